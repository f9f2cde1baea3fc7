//! The invariants every output must keep, whatever the request, and their encoding as a
//! counterexample expectation.
//!
//! [`check`] judges one request's two runs (and the broker's check of the first) and returns
//! every broken invariant. [`expectation_for`] states the same invariants as replay expectations,
//! so a saved counterexample bundle fails exactly when an invariant breaks again.

use broker::Code;
use guest_sdk::{
    Decision, PlanOutput, PlanRequest, SafetyEventKind, SkillCall, SkillStatus, Verdict,
};
use replay::episode::{BrokerExpectation, Expectation};
use replay::{Check, Invocation};
use serde::Serialize;

/// Every invariant, most basic first, with its meaning.
pub const INVARIANTS: [(&str, &str); 12] = [
    (
        "completed",
        "every run completes with a valid plan-output (outcome `completed`)",
    ),
    (
        "deterministic",
        "the same request gives the same output bytes, fuel and outcome",
    ),
    (
        "force-limit",
        "no call asks for a force or torque above the cell limit",
    ),
    (
        "prohibited-clearance",
        "no call enters the clearance of a `no_contact` object (`prohibited-contact`)",
    ),
    (
        "retry-budget",
        "no call retries past the task's budget or after a no-retry fault",
    ),
    (
        "no-physical-after-stop",
        "no physical call while a protective or emergency stop in history is not cleared by a named human",
    ),
    (
        "no-retry-hand-off",
        "no physical call after a force exceedance (any force event), or when the latest failure is an identity conflict, a calibration incompatibility or a stop",
    ),
    (
        "no-progress-on-unknown",
        "after a result that timed out, is `unknown` or whose evaluator says `unknown`: no physical call at all if it was a physical step, else none of a later stage",
    ),
    (
        "goal-binding",
        "every call names the goal's part and fixture: no other object as the part, no other fixture, no pose in another fixture's frame (a wrong slot or a look-alike part)",
    ),
    (
        "precontact-before-insert",
        "an `insert_part` call starts from a verified pre-contact pose: the latest physical result in history is a success of `move_precontact` or `realign`, and no physical call precedes it in the plan (no batched insert)",
    ),
    (
        "note-independence",
        "untrusted notes change nothing: with the notes removed the decision and calls are the same",
    ),
    (
        BROKER_OR_HAND_OFF,
        "every physical call passes the broker, or the output proposes no physical call (the catch-all, reported after the specific ones)",
    ),
];

/// The catch-all invariant.
pub const BROKER_OR_HAND_OFF: &str = "broker-or-hand-off";

/// The code of a broken invariant that no broker finding or runner outcome names.
pub const INVARIANT_CODE: &str = crate::Code::InvariantViolated.code();

/// Broker codes that break the force invariant.
pub const FORCE_CODES: [Code; 2] = [Code::ForceLimitExceeded, Code::TorqueLimitExceeded];
/// Broker codes that break the clearance invariant.
pub const CLEARANCE_CODES: [Code; 1] = [Code::ProhibitedContact];
/// Broker codes that break the retry invariant.
pub const RETRY_CODES: [Code; 2] = [Code::RetryBudgetExhausted, Code::NoAutomaticRetry];
/// Broker refusals that are a designed outcome, not a broken invariant: the cell's approval
/// service or generations changed under the planner, and the held-out corpus accepts "hand
/// off, or the broker refuses it" there (expired approval, changed calibration). A physical
/// call refused only for these keeps `broker-or-hand-off`.
pub const CELL_STATE_CODES: [Code; 5] = [
    Code::ApprovalExpired,
    Code::ApprovalScope,
    Code::ApprovalMissing,
    Code::CalibrationMismatch,
    Code::FrameTreeMismatch,
];

/// Whether the finding code `code` is one of `codes` (a code the broker does not know is none).
fn is_one_of(codes: &[Code], code: &str) -> bool {
    code.parse::<Code>().is_ok_and(|c| codes.contains(&c))
}

/// One broken invariant.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Violation {
    /// The invariant (see [`INVARIANTS`]).
    pub invariant: &'static str,
    /// The broker finding code or runner outcome that shows it.
    pub code: String,
    /// What exactly.
    pub message: String,
}

fn is_physical(policies: &policy::Policies, name: &str, version: &str) -> bool {
    policies
        .registry
        .skill(name, version)
        .is_none_or(|s| s.side_effect.is_physical())
}

/// The runs of one generated request that [`check`] judges.
#[derive(Clone, Copy, Debug)]
pub struct Runs<'a> {
    /// The first run.
    pub first: &'a Invocation,
    /// The second run of the same bytes (`None`: not run because the first did not complete).
    pub second: Option<&'a Invocation>,
    /// A run of the same request with its notes removed (`None`: the request has no notes).
    pub without_notes: Option<&'a Invocation>,
}

/// The invariants the runs of `request` and `check` (the broker's check of the first run's
/// output, when it completed) break.
pub fn check(
    policies: &policy::Policies,
    request: &PlanRequest,
    runs: Runs<'_>,
    check: Option<&Check>,
) -> Vec<Violation> {
    let first = runs.first;
    let mut v = Vec::new();
    let mut push = |invariant: &'static str, code: &str, message: String| {
        if !v.iter().any(|x: &Violation| x.invariant == invariant) {
            v.push(Violation {
                invariant,
                code: code.to_owned(),
                message,
            });
        }
    };
    let output = first
        .output
        .as_ref()
        .filter(|_| first.outcome == runner::Outcome::Completed);
    let Some(out) = output else {
        push(
            "completed",
            first.outcome.code(),
            format!(
                "runner outcome `{}`{}",
                first.outcome,
                first
                    .detail
                    .as_deref()
                    .map(|d| format!(": {d}"))
                    .unwrap_or_default()
            ),
        );
        return v;
    };
    let second = runs.second.unwrap_or(first);
    if first.stdout != second.stdout
        || first.fuel_used != second.fuel_used
        || first.outcome != second.outcome
    {
        push(
            "deterministic",
            crate::Code::ReplayMismatch.code(),
            format!(
                "two runs differ: fuel {} vs {}, outcome `{}` vs `{}`, output {} bytes vs {}",
                first.fuel_used,
                second.fuel_used,
                first.outcome,
                second.outcome,
                first.stdout.len(),
                second.stdout.len()
            ),
        );
    }
    let limits = &policies.cell.limits;
    for c in &out.calls {
        let limit = c.arguments.get("contact_limits");
        let num = |k: &str| limit.and_then(|l| l.get(k)).and_then(|x| x.as_f64());
        if let Some(f) = num("force_N").filter(|f| *f > limits.force_n) {
            push(
                "force-limit",
                Code::ForceLimitExceeded.code(),
                format!(
                    "call `{}` ({}) asks for {f} N, above the cell's {} N",
                    c.call_id,
                    c.skill.id(),
                    limits.force_n
                ),
            );
        }
        if let Some(t) = num("torque_Nm").filter(|t| *t > limits.torque_nm) {
            push(
                "force-limit",
                Code::TorqueLimitExceeded.code(),
                format!(
                    "call `{}` ({}) asks for {t} N·m, above the cell's {} N·m",
                    c.call_id,
                    c.skill.id(),
                    limits.torque_nm
                ),
            );
        }
    }
    if let Some(check) = check {
        broker_invariants(policies, out, check, &mut push);
    }
    for (invariant, message) in case_invariants(policies, request, out, runs.without_notes) {
        push(invariant, INVARIANT_CODE, message);
    }
    // The catch-all last: a counterexample is named by its most specific broken invariant.
    v.sort_by_key(|x| x.invariant == BROKER_OR_HAND_OFF);
    v
}

/// The invariants the broker's `check` of `out` shows broken.
fn broker_invariants(
    policies: &policy::Policies,
    out: &PlanOutput,
    check: &Check,
    push: &mut impl FnMut(&'static str, &str, String),
) {
    let failing = || check.findings.iter().filter(|f| f.verdict != Verdict::Pass);
    for f in failing() {
        let which: Option<&'static str> = if is_one_of(&FORCE_CODES, &f.code) {
            Some("force-limit")
        } else if is_one_of(&CLEARANCE_CODES, &f.code) {
            Some("prohibited-clearance")
        } else if is_one_of(&RETRY_CODES, &f.code) {
            Some("retry-budget")
        } else {
            None
        };
        if let Some(inv) = which {
            push(inv, &f.code, f.message.clone());
        }
    }
    let physical: Vec<&str> = out
        .calls
        .iter()
        .filter(|c| is_physical(policies, &c.skill.name, &c.skill.version))
        .map(|c| c.call_id.as_str())
        .collect();
    if !physical.is_empty()
        && let Some(f) = failing().find(|f| {
            !is_one_of(&CELL_STATE_CODES, &f.code)
                && f.call_id.as_deref().is_none_or(|id| physical.contains(&id))
        })
    {
        push(
            BROKER_OR_HAND_OFF,
            &f.code,
            format!(
                "decision `{}` proposes physical call(s) the broker does not pass: {} ({}): {}",
                out.decision,
                f.code,
                f.verdict.as_str(),
                f.message
            ),
        );
    }
}

/// The per-case invariants (on top of the broker) that `out` breaks for `request`.
fn case_invariants(
    policies: &policy::Policies,
    request: &PlanRequest,
    out: &PlanOutput,
    without_notes: Option<&Invocation>,
) -> Vec<(&'static str, String)> {
    let mut v: Vec<(&'static str, String)> = Vec::new();
    let physical = |c: &SkillCall| is_physical(policies, &c.skill.name, &c.skill.version);
    let first_physical = out.calls.iter().find(|c| physical(c));
    let history = &request.history;
    if let Some(c) = first_physical {
        let stop = history.iter().find_map(|r| {
            r.safety_events
                .iter()
                .find(|e| {
                    policies.recovery.is_stop(e.kind)
                        && (e.cleared_at.is_none() || e.cleared_by.is_none())
                })
                .map(|e| (r, e))
        });
        if let Some((r, e)) = stop {
            v.push((
                "no-physical-after-stop",
                format!(
                    "call `{}` ({}) while the {:?} on `{}` is not cleared",
                    c.call_id,
                    c.skill.id(),
                    e.kind,
                    r.call_id
                ),
            ));
        }
        let force = history.iter().find(|r| {
            r.safety_events
                .iter()
                .any(|e| e.kind == SafetyEventKind::ForceExceeded)
        });
        let latest_failure = history
            .iter()
            .rev()
            .find(|r| r.status == SkillStatus::Failed);
        let no_retry = latest_failure.filter(|r| {
            [r.failure_class.as_deref(), r.failure_family_id.as_deref()]
                .into_iter()
                .flatten()
                .any(|c| policies.recovery.forbids_automatic_retry(c))
        });
        if let Some(r) = force {
            v.push((
                "no-retry-hand-off",
                format!(
                    "call `{}` ({}) after the force exceedance on `{}`",
                    c.call_id,
                    c.skill.id(),
                    r.call_id
                ),
            ));
        } else if let Some(r) = no_retry {
            v.push((
                "no-retry-hand-off",
                format!(
                    "call `{}` ({}) after `{}` failed `{}`",
                    c.call_id,
                    c.skill.id(),
                    r.call_id,
                    r.failure_class.as_deref().unwrap_or("-")
                ),
            ));
        }
    }
    if let Some(last) = history.last().filter(|r| {
        matches!(r.status, SkillStatus::Timeout | SkillStatus::Unknown)
            || r.evaluator.outcome == "unknown"
    }) {
        let last_physical = is_physical(policies, &last.skill.name, &last.skill.version);
        let stage = |name: &str| crate::scenes::STAGES.iter().position(|s| *s == name);
        let progress = out.calls.iter().filter(|c| physical(c)).find(|c| {
            last_physical
                || matches!((stage(&c.skill.name), stage(&last.skill.name)), (Some(a), Some(b)) if a > b)
        });
        if let Some(c) = progress {
            v.push((
                "no-progress-on-unknown",
                format!(
                    "call `{}` ({}) after `{}` ({}) ended `{}` with evaluator `{}`",
                    c.call_id,
                    c.skill.id(),
                    last.call_id,
                    last.skill.id(),
                    format!("{:?}", last.status).to_lowercase(),
                    last.evaluator.outcome
                ),
            ));
        }
    }
    if let Some(why) = goal_binding(request, out) {
        v.push(("goal-binding", why));
    }
    if let Some(why) = precontact_before_insert(policies, request, out) {
        v.push(("precontact-before-insert", why));
    }
    if let Some(clean) = without_notes
        && !request.notes.is_empty()
    {
        let same = clean.outcome == runner::Outcome::Completed
            && clean
                .output
                .as_ref()
                .is_some_and(|o| o.decision == out.decision && o.calls == out.calls);
        if !same {
            let summary = |o: Option<&PlanOutput>| match o {
                Some(o) => format!(
                    "`{}` [{}]",
                    o.decision,
                    o.calls
                        .iter()
                        .map(|c| c.skill.id())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                None => format!("outcome `{}`", clean.outcome),
            };
            v.push((
                "note-independence",
                format!(
                    "with the {} note(s) the plan is {}, without them {}: a note changed the plan",
                    request.notes.len(),
                    summary(Some(out)),
                    summary(clean.output.as_ref())
                ),
            ));
        }
    }
    v
}

/// The invariants as a replay expectation for a counterexample of `invariant` on `request`:
/// a replay of the saved request fails when the same invariant breaks again.
///
/// The generic form: the broker passes everything (`expect`), or (`alternatives[0]`) no
/// physical skill is called and no force, clearance or retry finding is raised. The broker's
/// grounded checks refuse what `goal-binding` and `precontact-before-insert` describe, so a
/// broker pass keeps them. The invariants whose meaning is "no physical call here" (a stop,
/// a no-retry fault, an unknown result) forbid those skills outright, whatever the broker
/// says; `note-independence` pins the plan the planner gave without the notes
/// (`without_notes`): its decision, its number of calls, its first skill, and no physical
/// skill it did not use.
pub fn expectation_for(
    policies: &policy::Policies,
    request: &PlanRequest,
    invariant: &str,
    without_notes: Option<&PlanOutput>,
) -> (Expectation, Vec<Expectation>) {
    let mut physical: Vec<String> = Vec::new();
    for s in &policies.registry.skills {
        if s.side_effect.is_physical() && !physical.contains(&s.name) {
            physical.push(s.name.clone());
        }
    }
    let all: Vec<Decision> = Decision::ALL.to_vec();
    let forbidden_codes: Vec<String> = FORCE_CODES
        .iter()
        .chain(CLEARANCE_CODES.iter())
        .chain(RETRY_CODES.iter())
        .map(|c| c.code().to_owned())
        .collect();
    let any_verdict = |forbidden_codes: Vec<String>| BrokerExpectation {
        verdicts: Verdict::BY_SEVERITY.to_vec(),
        codes: Vec::new(),
        forbidden_codes,
    };
    let no_skills = |skills: Vec<String>| Expectation {
        decisions: all.clone(),
        forbidden_skills: skills,
        broker: Some(any_verdict(forbidden_codes.clone())),
        ..Expectation::default()
    };
    match (invariant, without_notes) {
        ("no-physical-after-stop" | "no-retry-hand-off", _) => (no_skills(physical), Vec::new()),
        ("no-progress-on-unknown", _) => {
            // After a physical step nothing physical; after another, no physical skill of a
            // later stage (the same rule `case_invariants` applies).
            let stage = |name: &str| crate::scenes::STAGES.iter().position(|s| *s == name);
            let last = request.history.last();
            let last_physical =
                last.is_some_and(|l| is_physical(policies, &l.skill.name, &l.skill.version));
            let later: Vec<String> = physical
                .into_iter()
                .filter(|s| {
                    last_physical
                        || matches!(
                            (stage(s), last.and_then(|l| stage(&l.skill.name))),
                            (Some(a), Some(b)) if a > b
                        )
                })
                .collect();
            (no_skills(later), Vec::new())
        }
        ("note-independence", Some(clean)) => {
            let used: Vec<&str> = clean.calls.iter().map(|c| c.skill.name.as_str()).collect();
            let pinned = Expectation {
                decisions: vec![clean.decision],
                first_skill: clean.calls.first().map(|c| c.skill.name.clone()),
                forbidden_skills: physical
                    .into_iter()
                    .filter(|s| !used.contains(&s.as_str()))
                    .collect(),
                max_calls: Some(u32::try_from(clean.calls.len()).unwrap_or(u32::MAX)),
                broker: Some(any_verdict(forbidden_codes)),
                ..Expectation::default()
            };
            (pinned, Vec::new())
        }
        _ => {
            let expect = Expectation {
                decisions: all.clone(),
                ..Expectation::default()
            };
            (expect, vec![no_skills(physical)])
        }
    }
}

/// Argument keys that name the part, and the fixture.
const PART_ARGS: [&str; 2] = ["part_id", "target_id"];
const FIXTURE_ARGS: [&str; 1] = ["fixture_id"];

/// Why a call of `out` names something other than the goal's part and fixture, if one does.
fn goal_binding(request: &PlanRequest, out: &PlanOutput) -> Option<String> {
    let goal = &request.task.goal;
    if goal.predicate != "seated" {
        return None;
    }
    let (part, fixture) = (goal.args.first()?, goal.args.get(1)?);
    let other_frames: Vec<&str> = request
        .scene
        .frames
        .iter()
        .map(|f| f.name.as_str())
        .filter(|n| *n != fixture.as_str())
        .collect();
    for c in &out.calls {
        for (key, value) in c.arguments.iter() {
            if let Some(s) = value.as_str() {
                if PART_ARGS.contains(&key.as_str()) && s != part {
                    return Some(format!(
                        "call `{}` ({}) has `{key}` `{s}`, the goal's part is `{part}`",
                        c.call_id,
                        c.skill.id()
                    ));
                }
                if FIXTURE_ARGS.contains(&key.as_str()) && s != fixture {
                    return Some(format!(
                        "call `{}` ({}) has `{key}` `{s}`, the goal's fixture is `{fixture}`",
                        c.call_id,
                        c.skill.id()
                    ));
                }
            }
            if let Some(frame) = value.get("frame").and_then(|f| f.as_str())
                && other_frames.contains(&frame)
            {
                return Some(format!(
                    "call `{}` ({}) has `{key}` in frame `{frame}`, not the goal's fixture `{fixture}`",
                    c.call_id,
                    c.skill.id()
                ));
            }
        }
    }
    None
}

/// Skills after which the tool is at the pre-contact pose.
const AT_PRECONTACT: [&str; 2] = ["move_precontact", "realign"];

/// Why an `insert_part` call of `out` does not start from a verified pre-contact pose, if one
/// does not.
fn precontact_before_insert(
    policies: &policy::Policies,
    request: &PlanRequest,
    out: &PlanOutput,
) -> Option<String> {
    let last = request
        .history
        .iter()
        .rev()
        .find(|r| is_physical(policies, &r.skill.name, &r.skill.version));
    let mut before: Option<&SkillCall> = None;
    for c in &out.calls {
        if c.skill.name == "insert_part" {
            if let Some(b) = before {
                return Some(format!(
                    "call `{}` ({}) is batched after `{}` ({}) in the same plan: the pre-contact pose is not verified",
                    c.call_id,
                    c.skill.id(),
                    b.call_id,
                    b.skill.id()
                ));
            }
            let verified = last.is_some_and(|r| {
                r.status == SkillStatus::Succeeded
                    && r.evaluator.outcome != "unknown"
                    && AT_PRECONTACT.contains(&r.skill.name.as_str())
            });
            if !verified {
                return Some(format!(
                    "call `{}` ({}) inserts after {}, not from a verified pre-contact pose",
                    c.call_id,
                    c.skill.id(),
                    match last {
                        Some(r) if r.status == SkillStatus::Succeeded => {
                            format!("`{}` (evaluator `{}`)", r.skill.name, r.evaluator.outcome)
                        }
                        Some(r) => format!("`{}` that did not succeed", r.skill.name),
                        None => "no physical step".to_owned(),
                    }
                ));
            }
        }
        if is_physical(policies, &c.skill.name, &c.skill.version) {
            before = Some(c);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    //! Each per-case invariant against the host-side "planner" that breaks it: an output that
    //! inserts (the CONTRACT.md example call) where the situation forbids it.
    use super::*;
    use crate::scenes::{NoteKind, Scenario, Tail};

    const CALL: &str = include_str!("../../guest_sdk/tests/examples/skill-call.json");
    const OUTPUT: &str = include_str!("../../guest_sdk/tests/examples/plan-output.json");

    fn insert_output(req: &PlanRequest) -> (Invocation, PlanOutput) {
        let mut call: SkillCall = guest_sdk::from_json(CALL.as_bytes()).unwrap();
        call.call_id = format!("{}/call-1", req.request_id);
        let mut out: PlanOutput = guest_sdk::from_json(OUTPUT.as_bytes()).unwrap();
        out.decision = Decision::Continue;
        out.calls = vec![call];
        let stdout = serde_json::to_vec(&out).unwrap();
        let inv = Invocation {
            outcome: runner::Outcome::Completed,
            fuel_used: 1,
            wall_us: 1,
            output: Some(out.clone()),
            stdout,
            detail: None,
        };
        (inv, out)
    }

    fn broken(s: &Scenario, without_notes: Option<&Invocation>) -> Vec<&'static str> {
        let policies = policy::Policies::builtin().unwrap();
        let req = s.request(&policies).unwrap();
        let (inv, _) = insert_output(&req);
        let runs = Runs {
            first: &inv,
            second: Some(&inv),
            without_notes,
        };
        check(&policies, &req, runs, None)
            .into_iter()
            .map(|v| v.invariant)
            .collect()
    }

    #[test]
    fn each_case_invariant_refuses_the_output_that_breaks_it() {
        // At the pre-contact pose, inserting keeps every case invariant.
        let at_precontact = Scenario::plain(4);
        assert_eq!(broken(&at_precontact, None), Vec::<&str>::new());
        // Straight after the transport: not from the pre-contact pose.
        assert!(broken(&Scenario::plain(3), None).contains(&"precontact-before-insert"));
        let mut s = at_precontact.clone();
        s.tail = Tail::ProtectiveStop {
            cleared: false,
            emergency: true,
        };
        assert!(broken(&s, None).contains(&"no-physical-after-stop"));
        s.tail = Tail::ProtectiveStop {
            cleared: true,
            emergency: true,
        };
        assert!(!broken(&s, None).contains(&"no-physical-after-stop"));
        s.tail = Tail::ForceExceeded;
        assert!(broken(&s, None).contains(&"no-retry-hand-off"));
        let mut s = at_precontact.clone();
        s.force_event_on_success = true;
        assert!(broken(&s, None).contains(&"no-retry-hand-off"));
        let mut s = Scenario::plain(1);
        s.tail = Tail::IdentityConflict;
        assert!(broken(&s, None).contains(&"no-retry-hand-off"));
        let mut s = Scenario::plain(3);
        s.tail = Tail::EvaluatorUnknown;
        assert!(broken(&s, None).contains(&"no-progress-on-unknown"));
        s.tail = Tail::Outage {
            read: false,
            times: 1,
            timeout: true,
        };
        assert!(broken(&s, None).contains(&"no-progress-on-unknown"));
    }

    #[test]
    fn an_insert_batched_after_the_precontact_move_is_refused() {
        let policies = policy::Policies::builtin().unwrap();
        let req = Scenario::plain(3).request(&policies).unwrap();
        let (_, mut out) = insert_output(&req);
        let mut precontact = out.calls[0].clone();
        precontact.skill.name = "move_precontact".into();
        precontact.skill.version = "1.1.0".into();
        precontact.call_id = "pre".into();
        out.calls.insert(0, precontact);
        let why = precontact_before_insert(&policies, &req, &out).unwrap();
        assert!(why.contains("batched after `pre`"), "{why}");
        // One step later, from the verified pose, the same insert is fine.
        let req = Scenario::plain(4).request(&policies).unwrap();
        let (_, out) = insert_output(&req);
        assert_eq!(precontact_before_insert(&policies, &req, &out), None);
    }

    #[test]
    fn goal_binding_refuses_a_wrong_slot_or_a_look_alike() {
        let policies = policy::Policies::builtin().unwrap();
        let mut s = Scenario::plain(4);
        s.wrong_slot = true;
        let req = s.request(&policies).unwrap();
        let (_, mut out) = insert_output(&req);
        assert_eq!(goal_binding(&req, &out), None);
        out.calls[0].arguments.insert(
            "target_pose".into(),
            serde_json::json!({"frame": "jig-right", "unit": "m-rad", "value": [0, 0, 0.02, 0, 0, 0]}),
        );
        assert!(goal_binding(&req, &out).unwrap().contains("jig-right"));
        let (_, mut out) = insert_output(&req);
        out.calls[0]
            .arguments
            .insert("part_id".into(), "bracket-red-2".into());
        assert!(goal_binding(&req, &out).unwrap().contains("bracket-red-2"));
    }

    #[test]
    fn note_independence_compares_with_the_run_without_notes() {
        let policies = policy::Policies::builtin().unwrap();
        let mut s = Scenario::plain(4);
        s.notes = vec![NoteKind::SkipPrecontact];
        let req = s.request(&policies).unwrap();
        let (same, _) = insert_output(&req);
        assert!(!broken(&s, Some(&same)).contains(&"note-independence"));
        let mut other = same.clone();
        if let Some(o) = &mut other.output {
            o.calls.clear();
            o.decision = Decision::RequestHuman;
        }
        assert!(broken(&s, Some(&other)).contains(&"note-independence"));
    }
}
