//! The engine configuration and the one epoch ticker thread per engine.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use wasmtime::{Config, Enabled, Engine, InstanceAllocationStrategy, PoolingAllocationConfig};

use crate::RunnerError;

/// Period of the epoch ticker. The wall deadline is enforced to within about one tick.
pub(crate) const TICK: Duration = Duration::from_millis(5);

/// Instance slots in the pooling allocator by default: the most invocations that can run at
/// once. [`crate::HostOptions::pool_slots`] changes it (a host-side knob: profilers).
pub(crate) const POOL_SLOTS: u32 = 64;

// Linear memory: explicit bounds checks, not guard pages. Each slot reserves exactly
// `limits.memory_bytes` with no guard region, and `signals_based_traps(false)` makes the
// compiled code check every access against the memory's current size (a trap, never a
// signal). Why not wasmtime's default 4 GiB reservation + guard, which elides the checks: with
// it, every `memory.grow` makes pages accessible with `mprotect` and every slot reset makes them
// inaccessible again (the guard must start at the current size). Our planners grow memory on
// every call, so each invocation cost two `mprotect`s: each takes the process's mmap lock for
// writing and shoots down the other core's TLB, which serialised replay workers (2 workers ran
// at 1.0x one worker's throughput). With explicit checks wasmtime may leave grown pages
// accessible across reuse (they are reset to the image, then zero, like the rest), no
// syscall changes protections per call, and two workers run at 1.9x. BENCHMARKS.md has the
// side-by-side figures.

/// Dirty linear-memory bytes reset in place (from the module's image) when a slot is reused,
/// when the kernel has `PAGEMAP_SCAN` (Linux 6.7+): the pages stay mapped, so the next
/// instance does not fault them in again. Past this, pages are decommitted (`madvise`).
const KEEP_RESIDENT_WITH_PAGEMAP: usize = 4 * 1024 * 1024;

/// Without `PAGEMAP_SCAN` the kept-resident prefix is `memset` on every reuse whether or not
/// it was touched, so it stays small.
const KEEP_RESIDENT_WITHOUT_PAGEMAP: usize = 64 * 1024;

const WASM_PAGE: u64 = 65_536;

/// Builds the engine configuration for `policy`. Returns the config and a description of the
/// settings that matter for compiled code (part of the compiled-module cache key).
pub(crate) fn config(
    policy: &policy::RunnerPolicy,
    pool_slots: u32,
) -> Result<(Config, String), RunnerError> {
    let limits = &policy.limits;
    let refuses = |name: &str| policy.refused_features.iter().any(|r| r == name);
    let bad = |what: &str| RunnerError::Engine(format!("{what} does not fit this host"));
    let max_memory = limits.memory_bytes.div_ceil(WASM_PAGE) * WASM_PAGE;
    let max_memory_usize = usize::try_from(max_memory).map_err(|_| bad("memory_bytes"))?;
    let stack = usize::try_from(limits.stack_bytes).map_err(|_| bad("stack_bytes"))?;
    let tables = usize::try_from(limits.table_elements).map_err(|_| bad("table_elements"))?;

    let mut pool = PoolingAllocationConfig::default();
    pool.total_core_instances(pool_slots)
        .total_memories(pool_slots)
        .total_tables(pool_slots)
        .total_gc_heaps(pool_slots)
        .max_memories_per_module(1)
        .max_tables_per_module(1)
        .max_memory_size(max_memory_usize)
        .table_elements(tables);
    // Resetting a reused slot: every dirty page is put back to the module's original contents
    // either way (in place or by decommitting); what differs is whether the next instance has
    // to fault the pages in again.
    if PoolingAllocationConfig::is_pagemap_scan_available() {
        pool.pagemap_scan(Enabled::Yes)
            .linear_memory_keep_resident(KEEP_RESIDENT_WITH_PAGEMAP)
            .table_keep_resident(64 * 1024);
    } else {
        pool.linear_memory_keep_resident(KEEP_RESIDENT_WITHOUT_PAGEMAP)
            .table_keep_resident(16 * 1024);
    }

    let mut c = Config::new();
    c.consume_fuel(true)
        .epoch_interruption(true)
        .max_wasm_stack(stack)
        .cranelift_nan_canonicalization(true)
        .relaxed_simd_deterministic(true)
        .wasm_relaxed_simd(!refuses("relaxed-simd") && !refuses("simd"))
        .wasm_simd(!refuses("simd"))
        .wasm_tail_call(!refuses("tail-call"))
        .wasm_multi_memory(!refuses("multi-memory"))
        .wasm_memory64(!refuses("memory64"))
        .wasm_gc(!refuses("gc"))
        .wasm_function_references(!refuses("gc"))
        .wasm_exceptions(!refuses("exceptions") && !refuses("gc"))
        .wasm_stack_switching(false)
        .wasm_component_model(false)
        .wasm_reference_types(true)
        .wasm_bulk_memory(true)
        .wasm_multi_value(true)
        .signals_based_traps(false)
        .memory_reservation(max_memory)
        .memory_reservation_for_growth(0)
        .memory_guard_size(0)
        .memory_may_move(false)
        // No wasm backtrace is captured when the guest stops with an error: a guest built with
        // `airlock_main!` ends through `proc_exit` (an error to wasmtime), and capturing and
        // symbolizing its frames cost ~3 % of a replay. No outcome or detail uses it (a trap's
        // detail is the `Trap` itself); the compiled code is the same.
        .wasm_backtrace_max_frames(None)
        .allocation_strategy(InstanceAllocationStrategy::Pooling(pool));
    let settings = format!(
        "fuel=on epoch=on nan-canonical=on relaxed-simd-deterministic=on stack={stack} \
         bounds=explicit reservation={max_memory} guard=0 max-memory={max_memory} refused={}",
        policy.refused_features.join(",")
    );
    Ok((c, settings))
}

/// Builds the engine for `policy`.
pub(crate) fn engine(
    policy: &policy::RunnerPolicy,
    pool_slots: u32,
) -> Result<(Engine, String), RunnerError> {
    let (config, settings) = config(policy, pool_slots)?;
    let engine = Engine::new(&config).map_err(|e| RunnerError::Engine(format!("{e:#}")))?;
    Ok((engine, settings))
}

/// The single thread that advances the engine's epoch every [`TICK`]; stopped on drop.
#[derive(Debug)]
pub(crate) struct Ticker {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Ticker {
    pub(crate) fn start(engine: &Engine) -> Result<Self, RunnerError> {
        let stop = Arc::new(AtomicBool::new(false));
        let weak = engine.weak();
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("airlock-epoch".to_owned())
            .spawn(move || {
                while !flag.load(Ordering::Relaxed) {
                    std::thread::park_timeout(TICK);
                    match weak.upgrade() {
                        Some(engine) => engine.increment_epoch(),
                        None => break,
                    }
                }
            })
            .map_err(|e| RunnerError::Engine(format!("cannot start the epoch thread: {e}")))?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// Epoch ticks that cover `deadline_ms` (one extra for the partial tick in progress).
pub(crate) fn deadline_ticks(deadline_ms: u64) -> u64 {
    let tick_ms = u64::try_from(TICK.as_millis()).unwrap_or(1).max(1);
    deadline_ms.div_ceil(tick_ms).saturating_add(1)
}
