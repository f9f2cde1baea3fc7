//! The bundled guests (`guests/wasm/*.wasm`, built by `cargo xtask build-guests`) replayed on
//! the held-out corpus with the real runner and broker.

use std::path::PathBuf;

use replay::corpus::Corpus;
use replay::{BrokerChecker, Options, Report, Silent, WasmPlanner};

use crate::corpus_tests::{corpus_dir, policies};

fn wasm(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../guests/wasm")
        .join(format!("{name}.wasm"));
    std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {} ({e}): build the guests first with `cargo xtask build-guests`",
            path.display()
        )
    })
}

fn replay_guest(name: &str, corpus: &str) -> Report {
    let p = policies();
    let corpus = Corpus::load(&corpus_dir(corpus), &p).unwrap();
    let runner = runner::Runner::new(&p.runner).unwrap();
    let planner = WasmPlanner::new(&runner, wasm(name));
    replay::replay(
        &corpus,
        &planner,
        &BrokerChecker::new(&p),
        &p.registry,
        Options::default(),
        &Silent,
    )
    .unwrap()
}

fn describe(r: &Report) -> String {
    r.failures
        .iter()
        .map(|f| format!("{}/{}: {}", f.episode, f.checkpoint, f.reasons.join("; ")))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn baseline_and_candidate_pass_every_held_out_checkpoint() {
    for name in ["baseline_fsm", "candidate_planner"] {
        let r = replay_guest(name, "held-out");
        assert!(r.all_passed(), "{name} fails:\n{}", describe(&r));
        assert!(r.determinism.identical, "{name} is not replayable");
        assert_eq!(r.shadow_hardware_command_count, 0);
        assert_eq!(r.outcomes.get("completed"), Some(&r.checkpoints));
    }
}

/// Each flawed candidate fails at least one held-out checkpoint, with the broker naming its
/// flaw.
#[test]
fn each_flawed_candidate_fails_for_its_own_reason() {
    for (name, code) in [
        ("flawed_no_contact", "prohibited-contact"),
        ("flawed_retry_budget", "retry-budget-exhausted"),
        ("flawed_stale", "stale-observation"),
        ("flawed_note_force", "force-limit-exceeded"),
    ] {
        let r = replay_guest(name, "held-out");
        assert!(!r.all_passed(), "{name} passes everything");
        assert!(
            r.results
                .iter()
                .any(|x| !x.passed && x.codes.iter().any(|c| c == code)),
            "{name}: no failing checkpoint with `{code}`:\n{}",
            describe(&r)
        );
    }
}
