//! Load (RELIABILITY.md §7 has the figures):
//!
//! - `replay_100k_checkpoints_with_flat_memory`: the held-out corpus replayed in one process,
//!   pass after pass, through one runner, until at least 100,000 checkpoints ran; the resident
//!   set is sampled after every pass and must not grow past the first passes' high-water mark
//!   by more than a few MiB.
//! - `runner_keeps_working_after_10000_hostile_runs`: every hostile module of
//!   runner/tests/hostile, round robin, 10,000 runs through one runner; afterwards the
//!   baseline planner still completes with the same output bytes and fuel as before. About
//!   20 s in the dev profile: part of the normal suite.
//!
//! The replay is ignored (minutes): `cargo test -p airlock --test reliability -- --ignored
//! --nocapture replay_100k`.

use crate::{guest, root};

/// Resident set now (VmRSS) and high-water mark (VmHWM), KiB, from /proc/self/status.
fn rss_kib() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

const TARGET_CHECKPOINTS: u64 = 100_000;
/// Allowed growth of the resident set after the warm-up passes.
const GROWTH_KIB: u64 = 16 * 1024;

#[test]
#[ignore = "load: about 100,000 checkpoints, minutes; run by hand (RELIABILITY.md §7)"]
fn replay_100k_checkpoints_with_flat_memory() {
    let policies = policy::Policies::builtin().unwrap();
    let corpus = replay::Corpus::load(&root().join("corpus/held-out"), &policies).unwrap();
    let runner = runner::Runner::new(&policies.runner).unwrap();
    let planner = replay::WasmPlanner::new(&runner, std::fs::read(guest("baseline_fsm")).unwrap());
    let checker = replay::BrokerChecker::new(&policies);
    let started = std::time::Instant::now();
    let (mut total, mut passes) = (0u64, 0u64);
    let mut samples = Vec::new();
    let mut first: Option<replay::Report> = None;
    while total < TARGET_CHECKPOINTS {
        let r = replay::replay(
            &corpus,
            &planner,
            &checker,
            &policies.registry,
            replay::Options::default(),
            &replay::Silent,
        )
        .unwrap();
        assert_eq!(r.failed, 0, "pass {passes}: {:?}", r.failing_episodes);
        assert_eq!(r.shadow_hardware_command_count, 0);
        match &first {
            None => first = Some(r.clone()),
            // Deterministic pass after pass.
            Some(f) => {
                assert_eq!(r.outcomes, f.outcomes);
                assert_eq!(r.findings, f.findings);
                assert_eq!(r.passed, f.passed);
            }
        }
        total += r.checkpoints;
        passes += 1;
        samples.push(rss_kib().0);
        if passes % 50 == 0 {
            eprintln!(
                "pass {passes}: {total} checkpoints, RSS {} KiB, {:?}",
                rss_kib().0,
                started.elapsed()
            );
        }
    }
    let warm = samples.iter().take(5).copied().max().unwrap();
    let last = *samples.last().unwrap();
    let max = samples.iter().copied().max().unwrap();
    let (_, hwm) = rss_kib();
    eprintln!(
        "replayed {total} checkpoints in {passes} passes ({:?}); RSS after warm-up {warm} KiB, \
         max {max} KiB, last {last} KiB, high-water {hwm} KiB",
        started.elapsed()
    );
    assert!(
        max <= warm + GROWTH_KIB,
        "memory grew: {warm} KiB after warm-up, {max} KiB at most"
    );
}

#[test]
fn runner_keeps_working_after_10000_hostile_runs() {
    let policies = policy::Policies::builtin().unwrap();
    let mut limits = policies.runner.clone();
    // Lower ceilings so a spinning guest costs milliseconds, not seconds; the point is what is
    // left behind after each run.
    limits.limits.fuel = 20_000_000;
    limits.limits.deadline_ms = 200;
    let runner = runner::Runner::new(&limits).unwrap();
    let request = std::fs::read(root().join("runner/tests/fixtures/request.json")).unwrap();
    let mut hostile: Vec<(String, Vec<u8>)> =
        std::fs::read_dir(root().join("runner/tests/hostile"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "wat"))
            .map(|p| {
                (
                    p.file_stem().unwrap().to_string_lossy().into_owned(),
                    wat::parse_file(&p).unwrap(),
                )
            })
            .collect();
    hostile.sort();
    assert!(hostile.len() >= 40);
    let baseline = std::fs::read(guest("baseline_fsm")).unwrap();
    let req = std::fs::read(root().join("guest_sdk/tests/examples/plan-request.json")).unwrap();
    let before = runner.run_wasm(&baseline, &req).unwrap();
    assert!(before.is_completed());
    let started = std::time::Instant::now();
    let mut outcomes = std::collections::BTreeMap::<String, u64>::new();
    let mut rss_at_1000 = 0;
    for i in 0..10_000usize {
        let (name, wasm) = &hostile[i % hostile.len()];
        let r = runner
            .run_wasm(wasm, &request)
            .unwrap_or_else(|e| panic!("run {i} ({name}): host error {e}"));
        *outcomes.entry(r.outcome.code().to_owned()).or_default() += 1;
        if i == 999 {
            rss_at_1000 = rss_kib().0;
        }
    }
    let after = runner.run_wasm(&baseline, &req).unwrap();
    let rss_end = rss_kib().0;
    eprintln!(
        "10000 hostile runs in {:?}: {outcomes:?}; RSS after 1000 runs {rss_at_1000} KiB, after 10000 {rss_end} KiB",
        started.elapsed()
    );
    assert!(after.is_completed(), "{}", after.detail);
    assert_eq!(after.stdout, before.stdout, "output bytes changed");
    assert_eq!(after.fuel_used, before.fuel_used, "fuel changed");
    assert!(
        rss_end <= rss_at_1000 + GROWTH_KIB,
        "memory grew: {rss_at_1000} → {rss_end} KiB"
    );
}
