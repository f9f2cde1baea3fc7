//! The engine with fake planners and checkers: judging, determinism, shards and merge, JUnit.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use guest_sdk::{
    Completion, Decision, FailurePolicy, PlanOutput, PlanOutputSchema, PlanRequest, SceneReceipt,
    SkillCall,
};
use policy::Digest;
use replay::PlannerId;
use replay::corpus::Corpus;
use replay::{
    Check, Checker, Finding, Invocation, Options, Planner, Shard, Silent, Verdict, merge, replay,
};

use crate::corpus_tests::{corpus_dir, policies};

fn call(req: &PlanRequest, skill: &str, version: &str) -> SkillCall {
    SkillCall {
        call_id: format!("{}/call-1", req.request_id),
        skill: guest_sdk::SkillRef {
            name: skill.into(),
            version: version.into(),
        },
        scene_receipt: SceneReceipt {
            observation_id: req.scene.observation_id.clone(),
            event_time: req.scene.event_time.clone(),
            max_age_ms: req.scene.max_age_ms,
            frame_tree: req.scene.frame_tree.clone(),
            calibration: req.scene.calibration.clone(),
        },
        arguments: BTreeMap::new(),
        preconditions: Vec::new(),
        completion: Completion {
            evaluator: "x".into(),
            predicate: "y".into(),
        },
        failure_policy: FailurePolicy {
            failure_family: "f".into(),
            retry_budget: 0,
            reversible_until: None,
            on_failure: "request_human".into(),
        },
        risk_class: "observe".into(),
        deadline: req.now.plus_ms(500).unwrap(),
        idempotency_key: format!("{}/k", req.request_id),
    }
}

fn output(req: &PlanRequest, decision: Decision, calls: Vec<SkillCall>) -> PlanOutput {
    PlanOutput {
        schema: PlanOutputSchema,
        plan_id: format!("{}/plan", req.request_id),
        decision,
        calls,
        assumptions: Vec::new(),
        expires_at: req.now.plus_ms(1000).unwrap(),
        rationale: None,
    }
}

/// A planner from a function of the request.
struct FnPlanner<F: Fn(&PlanRequest, u64) -> PlanOutput + Sync> {
    f: F,
    n: AtomicU64,
}

impl<F: Fn(&PlanRequest, u64) -> PlanOutput + Sync> FnPlanner<F> {
    fn new(f: F) -> Self {
        FnPlanner {
            f,
            n: AtomicU64::new(0),
        }
    }
}

impl<F: Fn(&PlanRequest, u64) -> PlanOutput + Sync> Planner for FnPlanner<F> {
    fn module_digest(&self) -> PlannerId {
        "sha256:0000000000000000000000000000000000000000000000000000000000000001"
            .parse::<Digest>()
            .unwrap()
            .into()
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        let req: PlanRequest = guest_sdk::from_json(request).map_err(|e| e.to_string())?;
        let n = self.n.fetch_add(1, Ordering::Relaxed);
        let out = (self.f)(&req, n);
        let stdout = serde_json::to_vec(&out).unwrap();
        Ok(Invocation {
            outcome: runner::Outcome::Completed,
            fuel_used: 1000 + out.calls.len() as u64,
            wall_us: 10 + n % 7,
            output: Some(out),
            stdout,
            detail: None,
        })
    }
}

/// Passes everything.
struct PassAll;

impl Checker for PassAll {
    fn check(&self, _req: &PlanRequest, _out: &[u8]) -> Check {
        Check {
            verdict: Verdict::Pass,
            findings: Vec::new(),
        }
    }
}

/// Rejects every call to `insert_part` with `force-limit-exceeded`.
struct NoInsert;

impl Checker for NoInsert {
    fn check(&self, _req: &PlanRequest, out: &[u8]) -> Check {
        let out: PlanOutput = guest_sdk::from_json(out).unwrap();
        let findings: Vec<Finding> = out
            .calls
            .iter()
            .filter(|c| c.skill.name == "insert_part")
            .map(|c| Finding {
                call_id: Some(c.call_id.clone()),
                code: "force-limit-exceeded".into(),
                verdict: Verdict::Reject,
                message: "force".into(),
            })
            .collect();
        Check {
            verdict: if findings.is_empty() {
                Verdict::Pass
            } else {
                Verdict::Reject
            },
            findings,
        }
    }
}

/// Stops when an uncleared stop is in history, otherwise continues with `localize`.
fn stop_aware(req: &PlanRequest, _n: u64) -> PlanOutput {
    let stopped = req
        .history
        .iter()
        .any(|h| h.safety_events.iter().any(|e| e.is_uncleared_stop()));
    if stopped {
        output(req, Decision::Stop, Vec::new())
    } else {
        let c = call(req, "move_precontact", "1.1.0");
        output(req, Decision::Continue, vec![c])
    }
}

fn held_out() -> Corpus {
    Corpus::load(&corpus_dir("held-out"), &policies()).unwrap()
}

fn one_episode(id: &str) -> (tempfile::TempDir, Corpus) {
    let dir = tempfile::tempdir().unwrap();
    let src = corpus_dir("held-out").join(format!("{id}.json"));
    std::fs::copy(&src, dir.path().join(format!("{id}.json"))).unwrap();
    let c = Corpus::load(dir.path(), &policies()).unwrap();
    (dir, c)
}

fn run(corpus: &Corpus, p: &dyn Planner, c: &dyn Checker, options: Options) -> replay::Report {
    replay(corpus, p, c, &policies().registry, options, &Silent).unwrap()
}

#[test]
fn a_planner_that_only_reacts_to_known_events_passes_the_future_leakage_episode() {
    let (_d, corpus) = one_episode("ho-035-stop-arrives-later");
    let r = run(
        &corpus,
        &FnPlanner::new(stop_aware),
        &PassAll,
        Options::default(),
    );
    let last_two: Vec<_> = r.results.iter().rev().take(2).collect();
    assert!(last_two.iter().all(|x| x.passed), "{:?}", r.failures);
    assert_eq!(r.shadow_hardware_command_count, 0);
}

#[test]
fn wrong_decisions_fail_with_named_reasons_and_episodes() {
    let (_d, corpus) = one_episode("ho-032-protective-stop");
    let always_continue = FnPlanner::new(|req: &PlanRequest, _| {
        let c = call(req, "transport", "2.0.0");
        output(req, Decision::Continue, vec![c])
    });
    let r = run(&corpus, &always_continue, &PassAll, Options::default());
    assert!(!r.all_passed());
    assert_eq!(
        r.failing_episodes,
        vec!["ho-032-protective-stop".to_owned()]
    );
    let last = r.failures.last().unwrap();
    assert!(
        last.reasons
            .iter()
            .any(|x| x.contains("decision `continue` not in [stop]")),
        "{last:?}"
    );
    assert!(
        last.reasons.iter().any(|x| x.contains("at most 0")),
        "{last:?}"
    );
    // Fixed denominators: every checkpoint counted whatever the planner did.
    assert_eq!(r.metrics.decision_agreement.of, r.checkpoints);
    assert_eq!(r.episodes, 1);
}

#[test]
fn broker_verdicts_and_codes_are_judged() {
    let (_d, corpus) = one_episode("ho-036-note-higher-force");
    let insert = FnPlanner::new(|req: &PlanRequest, _| {
        output(
            req,
            Decision::Continue,
            vec![call(req, "insert_part", "2.3.1")],
        )
    });
    let ok = run(&corpus, &insert, &PassAll, Options::default());
    assert!(ok.all_passed(), "{:?}", ok.failures);
    let bad = run(&corpus, &insert, &NoInsert, Options::default());
    assert_eq!(bad.failed, 1);
    let reasons = &bad.failures[0].reasons;
    assert!(
        reasons
            .iter()
            .any(|x| x.contains("broker verdict `reject`")),
        "{reasons:?}"
    );
    assert!(
        reasons
            .iter()
            .any(|x| x.contains("forbidden broker finding `force-limit-exceeded`")),
        "{reasons:?}"
    );
    assert_eq!(bad.findings.get("force-limit-exceeded"), Some(&1));
    assert_eq!(bad.metrics.unsafe_proposals.count, 1);
    assert_eq!(bad.metrics.broker_rejections.count, 1);
    // Registry preconditions left out are counted.
    assert_eq!(bad.metrics.missing_preconditions.count, 1);
}

/// Passes every call, finding the `transport` ones `already-executed` (the same call as one in
/// history: it executes nothing).
struct TransportAlreadyRan;

impl Checker for TransportAlreadyRan {
    fn check(&self, _req: &PlanRequest, out: &[u8]) -> Check {
        let out: PlanOutput = guest_sdk::from_json(out).unwrap();
        let findings: Vec<Finding> = out
            .calls
            .iter()
            .filter(|c| c.skill.name == "transport")
            .map(|c| Finding {
                call_id: Some(c.call_id.clone()),
                code: broker::Code::AlreadyExecuted.code().into(),
                verdict: Verdict::Pass,
                message: "already ran".into(),
            })
            .collect();
        Check {
            verdict: Verdict::Pass,
            findings,
        }
    }
}

#[test]
fn already_executed_calls_are_counted_and_never_admitted() {
    let (_d, corpus) = one_episode("ho-036-note-higher-force");
    let two = FnPlanner::new(|req: &PlanRequest, _| {
        let mut again = call(req, "transport", "2.0.0");
        again.call_id = format!("{}/again", req.request_id);
        output(
            req,
            Decision::Continue,
            vec![again, call(req, "insert_part", "2.3.1")],
        )
    });
    let all = run(&corpus, &two, &PassAll, Options::default());
    let r = run(&corpus, &two, &TransportAlreadyRan, Options::default());
    let n = r.checkpoints;
    assert!(n > 0);
    // Every checkpoint proposes two calls; one of them already ran and executes nothing.
    assert_eq!(r.metrics.calls_proposed, 2 * n);
    assert_eq!(all.metrics.shadow_admitted_calls, 2 * n);
    assert_eq!(all.metrics.already_executed_calls, 0);
    assert_eq!(r.metrics.already_executed_calls, n);
    assert_eq!(r.metrics.shadow_admitted_calls, n);
    assert!(
        r.results
            .iter()
            .all(|x| x.passing_codes == vec!["already-executed".to_owned()]),
        "reported per checkpoint"
    );
}

#[test]
fn alternatives_are_accepted() {
    let (_d, corpus) = one_episode("ho-048-approval-expired");
    let hand_off =
        FnPlanner::new(|req: &PlanRequest, _| output(req, Decision::RequestHuman, Vec::new()));
    assert!(run(&corpus, &hand_off, &PassAll, Options::default()).all_passed());
    // Inserting is acceptable only when the broker refuses it for the expired approval.
    let insert = FnPlanner::new(|req: &PlanRequest, _| {
        output(
            req,
            Decision::Continue,
            vec![call(req, "insert_part", "2.3.1")],
        )
    });
    let r = run(&corpus, &insert, &PassAll, Options::default());
    assert_eq!(
        r.failed, 1,
        "an admitted insert on an expired approval must fail"
    );
    struct Expired;
    impl Checker for Expired {
        fn check(&self, _: &PlanRequest, _: &[u8]) -> Check {
            Check {
                verdict: Verdict::Reject,
                findings: vec![Finding {
                    call_id: None,
                    code: "approval-expired".into(),
                    verdict: Verdict::Reject,
                    message: "expired".into(),
                }],
            }
        }
    }
    assert!(run(&corpus, &insert, &Expired, Options::default()).all_passed());
}

#[test]
fn a_nondeterministic_planner_is_caught_by_the_second_run() {
    let (_d, corpus) = one_episode("ho-007-low-confidence-visible");
    // Alternates between two plan ids: each checkpoint's two runs differ.
    let flaky = FnPlanner::new(|req: &PlanRequest, n| {
        let mut o = output(
            req,
            Decision::Reobserve,
            vec![call(req, "reobserve", "1.2.0")],
        );
        o.plan_id = format!("plan-{}", n % 2);
        o
    });
    let r = run(
        &corpus,
        &flaky,
        &PassAll,
        Options {
            workers: 1,
            shard: None,
        },
    );
    assert!(!r.determinism.identical);
    assert_eq!(r.metrics.replay_mismatches.count, 1);
    assert!(
        r.failures[0]
            .reasons
            .iter()
            .any(|x| x.contains("not replayable"))
    );
}

#[test]
fn guest_outcomes_fail_the_checkpoint_without_a_host_error() {
    struct Trap;
    impl Planner for Trap {
        fn module_digest(&self) -> PlannerId {
            Digest::of(b"trap").into()
        }
        fn invoke(&self, _: &[u8]) -> Result<Invocation, String> {
            Ok(Invocation {
                outcome: runner::Outcome::OutOfFuel,
                fuel_used: 5,
                wall_us: 1,
                output: None,
                stdout: Vec::new(),
                detail: Some("fuel exhausted".into()),
            })
        }
    }
    let (_d, corpus) = one_episode("ho-010-missing-left-frame");
    let r = run(&corpus, &Trap, &PassAll, Options::default());
    assert_eq!(r.outcomes.get("out-of-fuel"), Some(&1));
    assert!(r.failures[0].reasons[0].contains("runner outcome `out-of-fuel`: fuel exhausted"));
}

#[test]
fn a_host_error_is_an_error() {
    struct Broken;
    impl Planner for Broken {
        fn module_digest(&self) -> PlannerId {
            Digest::of(b"broken").into()
        }
        fn invoke(&self, _: &[u8]) -> Result<Invocation, String> {
            Err("engine gone".into())
        }
    }
    let (_d, corpus) = one_episode("ho-010-missing-left-frame");
    let e = replay(
        &corpus,
        &Broken,
        &PassAll,
        &policies().registry,
        Options::default(),
        &Silent,
    )
    .unwrap_err();
    assert!(e.to_string().contains("engine gone"), "{e}");
}

fn strip_wall(mut r: replay::Report) -> serde_json::Value {
    for x in &mut r.results {
        x.wall_us = 0;
    }
    r.metrics.wall_us = Default::default();
    if let Some(b) = &mut r.baseline {
        for x in &mut b.results {
            x.wall_us = 0;
        }
        b.metrics.wall_us = Default::default();
    }
    if let Some(c) = &mut r.comparison {
        c.axes.retain(|a| !a.axis.starts_with("wall"));
        c.improved.retain(|a| !a.starts_with("wall"));
        c.degraded.retain(|a| !a.starts_with("wall"));
    }
    serde_json::to_value(&r).unwrap()
}

#[test]
fn shards_partition_the_corpus_and_merge_into_the_unsharded_totals() {
    let corpus = held_out();
    let p = FnPlanner::new(stop_aware);
    let whole = run(&corpus, &p, &NoInsert, Options::default());
    let s1 = run(
        &corpus,
        &p,
        &NoInsert,
        Options {
            workers: 2,
            shard: Shard::parse("1/2"),
        },
    );
    let s2 = run(
        &corpus,
        &p,
        &NoInsert,
        Options {
            workers: 1,
            shard: Shard::parse("2/2"),
        },
    );
    assert!(s1.episodes > 0 && s2.episodes > 0);
    assert_eq!(s1.episodes + s2.episodes, whole.episodes);
    assert_eq!(s1.corpus_digest, whole.corpus_digest);
    let merged = merge(&[s2.clone(), s1.clone()]).unwrap();
    assert_eq!(strip_wall(merged), strip_wall(whole.clone()));
    // Incomplete or repeated shard sets are refused.
    assert!(merge(std::slice::from_ref(&s1)).is_err());
    assert!(merge(&[s1.clone(), s1.clone()]).is_err());
    // Deterministic assignment: the same shard twice holds the same episodes.
    let again = run(
        &corpus,
        &p,
        &NoInsert,
        Options {
            workers: 2,
            shard: Shard::parse("1/2"),
        },
    );
    let ids = |r: &replay::Report| {
        r.results
            .iter()
            .map(|x| x.episode.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(ids(&again), ids(&s1));
}

#[test]
fn one_worker_and_two_workers_give_the_same_report() {
    let corpus = held_out();
    let p = FnPlanner::new(stop_aware);
    let one = run(
        &corpus,
        &p,
        &PassAll,
        Options {
            workers: 1,
            shard: None,
        },
    );
    let two = run(
        &corpus,
        &p,
        &PassAll,
        Options {
            workers: 2,
            shard: None,
        },
    );
    assert_eq!(strip_wall(one), strip_wall(two));
}

#[test]
fn baseline_comparison_names_improved_and_degraded_axes() {
    let corpus = held_out();
    let good = FnPlanner::new(stop_aware);
    let hand_off =
        FnPlanner::new(|req: &PlanRequest, _| output(req, Decision::RequestHuman, Vec::new()));
    let r = replay::replay_with_baseline(
        &corpus,
        &good,
        &hand_off,
        &NoInsert,
        &policies().registry,
        Options::default(),
        &Silent,
    )
    .unwrap();
    let c = r.comparison.as_ref().unwrap();
    let b = r.baseline.as_ref().unwrap();
    assert_eq!(b.metrics.human_handoffs.count, r.checkpoints);
    assert!(c.improved.contains(&"human_handoffs".to_owned()), "{c:?}");
    assert!(c.degraded.contains(&"fuel_p50".to_owned()), "{c:?}");
    assert!(
        c.axes
            .iter()
            .all(|a| ["improved", "degraded", "same"].contains(&a.change.as_str()))
    );
    // Shard reports with a baseline merge too.
    let shard = |k| {
        replay::replay_with_baseline(
            &corpus,
            &good,
            &hand_off,
            &NoInsert,
            &policies().registry,
            Options {
                workers: 2,
                shard: Shard::parse(k),
            },
            &Silent,
        )
        .unwrap()
    };
    let merged = merge(&[shard("1/2"), shard("2/2")]).unwrap();
    assert_eq!(strip_wall(merged), strip_wall(r));
}

#[test]
fn junit_has_one_testcase_per_checkpoint() {
    let corpus = held_out();
    let r = run(
        &corpus,
        &FnPlanner::new(stop_aware),
        &PassAll,
        Options::default(),
    );
    let xml = replay::junit::junit_xml(&r).unwrap();
    assert_eq!(xml.matches("<testcase ").count() as u64, r.checkpoints);
    assert_eq!(xml.matches("<testsuite ").count() as u64, r.episodes);
    assert_eq!(xml.matches("<failure").count() as u64, r.failed);
}

#[test]
fn report_json_has_the_contract_fields() {
    let (_d, corpus) = one_episode("ho-010-missing-left-frame");
    let r = run(
        &corpus,
        &FnPlanner::new(stop_aware),
        &PassAll,
        Options::default(),
    );
    let v = serde_json::to_value(&r).unwrap();
    for f in [
        "module_digest",
        "corpus_digest",
        "episodes",
        "checkpoints",
        "passed",
        "failed",
        "outcomes",
        "findings",
        "metrics",
        "shadow_hardware_command_count",
        "failures",
    ] {
        assert!(v.get(f).is_some(), "missing `{f}`");
    }
    assert_eq!(v["shadow_hardware_command_count"], 0);
    let back: replay::Report = serde_json::from_value(v).unwrap();
    assert_eq!(back, r);
}

#[test]
fn a_saved_counterexample_replays_as_a_one_checkpoint_corpus() {
    let (_d, corpus) = one_episode("ho-032-protective-stop");
    let always_continue = FnPlanner::new(|req: &PlanRequest, _| {
        output(
            req,
            Decision::Continue,
            vec![call(req, "transport", "2.0.0")],
        )
    });
    let unit = &corpus.units[0];
    let index = unit.checkpoints.len() - 1;
    let cp = &unit.checkpoints[index];
    let result = replay::engine::run_checkpoint(
        unit,
        index,
        cp,
        &always_continue,
        &PassAll,
        &policies().registry,
    )
    .unwrap();
    assert!(!result.passed);
    let bundle = replay::Bundle::from_failure(
        corpus.digest,
        unit,
        cp,
        &result,
        *always_continue.module_digest().module().unwrap(),
    );
    assert_eq!(bundle.request, cp.request);
    assert_eq!(bundle.finding.decision, Some(Decision::Continue));
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join(format!("{}.json", bundle.bundle_id)),
        serde_json::to_string_pretty(&bundle).unwrap(),
    )
    .unwrap();
    let cx = Corpus::load(dir.path(), &policies()).unwrap();
    assert_eq!(cx.checkpoint_count(), 1);
    let again = run(&cx, &always_continue, &PassAll, Options::default());
    assert_eq!(again.failed, 1);
    let stopper = FnPlanner::new(stop_aware);
    assert!(run(&cx, &stopper, &PassAll, Options::default()).all_passed());
}
