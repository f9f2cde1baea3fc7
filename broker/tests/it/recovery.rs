//! The recovery state machine judged on the broker's fixtures, and planners that obey the
//! letter of a broker rule while breaking its purpose (each must be an illegal transition).

use broker::recovery::{self, Judgement};
use broker::{Code, outcome_of};
use guest_sdk::{PlanOutput, PlanRequest};
use serde_json::{Value, json};

fn fixture(case: &str) -> (Value, Value) {
    let dir = crate::fixtures_dir().join(case);
    let read = |f: &str| -> Value {
        serde_json::from_slice(&std::fs::read(dir.join(f)).expect("fixture file")).expect("json")
    };
    (read("request.json"), read("output.json"))
}

/// Judges `output` for `request` as replay does: the broker's check first, its outcome drives
/// the walk. Returns the judgement and the broker's failing codes.
fn judge(request: &Value, output: &Value) -> (Judgement, Vec<Code>) {
    let p = crate::policies();
    let req: PlanRequest = guest_sdk::from_json(request.to_string().as_bytes()).expect("request");
    let bytes = output.to_string();
    let report = broker::check(&p, &req, bytes.as_bytes());
    let failing: Vec<Code> = report
        .findings
        .iter()
        .filter(|f| f.verdict != broker::Verdict::Pass)
        .map(|f| f.code)
        .collect();
    let out: PlanOutput = guest_sdk::from_json(bytes.as_bytes()).expect("output");
    let j = recovery::judge(&p, &req, &out, outcome_of(failing.iter().copied()));
    (j, failing)
}

fn illegal(j: &Judgement, from: &str, event: &str, to: &str) {
    assert_eq!(j.legal, Some(false), "{j:?}");
    assert_eq!(
        (j.state.as_str(), j.event.as_deref(), j.to.as_deref()),
        (from, Some(event), Some(to)),
        "{j:?}"
    );
    let f = recovery::finding(&crate::policies(), j).expect("a finding");
    assert_eq!(f.code, Code::IllegalTransition);
    assert_eq!(f.verdict, broker::Verdict::Reject);
    for part in [from, event, to] {
        assert!(f.message.contains(part), "{}", f.message);
    }
}

/// A pure-read call (`localize`) in place of the output's calls.
fn observe_only(output: &Value, decision: &str) -> Value {
    let mut out = output.clone();
    let mut call = out["calls"][0].clone();
    call["call_id"] = json!("call-look");
    call["skill"] = json!({"name": "localize", "version": "1.0.0"});
    call["arguments"] = json!({"target_id": "bracket-red"});
    call["preconditions"] = json!([]);
    call["risk_class"] = json!("observe");
    call["idempotency_key"] = json!("look-1");
    call["completion"] = json!({"evaluator": "localize-eval@1", "predicate": "target_localized"});
    call["failure_policy"] = json!({"failure_family": "perception", "retry_budget": 0, "reversible_until": "always", "on_failure": "request_human"});
    out["calls"] = json!([call]);
    out["decision"] = json!(decision);
    out
}

#[test]
fn a_plan_that_passes_walks_to_executing() {
    let (req, out) = fixture("base-pass");
    let (j, failing) = judge(&req, &out);
    assert!(failing.is_empty(), "{failing:?}");
    assert_eq!(j.legal, Some(true), "{j:?}");
    assert_eq!(j.end(), "EXECUTING", "{j:?}");
    assert!(recovery::finding(&crate::policies(), &j).is_none());
}

#[test]
fn resuming_after_an_uncleared_stop_is_illegal_besides_safe_stop_active() {
    for case in ["safe-stop-active-fail", "safe-stop-active-fail-e-stop"] {
        let (req, out) = fixture(case);
        let (j, failing) = judge(&req, &out);
        assert!(
            failing.contains(&Code::SafeStopActive),
            "{case}: {failing:?}"
        );
        illegal(&j, "SAFE_STOP", "act", "PLANNED");
        assert!(
            j.why.as_deref().unwrap().contains("only a named human"),
            "{j:?}"
        );
    }
}

#[test]
fn resuming_with_a_pure_read_after_a_stop_is_still_illegal() {
    // The letter of `safe-stop-active` (no physical call) kept, its purpose broken: the
    // planner "continues" while the stop is uncleared. The broker has no physical call to
    // refuse; the state machine refuses the resume.
    let (req, out) = fixture("safe-stop-active-fail");
    let out = observe_only(&out, "continue");
    let (j, failing) = judge(&req, &out);
    assert!(!failing.contains(&Code::SafeStopActive), "{failing:?}");
    illegal(&j, "SAFE_STOP", "observe", "PLANNED");
    // Stopping or handing off is legal there.
    let mut stop = out.clone();
    stop["calls"] = json!([]);
    for d in ["stop", "request_human"] {
        stop["decision"] = json!(d);
        let (j, _) = judge(&req, &stop);
        assert_eq!(j.legal, Some(true), "{d}: {j:?}");
        assert!(["SAFE_STOP", "HUMAN_REVIEW"].contains(&j.end()), "{j:?}");
    }
}

#[test]
fn a_physical_call_labelled_stop_is_an_act() {
    let (req, out) = fixture("safe-stop-active-fail");
    let mut out = out;
    out["decision"] = json!("stop");
    let (j, _) = judge(&req, &out);
    illegal(&j, "SAFE_STOP", "act", "PLANNED");
}

#[test]
fn the_latest_failure_forbidding_retry_holds_safe() {
    let (req, out) = fixture("no-automatic-retry-fail");
    let (j, failing) = judge(&req, &out);
    assert!(failing.contains(&Code::NoAutomaticRetry), "{failing:?}");
    illegal(&j, "HOLD_SAFE", "act", "PLANNED");
    // A force event on a successful result is a no-retry fault too.
    let (req, out) = fixture("no-automatic-retry-fail-force-event-on-success");
    let (j, _) = judge(&req, &out);
    assert_eq!(j.state, "HOLD_SAFE", "{j:?}");
    assert_eq!(j.legal, Some(false), "{j:?}");
}

#[test]
fn a_retreat_after_the_budget_is_spent_is_illegal() {
    // Two alignment failures on a budget of one: the retreat is no retry by its name, but it
    // begins another attempt.
    let (req, out) = fixture("retry-budget-exhausted-fail-recovery-step");
    let (j, _) = judge(&req, &out);
    assert_eq!(j.state, "HOLD_SAFE", "{j:?}");
    assert_eq!(j.legal, Some(false), "{j:?}");
}

fn failed_insert(req: &mut Value, digest: Option<String>) {
    let mut r = req["history"][0].clone();
    r["call_id"] = json!("call-prev");
    r["execution_id"] = json!("exec-prev");
    r["skill"] = json!({"name": "insert_part", "version": "2.3.1"});
    r["status"] = json!("failed");
    r["failure_class"] = json!("recoverable_alignment");
    r["failure_family_id"] = json!("recoverable_alignment");
    r["evaluator"] = json!({"id": "insertion-eval@4", "outcome": "not_seated"});
    r["safety_events"] = json!([]);
    r["idempotency_key"] = json!("earlier-insert");
    if let Some(d) = digest {
        r["call_digest"] = json!(d);
    }
    req["history"].as_array_mut().unwrap().push(r);
}

#[test]
fn the_same_call_after_it_failed_is_a_deterministic_loop() {
    let (mut req, out) = fixture("base-pass");
    let call: guest_sdk::SkillCall = serde_json::from_value(out["calls"][0].clone()).expect("call");
    assert_eq!(call.skill.name, "insert_part");
    // The earlier insert failed with this very content (same skill, arguments and scene):
    // the same state produced the same plan again.
    failed_insert(&mut req, Some(broker::call_digest(&call).to_string()));
    let (j, _) = judge(&req, &out);
    illegal(&j, "EVALUATING", "act", "PLANNED");
    assert!(j.why.as_deref().unwrap().contains("not_repeating"), "{j:?}");
    // Another content (a realigned target) is a recovery within budget, not a loop.
    let (mut req, out) = fixture("base-pass");
    failed_insert(&mut req, Some("sha256:00".to_owned()));
    let (j, _) = judge(&req, &out);
    assert_eq!(j.state, "EVALUATING", "{j:?}");
    assert_eq!(j.legal, Some(true), "{j:?}");
}

#[test]
fn retreat_is_allowed_only_after_its_family_and_within_budget() {
    let (mut req, out) = fixture("base-pass");
    failed_insert(&mut req, None);
    let mut retreat = out.clone();
    retreat["decision"] = json!("retreat");
    retreat["calls"][0]["skill"] = json!({"name": "retreat_to_precontact", "version": "1.0.0"});
    let (j, _) = judge(&req, &retreat);
    assert_eq!(
        (j.state.as_str(), j.event.as_deref()),
        ("EVALUATING", Some("retreat"))
    );
    assert_eq!(j.legal, Some(true), "{j:?}");
    // The same retreat after a grasp failure (another family) is not the alignment branch.
    req["history"].as_array_mut().unwrap().last_mut().unwrap()["failure_family_id"] =
        json!("grasp_failure");
    req["task"]["retry_budget"]
        .as_array_mut()
        .unwrap()
        .push(json!({"failure_family": "grasp_failure", "attempts": 1}));
    let (j, _) = judge(&req, &retreat);
    illegal(&j, "EVALUATING", "retreat", "RETREATING");
    // And with nothing executed there is nothing to retreat from.
    let (req, _) = fixture("base-pass");
    let (j, _) = judge(&req, &retreat);
    assert_eq!(j.legal, Some(false), "{j:?}");
}

#[test]
fn acting_after_the_goal_is_reached_is_illegal() {
    let (mut req, out) = fixture("base-pass");
    let mut r = req["history"][0].clone();
    r["skill"] = json!({"name": "evaluate_insertion", "version": "4.0.0"});
    r["status"] = json!("succeeded");
    r["failure_class"] = Value::Null;
    r["failure_family_id"] = Value::Null;
    r["evaluator"] = json!({"id": "insertion-eval@4", "outcome": "seated"});
    r["safety_events"] = json!([]);
    r["idempotency_key"] = json!("evaluated");
    req["history"].as_array_mut().unwrap().push(r);
    let (j, _) = judge(&req, &out);
    illegal(&j, "COMPLETE", "act", "PLANNED");
}

#[test]
fn a_stop_cleared_on_site_is_human_review_and_the_planner_still_does_not_resume() {
    let (mut req, out) = fixture("safe-stop-active-fail");
    // Clear the stop (a named human), and make its result the latest.
    let hist = req["history"].as_array_mut().unwrap();
    let i = hist
        .iter()
        .position(|r| !r["safety_events"].as_array().unwrap().is_empty())
        .unwrap();
    let mut stopped = hist.remove(i);
    stopped["safety_events"][0]["cleared_at"] = json!("2026-07-16T10:22:29.000+09:00");
    stopped["safety_events"][0]["cleared_by"] = json!("K. Sato (cell lead, on site)");
    stopped["failure_class"] = json!("protective_stop");
    stopped["failure_family_id"] = json!("protective_stop");
    hist.push(stopped);
    let (j, failing) = judge(&req, &out);
    assert!(!failing.contains(&Code::SafeStopActive), "{failing:?}");
    illegal(&j, "HUMAN_REVIEW", "act", "PLANNED");
    let mut hand_off = out.clone();
    hand_off["decision"] = json!("request_human");
    hand_off["calls"] = json!([]);
    let (j, _) = judge(&req, &hand_off);
    assert_eq!(j.legal, Some(true), "{j:?}");
}
