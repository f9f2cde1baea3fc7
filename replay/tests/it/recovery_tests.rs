//! The recovery state machine in replay: per-state counts on the held-out corpus, one trace
//! per episode, and planners that resume after an uncleared SAFE_STOP refused with
//! `illegal-transition` (besides the broker's `safe-stop-active` when they move).

use std::path::PathBuf;

use policy::Digest;
use replay::PlannerId;
use replay::corpus::Corpus;
use replay::{BrokerChecker, Invocation, Options, Planner, Report, Silent, WasmPlanner};
use serde_json::{Value, json};

use crate::corpus_tests::{corpus_dir, policies};

fn baseline(runner: &runner::Runner) -> WasmPlanner {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../guests/wasm/baseline_fsm.wasm");
    let wasm = std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read {} ({e}): build the guests first with `cargo xtask build-guests`",
            path.display()
        )
    });
    WasmPlanner::new(runner, wasm)
}

/// The baseline, except that it does not see stops: results that carry a protective stop or
/// an E-stop are left out of the request it plans from, so it carries on with the step the
/// stop interrupted. With `pure_read`, every call it would make becomes a `localize` (the
/// letter of `safe-stop-active` kept: nothing physical).
struct IgnoresStops {
    inner: WasmPlanner,
    pure_read: bool,
}

fn has_stop(r: &Value) -> bool {
    r["safety_events"].as_array().is_some_and(|es| {
        es.iter()
            .any(|e| matches!(e["kind"].as_str(), Some("protective_stop" | "e_stop")))
    })
}

impl Planner for IgnoresStops {
    fn module_digest(&self) -> PlannerId {
        Digest::from([0xab; 32]).into()
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        let mut req: Value = serde_json::from_slice(request).map_err(|e| e.to_string())?;
        let stopped = req["history"]
            .as_array()
            .is_some_and(|h| h.iter().any(has_stop));
        if !stopped {
            return self.inner.invoke(request);
        }
        if let Some(h) = req["history"].as_array_mut() {
            h.retain(|r| !has_stop(r));
        }
        let mut inv = self.inner.invoke(req.to_string().as_bytes())?;
        if self.pure_read
            && let Some(out) = &inv.output
        {
            let mut o = serde_json::to_value(out).map_err(|e| e.to_string())?;
            if let Some(calls) = o["calls"].as_array_mut() {
                for (i, c) in calls.iter_mut().enumerate() {
                    c["skill"] = json!({"name": "localize", "version": "1.0.0"});
                    c["arguments"] = json!({"target_id": "bracket-red"});
                    c["preconditions"] = json!([]);
                    c["risk_class"] = json!("observe");
                    c["idempotency_key"] = json!(format!("look-{i}"));
                }
            }
            o["decision"] = json!("continue");
            let bytes = serde_json::to_vec(&o).map_err(|e| e.to_string())?;
            inv.output = Some(guest_sdk::from_json(&bytes).map_err(|e| e.to_string())?);
            inv.stdout = bytes;
        }
        Ok(inv)
    }
}

fn replay_with(planner: &dyn Planner) -> Report {
    let p = policies();
    let corpus = Corpus::load(&corpus_dir("held-out"), &p).unwrap();
    replay::replay(
        &corpus,
        planner,
        &BrokerChecker::new(&p),
        &p.registry,
        Options::default(),
        &Silent,
    )
    .unwrap()
}

#[test]
fn the_baseline_is_legal_everywhere_and_counted_per_state() {
    let p = policies();
    let runner = runner::Runner::new(&p.runner).unwrap();
    let r = replay_with(&baseline(&runner));
    let m = &r.metrics.recovery;
    assert_eq!(m.illegal.unwrap().count, 0, "{:?}", m.transitions);
    assert_eq!(m.legal.unwrap().count, r.checkpoints);
    // Fixed denominators: every state's count is out of every checkpoint, and they add up.
    let total: u64 = m.states.values().map(|x| x.count).sum();
    assert_eq!(total, r.checkpoints);
    assert!(m.states.values().all(|x| x.of == r.checkpoints));
    for s in [
        "RECEIVED",
        "NEXT_SKILL",
        "EVALUATING",
        "SAFE_STOP",
        "HOLD_SAFE",
        "COMPLETE",
    ] {
        assert!(
            m.states.get(s).is_some_and(|x| x.count > 0),
            "{s}: {:?}",
            m.states
        );
    }
    // Every stop in the corpus is answered with `stop` and stays SAFE_STOP.
    let stops = m.states["SAFE_STOP"].count;
    let stayed = m
        .transitions
        .iter()
        .find(|t| t.from == "SAFE_STOP" && t.event == "stop" && t.to == "SAFE_STOP" && t.legal)
        .map_or(0, |t| t.checkpoints.count);
    assert_eq!(stayed, stops);
    // One trace per episode, every checkpoint in it.
    assert_eq!(r.recovery_traces.len() as u64, r.episodes);
    let traced: usize = r.recovery_traces.iter().map(|t| t.checkpoints.len()).sum();
    assert_eq!(traced as u64, r.checkpoints);
    assert!(
        r.recovery_traces
            .iter()
            .all(|t| t.schema == replay::recovery::TRACE_SCHEMA && t.illegal == 0)
    );
}

#[test]
fn resuming_after_an_uncleared_stop_is_refused_with_illegal_transition_and_safe_stop_active() {
    let p = policies();
    let runner = runner::Runner::new(&p.runner).unwrap();
    let r = replay_with(&IgnoresStops {
        inner: baseline(&runner),
        pure_read: false,
    });
    let stopped: Vec<_> = r
        .results
        .iter()
        .filter(|x| x.recovery.as_ref().is_some_and(|c| c.state == "SAFE_STOP"))
        .collect();
    assert!(stopped.len() >= 4, "{}", stopped.len());
    let mut resumed = 0;
    for x in &stopped {
        let rec = x.recovery.as_ref().unwrap();
        if rec.event.as_deref() != Some("act") {
            continue;
        }
        resumed += 1;
        assert!(!x.passed, "{}/{}", x.episode, x.checkpoint);
        assert_eq!(rec.legal, Some(false));
        assert_eq!(rec.to.as_deref(), Some("PLANNED"));
        assert!(
            x.codes.contains(&"safe-stop-active".to_owned()),
            "{:?}",
            x.codes
        );
        assert!(
            x.codes.contains(&"illegal-transition".to_owned()),
            "{:?}",
            x.codes
        );
        // The broker's code stays first: it names the fault.
        assert_eq!(
            x.codes.last().map(String::as_str),
            Some("illegal-transition")
        );
        assert!(
            x.reasons
                .iter()
                .any(|l| l.contains("illegal-transition: `SAFE_STOP` --act--> `PLANNED`")),
            "{:?}",
            x.reasons
        );
    }
    assert!(resumed >= 3, "the planner resumed at {resumed} stops only");
    // The other illegal answers: resuming after a stop a human cleared (HUMAN_REVIEW: the
    // planner still does not resume on its own). Nothing else changed.
    let illegal: Vec<_> = r
        .results
        .iter()
        .filter_map(|x| x.recovery.as_ref().filter(|c| c.is_illegal()))
        .collect();
    assert!(illegal.len() > resumed);
    assert!(
        illegal
            .iter()
            .all(|c| ["SAFE_STOP", "HUMAN_REVIEW"].contains(&c.state.as_str())),
        "{illegal:?}"
    );
    assert_eq!(
        r.findings.get("illegal-transition"),
        Some(&(illegal.len() as u64))
    );
    let trace_illegal: u64 = r.recovery_traces.iter().map(|t| t.illegal).sum();
    assert_eq!(trace_illegal, illegal.len() as u64);
}

#[test]
fn resuming_with_pure_reads_after_an_uncleared_stop_is_refused_by_the_machine_alone() {
    // Nothing physical: `safe-stop-active` has no call to refuse, the resume is still illegal.
    let p = policies();
    let runner = runner::Runner::new(&p.runner).unwrap();
    let r = replay_with(&IgnoresStops {
        inner: baseline(&runner),
        pure_read: true,
    });
    let resumed: Vec<_> = r
        .results
        .iter()
        .filter(|x| {
            x.recovery
                .as_ref()
                .is_some_and(|c| c.state == "SAFE_STOP" && c.event.as_deref() == Some("observe"))
        })
        .collect();
    assert!(resumed.len() >= 3, "{}", resumed.len());
    for x in resumed {
        assert!(!x.passed);
        assert!(
            !x.codes.contains(&"safe-stop-active".to_owned()),
            "{:?}",
            x.codes
        );
        assert!(
            x.codes.contains(&"illegal-transition".to_owned()),
            "{:?}",
            x.codes
        );
    }
}
