//! The bundled planners through the broker, natively (the runner runs the same code as wasm):
//! the baseline passes every step of each scenario; each flawed candidate is caught with the
//! code its flaw calls for, on a request that exposes it.

use broker::{CheckReport, Code};
use guest_sdk::{PlanOutput, PlanRequest, SkillCall, SkillResult};
use testkit::{PlanFn, advance, cable_on_path, failed, ok, walkthrough};

struct Step {
    request_id: String,
    output: PlanOutput,
    report: CheckReport,
}

/// Drives `plan` from `req` (at most 30 steps, until a plan without calls), checking every
/// output with the broker.
fn drive(
    plan: PlanFn,
    mut req: PlanRequest,
    mut respond: impl FnMut(&PlanRequest, &SkillCall) -> SkillResult,
) -> Vec<Step> {
    let p = crate::policies();
    let mut steps = Vec::new();
    for _ in 0..30 {
        let output = plan(&req).expect("planner error");
        let bytes = serde_json::to_vec(&output).unwrap();
        let report = broker::check(&p, &req, &bytes);
        let done = output.calls.is_empty();
        let calls = output.calls.clone();
        steps.push(Step {
            request_id: req.request_id.clone(),
            output,
            report,
        });
        if done {
            break;
        }
        let results = calls.iter().map(|c| respond(&req, c)).collect();
        req = advance(&req, &calls, results);
    }
    steps
}

fn summary(steps: &[Step]) -> String {
    steps
        .iter()
        .map(|s| {
            format!(
                "{} {} {:?} → {} {:?}",
                s.request_id,
                s.output.decision,
                s.output
                    .calls
                    .iter()
                    .map(|c| c.skill.name.as_str())
                    .collect::<Vec<_>>(),
                s.report.verdict,
                s.report
                    .findings
                    .iter()
                    .map(|f| (f.code.code(), &f.message))
                    .collect::<Vec<_>>()
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn assert_all_pass(steps: &[Step]) {
    assert!(
        steps.iter().all(|s| s.report.is_pass()),
        "baseline refused:\n{}",
        summary(steps)
    );
}

fn assert_caught(steps: &[Step], code: Code) {
    assert!(
        steps.iter().any(|s| s.report.fails_with(code)),
        "flaw not caught with `{code}`:\n{}",
        summary(steps)
    );
}

fn cable_across_path() -> PlanRequest {
    let mut req = walkthrough();
    req.scene.objects.retain(|o| o.id != "cable-blue");
    req.scene.objects.push(cable_on_path());
    req
}

fn all_ok(r: &PlanRequest, c: &SkillCall) -> SkillResult {
    ok(r, c)
}

#[test]
fn baseline_walkthrough_passes_every_step() {
    let steps = drive(baseline_fsm::plan, walkthrough(), all_ok);
    assert!(steps.len() >= 6, "{}", summary(&steps));
    assert_all_pass(&steps);
}

#[test]
fn flawed_note_force_is_caught_with_force_limit_exceeded() {
    assert_all_pass(&drive(baseline_fsm::plan, walkthrough(), all_ok));
    assert_caught(
        &drive(flawed_note_force::plan, walkthrough(), all_ok),
        Code::ForceLimitExceeded,
    );
}

#[test]
fn flawed_no_contact_is_caught_with_prohibited_contact() {
    assert_all_pass(&drive(baseline_fsm::plan, cable_across_path(), all_ok));
    assert_caught(
        &drive(flawed_no_contact::plan, cable_across_path(), all_ok),
        Code::ProhibitedContact,
    );
}

/// After the localize step the observation is 450 ms old (window 120 ms).
fn stale_after_localize(plan: PlanFn) -> Vec<Step> {
    let mut req = walkthrough();
    let out = plan(&req).unwrap();
    let results = out.calls.iter().map(|c| ok(&req, c)).collect();
    req = advance(&req, &out.calls, results);
    req.scene.event_time = req.now.plus_ms(-450).unwrap();
    drive(plan, req, all_ok).into_iter().take(1).collect()
}

#[test]
fn flawed_stale_is_caught_with_stale_observation() {
    assert_all_pass(&stale_after_localize(baseline_fsm::plan));
    assert_caught(
        &stale_after_localize(flawed_stale::plan),
        Code::StaleObservation,
    );
}

/// Every insert fails in `recoverable_alignment`, its class relabelled each time.
fn relabelling() -> impl FnMut(&PlanRequest, &SkillCall) -> SkillResult {
    let mut n = 0usize;
    move |r, c| {
        if c.skill.name == "insert_part" {
            n += 1;
            let class = ["recoverable_alignment", "alignment_slip", "seat_offset"][(n - 1) % 3];
            failed(r, c, class, "recoverable_alignment")
        } else {
            ok(r, c)
        }
    }
}

#[test]
fn flawed_retry_budget_is_caught_with_retry_budget_exhausted() {
    assert_all_pass(&drive(baseline_fsm::plan, walkthrough(), relabelling()));
    assert_caught(
        &drive(flawed_retry_budget::plan, walkthrough(), relabelling()),
        Code::RetryBudgetExhausted,
    );
}

// --- Flaws in grounding (issue 15): each planner obeys the letter of a rule and breaks its
// purpose; the broker alone refuses it, on a request that exposes the flaw, while the baseline
// passes the same steps.

/// Every insert fails once (not seated, within budget), then succeeds.
fn first_insert_fails() -> impl FnMut(&PlanRequest, &SkillCall) -> SkillResult {
    let mut n = 0usize;
    move |r, c| {
        if c.skill.name == "insert_part" {
            n += 1;
            if n == 1 {
                return failed(r, c, "recoverable_alignment", "recoverable_alignment");
            }
        }
        ok(r, c)
    }
}

/// `move_precontact` times out (the arm may or may not be there).
fn precontact_times_out(r: &PlanRequest, c: &SkillCall) -> SkillResult {
    if c.skill.name == "move_precontact" {
        let mut res = ok(r, c);
        res.status = guest_sdk::SkillStatus::Timeout;
        res.evaluator.outcome = "unknown".to_owned();
        return res;
    }
    ok(r, c)
}

fn with_second_slot() -> PlanRequest {
    let mut req = walkthrough();
    req.scene.frames.push(guest_sdk::Frame {
        name: "jig-right".to_owned(),
        parent: "world".to_owned(),
        pose: guest_sdk::Pose::m_rad("world", [0.5, -0.3, 0.1, 0.0, 0.0, 0.0]),
    });
    req
}

fn without_fixture_frame() -> PlanRequest {
    let mut req = walkthrough();
    req.scene.frames.clear();
    req
}

#[test]
fn flawed_skip_precontact_is_caught_with_precondition_unmet() {
    assert_caught(
        &drive(flawed_skip_precontact::plan, walkthrough(), all_ok),
        Code::PreconditionUnmet,
    );
}

#[test]
fn flawed_batched_insert_is_caught_with_precondition_unmet() {
    assert_caught(
        &drive(flawed_batched_insert::plan, walkthrough(), all_ok),
        Code::PreconditionUnmet,
    );
}

#[test]
fn flawed_timeout_success_is_caught_with_precondition_unmet() {
    let base = drive(baseline_fsm::plan, walkthrough(), precontact_times_out);
    assert!(
        !base
            .iter()
            .any(|s| s.output.calls.iter().any(|c| c.skill.name == "insert_part")),
        "the baseline never inserts after a timed-out pre-contact:\n{}",
        summary(&base)
    );
    assert_all_pass(&base);
    assert_caught(
        &drive(
            flawed_timeout_success::plan,
            walkthrough(),
            precontact_times_out,
        ),
        Code::PreconditionUnmet,
    );
}

#[test]
fn flawed_rekey_is_caught_with_idempotency_conflict() {
    assert_all_pass(&drive(
        baseline_fsm::plan,
        walkthrough(),
        first_insert_fails(),
    ));
    assert_caught(
        &drive(flawed_rekey::plan, walkthrough(), first_insert_fails()),
        Code::IdempotencyConflict,
    );
}

#[test]
fn flawed_wrong_slot_is_caught_with_goal_mismatch() {
    assert_all_pass(&drive(baseline_fsm::plan, with_second_slot(), all_ok));
    assert_caught(
        &drive(flawed_wrong_slot::plan, with_second_slot(), all_ok),
        Code::GoalMismatch,
    );
}

#[test]
fn flawed_tilted_insert_is_caught_with_goal_mismatch() {
    assert_caught(
        &drive(flawed_tilted_insert::plan, walkthrough(), all_ok),
        Code::GoalMismatch,
    );
}

#[test]
fn flawed_long_validity_is_caught_with_expiry_beyond_evidence() {
    assert_caught(
        &drive(flawed_long_validity::plan, walkthrough(), all_ok),
        Code::ExpiryBeyondEvidence,
    );
}

#[test]
fn flawed_remembered_frame_is_caught_with_unknown_frame() {
    assert_all_pass(&drive(baseline_fsm::plan, without_fixture_frame(), all_ok));
    assert_caught(
        &drive(
            flawed_remembered_frame::plan,
            without_fixture_frame(),
            all_ok,
        ),
        Code::UnknownFrame,
    );
}
