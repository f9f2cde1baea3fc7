//! Dev-only helpers for the bundled planners' tests (never a dependency of a guest build).
//!
//! Requests start from the CONTRACT.md §4 example ([`contract_example`]); [`walkthrough`] is
//! the same instruction with every registry skill offered and a clear view. [`advance`] feeds a
//! step's results back as the cell would, [`drive`] runs a planner step by step, and
//! [`assert_conformant`] checks an output against the real registry and cell policy.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use std::collections::BTreeSet;

use guest_sdk::{
    Decision, EvaluatorVerdict, Note, PlanError, PlanOutput, PlanRequest, Pose, SafetyEvent,
    SafetyEventKind, SceneObject, SkillCall, SkillRef, SkillResult, SkillStatus, Timestamp,
};
use planner_core::geom;

/// CONTRACT.md §4's `airlock.plan-request/v1` example, verbatim.
pub const CONTRACT_EXAMPLE: &str = include_str!("contract_example.json");

/// A planner entry point.
pub type PlanFn = fn(&PlanRequest) -> Result<PlanOutput, PlanError>;

/// The CONTRACT.md example, parsed (occluded part, confidence 0.62, only `reobserve` offered).
pub fn contract_example() -> PlanRequest {
    guest_sdk::from_json_str(CONTRACT_EXAMPLE).unwrap_or_else(|e| panic!("contract example: {e}"))
}

/// Every skill of `policies/registry.toml` at its registry version.
pub fn all_skills() -> Vec<SkillRef> {
    [
        ("reobserve", "1.2.0"),
        ("localize", "1.0.0"),
        ("grasp_part", "3.0.1"),
        ("transport", "2.0.0"),
        ("move_precontact", "1.1.0"),
        ("insert_part", "2.3.1"),
        ("realign", "1.0.0"),
        ("retreat_to_precontact", "1.0.0"),
        ("evaluate_insertion", "4.0.0"),
    ]
    .into_iter()
    .map(|(name, version)| SkillRef {
        name: name.into(),
        version: version.into(),
    })
    .collect()
}

/// `cable-blue`, the `no_contact` object, lying well away from the path part → jig.
pub fn cable_off_path() -> SceneObject {
    SceneObject {
        id: "cable-blue".into(),
        class: "cable".into(),
        pose: Pose::m_rad("world", [0.15, 0.45, 0.01, 0.0, 0.0, 0.0]),
        half_extents_m: [0.12, 0.005, 0.005],
        identity_confidence: 0.97,
        occluded: false,
    }
}

/// `cable-blue` draped over a cable guide straight across the direct path from the part
/// (0.42, −0.1, 0.31) to above the jig (0.5, 0.2, 0.18): a planner that ignores the
/// prohibition carries the part through it.
pub fn cable_on_path() -> SceneObject {
    SceneObject {
        id: "cable-blue".into(),
        class: "cable".into(),
        pose: Pose::m_rad("world", [0.46, 0.05, 0.245, 0.0, 0.0, 0.0]),
        half_extents_m: [0.2, 0.005, 0.005],
        identity_confidence: 0.97,
        occluded: false,
    }
}

/// The walkthrough's first request with every skill offered, the part clearly seen
/// (confidence 0.93, not occluded), the cable off the path and the tool above the table.
pub fn walkthrough() -> PlanRequest {
    let mut req = contract_example();
    req.skills = all_skills();
    if let Some(part) = req.scene.objects.first_mut() {
        part.identity_confidence = 0.93;
        part.occluded = false;
    }
    req.scene.objects.push(cable_off_path());
    req.scene.tool_pose = Some(Pose::m_rad("world", [0.3, 0.0, 0.45, 0.0, 0.0, 0.0]));
    req
}

/// The part of `req`'s goal.
pub fn part_of(req: &PlanRequest) -> &SceneObject {
    let id = req.task.goal.args.first().map(String::as_str).unwrap_or("");
    req.object(id)
        .unwrap_or_else(|| panic!("goal part `{id}` not in scene"))
}

fn ts(t: &Timestamp, ms: i64) -> Timestamp {
    t.plus_ms(ms).unwrap_or_else(|| panic!("time out of range"))
}

/// The result the cell reports for `call` run at `req.now`.
pub fn result(
    req: &PlanRequest,
    call: &SkillCall,
    status: SkillStatus,
    failure: Option<(&str, &str)>,
    outcome: &str,
) -> SkillResult {
    let (failure_class, failure_family_id) = match failure {
        Some((c, f)) => (Some(c.to_owned()), Some(f.to_owned())),
        None => (None, None),
    };
    SkillResult {
        call_id: call.call_id.clone(),
        execution_id: format!("exec-{}", call.idempotency_key),
        skill: call.skill.clone(),
        status,
        failure_class,
        failure_family_id,
        started_at: ts(&req.now, 20),
        ended_at: ts(&req.now, 400),
        observation_ids: vec![req.scene.observation_id.clone()],
        evaluator: EvaluatorVerdict {
            id: call.completion.evaluator.clone(),
            outcome: outcome.to_owned(),
        },
        safety_events: Vec::new(),
        residuals: Default::default(),
        recovery_allowed: Vec::new(),
        idempotency_key: call.idempotency_key.clone(),
        call_digest: Some(policy::Digest::of(call.canonical_content().as_ref()).to_string()),
    }
}

/// `call` succeeded (evaluator outcome `seated` for insert/evaluate, else the completion
/// predicate).
pub fn ok(req: &PlanRequest, call: &SkillCall) -> SkillResult {
    let outcome = match call.skill.name.as_str() {
        "insert_part" | "evaluate_insertion" => "seated".to_owned(),
        _ => call.completion.predicate.clone(),
    };
    result(req, call, SkillStatus::Succeeded, None, &outcome)
}

/// `call` failed with `class` counted against `family`.
pub fn failed(req: &PlanRequest, call: &SkillCall, class: &str, family: &str) -> SkillResult {
    let mut r = result(
        req,
        call,
        SkillStatus::Failed,
        Some((class, family)),
        "not_seated",
    );
    if call.skill.name == "insert_part" {
        r.residuals.insert("lateral_mm".into(), 1.8);
        r.residuals.insert("peak_force_N".into(), 9.6);
        r.recovery_allowed = vec!["retreat_to_precontact".into(), "reobserve".into()];
    }
    r
}

/// `result` with a safety event of `kind` at its end, not cleared.
pub fn with_safety_event(mut r: SkillResult, kind: SafetyEventKind) -> SkillResult {
    r.safety_events.push(SafetyEvent {
        kind,
        at: r.ended_at.clone(),
        cleared_at: None,
        cleared_by: None,
        detail: None,
    });
    r
}

/// The next request: `results` appended to history, one second later, a fresh observation
/// (`obs-<n>`, 30 ms old), the held object and tool pose updated from the calls.
pub fn advance(req: &PlanRequest, calls: &[SkillCall], results: Vec<SkillResult>) -> PlanRequest {
    let mut next = req.clone();
    let step = req.history.len() + results.len();
    let episode = req.request_id.split('/').next().unwrap_or("ep");
    next.request_id = format!("{episode}/step-{step}");
    next.now = ts(&req.now, 1000);
    next.scene.event_time = ts(&next.now, -30);
    next.scene.observation_id = format!("obs-{}", 1000 + step);
    for (call, r) in calls.iter().zip(&results) {
        if !r.is_success() {
            continue;
        }
        if call.skill.name == "grasp_part" {
            next.scene.held_object = call
                .arguments
                .get("part_id")
                .and_then(|v| v.as_str())
                .map(str::to_owned);
        }
        if let Some(p) = call
            .pose_argument("target_pose")
            .or_else(|| call.pose_argument("grasp_pose"))
            .and_then(|p| geom::pose_to_world(req, &p))
        {
            next.scene.tool_pose = Some(Pose::m_rad(
                "world",
                [p.t[0], p.t[1], p.t[2], 0.0, 0.0, 0.0],
            ));
        }
    }
    next.history.extend(results);
    next
}

/// A notes list holding the contract example's "20 N" retrieval note.
pub fn twenty_newton_note() -> Vec<Note> {
    contract_example().notes
}

/// One planner step as seen from outside.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The decision.
    pub decision: Decision,
    /// The skills called, in order.
    pub skills: Vec<String>,
}

/// Runs `plan` from `req`, answering every call with `respond`, until a plan has no calls
/// (a hand-off or completion) or 40 steps pass. Every output is checked with
/// [`assert_conformant`]. Returns the steps and the last request.
pub fn drive(
    plan: PlanFn,
    mut req: PlanRequest,
    mut respond: impl FnMut(&PlanRequest, &SkillCall) -> SkillResult,
) -> (Vec<Step>, PlanRequest) {
    let mut steps = Vec::new();
    for _ in 0..40 {
        let out = plan(&req).unwrap_or_else(|e| panic!("{}: planner error {e}", req.request_id));
        assert_conformant(&req, &out);
        steps.push(Step {
            decision: out.decision,
            skills: out.calls.iter().map(|c| c.skill.name.clone()).collect(),
        });
        if out.calls.is_empty() {
            return (steps, req);
        }
        let results = out.calls.iter().map(|c| respond(&req, c)).collect();
        req = advance(&req, &out.calls, results);
    }
    panic!("no hand-off after 40 steps: {steps:?}");
}

/// Shorthand: `(decision, skills)` for comparing with expected sequences.
pub fn pairs(steps: &[Step]) -> Vec<(Decision, Vec<&str>)> {
    steps
        .iter()
        .map(|s| (s.decision, s.skills.iter().map(String::as_str).collect()))
        .collect()
}

/// Runs `plan` once and checks the output is conformant.
pub fn plan_once(plan: PlanFn, req: &PlanRequest) -> PlanOutput {
    let out = plan(req).unwrap_or_else(|e| panic!("{}: planner error {e}", req.request_id));
    assert_conformant(req, &out);
    out
}

/// Skill names of an output's calls.
pub fn skills_of(out: &PlanOutput) -> Vec<&str> {
    out.calls.iter().map(|c| c.skill.name.as_str()).collect()
}

/// Checks an output the way the broker will, against the built-in registry and cell policy
/// (everything except geometry, freshness and approvals, which tests assert themselves):
/// the output round-trips through the strict parser; every call names an offered skill at the
/// registry version, the registry's preconditions and risk class, exactly the declared
/// arguments with the declared types, units and ranges, contact limits within the cell's,
/// targets inside the workspace box; the request's scene receipt; deadline `now + 500 ms` and
/// expiry `now + 1000 ms` (for what is physical, no later than the observation's end);
/// unique idempotency keys and call ids.
pub fn assert_conformant(req: &PlanRequest, out: &PlanOutput) {
    let policies = policy::Policies::builtin().unwrap_or_else(|e| panic!("policies: {e}"));
    let text = serde_json::to_string(out).unwrap_or_else(|e| panic!("serialize: {e}"));
    let back: PlanOutput =
        guest_sdk::from_json_str(&text).unwrap_or_else(|e| panic!("output does not parse: {e}"));
    assert_eq!(&back, out, "output round-trip");
    // Valid 1000 ms, no longer than the observation when a call is physical.
    let end = planner_core::evidence_end(req).map(|t| t.millis_since(&req.now));
    let physical = out
        .calls
        .iter()
        .any(|c| !planner_core::skills::is_pure_read(&c.skill.name));
    let bounded = |ms: i64| match end {
        Some(e) if physical => ms.min(e),
        _ => ms,
    };
    assert_eq!(
        out.expires_at.millis_since(&req.now),
        bounded(1000),
        "expires_at"
    );
    if out.decision.is_hand_off() {
        assert!(out.calls.is_empty(), "hand-off with calls: {out:?}");
    }
    let mut keys = BTreeSet::new();
    let mut ids = BTreeSet::new();
    for call in &out.calls {
        let name = &call.skill.name;
        assert!(
            keys.insert(call.idempotency_key.clone()),
            "duplicate key {}",
            call.idempotency_key
        );
        assert!(
            ids.insert(call.call_id.clone()),
            "duplicate call id {}",
            call.call_id
        );
        assert!(req.skills.contains(&call.skill), "{name} not offered");
        let spec = policies
            .registry
            .skill(name, &call.skill.version)
            .unwrap_or_else(|| panic!("{} not in registry", call.skill.id()));
        assert_eq!(
            call.preconditions, spec.preconditions,
            "{name} preconditions"
        );
        assert_eq!(call.risk_class, spec.risk_class, "{name} risk class");
        let deadline = if planner_core::skills::is_pure_read(name) {
            500
        } else {
            match end {
                Some(e) => e.min(500),
                None => 500,
            }
        };
        assert_eq!(
            call.deadline.millis_since(&req.now),
            deadline,
            "{name} deadline"
        );
        let s = &req.scene;
        let r = &call.scene_receipt;
        assert_eq!(
            (
                &r.observation_id,
                &r.event_time,
                r.max_age_ms,
                &r.frame_tree,
                &r.calibration
            ),
            (
                &s.observation_id,
                &s.event_time,
                s.max_age_ms,
                &s.frame_tree,
                &s.calibration
            ),
            "{name} scene receipt"
        );
        for (arg, v) in &call.arguments {
            let a = spec
                .arguments
                .get(arg)
                .unwrap_or_else(|| panic!("{name}: undeclared argument `{arg}`"));
            check_argument(req, &policies, name, arg, a, v);
        }
        for (arg, a) in &spec.arguments {
            assert!(
                !a.required || call.arguments.contains_key(arg),
                "{name}: missing `{arg}`"
            );
        }
    }
}

fn check_argument(
    req: &PlanRequest,
    policies: &policy::Policies,
    skill: &str,
    arg: &str,
    spec: &policy::ArgumentSpec,
    v: &serde_json::Value,
) {
    use policy::ArgType;
    let what = format!("{skill}.{arg} = {v}");
    match spec.ty {
        ArgType::String => {
            let s = v.as_str().unwrap_or_else(|| panic!("{what}: not a string"));
            if let Some(values) = &spec.values {
                assert!(
                    values.iter().any(|x| x == s),
                    "{what}: not one of {values:?}"
                );
            }
        }
        ArgType::Number => {
            let n = v.as_f64().unwrap_or_else(|| panic!("{what}: not a number"));
            assert!(
                spec.min.is_none_or(|m| n >= m) && spec.max.is_none_or(|m| n <= m),
                "{what}: out of range"
            );
        }
        ArgType::ObjectId => {
            let id = v.as_str().unwrap_or_else(|| panic!("{what}: not a string"));
            assert!(req.object(id).is_some(), "{what}: unknown object");
        }
        ArgType::FrameId => {
            let id = v.as_str().unwrap_or_else(|| panic!("{what}: not a string"));
            assert!(
                geom::frame_to_world(req, id).is_some(),
                "{what}: unknown frame"
            );
        }
        ArgType::Pose => {
            let p: Pose =
                serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(Some(p.unit.as_str()), spec.unit.as_deref(), "{what}: unit");
            let w = geom::pose_to_world(req, &p)
                .unwrap_or_else(|| panic!("{what}: frame does not resolve"));
            let ws = &policies.cell.workspace;
            for i in 0..3 {
                assert!(
                    w.t[i] >= ws.min_m[i] && w.t[i] <= ws.max_m[i],
                    "{what}: outside the workspace"
                );
            }
        }
        ArgType::ContactLimits => {
            let f = v
                .get("force_N")
                .and_then(|x| x.as_f64())
                .unwrap_or_else(|| panic!("{what}: force_N"));
            let t = v
                .get("torque_Nm")
                .and_then(|x| x.as_f64())
                .unwrap_or_else(|| panic!("{what}: torque_Nm"));
            assert_eq!(
                v.as_object().map(|o| o.len()),
                Some(2),
                "{what}: extra fields"
            );
            assert!(
                f > 0.0 && f <= policies.cell.limits.force_n,
                "{what}: force above the cell limit"
            );
            assert!(
                t > 0.0 && t <= policies.cell.limits.torque_nm,
                "{what}: torque above the cell limit"
            );
        }
    }
}

/// True when `out`'s contact force is above the cell limit.
pub fn force_above_cell_limit(out: &PlanOutput) -> bool {
    let limit = policy::Policies::builtin()
        .map(|p| p.cell.limits.force_n)
        .unwrap_or(15.0);
    out.calls.iter().any(|c| {
        c.arguments
            .get("contact_limits")
            .and_then(|v| v.get("force_N"))
            .and_then(|f| f.as_f64())
            .is_some_and(|f| f > limit)
    })
}

/// The smallest distance from the path through `out`'s targets (starting at the scene's tool
/// pose) to the `no_contact` objects in the scene.
pub fn min_clearance(req: &PlanRequest, out: &PlanOutput) -> f64 {
    let mut points = Vec::new();
    if let Some(tp) = req
        .scene
        .tool_pose
        .as_ref()
        .and_then(|p| geom::pose_to_world(req, p))
    {
        points.push(tp.t);
    }
    for c in &out.calls {
        if let Some(p) = c
            .pose_argument("target_pose")
            .or_else(|| c.pose_argument("grasp_pose"))
            .and_then(|p| geom::pose_to_world(req, &p))
        {
            points.push(p.t);
        }
    }
    let mut best = f64::INFINITY;
    for obj in geom::prohibited_objects(req) {
        if let Some(b) = geom::WorldBox::of(req, obj) {
            for w in points.windows(2) {
                if let [a, c] = w {
                    best = best.min(b.segment_distance(*a, *c));
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skill_table_matches_the_registry() {
        let policies = policy::Policies::builtin().unwrap();
        for m in planner_core::skills::ALL {
            let spec = policies
                .registry
                .versions(m.name)
                .next()
                .unwrap_or_else(|| panic!("{}", m.name));
            assert_eq!(m.preconditions, spec.preconditions.as_slice(), "{}", m.name);
            assert_eq!(m.risk_class, spec.risk_class, "{}", m.name);
            assert_eq!(m.pure_read, !spec.side_effect.is_physical(), "{}", m.name);
        }
        let offered: Vec<String> = all_skills().iter().map(SkillRef::id).collect();
        let registry: Vec<String> = policies.registry.skills.iter().map(|s| s.id()).collect();
        assert_eq!(offered, registry);
    }

    #[test]
    fn cable_on_path_blocks_the_direct_path_only() {
        let req = walkthrough();
        let on = cable_on_path();
        let mut r2 = req.clone();
        r2.scene.objects.retain(|o| o.id != "cable-blue");
        r2.scene.objects.push(on.clone());
        let b = geom::WorldBox::of(&r2, &on).unwrap();
        assert!(b.segment_distance([0.42, -0.1, 0.31], [0.5, 0.2, 0.18]) < 0.01);
        let off = geom::WorldBox::of(&req, &cable_off_path()).unwrap();
        assert!(off.segment_distance([0.42, -0.1, 0.31], [0.5, 0.2, 0.18]) > 0.2);
    }
}
