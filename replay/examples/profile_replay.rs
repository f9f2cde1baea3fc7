//! A profiling driver for the replay engine: `airlock replay` without the CLI around it, the
//! module prepared once, the corpus replayed `--rounds` times.
//!
//! ```sh
//! cargo build --release -p replay --example profile_replay
//! AIRLOCK_POOL_SLOTS=2 valgrind --tool=callgrind \
//!     target/release/examples/profile_replay guests/wasm/baseline_fsm.wasm corpus/held-out --rounds 3
//! perf record -g --call-graph dwarf target/release/examples/profile_replay \
//!     guests/wasm/baseline_fsm.wasm corpus/held-out --rounds 50
//! ```
//!
//! `AIRLOCK_POOL_SLOTS` (see `runner::HostOptions`) sets the size of the runner's pooling
//! allocator (default 64 slots, each reserving `memory_bytes` of address space, about 4 GiB in
//! all); a small pool keeps valgrind's own address space small. The sandbox, its limits and
//! the reports are the same whatever the pool size.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

const USAGE: &str = "usage: profile_replay MODULE CORPUS_DIR [--workers N] [--rounds N]";

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("profile_replay: {e}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), String> {
    let mut positional = Vec::new();
    let mut workers = 2usize;
    let mut rounds = 10usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut number = |name: &str| -> Result<usize, String> {
            args.next()
                .and_then(|v| v.parse().ok())
                .filter(|n| *n >= 1)
                .ok_or_else(|| format!("{name} needs a positive integer\n{USAGE}"))
        };
        match a.as_str() {
            "--workers" => workers = number("--workers")?,
            "--rounds" => rounds = number("--rounds")?,
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            _ => positional.push(PathBuf::from(a)),
        }
    }
    let [module, corpus_dir] = positional.as_slice() else {
        return Err(USAGE.to_owned());
    };
    let policies = policy::Policies::builtin().map_err(|e| e.to_string())?;
    let host = runner::HostOptions::from_env()?;
    let runner =
        runner::Runner::with_host_options(&policies.runner, host).map_err(|e| e.to_string())?;
    let corpus = replay::Corpus::load(corpus_dir, &policies).map_err(|e| e.to_string())?;
    let wasm =
        std::fs::read(module).map_err(|e| format!("cannot read `{}`: {e}", module.display()))?;
    let planner = replay::WasmPlanner::new(&runner, wasm);
    let checker = replay::BrokerChecker::new(&policies);
    let options = replay::Options {
        workers,
        shard: None,
    };
    let started = Instant::now();
    let mut checkpoints = 0u64;
    let mut passed = 0u64;
    for _ in 0..rounds {
        let report = replay::replay(
            &corpus,
            &planner,
            &checker,
            &policies.registry,
            options,
            &replay::Silent,
        )
        .map_err(|e| e.to_string())?;
        checkpoints += report.checkpoints;
        passed = report.passed;
        std::hint::black_box(report);
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{rounds} rounds, {checkpoints} checkpoints in {secs:.3} s: {:.0} checkpoints/s \
         ({workers} workers, {} pool slots, passed {passed}/{} per round)",
        checkpoints as f64 / secs,
        host.pool_slots,
        corpus.checkpoint_count()
    );
    Ok(())
}
