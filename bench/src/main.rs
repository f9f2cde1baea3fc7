//! `airlock-bench`: airlock's sandbox measured side by side with native code, naive wasmtime,
//! wasmi and Extism, in one process run, on the bundled guests and the held-out corpus.
//!
//! ```text
//! cargo run --release --manifest-path bench/Cargo.toml -- [--json FILE] [--iterations N] [--only KEY]...
//! ```
//!
//! Prints Markdown tables (medians and p99 per call, replay throughput, host memory, the goals)
//! and writes the same figures as JSON. Ratios are taken within this one run, so a loaded
//! machine slows every column alike; the load average before and after is printed.
//! `--only KEY` runs only the benchmarks whose key contains KEY (keys are printed in the
//! tables), e.g. under `valgrind --tool=callgrind` with `AIRLOCK_POOL_SLOTS=2` (a small pool:
//! see `runner::HostOptions`).

mod engines;
mod proc;
mod stats;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use serde::Serialize;

use crate::stats::{Plan, Samples, measure, measure_inner};

const USAGE: &str = "usage: airlock-bench [--json FILE] [--iterations N] [--only KEY]...

  --json FILE      also write every figure as JSON to FILE
  --iterations N   timed calls per per-invocation benchmark (default 2000; slow hosts and
                   cold starts use fewer, see BENCHMARKS.md)
  --only KEY       run only benchmarks whose key contains KEY (repeatable)
  --root DIR       the airlock checkout (default: the parent of this crate)

environment:
  AIRLOCK_POOL_SLOTS=N   instance slots of the runner's pooling allocator (default 64, each
                         reserving the policy's memory_bytes, 64 MiB); 2 keeps valgrind small
";

type Res<T> = Result<T, String>;

#[derive(Debug)]
struct Args {
    json: Option<PathBuf>,
    iterations: usize,
    only: Vec<String>,
    root: PathBuf,
}

fn parse_args(mut it: impl Iterator<Item = String>) -> Res<Args> {
    let mut args = Args {
        json: None,
        iterations: 2000,
        only: Vec::new(),
        root: Path::new(env!("CARGO_MANIFEST_DIR")).join(".."),
    };
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("`{name}` needs a value"));
        match a.as_str() {
            "--json" => args.json = Some(PathBuf::from(value("--json")?)),
            "--iterations" => {
                let v = value("--iterations")?;
                args.iterations = v
                    .parse()
                    .ok()
                    .filter(|n| *n >= 1)
                    .ok_or_else(|| format!("`--iterations {v}` is not a positive integer"))?;
            }
            "--only" => args.only.push(value("--only")?),
            "--root" => args.root = PathBuf::from(value("--root")?),
            "-h" | "--help" => return Err(String::new()),
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse_args(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) if e.is_empty() => {
            print!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("airlock-bench: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    // The runner executes guests on the calling thread: give it a stack well above the
    // sandbox's wasm stack limit, like the replay workers.
    let worker = std::thread::Builder::new()
        .name("bench".into())
        .stack_size(replay::engine::WORKER_STACK_BYTES)
        .spawn(move || run(args));
    let result = match worker {
        Ok(h) => h
            .join()
            .unwrap_or_else(|_| Err("the benchmark thread stopped unexpectedly".into())),
        Err(e) => Err(format!("cannot start the benchmark thread: {e}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("airlock-bench: {e}");
            ExitCode::from(2)
        }
    }
}

// ---------------------------------------------------------------------------------------
// Results

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum Status {
    Measured,
    NotMeasured,
}

/// One per-call benchmark.
#[derive(Clone, Debug, Serialize)]
struct Row {
    key: String,
    section: &'static str,
    bench: String,
    runtime: String,
    status: Status,
    samples: usize,
    median_us: f64,
    p99_us: f64,
    mean_us: f64,
    /// Median over the section's reference row's median (see `REFERENCE`).
    ratio: Option<f64>,
    note: String,
}

/// Per section: the runtime whose median the ratio column divides by.
const REFERENCE: [(&str, &str); 3] = [
    ("invocation", AIRLOCK),
    ("cold-start", "cold: validate + compile"),
    ("broker", "broker::check"),
];

const AIRLOCK: &str = "airlock runner";

#[derive(Clone, Debug, Serialize)]
struct Throughput {
    key: String,
    planner: String,
    workers: usize,
    status: Status,
    rounds: usize,
    checkpoints: u64,
    invocations: u64,
    seconds: f64,
    checkpoints_per_s: f64,
    median_round_ms: f64,
    note: String,
}

#[derive(Clone, Debug, Serialize)]
struct Memory {
    status: Status,
    planner: String,
    workers: usize,
    invocations: usize,
    rss_before_kib: u64,
    peak_kib: u64,
    peak_reset: bool,
    first_1000_mean_rss_kib: f64,
    last_1000_mean_rss_kib: f64,
    growth_kib: f64,
    samples: usize,
    note: String,
}

#[derive(Clone, Debug, Serialize)]
struct Goal {
    goal: &'static str,
    target: &'static str,
    measured: String,
    status: &'static str,
}

#[derive(Debug, Serialize)]
struct Report {
    schema: &'static str,
    command: String,
    iterations: usize,
    cores: usize,
    load_before: Option<[f64; 3]>,
    load_after: Option<[f64; 3]>,
    wall_s: f64,
    versions: BTreeMap<&'static str, &'static str>,
    checkpoints: usize,
    rows: Vec<Row>,
    replay: Vec<Throughput>,
    memory: Option<Memory>,
    goals: Vec<Goal>,
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

impl Row {
    fn measured(
        key: String,
        section: &'static str,
        bench: &str,
        runtime: &str,
        s: &Samples,
    ) -> Row {
        Row {
            key,
            section,
            bench: bench.to_owned(),
            runtime: runtime.to_owned(),
            status: Status::Measured,
            samples: s.len(),
            median_us: us(s.median()),
            p99_us: us(s.p99()),
            mean_us: s.mean() / 1000.0,
            ratio: None,
            note: String::new(),
        }
    }

    fn not_measured(
        key: String,
        section: &'static str,
        bench: &str,
        runtime: &str,
        why: String,
    ) -> Row {
        Row {
            key,
            section,
            bench: bench.to_owned(),
            runtime: runtime.to_owned(),
            status: Status::NotMeasured,
            samples: 0,
            median_us: 0.0,
            p99_us: 0.0,
            mean_us: 0.0,
            ratio: None,
            note: why,
        }
    }

    fn with_note(mut self, note: impl Into<String>) -> Row {
        self.note = note.into();
        self
    }
}

// ---------------------------------------------------------------------------------------
// The run

type NativePlan = fn(&PlanRequest) -> Result<PlanOutput, PlanError>;

/// A guest's whole work on request bytes (what its `_start` does), natively.
type NativeGuest = fn(&[u8]) -> Res<Vec<u8>>;

/// The planners that also exist as native libraries: the plan function, and the guest's own
/// code from request bytes to stdout bytes.
const NATIVE: [(&str, NativePlan, NativeGuest); 3] = [
    ("echo", echo::plan, echo_guest),
    ("baseline_fsm", baseline_fsm::plan, |b| {
        native_bytes(baseline_fsm::plan, b)
    }),
    ("candidate_planner", candidate_planner::plan, |b| {
        native_bytes(candidate_planner::plan, b)
    }),
];

/// The echo guest's `main`, natively: `echo::respond` and the newline.
fn echo_guest(request: &[u8]) -> Res<Vec<u8>> {
    let mut bytes = echo::respond(request).map_err(|e| e.to_string())?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// A module that only returns: the per-invocation floor.
const EMPTY_WAT: &str = r#"(module (memory (export "memory") 1) (func (export "_start")))"#;

struct Checkpoint {
    request: PlanRequest,
    bytes: Vec<u8>,
}

struct Ctx {
    args: Args,
    policies: policy::Policies,
    host: runner::HostOptions,
    runner: runner::Runner,
    corpus: replay::Corpus,
    cps: Vec<Checkpoint>,
    /// `empty` first, then `guests/wasm/*.wasm` by name.
    modules: Vec<(String, Vec<u8>)>,
    #[cfg_attr(not(feature = "extism"), allow(dead_code))]
    extism_plugin: Result<Vec<u8>, String>,
    rows: Vec<Row>,
}

impl Ctx {
    fn wants(&self, key: &str) -> bool {
        self.args.only.is_empty() || self.args.only.iter().any(|o| key.contains(o.as_str()))
    }

    fn fast(&self) -> Plan {
        Plan {
            warmup: 20,
            iterations: self.args.iterations,
            budget: Duration::from_secs(6),
            min_samples: 50.min(self.args.iterations),
        }
    }

    fn module(&self, name: &str) -> Option<&[u8]> {
        self.modules
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.as_slice())
    }

    fn cp(&self, i: usize) -> &Checkpoint {
        &self.cps[i % self.cps.len()]
    }
}

fn run(args: Args) -> Res<()> {
    let started = Instant::now();
    let load_before = proc::loadavg();
    // The binary by name only: the report is committed, and a machine's paths stay out of it.
    let command = std::iter::once("airlock-bench".to_owned())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let root = args.root.clone();
    let policies =
        policy::Policies::builtin().map_err(|e| format!("cannot read the policies: {e}"))?;
    let host = runner::HostOptions::from_env()?;
    let runner = runner::Runner::with_host_options(&policies.runner, host)
        .map_err(|e| format!("cannot start the runner: {e}"))?;
    let corpus_dir = root.join("corpus/held-out");
    let corpus = replay::Corpus::load(&corpus_dir, &policies)
        .map_err(|e| format!("cannot load `{}`: {e}", corpus_dir.display()))?;
    let cps: Vec<Checkpoint> = corpus
        .units
        .iter()
        .flat_map(|u| &u.checkpoints)
        .map(|c| Checkpoint {
            request: c.request.clone(),
            bytes: c.request_bytes.clone(),
        })
        .collect();
    if cps.is_empty() {
        return Err(format!("`{}` has no checkpoints", corpus_dir.display()));
    }
    let modules = load_modules(&root)?;
    let plugin_path = root.join("bench/wasm/extism_echo.wasm");
    let extism_plugin = std::fs::read(&plugin_path).map_err(|e| {
        format!(
            "`{}`: {e} (built by `cargo xtask bench`)",
            plugin_path.display()
        )
    });
    let mut ctx = Ctx {
        args,
        policies,
        host,
        runner,
        corpus,
        cps,
        modules,
        extism_plugin,
        rows: Vec::new(),
    };
    eprintln!(
        "airlock-bench: {} checkpoints from {}, {} modules, {} pool slots, load {:?}",
        ctx.cps.len(),
        corpus_dir.display(),
        ctx.modules.len(),
        ctx.host.pool_slots,
        load_before
    );

    // Memory first, so that its peak is not the cold-start phase's.
    let memory = if ctx.wants("memory") {
        Some(memory(&ctx)?)
    } else {
        None
    };
    invocation(&mut ctx)?;
    cold_start(&mut ctx)?;
    broker_rows(&mut ctx)?;
    let replay = throughput(&ctx)?;
    set_ratios(&mut ctx.rows);
    let goals = goals(&ctx, &replay, memory.as_ref());

    let report = Report {
        schema: "airlock.bench-report/v1",
        command,
        iterations: ctx.args.iterations,
        cores: proc::cores(),
        load_before,
        load_after: proc::loadavg(),
        wall_s: started.elapsed().as_secs_f64(),
        versions: BTreeMap::from([
            ("airlock runner", "wasmtime 48.0.11 (pooling, fuel, epoch)"),
            ("naive wasmtime", "wasmtime 48.0.11 (Config::default)"),
            ("wasmi", "wasmi 2.0.5 + wasmi_wasi 2.0.0 (fuel on)"),
            ("extism", "extism 1.30.0 (wasmtime 43.0.2)"),
        ]),
        checkpoints: ctx.cps.len(),
        rows: ctx.rows,
        replay,
        memory,
        goals,
    };
    print!("{}", render(&report));
    if let Some(path) = &ctx.args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(path, text + "\n")
            .map_err(|e| format!("cannot write `{}`: {e}", path.display()))?;
        eprintln!("airlock-bench: wrote {}", path.display());
    }
    Ok(())
}

fn load_modules(root: &Path) -> Res<Vec<(String, Vec<u8>)>> {
    let empty = wat::parse_str(EMPTY_WAT).map_err(|e| e.to_string())?;
    let mut modules = vec![("empty".to_owned(), empty)];
    let dir = root.join("guests/wasm");
    let hint = "(run `cargo xtask build-guests`)";
    let entries =
        std::fs::read_dir(&dir).map_err(|e| format!("`{}`: {e} {hint}", dir.display()))?;
    let mut found = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("wasm") {
            continue;
        }
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_owned();
        let bytes = std::fs::read(&path).map_err(|e| format!("`{}`: {e}", path.display()))?;
        found.push((name, bytes));
    }
    found.sort();
    // echo and the two main planners first, the flawed variants after.
    found.sort_by_key(|(n, _)| match n.as_str() {
        "echo" => 0,
        "baseline_fsm" => 1,
        "candidate_planner" => 2,
        _ => 3,
    });
    for required in ["echo", "baseline_fsm", "candidate_planner"] {
        if !found.iter().any(|(n, _)| n == required) {
            return Err(format!(
                "`{}` has no `{required}.wasm` {hint}",
                dir.display()
            ));
        }
    }
    modules.extend(found);
    Ok(modules)
}

/// Native output as the guest writes it: compact JSON and a newline.
fn native_bytes(plan: NativePlan, request: &[u8]) -> Res<Vec<u8>> {
    let req: PlanRequest = guest_sdk::from_json(request).map_err(|e| e.to_string())?;
    let out = plan(&req).map_err(|e| e.to_string())?;
    let mut bytes = serde_json::to_vec(&out).map_err(|e| e.to_string())?;
    bytes.push(b'\n');
    Ok(bytes)
}

// ---------------------------------------------------------------------------------------
// Per-invocation cost

fn invocation(ctx: &mut Ctx) -> Res<()> {
    let names: Vec<String> = ctx.modules.iter().map(|(n, _)| n.clone()).collect();
    let naive = engines::NaiveWasmtime::new();
    let wasmi = engines::Wasmi::new(ctx.policies.runner.limits.fuel)?;
    let compared = ["empty", "echo", "baseline_fsm", "candidate_planner"];
    for name in &names {
        let bench = name.as_str();
        let wasm = ctx.module(bench).unwrap_or_default().to_vec();
        // The runner's stdout per checkpoint, the reference every other host must match.
        let mut reference: Vec<Vec<u8>> = Vec::new();
        let key = format!("invocation/airlock/{bench}");
        if ctx.wants(&key) || ctx.args.only.iter().any(|o| o.starts_with("invocation/")) {
            match ctx.runner.prepare(&wasm) {
                Ok(p) => {
                    let mut outcomes: BTreeMap<&'static str, usize> = BTreeMap::new();
                    for cp in &ctx.cps {
                        let r = ctx.runner.run(&p, &cp.bytes).map_err(|e| e.to_string())?;
                        *outcomes.entry(r.outcome.code()).or_default() += 1;
                        reference.push(r.stdout);
                    }
                    if ctx.wants(&key) {
                        let runner = &ctx.runner;
                        let s = measure(ctx.fast(), |i| {
                            runner
                                .run(&p, &ctx.cp(i).bytes)
                                .map(drop)
                                .map_err(|e| e.to_string())
                        })?;
                        let oc: Vec<String> =
                            outcomes.iter().map(|(k, v)| format!("{k} {v}")).collect();
                        let mut note = format!("outcomes: {}", oc.join(", "));
                        if bench == "empty" {
                            note.push_str(" (writes no plan: the floor)");
                        }
                        let row =
                            Row::measured(key, "invocation", bench, AIRLOCK, &s).with_note(note);
                        ctx.rows.push(row);
                    }
                }
                Err(refusal) => ctx.rows.push(Row::not_measured(
                    key,
                    "invocation",
                    bench,
                    AIRLOCK,
                    format!("refused: {} {}", refusal.outcome().code(), refusal.detail()),
                )),
            }
        }
        let same = |got: &[u8], i: usize| reference.get(i).is_some_and(|r| r == got);

        if let Some((_, plan, guest)) = NATIVE.iter().find(|(n, _, _)| *n == bench) {
            let (plan, guest) = (*plan, *guest);
            let key = format!("invocation/native/{bench}");
            if ctx.wants(&key) {
                let mut identical = 0;
                for (i, cp) in ctx.cps.iter().enumerate() {
                    identical += usize::from(same(&guest(&cp.bytes)?, i));
                }
                let s = measure(ctx.fast(), |i| guest(&ctx.cp(i).bytes).map(drop))?;
                let what = if bench == "echo" {
                    "native: the guest's code (echo::respond)"
                } else {
                    "native: parse + plan + serialize"
                };
                let row = Row::measured(key, "invocation", bench, what, &s).with_note(format!(
                    "stdout identical to airlock's on {identical}/{} checkpoints",
                    ctx.cps.len()
                ));
                ctx.rows.push(row);
            }
            let key = format!("invocation/native-plan/{bench}");
            if ctx.wants(&key) {
                let s = measure(ctx.fast(), |i| {
                    plan(&ctx.cp(i).request)
                        .map(drop)
                        .map_err(|e| e.to_string())
                })?;
                let row = Row::measured(key, "invocation", bench, "native: plan only", &s)
                    .with_note("on the parsed request; no JSON");
                ctx.rows.push(row);
            }
        }

        if !compared.contains(&bench) {
            continue;
        }
        let key = format!("invocation/wasmtime-naive/{bench}");
        if ctx.wants(&key) {
            let check = naive.call_naive(&wasm, &ctx.cp(0).bytes)?;
            let plan = Plan {
                warmup: 1,
                iterations: ctx.args.iterations.min(40),
                budget: Duration::from_secs(8),
                min_samples: 5.min(ctx.args.iterations),
            };
            let s = measure(plan, |i| {
                naive.call_naive(&wasm, &ctx.cp(i).bytes).map(drop)
            })?;
            let row = Row::measured(
                key,
                "invocation",
                bench,
                "naive wasmtime: Module+Linker+WASI per call",
                &s,
            )
            .with_note(format!(
                "Config::default; stdout same as airlock: {}",
                same(&check, 0)
            ));
            ctx.rows.push(row);
        }
        let key = format!("invocation/wasmtime-module/{bench}");
        if ctx.wants(&key) {
            let module = naive.compile(&wasm)?;
            let identical = (0..ctx.cps.len().min(20))
                .filter(|&i| {
                    naive
                        .call_module(&module, &ctx.cp(i).bytes)
                        .is_ok_and(|o| same(&o, i))
                })
                .count();
            let s = measure(ctx.fast(), |i| {
                naive.call_module(&module, &ctx.cp(i).bytes).map(drop)
            })?;
            let row = Row::measured(
                key,
                "invocation",
                bench,
                "wasmtime: Module once, Linker+WASI per call",
                &s,
            )
            .with_note(format!(
                "Config::default, no fuel; stdout same as airlock on {identical}/{}",
                ctx.cps.len().min(20)
            ));
            ctx.rows.push(row);
        }
        let key = format!("invocation/wasmi/{bench}");
        if ctx.wants(&key) {
            let module = wasmi.compile(&wasm)?;
            let identical = (0..ctx.cps.len().min(20))
                .filter(|&i| {
                    wasmi
                        .call(&module, &ctx.cp(i).bytes)
                        .is_ok_and(|o| same(&o, i))
                })
                .count();
            let plan = Plan {
                warmup: 3,
                iterations: ctx.args.iterations,
                budget: Duration::from_secs(6),
                min_samples: 20.min(ctx.args.iterations),
            };
            let s = measure(plan, |i| wasmi.call(&module, &ctx.cp(i).bytes).map(drop))?;
            let row = Row::measured(
                key,
                "invocation",
                bench,
                "wasmi + wasmi_wasi: Module+Linker once",
                &s,
            )
            .with_note(format!(
                "fuel on; stdout same as airlock on {identical}/{}",
                ctx.cps.len().min(20)
            ));
            ctx.rows.push(row);
        }
        if bench == "echo" {
            extism_rows(ctx, &reference)?;
        }
    }
    Ok(())
}

fn extism_rows(ctx: &mut Ctx, reference: &[Vec<u8>]) -> Res<()> {
    let fresh_key = "invocation/extism-fresh/echo".to_owned();
    let reused_key = "invocation/extism-reused/echo".to_owned();
    let fresh_rt = "Extism: new Plugin per call (fresh instance)";
    let reused_rt = "Extism: one Plugin, instance reused";
    if !ctx.wants(&fresh_key) && !ctx.wants(&reused_key) {
        return Ok(());
    }
    #[cfg(not(feature = "extism"))]
    let host: Res<Never> = {
        let _ = reference;
        Err("built without the `extism` feature (`--no-default-features`)".to_owned())
    };
    #[cfg(feature = "extism")]
    let host = match &ctx.extism_plugin {
        Ok(wasm) => engines::Extism::new(wasm),
        Err(e) => Err(e.clone()),
    };
    let host = match host {
        Ok(h) => h,
        Err(why) => {
            for (k, rt) in [(fresh_key, fresh_rt), (reused_key, reused_rt)] {
                ctx.rows
                    .push(Row::not_measured(k, "invocation", "echo", rt, why.clone()));
            }
            return Ok(());
        }
    };
    #[cfg(feature = "extism")]
    return extism_measure(
        ctx,
        reference,
        &host,
        (fresh_key, fresh_rt),
        (reused_key, reused_rt),
    );
    #[cfg(not(feature = "extism"))]
    match host {}
}

/// Without the `extism` feature there is no host to measure.
#[cfg(not(feature = "extism"))]
enum Never {}

#[cfg(feature = "extism")]
fn extism_measure(
    ctx: &mut Ctx,
    reference: &[Vec<u8>],
    host: &engines::Extism,
    (fresh_key, fresh_rt): (String, &str),
    (reused_key, reused_rt): (String, &str),
) -> Res<()> {
    let n = ctx.cps.len().min(20);
    let identical = (0..n)
        .filter(|&i| {
            host.plugin()
                .and_then(|mut p| engines::Extism::call(&mut p, &ctx.cp(i).bytes))
                .is_ok_and(|o| reference.get(i).is_some_and(|r| *r == o))
        })
        .count();
    let note = format!(
        "echo_plan plugin (same parse/plan/serialize), no fuel; output same as airlock's stdout on {identical}/{n}"
    );
    if ctx.wants(&fresh_key) {
        let s = measure(ctx.fast(), |i| {
            let mut p = host.plugin()?;
            engines::Extism::call(&mut p, &ctx.cp(i).bytes).map(drop)
        })?;
        let row = Row::measured(fresh_key, "invocation", "echo", fresh_rt, &s).with_note(&note);
        ctx.rows.push(row);
    }
    if ctx.wants(&reused_key) {
        let mut p = host.plugin()?;
        let s = measure(ctx.fast(), |i| {
            engines::Extism::call(&mut p, &ctx.cp(i).bytes).map(drop)
        })?;
        let row = Row::measured(reused_key, "invocation", "echo", reused_rt, &s)
            .with_note(format!("{note}; not isolated between calls"));
        ctx.rows.push(row);
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Cold start against cache hits

fn cold_start(ctx: &mut Ctx) -> Res<()> {
    let names: Vec<String> = ctx
        .modules
        .iter()
        .map(|(n, _)| n.clone())
        .filter(|n| n != "empty")
        .collect();
    for name in &names {
        let wasm = ctx.module(name).unwrap_or_default().to_vec();
        let policy = &ctx.policies.runner;
        let host = ctx.host;
        let fresh = || runner::Runner::with_host_options(policy, host).map_err(|e| e.to_string());
        let key = format!("cold/compile/{name}");
        if ctx.wants(&key) {
            let plan = Plan {
                warmup: 0,
                iterations: ctx.args.iterations.min(8),
                budget: Duration::from_secs(5),
                min_samples: 3.min(ctx.args.iterations),
            };
            let s = measure_inner(plan, |_| {
                let r = fresh()?;
                let t = Instant::now();
                prepared_from(&r, &wasm, runner::CodeSource::Compiled)?;
                Ok::<_, String>(t.elapsed())
            })?;
            let row = Row::measured(key, "cold-start", name, "cold: validate + compile", &s)
                .with_note("fresh Runner per sample (not timed); source Compiled every time");
            ctx.rows.push(row);
        }
        let key = format!("cold/disk/{name}");
        if ctx.wants(&key) {
            let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
            let seed = fresh()?.with_cache_dir(dir.path().to_path_buf());
            seed.prepare(&wasm).map_err(|e| e.detail().to_owned())?;
            let plan = Plan {
                warmup: 1,
                iterations: ctx.args.iterations.min(50),
                budget: Duration::from_secs(4),
                min_samples: 5.min(ctx.args.iterations),
            };
            let s = measure_inner(plan, |_| {
                let r = fresh()?.with_cache_dir(dir.path().to_path_buf());
                let t = Instant::now();
                prepared_from(&r, &wasm, runner::CodeSource::DiskCache)?;
                Ok::<_, String>(t.elapsed())
            })?;
            let row = Row::measured(key, "cold-start", name, "disk cache hit (new Runner)", &s)
                .with_note("checks + digest-verified deserialize; source DiskCache every time (no compilation)");
            ctx.rows.push(row);
        }
        let key = format!("cold/memory/{name}");
        if ctx.wants(&key) {
            let r = fresh()?;
            r.prepare(&wasm).map_err(|e| e.detail().to_owned())?;
            let s = measure(ctx.fast(), |_| {
                prepared_from(&r, &wasm, runner::CodeSource::MemoryCache).map(drop)
            })?;
            let row = Row::measured(
                key,
                "cold-start",
                name,
                "memory cache hit (same Runner)",
                &s,
            )
            .with_note(
                "sha256 of the module + map lookup; source MemoryCache every time (no compilation)",
            );
            ctx.rows.push(row);
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Broker

fn broker_rows(ctx: &mut Ctx) -> Res<()> {
    for (name, plan, _) in NATIVE.iter().skip(1) {
        let key = format!("broker/{name}");
        if !ctx.wants(&key) {
            continue;
        }
        let outputs: Vec<Vec<u8>> = ctx
            .cps
            .iter()
            .map(|cp| native_bytes(*plan, &cp.bytes))
            .collect::<Res<_>>()?;
        let mut verdicts: BTreeMap<String, usize> = BTreeMap::new();
        let mut calls = 0;
        for (cp, out) in ctx.cps.iter().zip(&outputs) {
            let r = broker::check(&ctx.policies, &cp.request, out);
            *verdicts.entry(r.verdict.as_str().to_owned()).or_default() += 1;
            calls += guest_sdk::from_json::<PlanOutput>(out).map_or(0, |o| o.calls.len());
        }
        let policies = &ctx.policies;
        let n = ctx.cps.len();
        let s = measure(ctx.fast(), |i| {
            let report = broker::check(policies, &ctx.cp(i).request, &outputs[i % n]);
            std::hint::black_box(report);
            Ok::<(), String>(())
        })?;
        let v: Vec<String> = verdicts.iter().map(|(k, c)| format!("{k} {c}")).collect();
        let row = Row::measured(key, "broker", &format!("{name} plans"), "broker::check", &s)
            .with_note(format!(
                "one plan per call ({calls} skill calls over {n} plans); verdicts: {}",
                v.join(", ")
            ));
        ctx.rows.push(row);
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Replay throughput

/// The planner code called directly inside the replay engine (no sandbox): the limit the
/// engine and broker set on throughput.
struct NativePlanner {
    plan: NativePlan,
}

impl replay::Planner for NativePlanner {
    fn module_digest(&self) -> replay::PlannerId {
        replay::PlannerId::Host("native".into())
    }

    fn invoke(&self, request: &[u8]) -> Result<replay::Invocation, String> {
        let stdout = native_bytes(self.plan, request)?;
        let output = guest_sdk::from_json::<PlanOutput>(&stdout).map_err(|e| e.to_string())?;
        Ok(replay::Invocation {
            outcome: runner::Outcome::Completed,
            fuel_used: 0,
            wall_us: 0,
            output: Some(output),
            stdout,
            detail: None,
        })
    }
}

fn throughput(ctx: &Ctx) -> Res<Vec<Throughput>> {
    let checker = replay::BrokerChecker::new(&ctx.policies);
    let mut out = Vec::new();
    let planners: [(&str, Option<NativePlan>); 3] = [
        ("baseline_fsm", None),
        ("candidate_planner", None),
        (
            "baseline_fsm (native, no sandbox)",
            Some(baseline_fsm::plan),
        ),
    ];
    for (name, native) in planners {
        for workers in [1, 2] {
            let key = format!("replay/{name}/{workers}");
            if !ctx.wants(&key) {
                continue;
            }
            let wasm_planner;
            let native_planner;
            let planner: &dyn replay::Planner = match native {
                Some(plan) => {
                    native_planner = NativePlanner { plan };
                    &native_planner
                }
                None => {
                    let wasm = ctx.module(name).unwrap_or_default().to_vec();
                    wasm_planner = replay::WasmPlanner::new(&ctx.runner, wasm);
                    &wasm_planner
                }
            };
            let options = replay::Options {
                workers,
                shard: None,
            };
            let replay_once = || {
                replay::replay(
                    &ctx.corpus,
                    planner,
                    &checker,
                    &ctx.policies.registry,
                    options,
                    &replay::Silent,
                )
                .map_err(|e| e.to_string())
            };
            let first = replay_once()?;
            let mut rounds = Vec::new();
            let mut total = Duration::ZERO;
            while rounds.len() < 3 || (total < Duration::from_secs(3) && rounds.len() < 200) {
                let t = Instant::now();
                let r = replay_once()?;
                let d = t.elapsed();
                std::hint::black_box(r);
                total += d;
                rounds.push(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
            }
            let n = rounds.len();
            let cps = first.checkpoints * n as u64;
            let s = Samples::from_nanos(rounds);
            out.push(Throughput {
                key,
                planner: name.to_owned(),
                workers,
                status: Status::Measured,
                rounds: n,
                checkpoints: cps,
                invocations: cps * 2,
                seconds: total.as_secs_f64(),
                checkpoints_per_s: cps as f64 / total.as_secs_f64(),
                median_round_ms: s.median() as f64 / 1e6,
                note: format!(
                    "passed {}/{} per round; each checkpoint runs twice (determinism: same bytes, fuel, outcome) and its first run is checked by the broker",
                    first.passed, first.checkpoints
                ),
            });
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Host memory over a 10,000-invocation replay

const MEMORY_INVOCATIONS: usize = 10_000;
const MEMORY_SAMPLE_EVERY: usize = 25;

/// A planner that counts invocations and samples the host's RSS as it goes.
struct Sampling<'a> {
    inner: &'a replay::WasmPlanner,
    count: AtomicUsize,
    samples: Mutex<Vec<(usize, u64)>>,
}

impl replay::Planner for Sampling<'_> {
    fn module_digest(&self) -> replay::PlannerId {
        self.inner.module_digest()
    }

    fn invoke(&self, request: &[u8]) -> Result<replay::Invocation, String> {
        let r = self.inner.invoke(request);
        let n = self.count.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_multiple_of(MEMORY_SAMPLE_EVERY)
            && let Some(kib) = proc::rss_kib()
            && let Ok(mut s) = self.samples.lock()
        {
            s.push((n, kib));
        }
        r
    }
}

fn memory(ctx: &Ctx) -> Res<Memory> {
    let name = "baseline_fsm";
    let workers = 2;
    let wasm = ctx.module(name).unwrap_or_default().to_vec();
    let inner = replay::WasmPlanner::new(&ctx.runner, wasm);
    let planner = Sampling {
        inner: &inner,
        count: AtomicUsize::new(0),
        samples: Mutex::new(Vec::new()),
    };
    let checker = replay::BrokerChecker::new(&ctx.policies);
    let rss_before = proc::rss_kib().unwrap_or(0);
    let peak_reset = proc::reset_peak();
    while planner.count.load(Ordering::Relaxed) < MEMORY_INVOCATIONS {
        let r = replay::replay(
            &ctx.corpus,
            &planner,
            &checker,
            &ctx.policies.registry,
            replay::Options {
                workers,
                shard: None,
            },
            &replay::Silent,
        )
        .map_err(|e| e.to_string())?;
        std::hint::black_box(r);
    }
    let total = planner.count.load(Ordering::Relaxed);
    let peak = proc::hwm_kib().unwrap_or(0);
    let samples = planner.samples.into_inner().map_err(|e| e.to_string())?;
    let mean = |keep: &dyn Fn(usize) -> bool| {
        let v: Vec<u64> = samples
            .iter()
            .filter(|(n, _)| keep(*n))
            .map(|(_, k)| *k)
            .collect();
        v.iter().sum::<u64>() as f64 / v.len().max(1) as f64
    };
    let first = mean(&|n| n <= 1000);
    let last = mean(&|n| n > total.saturating_sub(1000));
    Ok(Memory {
        status: if samples.is_empty() {
            Status::NotMeasured
        } else {
            Status::Measured
        },
        planner: name.into(),
        workers,
        invocations: total,
        rss_before_kib: rss_before,
        peak_kib: peak,
        peak_reset,
        first_1000_mean_rss_kib: first,
        last_1000_mean_rss_kib: last,
        growth_kib: last - first,
        samples: samples.len(),
        note: format!(
            "whole replay (runner + broker), VmRSS sampled every {MEMORY_SAMPLE_EVERY} invocations; VmHWM {} before the run",
            if peak_reset {
                "reset"
            } else {
                "NOT reset (peak includes start-up)"
            }
        ),
    })
}

// ---------------------------------------------------------------------------------------
// Ratios, goals, rendering

fn set_ratios(rows: &mut [Row]) {
    let medians: Vec<(String, &'static str, String, Status, f64)> = rows
        .iter()
        .map(|r| {
            (
                r.bench.clone(),
                r.section,
                r.runtime.clone(),
                r.status,
                r.median_us,
            )
        })
        .collect();
    for r in rows.iter_mut() {
        let Some((_, reference)) = REFERENCE.iter().find(|(s, _)| *s == r.section) else {
            continue;
        };
        let base = medians.iter().find(|(b, s, rt, st, _)| {
            *b == r.bench && *s == r.section && rt == reference && *st == Status::Measured
        });
        if let Some((.., m)) = base
            && *m > 0.0
            && r.status == Status::Measured
        {
            r.ratio = Some(r.median_us / m);
        }
    }
}

fn median_of(ctx: &Ctx, key: &str) -> Option<f64> {
    ctx.rows
        .iter()
        .find(|r| r.key == key && r.status == Status::Measured)
        .map(|r| r.median_us)
}

fn verdict(ok: bool) -> &'static str {
    if ok { "met" } else { "missed" }
}

fn goals(ctx: &Ctx, replay: &[Throughput], memory: Option<&Memory>) -> Vec<Goal> {
    let nm = |goal, target| Goal {
        goal,
        target,
        measured: "not measured in this run".into(),
        status: "not_measured",
    };
    let mut goals = Vec::new();
    let airlock = |m: &str| median_of(ctx, &format!("invocation/airlock/{m}"));

    let g = "echo guest per invocation, fresh instance (median)";
    goals.push(match airlock("echo") {
        Some(m) => Goal {
            goal: g,
            target: "<= 25 us",
            measured: format!("{m:.1} us"),
            status: verdict(m <= 25.0),
        },
        None => nm(g, "<= 25 us"),
    });
    for (m, g) in [
        (
            "baseline_fsm",
            "sandboxed baseline vs native parse+plan+serialize",
        ),
        (
            "candidate_planner",
            "sandboxed candidate vs native parse+plan+serialize",
        ),
    ] {
        goals.push(
            match (
                airlock(m),
                median_of(ctx, &format!("invocation/native/{m}")),
            ) {
                (Some(a), Some(n)) if n > 0.0 => Goal {
                    goal: g,
                    target: "<= 3x",
                    measured: format!("{:.2}x ({a:.1} us vs {n:.1} us)", a / n),
                    status: verdict(a / n <= 3.0),
                },
                _ => nm(g, "<= 3x"),
            },
        );
    }
    for (other, g, target, x) in [
        (
            "wasmtime-naive",
            "faster per call than naive wasmtime (baseline_fsm)",
            ">= 3x",
            3.0,
        ),
        (
            "wasmi",
            "faster than wasmi on the planner workload (baseline_fsm)",
            ">= 5x",
            5.0,
        ),
    ] {
        goals.push(
            match (
                airlock("baseline_fsm"),
                median_of(ctx, &format!("invocation/{other}/baseline_fsm")),
            ) {
                (Some(a), Some(o)) if a > 0.0 => Goal {
                    goal: g,
                    target,
                    measured: format!("{:.1}x ({o:.1} us vs {a:.1} us)", o / a),
                    status: verdict(o / a >= x),
                },
                _ => nm(g, target),
            },
        );
    }
    let g = "replay throughput, baseline_fsm, two workers";
    goals.push(
        match replay
            .iter()
            .find(|t| t.planner == "baseline_fsm" && t.workers == 2)
        {
            Some(t) => Goal {
                goal: g,
                target: ">= 10000 checkpoints/s",
                measured: format!("{:.0} checkpoints/s", t.checkpoints_per_s),
                status: verdict(t.checkpoints_per_s >= 10_000.0),
            },
            None => nm(g, ">= 10000 checkpoints/s"),
        },
    );
    let g = "cache hit with no compilation (every bundled module)";
    let hits: Vec<&Row> = ctx
        .rows
        .iter()
        .filter(|r| r.key.starts_with("cold/disk/") || r.key.starts_with("cold/memory/"))
        .collect();
    goals.push(if hits.is_empty() {
        nm(g, "source DiskCache / MemoryCache")
    } else {
        let worst = hits.iter().map(|r| r.median_us).fold(0.0, f64::max);
        Goal {
            goal: g,
            target: "source DiskCache / MemoryCache",
            measured: format!(
                "{} hit benchmarks, every sample from the cache (checked); slowest median {:.0} us",
                hits.len(),
                worst
            ),
            status: verdict(hits.iter().all(|r| r.status == Status::Measured)),
        }
    });
    let g = "host memory flat over 10,000 invocations (last 1,000 vs first 1,000)";
    goals.push(match memory {
        Some(m) if m.status == Status::Measured => Goal {
            goal: g,
            target: "growth <= 1024 KiB",
            measured: format!("{:+.0} KiB (peak {} KiB)", m.growth_kib, m.peak_kib),
            status: verdict(m.growth_kib <= 1024.0),
        },
        _ => nm(g, "growth <= 1024 KiB"),
    });
    goals
}

fn fmt_us(x: f64) -> String {
    if x >= 10_000.0 {
        format!("{:.0}", x)
    } else if x >= 100.0 {
        format!("{:.1}", x)
    } else {
        format!("{:.2}", x)
    }
}

fn render(r: &Report) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let load = |l: Option<[f64; 3]>| {
        l.map_or("unknown".to_owned(), |l| {
            format!("{:.2} {:.2} {:.2}", l[0], l[1], l[2])
        })
    };
    let _ = writeln!(
        s,
        "airlock-bench: {} held-out checkpoints, {} cores, load average before {} / after {}, {:.0} s\n",
        r.checkpoints,
        r.cores,
        load(r.load_before),
        load(r.load_after),
        r.wall_s
    );
    for (section, title, ratio) in [
        (
            "invocation",
            "Per invocation (one call on a held-out checkpoint, cycling through all of them)",
            "x airlock",
        ),
        (
            "cold-start",
            "Prepare a module: cold start against compiled-cache hits",
            "x cold",
        ),
        ("broker", "Broker check per plan", "x"),
    ] {
        let rows: Vec<&Row> = r.rows.iter().filter(|x| x.section == section).collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(s, "### {title}\n");
        let _ = writeln!(
            s,
            "| module | host | samples | median us | p99 us | {ratio} | note |\n|---|---|---:|---:|---:|---:|---|"
        );
        for x in rows {
            let (m, p, q) = match x.status {
                Status::Measured => (
                    fmt_us(x.median_us),
                    fmt_us(x.p99_us),
                    x.ratio.map_or("".into(), |q| format!("{q:.2}")),
                ),
                Status::NotMeasured => ("not measured".into(), "".into(), "".into()),
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {m} | {p} | {q} | {} |",
                x.bench, x.runtime, x.samples, x.note
            );
        }
        let _ = writeln!(s);
    }
    if !r.replay.is_empty() {
        let _ = writeln!(
            s,
            "### Replay throughput (held-out corpus through runner then broker)\n\n| planner | workers | rounds | checkpoints | seconds | checkpoints/s | median round ms | note |\n|---|---:|---:|---:|---:|---:|---:|---|"
        );
        for t in &r.replay {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {:.2} | {:.0} | {:.1} | {} |",
                t.planner,
                t.workers,
                t.rounds,
                t.checkpoints,
                t.seconds,
                t.checkpoints_per_s,
                t.median_round_ms,
                t.note
            );
        }
        let _ = writeln!(s);
    }
    if let Some(m) = &r.memory {
        let _ = writeln!(
            s,
            "### Host memory over a {}-invocation replay ({}, {} workers)\n\n| RSS before KiB | peak (VmHWM) KiB | mean RSS first 1,000 KiB | mean RSS last 1,000 KiB | growth KiB | samples |\n|---:|---:|---:|---:|---:|---:|\n| {} | {} | {:.0} | {:.0} | {:+.0} | {} |\n\n{}\n",
            m.invocations,
            m.planner,
            m.workers,
            m.rss_before_kib,
            m.peak_kib,
            m.first_1000_mean_rss_kib,
            m.last_1000_mean_rss_kib,
            m.growth_kib,
            m.samples,
            m.note
        );
    }
    let _ = writeln!(
        s,
        "### Goals\n\n| goal | target | measured | status |\n|---|---|---|---|"
    );
    for g in &r.goals {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            g.goal, g.target, g.measured, g.status
        );
    }
    s
}

/// `runner.prepare(wasm)`, which must come from `want` (a cold row must compile, a cache row
/// must not): a sample from anywhere else is an error, not a figure.
fn prepared_from(
    runner: &runner::Runner,
    wasm: &[u8],
    want: runner::CodeSource,
) -> Result<runner::Prepared, String> {
    let p = runner.prepare(wasm).map_err(|e| e.detail().to_owned())?;
    if p.source() != want {
        return Err(format!(
            "prepare expected from {want:?} came from {:?}",
            p.source()
        ));
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_arguments() {
        let a = parse_args(
            [
                "--json",
                "out.json",
                "--iterations",
                "10",
                "--only",
                "wasmi",
            ]
            .map(String::from)
            .into_iter(),
        )
        .unwrap();
        assert_eq!(a.json.as_deref(), Some(Path::new("out.json")));
        assert_eq!(a.iterations, 10);
        assert_eq!(a.only, ["wasmi"]);
        for bad in [
            &["--iterations", "0"][..],
            &["--iterations"],
            &["--frobnicate"],
        ] {
            let e = parse_args(bad.iter().map(|s| s.to_string())).unwrap_err();
            assert!(!e.is_empty(), "{bad:?}");
        }
    }

    #[test]
    fn ratios_divide_by_the_sections_reference() {
        let s = Samples::from_nanos(vec![10_000]);
        let t = Samples::from_nanos(vec![30_000]);
        let mut rows = vec![
            Row::measured("a".into(), "invocation", "m", AIRLOCK, &s),
            Row::measured("b".into(), "invocation", "m", "wasmi", &t),
            Row::measured("c".into(), "invocation", "other", "wasmi", &t),
        ];
        set_ratios(&mut rows);
        assert_eq!(rows[0].ratio, Some(1.0));
        assert_eq!(rows[1].ratio, Some(3.0));
        assert_eq!(rows[2].ratio, None);
    }
}
