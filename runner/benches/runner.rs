//! Per-invocation cost of the sandbox, side by side with a naive wasmtime setup.
//!
//! `cargo bench -p runner` prints a table (median, p99, mean per invocation) and writes
//! `target/bench/runner.json`. Rows: an empty `_start` guest, the Rust echo guest and each
//! bundled planner through [`runner::Runner`] (pooling allocator, `InstancePre` once, a fresh
//! instance and WASI context per call), and the same empty and echo guests through a naive
//! setup (default engine, the module compiled once, a new `Linker` and WASI context and a
//! fresh instantiation per call). Bundled guests come from `cargo xtask build-guests`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use wasmtime::{Engine, Linker, Module, Store};
use wasmtime_wasi::WasiCtxBuilder;
use wasmtime_wasi::p1::WasiP1Ctx;
use wasmtime_wasi::p2::pipe::{MemoryInputPipe, MemoryOutputPipe};

const EMPTY: &str = r#"(module (memory (export "memory") 1) (func (export "_start")))"#;

struct Row {
    name: String,
    setup: &'static str,
    samples: Vec<Duration>,
    fuel: u64,
    outcome: String,
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_owned)
        .unwrap_or_default()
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

fn bench_runner(r: &runner::Runner, name: &str, wasm: &[u8], req: &[u8], n: usize) -> Option<Row> {
    let m = match r.prepare(wasm) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{name}: refused: {e}");
            return None;
        }
    };
    let mut last = None;
    for _ in 0..n / 10 {
        last = r.run(&m, req).ok();
    }
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        let rep = r.run(&m, req);
        samples.push(t.elapsed());
        last = rep.ok();
    }
    let rep = last?;
    Some(Row {
        name: name.to_owned(),
        setup: "runner",
        samples,
        fuel: rep.fuel_used,
        outcome: rep.outcome.code().to_owned(),
    })
}

fn bench_naive(name: &str, wasm: &[u8], req: &[u8], n: usize) -> Option<Row> {
    let engine = Engine::default();
    let module = Module::new(&engine, wasm).ok()?;
    let once = || -> wasmtime::Result<usize> {
        let mut linker: Linker<WasiP1Ctx> = Linker::new(&engine);
        wasmtime_wasi::p1::add_to_linker_sync(&mut linker, |s| s)?;
        let stdout = MemoryOutputPipe::new(1 << 20);
        let wasi = WasiCtxBuilder::new()
            .stdin(MemoryInputPipe::new(req.to_vec()))
            .stdout(stdout.clone())
            .args(&["planner"])
            .build_p1();
        let mut store = Store::new(&engine, wasi);
        let instance = linker.instantiate(&mut store, &module)?;
        let start = instance.get_typed_func::<(), ()>(&mut store, "_start")?;
        start.call(&mut store, ())?;
        Ok(stdout.contents().len())
    };
    for _ in 0..n / 10 {
        let _ = once();
    }
    let mut samples = Vec::with_capacity(n);
    let mut ok = true;
    for _ in 0..n {
        let t = Instant::now();
        ok &= once().is_ok();
        samples.push(t.elapsed());
    }
    Some(Row {
        name: name.to_owned(),
        setup: "naive",
        samples,
        fuel: 0,
        outcome: if ok { "ok" } else { "error" }.to_owned(),
    })
}

fn main() {
    let policy = policy::Policies::builtin().map(|p| p.runner);
    let Ok(policy) = policy else {
        eprintln!("built-in policies do not load");
        std::process::exit(2);
    };
    let Ok(r) = runner::Runner::new(&policy) else {
        eprintln!("cannot start the runner");
        std::process::exit(2);
    };
    let request =
        std::fs::read(workspace().join("runner/tests/fixtures/request.json")).unwrap_or_default();
    let n: usize = std::env::var("BENCH_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let empty = wat::parse_str(EMPTY).unwrap_or_default();
    let mut rows = Vec::new();
    rows.extend(bench_runner(&r, "empty _start", &empty, &request, n));
    rows.extend(bench_naive("empty _start", &empty, &request, n));
    let mut missing = Vec::new();
    for name in ["echo", "baseline_fsm", "candidate_planner"] {
        let path = workspace().join("guests/wasm").join(format!("{name}.wasm"));
        match std::fs::read(&path) {
            Ok(wasm) => {
                let label = format!("{name} ({} KB)", wasm.len() / 1024);
                rows.extend(bench_runner(&r, &label, &wasm, &request, n));
                if name == "echo" {
                    rows.extend(bench_naive(&label, &wasm, &request, n));
                }
            }
            Err(_) => missing.push(name),
        }
    }
    // Host-side cost inside every run: strict parsing of the request.
    let t = Instant::now();
    for _ in 0..n {
        let _ = guest_sdk::from_json::<guest_sdk::PlanRequest>(&request);
    }
    let parse_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;

    println!(
        "{:<28} {:<7} {:>10} {:>10} {:>10} {:>10}  outcome",
        "guest", "setup", "median µs", "p99 µs", "mean µs", "fuel"
    );
    let mut json_rows = Vec::new();
    for row in &rows {
        let (median, p99, mean) = stats(&row.samples);
        println!(
            "{:<28} {:<7} {:>10.1} {:>10.1} {:>10.1} {:>10}  {}",
            row.name, row.setup, median, p99, mean, row.fuel, row.outcome
        );
        json_rows.push(serde_json::json!({
            "guest": row.name, "setup": row.setup, "iterations": row.samples.len(),
            "median_us": median, "p99_us": p99, "mean_us": mean,
            "fuel_used": row.fuel, "outcome": row.outcome,
        }));
    }
    println!(
        "request parse (host, inside every run): {parse_us:.1} µs, {} bytes",
        request.len()
    );
    for m in &missing {
        println!("missing guests/wasm/{m}.wasm: run `cargo xtask build-guests` first");
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace().join("target"));
    let out = target.join("bench");
    let doc = serde_json::json!({
        "bench": "runner", "request_bytes": request.len(), "request_parse_us": parse_us,
        "rows": json_rows, "missing": missing,
    });
    let written = std::fs::create_dir_all(&out).and_then(|_| {
        std::fs::write(
            out.join("runner.json"),
            serde_json::to_vec_pretty(&doc).unwrap_or_default(),
        )
    });
    match written {
        Ok(()) => println!("wrote {}", out.join("runner.json").display()),
        Err(e) => eprintln!("cannot write {}: {e}", out.display()),
    }
}
