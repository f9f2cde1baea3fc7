//! Per-invocation cost of the sandbox, side by side with a naive wasmtime setup, in one run.
//!
//! `cargo bench -p runner [-- --iterations N] [-- --json PATH]` (release profile) prints a table
//! (median, p99, mean wall time per invocation; median and p99 of the calling thread's CPU time
//! per invocation; the share of calls that spent 10 µs or more off the CPU; page faults, fuel,
//! outcome) and writes it as JSON (default `$CARGO_TARGET_DIR/bench-runner.json`, else
//! `target/bench-runner.json`). The goal is judged on wall time; the CPU-time columns say how
//! much of a wall-time tail was the scheduler running something else on a shared machine.
//!
//! Rows, every one a fresh instance per call:
//! - `runner`: an empty `_start` guest, the Rust echo guest and every bundled guest
//!   (`guests/wasm/*.wasm`, from `cargo xtask build-guests`) through [`runner::Runner`] on the
//!   CONTRACT example request; plus the echo guest on a different request every call (no
//!   request seen before, so the strict request validation is never a cache hit).
//! - `naive`: the same empty and echo guests through a default engine, the module compiled
//!   once, and per call a new `Linker`, WASI context (stdin, stdout and stderr pipes) and
//!   instantiation. Its stdout must equal the sandbox's, byte for byte, or the bench fails.
//! - `naive+compile`: the echo guest with `Module::new` per call as well (few iterations).
//!
//! Then the compiled-module cache: `prepare` of the echo guest compiling, loading from the
//! cache directory (a new runner: deserialize only) and from memory, with where the code came
//! from ([`runner::CodeSource`]): a hit must not say `Compiled`.
//!
//! `AIRLOCK_POOL_SLOTS=N` (see [`runner::HostOptions`]) sets the runner's pool size (default 64
//! slots of `memory_bytes` each, about 4 GiB of address space); `2` keeps
//! `valgrind --tool=callgrind` small.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use wasmtime::{Engine, Linker, Module, Store};
use wasmtime_wasi::WasiCtxBuilder;
use wasmtime_wasi::p1::WasiP1Ctx;
use wasmtime_wasi::p2::pipe::{MemoryInputPipe, MemoryOutputPipe};

const EMPTY: &str = r#"(module (memory (export "memory") 1) (func (export "_start")))"#;

/// The goal for the echo guest (issue #3): median and p99 per invocation, µs.
const GOAL_MEDIAN_US: f64 = 25.0;
const GOAL_P99_US: f64 = 60.0;

struct Row {
    name: String,
    setup: &'static str,
    /// Wall time per call.
    samples: Vec<Duration>,
    /// The calling thread's CPU time per call (user + system, `CLOCK_THREAD_CPUTIME_ID`): the
    /// wall time minus the time the scheduler gave the core to someone else. On a shared
    /// 2-core machine the wall-time tail is mostly that; the CPU-time tail is the call's own.
    cpu: Vec<Duration>,
    /// Minor page faults of the process per timed call (kernel work wall time includes and
    /// instruction counts do not).
    faults: f64,
    fuel: u64,
    outcome: String,
}

/// This thread's CPU time so far.
fn thread_cpu() -> Duration {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    Duration::new(
        u64::try_from(t.tv_sec).unwrap_or(0),
        u32::try_from(t.tv_nsec).unwrap_or(0),
    )
}

/// Times `n` calls of `call`: (wall, thread CPU) per call.
fn timed<T>(n: usize, mut call: impl FnMut() -> T) -> (Vec<Duration>, Vec<Duration>) {
    let mut wall = Vec::with_capacity(n);
    let mut cpu = Vec::with_capacity(n);
    for _ in 0..n {
        let c = thread_cpu();
        let t = Instant::now();
        std::hint::black_box(call());
        wall.push(t.elapsed());
        cpu.push(thread_cpu().saturating_sub(c));
    }
    (wall, cpu)
}

/// Minor page faults of this process so far (`/proc/self/stat` field 10).
fn minor_faults() -> u64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let after = s.rsplit_once(')')?.1.to_owned();
            after.split_whitespace().nth(7)?.parse().ok()
        })
        .unwrap_or(0)
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_owned)
        .unwrap_or_default()
}

fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("bench failed: {msg}");
    std::process::exit(1)
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".to_owned())
}

fn stats(samples: &[Duration]) -> (f64, f64, f64) {
    let mut us: Vec<f64> = samples.iter().map(|d| d.as_secs_f64() * 1e6).collect();
    us.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| {
        us.get(((us.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let mean = us.iter().sum::<f64>() / us.len().max(1) as f64;
    (at(0.5), at(0.99), mean)
}

/// Runs `module` on each request in turn (cycling), `n` timed calls after `n / 10` warm-up
/// calls. Returns the row and the last report.
fn bench_runner(
    r: &runner::Runner,
    name: &str,
    wasm: &[u8],
    requests: &[Vec<u8>],
    n: usize,
) -> Option<(Row, runner::RunReport)> {
    let m = match r.prepare(wasm) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{name}: refused: {e}");
            return None;
        }
    };
    let mut cycle = requests.iter().cycle();
    let mut next = || cycle.next().map(Vec::as_slice).unwrap_or_default();
    for _ in 0..n / 10 {
        let _ = r.run(&m, next());
    }
    let mut last = None;
    let faults = minor_faults();
    let (samples, cpu) = timed(n, || {
        let req = next();
        match r.run(&m, req) {
            Ok(rep) => last = Some(rep),
            Err(e) => fail(format!("{name}: host error {e}")),
        }
    });
    let faults = (minor_faults() - faults) as f64 / n.max(1) as f64;
    let rep = last?;
    let row = Row {
        name: name.to_owned(),
        setup: "runner",
        samples,
        cpu,
        faults,
        fuel: rep.fuel_used,
        outcome: rep.outcome.code().to_owned(),
    };
    Some((row, rep))
}

/// One naive invocation: new `Linker`, WASI context and instance; returns stdout.
fn naive_once(engine: &Engine, module: &Module, req: &[u8]) -> wasmtime::Result<Vec<u8>> {
    let mut linker: Linker<WasiP1Ctx> = Linker::new(engine);
    wasmtime_wasi::p1::add_to_linker_sync(&mut linker, |s| s)?;
    let stdout = MemoryOutputPipe::new(1 << 20);
    let stderr = MemoryOutputPipe::new(1 << 16);
    let wasi = WasiCtxBuilder::new()
        .stdin(MemoryInputPipe::new(req.to_vec()))
        .stdout(stdout.clone())
        .stderr(stderr.clone())
        .args(&["planner"])
        .build_p1();
    let mut store = Store::new(engine, wasi);
    let instance = linker.instantiate(&mut store, module)?;
    let start = instance.get_typed_func::<(), ()>(&mut store, "_start")?;
    match start.call(&mut store, ()) {
        Ok(()) => {}
        // A Rust guest ends with `proc_exit(0)` (`std::process::exit`): that is completion.
        Err(e)
            if e.downcast_ref::<wasmtime_wasi::I32Exit>()
                .is_some_and(|x| x.0 == 0) => {}
        Err(e) => return Err(e),
    }
    drop(store);
    Ok(stdout.contents().to_vec())
}

/// The naive setup on `wasm`; every call must complete with exactly `expected` on stdout.
/// `compile_each_call` also compiles the module per call.
fn bench_naive(
    name: &str,
    wasm: &[u8],
    req: &[u8],
    expected: &[u8],
    n: usize,
    compile_each_call: bool,
) -> Row {
    let engine = Engine::default();
    let compiled = Module::new(&engine, wasm).unwrap_or_else(|e| fail(format!("{name}: {e}")));
    let once = || -> Vec<u8> {
        let fresh;
        let module = if compile_each_call {
            fresh = Module::new(&engine, wasm).unwrap_or_else(|e| fail(format!("{name}: {e}")));
            &fresh
        } else {
            &compiled
        };
        let out = naive_once(&engine, module, req)
            .unwrap_or_else(|e| fail(format!("{name} (naive): {e:#}")));
        if out != expected {
            fail(format!(
                "{name} (naive): stdout differs from the sandbox's ({} vs {} bytes)",
                out.len(),
                expected.len()
            ));
        }
        out
    };
    for _ in 0..(n / 10).max(1) {
        once();
    }
    let faults = minor_faults();
    let (samples, cpu) = timed(n, once);
    let faults = (minor_faults() - faults) as f64 / n.max(1) as f64;
    Row {
        faults,
        name: name.to_owned(),
        setup: if compile_each_call {
            "naive+compile"
        } else {
            "naive"
        },
        samples,
        cpu,
        fuel: 0,
        outcome: "completed (stdout = sandbox's)".to_owned(),
    }
}

/// `prepare` timings for the compiled-module cache: compile, disk hit (new runner), memory hit.
fn bench_cache(policy: &policy::RunnerPolicy, wasm: &[u8]) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("airlock-bench-cache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let host = runner::HostOptions::from_env().unwrap_or_else(|e| fail(e));
    let runner_for = || {
        runner::Runner::with_host_options(policy, host)
            .unwrap_or_else(|e| fail(e))
            .with_cache_dir(dir.clone())
    };
    let timed = |r: &runner::Runner| {
        let t = Instant::now();
        let p = r.prepare(wasm).unwrap_or_else(|e| fail(e));
        (t.elapsed().as_secs_f64() * 1e3, p.source())
    };
    let first = runner_for();
    let (compile_ms, compile_src) = timed(&first);
    let (memory_ms, memory_src) = timed(&first);
    let mut disk = Vec::new();
    for _ in 0..5 {
        let r = runner_for();
        disk.push(timed(&r));
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut disk_ms: Vec<f64> = disk.iter().map(|d| d.0).collect();
    disk_ms.sort_by(|a, b| a.total_cmp(b));
    let disk_median = disk_ms.get(disk_ms.len() / 2).copied().unwrap_or(0.0);
    if compile_src != runner::CodeSource::Compiled
        || memory_src != runner::CodeSource::MemoryCache
        || disk.iter().any(|d| d.1 != runner::CodeSource::DiskCache)
    {
        fail(format!(
            "cache: expected Compiled, MemoryCache, DiskCache; got {compile_src:?}, {memory_src:?}, {:?}",
            disk.iter().map(|d| d.1).collect::<Vec<_>>()
        ));
    }
    println!(
        "prepare echo: compile {compile_ms:.1} ms ({compile_src:?}) · cache dir hit {disk_median:.2} ms \
         median of 5 new runners (DiskCache: deserialize, no compilation) · memory hit {memory_ms:.3} ms ({memory_src:?})"
    );
    serde_json::json!({
        "compile_ms": compile_ms, "disk_hit_ms_median": disk_median, "disk_hit_ms": disk_ms,
        "memory_hit_ms": memory_ms,
        "sources": [format!("{compile_src:?}"), "DiskCache", format!("{memory_src:?}")],
    })
}

/// The fixture request with `request_id` made unique per `i`.
fn request_variant(base: &[u8], i: usize) -> Vec<u8> {
    let mut v: serde_json::Value =
        serde_json::from_slice(base).unwrap_or_else(|e| fail(format!("fixture request: {e}")));
    v["request_id"] = serde_json::Value::String(format!("bench-{i:06}"));
    serde_json::to_vec(&v).unwrap_or_else(|e| fail(e))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let n: usize = flag("--iterations")
        .or_else(|| std::env::var("BENCH_ITERATIONS").ok())
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let json_path = flag("--json").map(PathBuf::from).unwrap_or_else(|| {
        std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| workspace().join("target"))
            .join("bench-runner.json")
    });
    // `--only TEXT`: just the rows whose guest name contains TEXT, no compile-per-call row and
    // no cache section (for profiling one row under valgrind).
    let only = flag("--only");
    let wanted = |label: &str| only.as_deref().is_none_or(|o| label.contains(o));
    let load_before = loadavg();
    let policy = policy::Policies::builtin()
        .map(|p| p.runner)
        .unwrap_or_else(|e| fail(format!("built-in policies: {e}")));
    // `AIRLOCK_POOL_SLOTS=2` shrinks the pool so that valgrind can run the bench.
    let host = runner::HostOptions::from_env().unwrap_or_else(|e| fail(e));
    let r = runner::Runner::with_host_options(&policy, host).unwrap_or_else(|e| fail(e));
    let request = std::fs::read(workspace().join("runner/tests/fixtures/request.json"))
        .unwrap_or_else(|e| fail(format!("fixture request: {e}")));
    let one = [request.clone()];
    let empty = wat::parse_str(EMPTY).unwrap_or_else(|e| fail(e));

    let mut guests: Vec<(String, Vec<u8>)> = std::fs::read_dir(workspace().join("guests/wasm"))
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "wasm"))
                .filter_map(|p| {
                    let name = p.file_stem()?.to_string_lossy().into_owned();
                    Some((name, std::fs::read(&p).ok()?))
                })
                .collect()
        })
        .unwrap_or_default();
    // echo first, then the planners by name.
    guests.sort_by_key(|(name, _)| (name != "echo", name.clone()));
    let Some(echo) = guests
        .iter()
        .find(|(name, _)| name == "echo")
        .map(|g| g.1.clone())
    else {
        fail("guests/wasm/echo.wasm is missing: run `cargo xtask build-guests` first")
    };

    let mut rows = Vec::new();
    if wanted("empty _start") {
        let (row, rep) = bench_runner(&r, "empty _start", &empty, &one, n)
            .unwrap_or_else(|| fail("empty guest"));
        rows.push(row);
        rows.push(bench_naive(
            "empty _start",
            &empty,
            &request,
            &rep.stdout,
            n,
            false,
        ));
    }
    for (name, wasm) in &guests {
        let label = format!("{name} ({} KB)", wasm.len() / 1024);
        if !wanted(&label) {
            continue;
        }
        let Some((row, rep)) = bench_runner(&r, &label, wasm, &one, n) else {
            continue;
        };
        rows.push(row);
        if name == "echo" {
            if !rep.is_completed() {
                fail(format!("echo: {} ({})", rep.outcome, rep.detail));
            }
            let fresh: Vec<Vec<u8>> = (0..n + n / 10 + 1)
                .map(|i| request_variant(&request, i))
                .collect();
            if let Some((mut row, _)) = bench_runner(&r, &label, wasm, &fresh, n) {
                row.name = format!("{label}, new request");
                rows.push(row);
            }
            rows.push(bench_naive(&label, wasm, &request, &rep.stdout, n, false));
            if only.is_none() {
                rows.push(bench_naive(&label, wasm, &request, &rep.stdout, 5, true));
            }
        }
    }
    // Host-side strict parse of the request (what the runner does on a request not seen before).
    let t = Instant::now();
    for _ in 0..n {
        let _ = std::hint::black_box(guest_sdk::from_json::<guest_sdk::PlanRequest>(
            std::hint::black_box(&request),
        ));
    }
    let parse_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;

    println!(
        "{:<34} {:<13} {:>10} {:>10} {:>10} {:>9} {:>9} {:>8} {:>8} {:>10}  outcome",
        "guest",
        "setup",
        "median µs",
        "p99 µs",
        "mean µs",
        "cpu med",
        "cpu p99",
        "off-cpu",
        "faults",
        "fuel"
    );
    let mut json_rows = Vec::new();
    let mut echo_goal = None;
    for row in &rows {
        let (median, p99, mean) = stats(&row.samples);
        let (cpu_median, cpu_p99, _) = stats(&row.cpu);
        // Calls that spent 10 µs or more off the CPU (preempted, or waiting on a fault).
        let off = row
            .samples
            .iter()
            .zip(&row.cpu)
            .filter(|(w, c)| w.saturating_sub(**c) >= Duration::from_micros(10))
            .count();
        let off_pct = 100.0 * off as f64 / row.samples.len().max(1) as f64;
        println!(
            "{:<34} {:<13} {:>10.1} {:>10.1} {:>10.1} {:>9.1} {:>9.1} {:>7.1}% {:>8.1} {:>10}  {}",
            row.name,
            row.setup,
            median,
            p99,
            mean,
            cpu_median,
            cpu_p99,
            off_pct,
            row.faults,
            row.fuel,
            row.outcome
        );
        if row.setup == "runner" && row.name.starts_with("echo (") && !row.name.contains(',') {
            echo_goal = Some((median, p99, cpu_p99));
        }
        json_rows.push(serde_json::json!({
            "guest": row.name, "setup": row.setup, "iterations": row.samples.len(),
            "median_us": median, "p99_us": p99, "mean_us": mean,
            "cpu_median_us": cpu_median, "cpu_p99_us": cpu_p99, "off_cpu_10us_pct": off_pct,
            "minor_faults_per_call": row.faults, "fuel_used": row.fuel, "outcome": row.outcome,
        }));
    }
    println!(
        "strict request parse on the host: {parse_us:.1} µs ({} bytes)",
        request.len()
    );
    let cache = if only.is_none() {
        bench_cache(&policy, &echo)
    } else {
        serde_json::Value::Null
    };
    let load_after = loadavg();
    println!("load average: {load_before} (start), {load_after} (end); 2 cores");
    if let Some((median, p99, cpu_p99)) = echo_goal {
        // Judged on wall time; the thread-CPU p99 beside it says how much of a miss is time
        // the scheduler gave to other processes.
        let met = median <= GOAL_MEDIAN_US && p99 <= GOAL_P99_US;
        println!(
            "echo goal ≤ {GOAL_MEDIAN_US} µs median, ≤ {GOAL_P99_US} µs p99 (wall): {median:.1} / {p99:.1} µs: {} (thread-CPU p99 {cpu_p99:.1} µs)",
            if met { "met" } else { "NOT met" }
        );
    }
    let doc = serde_json::json!({
        "bench": "runner", "request_bytes": request.len(), "request_parse_us": parse_us,
        "iterations": n, "loadavg_start": load_before, "loadavg_end": load_after,
        "goal": {"echo_median_us": GOAL_MEDIAN_US, "echo_p99_us": GOAL_P99_US},
        "rows": json_rows, "cache": cache,
    });
    if let Some(parent) = json_path.parent() {
        let _ = std::fs::create_dir_all(parent);
    }
    match std::fs::write(
        &json_path,
        serde_json::to_vec_pretty(&doc).unwrap_or_default(),
    ) {
        Ok(()) => println!("wrote {}", json_path.display()),
        Err(e) => fail(format!("cannot write {}: {e}", json_path.display())),
    }
}
