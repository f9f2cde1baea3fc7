//! Fuzz target `runner`: raw bytes and wasm-smith modules through the runner's static checks
//! and a run. Every input must end as an outcome or a refusal with a one-line detail: a panic,
//! abort or host error is a bug. The wasm-smith module is built one of three ways (picked by
//! the input):
//!
//! - `wasi`: only the allowed imports (the runner.toml allowlist, with their WASI preview 1
//!   signatures) and the required exports (`_start`, `memory`), features the runner accepts:
//!   these modules pass the static checks and run, so traps, fuel, memory growth, stdout and
//!   the WASI host functions are exercised. Must never be `forbidden-import` or
//!   `missing-export`, and two runs give the same outcome, stdout and fuel.
//! - `no-imports`: the same but without any import (pure computation, start sections).
//! - `arbitrary`: any wasm-smith configuration (arbitrary imports and exports, refused
//!   features): mostly refusals, which must be named.
//!
//! Needs the `sandbox` feature (links wasmtime).
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use wasm_encoder::{
    EntityType, ExportKind, ExportSection, Function, FunctionSection, ImportSection, MemorySection,
    MemoryType, Module, TypeSection, ValType,
};

const REQUEST: &[u8] = include_bytes!("../../runner/tests/fixtures/request.json");

fn runner() -> &'static runner::Runner {
    static R: OnceLock<runner::Runner> = OnceLock::new();
    R.get_or_init(|| {
        let mut p = policy::Policies::builtin()
            .expect("built-in policies")
            .runner;
        p.limits.fuel = 1_000_000;
        p.limits.deadline_ms = 200;
        p.limits.memory_bytes = 4 << 20;
        runner::Runner::new(&p).expect("runner")
    })
}

/// WASI preview 1 signatures of every function the built-in allowlist admits.
fn wasi_signature(name: &str) -> Option<(&'static [ValType], &'static [ValType])> {
    use ValType::{I32, I64};
    const R: &[ValType] = &[I32];
    Some(match name {
        "args_get" | "args_sizes_get" | "environ_get" | "environ_sizes_get" => (&[I32, I32], R),
        "clock_res_get" | "fd_fdstat_get" | "fd_prestat_get" | "random_get" => (&[I32, I32], R),
        "clock_time_get" => (&[I32, I64, I32], R),
        "fd_close" => (&[I32], R),
        "fd_prestat_dir_name" => (&[I32, I32, I32], R),
        "fd_read" | "fd_write" => (&[I32, I32, I32, I32], R),
        "fd_seek" => (&[I32, I64, I32, I32], R),
        "proc_exit" => (&[I32], &[]),
        "sched_yield" => (&[], R),
        _ => return None,
    })
}

/// A module importing every allowed WASI function (wasm-smith's `available_imports`).
fn wasi_imports() -> &'static [u8] {
    static M: OnceLock<Vec<u8>> = OnceLock::new();
    M.get_or_init(|| {
        let allow = &policy::Policies::builtin()
            .expect("built-in policies")
            .runner
            .imports;
        let mut types = TypeSection::new();
        let mut imports = ImportSection::new();
        let mut n = 0;
        for name in allow.allowed() {
            let (params, results) = wasi_signature(name).unwrap_or_else(|| {
                panic!("fuzz/runner.rs: no WASI signature for allowed `{name}`")
            });
            types
                .ty()
                .function(params.iter().copied(), results.iter().copied());
            imports.import("wasi_snapshot_preview1", name, EntityType::Function(n));
            n += 1;
        }
        assert!(n > 0, "the allowlist admits no WASI function");
        let mut m = Module::new();
        m.section(&types).section(&imports);
        m.finish()
    })
}

/// A module exporting `_start: [] -> []` and `memory` (wasm-smith's `exports`).
fn required_exports() -> &'static [u8] {
    static M: OnceLock<Vec<u8>> = OnceLock::new();
    M.get_or_init(|| {
        let mut types = TypeSection::new();
        types.ty().function([], []);
        let mut funcs = FunctionSection::new();
        funcs.function(0);
        let mut memories = MemorySection::new();
        memories.memory(MemoryType {
            minimum: 1,
            maximum: None,
            memory64: false,
            shared: false,
            page_size_log2: None,
        });
        let mut exports = ExportSection::new();
        exports.export("_start", ExportKind::Func, 0);
        exports.export("memory", ExportKind::Memory, 0);
        let mut code = wasm_encoder::CodeSection::new();
        let mut body = Function::new([]);
        body.instructions().end();
        code.function(&body);
        let mut m = Module::new();
        m.section(&types)
            .section(&funcs)
            .section(&memories)
            .section(&exports)
            .section(&code);
        m.finish()
    })
}

/// With `AIRLOCK_FUZZ_STATS=1`, outcome counts per mode on stderr at every power of two
/// (to see that the generated modules run, and are not all refused), and why a constrained
/// module was refused.
fn tally(mode: Mode, report: &runner::RunReport) {
    let outcome = report.outcome;
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicU64, Ordering};
    static ON: OnceLock<bool> = OnceLock::new();
    if !*ON.get_or_init(|| std::env::var_os("AIRLOCK_FUZZ_STATS").is_some()) {
        return;
    }
    static COUNTS: Mutex<Vec<(Mode, runner::Outcome, u64)>> = Mutex::new(Vec::new());
    static N: AtomicU64 = AtomicU64::new(0);
    let mut c = COUNTS.lock().unwrap_or_else(|p| p.into_inner());
    match c.iter_mut().find(|(m, o, _)| *m == mode && *o == outcome) {
        Some(e) => e.2 += 1,
        None => c.push((mode, outcome, 1)),
    }
    let n = N.fetch_add(1, Ordering::Relaxed) + 1;
    if mode != Mode::Arbitrary && outcome.is_refusal() {
        eprintln!(
            "runner stats: {mode:?} refused {}: {}",
            outcome.code(),
            report.detail
        );
    }
    if n.is_power_of_two() {
        c.sort_by_key(|(m, o, _)| (*m as u8, *o));
        let line: Vec<String> = c
            .iter()
            .map(|(m, o, k)| format!("{m:?}/{}={k}", o.code()))
            .collect();
        eprintln!("runner stats after {n} modules: {}", line.join(" "));
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Mode {
    Wasi,
    NoImports,
    Arbitrary,
}

fn check(report: &runner::RunReport, what: &str) {
    assert!(runner::Outcome::ALL.contains(&report.outcome));
    assert!(
        !report.detail.contains('\n'),
        "{what}: detail not one line: {:?}",
        report.detail
    );
    if report.outcome != runner::Outcome::Completed {
        assert!(
            !report.detail.is_empty(),
            "{what}: {} without a detail",
            report.outcome.code()
        );
    }
}

fuzz_target!(|data: &[u8]| {
    let r = runner();
    // Raw bytes as a module.
    let report = r
        .run_wasm(data, REQUEST)
        .expect("raw bytes: not a host error");
    check(&report, "raw bytes");

    // The same bytes as wasm-smith input.
    let mut u = arbitrary::Unstructured::new(data);
    let mode = match u.int_in_range(0u8..=3).unwrap_or(0) {
        0 | 1 => Mode::Wasi,
        2 => Mode::NoImports,
        _ => Mode::Arbitrary,
    };
    let Ok(mut config) = u.arbitrary::<wasm_smith::Config>() else {
        return;
    };
    // Room for memories above the fuzz runner's 4 MiB limit, not for huge ones.
    config.max_memory32_bytes = config.max_memory32_bytes.min(1 << 26);
    if mode != Mode::Arbitrary {
        config.exports = Some(required_exports().to_vec());
        if mode == Mode::Wasi {
            config.available_imports = Some(wasi_imports().to_vec());
        } else {
            config.max_imports = 0;
        }
        // Features the built-in runner.toml refuses, and shapes it does not take.
        config.threads_enabled = false;
        config.shared_everything_threads_enabled = false;
        config.memory64_enabled = false;
        config.exceptions_enabled = false;
        config.gc_enabled = false;
        config.relaxed_simd_enabled = false;
        config.custom_page_sizes_enabled = false;
        // The exported memory is generated beyond `max_memories`: no other one (one memory).
        config.max_memories = 0;
        config.max_tables = config.max_tables.min(1);
        config.max_table_elements = config.max_table_elements.min(100_000);
        config.max_memory32_bytes = config.max_memory32_bytes.min(8 << 20);
    }
    let Ok(module) = wasm_smith::Module::new(config, &mut u) else {
        return;
    };
    let bytes = module.to_bytes();
    let report = r
        .run_wasm(&bytes, REQUEST)
        .expect("wasm-smith module: not a host error");
    check(&report, "wasm-smith module");
    tally(mode, &report);
    if mode == Mode::Arbitrary {
        return;
    }
    assert!(
        !matches!(
            report.outcome,
            runner::Outcome::ForbiddenImport | runner::Outcome::MissingExport
        ),
        "{mode:?} module refused: {} {}",
        report.outcome.code(),
        report.detail
    );
    assert!(
        !report.detail.contains("imports do not match"),
        "{mode:?} module: {}",
        report.detail
    );
    // Determinism: the same module and request give the same outcome, stdout and fuel (a wall
    // deadline is the one outcome that depends on the machine).
    let again = r
        .run_wasm(&bytes, REQUEST)
        .expect("wasm-smith module, second run: not a host error");
    let deadline = runner::Outcome::DeadlineExceeded;
    if report.outcome != deadline && again.outcome != deadline {
        assert_eq!(
            report.outcome, again.outcome,
            "outcome differs between runs"
        );
        assert_eq!(report.stdout, again.stdout, "stdout differs between runs");
        assert_eq!(
            report.fuel_used, again.fuel_used,
            "fuel differs between runs"
        );
    }
});
