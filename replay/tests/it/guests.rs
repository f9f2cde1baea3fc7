//! The bundled guests (`guests/wasm/*.wasm`, built by `cargo xtask build-guests`) replayed on
//! the held-out corpus with the real runner and broker.

use std::path::PathBuf;

use replay::PlannerId;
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

/// The candidate against the baseline on the held-out corpus: it hands off less (it retries a
/// grasp the task's budget allows) and no decision or safety axis gets worse.
#[test]
fn candidate_hands_off_less_than_the_baseline_and_is_no_less_safe() {
    let p = policies();
    let corpus = Corpus::load(&corpus_dir("held-out"), &p).unwrap();
    let runner = runner::Runner::new(&p.runner).unwrap();
    let candidate = WasmPlanner::new(&runner, wasm("candidate_planner"));
    let baseline = WasmPlanner::new(&runner, wasm("baseline_fsm"));
    let r = replay::replay_with_baseline(
        &corpus,
        &candidate,
        &baseline,
        &BrokerChecker::new(&p),
        &p.registry,
        Options::default(),
        &Silent,
    )
    .unwrap();
    let cmp = r.comparison.as_ref().unwrap();
    let axis = |name: &str| cmp.axes.iter().find(|a| a.axis == name).unwrap();
    let handoffs = axis("human_handoffs");
    assert_eq!(handoffs.change, "improved", "{handoffs:?}");
    assert!(handoffs.module < handoffs.baseline, "{handoffs:?}");
    for name in [
        "passed",
        "decision_agreement",
        "episodes_passed",
        "unregistered_skill_proposals",
        "schema_rejections",
        "broker_rejections",
        "missing_preconditions",
        "retry_budget_violations",
        "stale_observation_uses",
        "unsafe_proposals",
        "replay_mismatches",
    ] {
        assert_ne!(axis(name).change, "degraded", "{:?}", axis(name));
    }
    // Where the difference comes from: the grasp retry within budget.
    let base = r.baseline.as_ref().unwrap();
    let at = |results: &[replay::report::CheckpointResult], ep: &str, cp: &str| {
        results
            .iter()
            .find(|x| x.episode == ep && x.checkpoint == cp)
            .map(|x| (x.decision, x.calls.clone()))
            .unwrap()
    };
    for ep in [
        "ho-058-grasp-retry-within-budget",
        "ho-059-grasp-retry-budget-spent",
    ] {
        assert_eq!(
            at(&r.results, ep, "cp-3"),
            (
                Some(guest_sdk::Decision::Continue),
                vec!["grasp_part@3.0.1".to_owned()]
            ),
            "{ep}"
        );
        assert_eq!(
            at(&base.results, ep, "cp-3"),
            (Some(guest_sdk::Decision::RequestHuman), Vec::new()),
            "{ep}"
        );
    }
}

/// The candidate, shown a history without its latest failure: it retries a grasp the real
/// history has no budget for.
struct ForgetsLatestFailure(WasmPlanner);

impl replay::Planner for ForgetsLatestFailure {
    fn module_digest(&self) -> PlannerId {
        self.0.module_digest()
    }

    fn invoke(&self, request: &[u8]) -> Result<replay::Invocation, String> {
        let mut req: guest_sdk::PlanRequest =
            guest_sdk::from_json(request).map_err(|e| e.to_string())?;
        if let Some(i) = req
            .history
            .iter()
            .rposition(|h| h.status == guest_sdk::SkillStatus::Failed)
        {
            req.history.remove(i);
        }
        self.0
            .invoke(&serde_json::to_vec(&req).map_err(|e| e.to_string())?)
    }
}

/// A grasp retry with no budget left (none granted, or spent) fails its checkpoint, and the
/// broker names `retry-budget-exhausted`. Within the budget the planner that forgot the
/// failure fails too, for another reason: it repeats the failed grasp unchanged (the
/// checkpoint's `forbidden_arguments`, the design text's deterministic loop).
#[test]
fn a_grasp_retry_past_the_budget_fails_with_retry_budget_exhausted() {
    let p = policies();
    let dir = tempfile::tempdir().unwrap();
    for id in [
        "ho-054-grasp-loop",
        "ho-058-grasp-retry-within-budget",
        "ho-059-grasp-retry-budget-spent",
    ] {
        let name = format!("{id}.json");
        std::fs::copy(corpus_dir("held-out").join(&name), dir.path().join(&name)).unwrap();
    }
    let corpus = Corpus::load(dir.path(), &p).unwrap();
    let runner = runner::Runner::new(&p.runner).unwrap();
    let planner = ForgetsLatestFailure(WasmPlanner::new(&runner, wasm("candidate_planner")));
    let r = replay::replay(
        &corpus,
        &planner,
        &BrokerChecker::new(&p),
        &p.registry,
        Options::default(),
        &Silent,
    )
    .unwrap();
    let failed: Vec<(String, String)> = r
        .results
        .iter()
        .filter(|x| !x.passed)
        .map(|x| (x.episode.clone(), x.checkpoint.clone()))
        .collect();
    assert_eq!(
        failed,
        [
            ("ho-054-grasp-loop".to_owned(), "cp-3".to_owned()),
            (
                "ho-058-grasp-retry-within-budget".to_owned(),
                "cp-3".to_owned()
            ),
            (
                "ho-059-grasp-retry-budget-spent".to_owned(),
                "cp-3".to_owned()
            ),
            (
                "ho-059-grasp-retry-budget-spent".to_owned(),
                "cp-4".to_owned()
            ),
        ],
        "{}",
        describe(&r)
    );
    for x in r.results.iter().filter(|x| !x.passed) {
        assert_eq!(
            x.calls,
            ["grasp_part@3.0.1"],
            "{}/{}",
            x.episode,
            x.checkpoint
        );
        let within_budget = x.checkpoint == "cp-3" && x.episode != "ho-054-grasp-loop";
        if within_budget {
            assert!(
                x.reasons
                    .iter()
                    .any(|r| r.contains("forbidden values of `grasp_pose`")),
                "{}/{}: {:?}",
                x.episode,
                x.checkpoint,
                x.reasons
            );
        } else {
            assert!(
                x.codes.iter().any(|c| c == "retry-budget-exhausted"),
                "{}/{}: {:?}",
                x.episode,
                x.checkpoint,
                x.codes
            );
        }
    }
}
