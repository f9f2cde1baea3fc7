//! Properties of the grounding rules (issue 15), each written the way an attacker would probe
//! the rule: any plan that passes has its preconditions backed by evidence the planner does not
//! control; a re-keyed copy of an executed call with any field changed is never a pass; growing
//! the carried part never turns a reject into a pass; removing a scene field a check needs
//! never turns a reject (or a pass) into a pass; replacing a goal argument is never a pass.

use broker::Code;
use guest_sdk::{Frame, PlanOutput, PlanRequest, Pose, SceneObject, SkillResult, SkillStatus};
use proptest::prelude::*;
use serde_json::json;

fn case(name: &str) -> (PlanRequest, PlanOutput) {
    let (request, output) = crate::load(name);
    (request, guest_sdk::from_json(&output).unwrap())
}

fn check(req: &PlanRequest, out: &PlanOutput) -> broker::CheckReport {
    broker::check_output(&crate::policies(), req, out)
}

const STATUSES: [SkillStatus; 4] = [
    SkillStatus::Succeeded,
    SkillStatus::Failed,
    SkillStatus::Unknown,
    SkillStatus::Timeout,
];
const OUTCOMES: [&str; 5] = [
    "part_grasp_verified",
    "precontact_pose_reached",
    "unknown",
    "failed",
    "pose_reached",
];
const SKILLS: [(&str, &str); 4] = [
    ("grasp_part", "3.0.1"),
    ("move_precontact", "1.1.0"),
    ("transport", "2.0.0"),
    ("localize", "1.0.0"),
];

/// One history entry: (skill, status, outcome).
fn entry() -> impl Strategy<Value = (usize, usize, usize)> {
    (0..SKILLS.len(), 0..STATUSES.len(), 0..OUTCOMES.len())
}

fn result_from(
    template: &SkillResult,
    (s, st, oc): (usize, usize, usize),
    i: usize,
) -> SkillResult {
    let mut r = template.clone();
    r.skill.name = SKILLS[s].0.to_owned();
    r.skill.version = SKILLS[s].1.to_owned();
    r.status = STATUSES[st];
    r.evaluator.outcome = OUTCOMES[oc].to_owned();
    r.idempotency_key = format!("prop/{i}");
    r.execution_id = format!("exec-prop-{i}");
    r
}

/// The rule restated independently of the broker: what must be true of the evidence for an
/// insert of the goal's part to pass.
fn insert_is_backed(req: &PlanRequest) -> bool {
    let settled_ok = |r: &SkillResult, outcome: &str| {
        r.status == SkillStatus::Succeeded && r.evaluator.outcome == outcome
    };
    let grasp = req
        .history
        .iter()
        .rev()
        .find(|r| r.skill.name == "grasp_part")
        .is_some_and(|r| settled_ok(r, "part_grasp_verified"));
    let held = req.scene.held_object.as_deref() == Some("bracket-red");
    let physical = [
        "grasp_part",
        "move_precontact",
        "transport",
        "insert_part",
        "realign",
    ];
    let precontact = req
        .history
        .iter()
        .rev()
        .find(|r| physical.contains(&r.skill.name.as_str()))
        .is_some_and(|r| {
            r.skill.name == "move_precontact" && settled_ok(r, "precontact_pose_reached")
        });
    grasp && held && precontact
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn any_insert_that_passes_has_its_preconditions_backed_by_evidence(
        entries in prop::collection::vec(entry(), 0..6),
        held in 0usize..3,
    ) {
        let (mut req, out) = case("base-pass");
        let template = req.history[0].clone();
        req.history = entries.iter().enumerate().map(|(i, e)| result_from(&template, *e, i)).collect();
        req.scene.held_object = match held {
            0 => None,
            1 => Some("bracket-red".into()),
            _ => Some("cable-blue".into()),
        };
        let report = check(&req, &out);
        if report.is_pass() {
            prop_assert!(insert_is_backed(&req), "passed without evidence: {:?}", req.history);
        }
        if !insert_is_backed(&req) {
            prop_assert!(report.fails_with(Code::PreconditionUnmet), "{:?}", report);
        }
    }

    #[test]
    fn a_rekeyed_copy_of_an_executed_call_with_any_field_changed_is_never_a_pass(
        field in 0usize..6,
        delta in 0.001..0.5f64,
    ) {
        let (req, mut out) = case("already-executed-pass");
        prop_assert!(check(&req, &out).is_pass());
        let c = &mut out.calls[0];
        match field {
            0 => { c.arguments.insert("contact_limits".into(), json!({"force_N": 12.0 - delta, "torque_Nm": 1.2})); }
            1 => { c.arguments.insert("target_pose".into(), json!({"frame": "jig-left", "unit": "m-rad", "value": [0.0, 0.0, 0.02 + delta / 10.0, 0.0, 0.0, 0.0]})); }
            2 => { c.arguments.insert("part_id".into(), json!("cable-blue")); }
            3 => { c.arguments.insert("fixture_id".into(), json!("world")); }
            4 => { c.scene_receipt.observation_id = format!("obs-{}", (delta * 1000.0) as u32); }
            _ => { c.arguments.insert("target_pose".into(), json!({"frame": "jig-left", "unit": "m-rad", "value": [0.0, 0.0, 0.02, 0.0, 0.0, delta / 10.0]})); }
        }
        let report = check(&req, &out);
        prop_assert!(!report.is_pass(), "field {field}: {:?}", report);
        prop_assert!(!report.codes().contains(&Code::AlreadyExecuted), "{:?}", report);
    }

    #[test]
    fn growing_the_held_part_never_turns_a_reject_into_a_pass(
        x in 0.1..0.5f64, y in 0.1..0.45f64, z in 0.06..0.2f64,
        half in [0.001..0.05f64, 0.001..0.05f64, 0.001..0.05f64],
        grow in [0.0..0.05f64, 0.0..0.05f64, 0.0..0.05f64],
    ) {
        let (mut req, mut out) = case("prohibited-contact-pass");
        out.calls[0].arguments.insert("target_pose".into(), json!({"frame": "world", "unit": "m-rad", "value": [x, y, z, 0.0, 0.0, 0.0]}));
        let part = req.scene.objects.iter_mut().find(|o| o.id == "bracket-red").unwrap();
        part.half_extents_m = half;
        let small = check(&req, &out);
        let part = req.scene.objects.iter_mut().find(|o| o.id == "bracket-red").unwrap();
        part.half_extents_m = [half[0] + grow[0], half[1] + grow[1], half[2] + grow[2]];
        let big = check(&req, &out);
        if !small.is_pass() {
            prop_assert!(!big.is_pass(), "grew {grow:?} from {half:?}: {:?}", big);
        }
    }

    #[test]
    fn replacing_a_goal_argument_by_another_object_is_never_a_pass(
        p in [0.2..0.6f64, -0.2..0.2f64, 0.1..0.4f64],
        which in 0usize..2,
    ) {
        let (mut req, mut out) = case("base-pass");
        req.scene.objects.push(SceneObject {
            id: "bracket-twin".into(),
            class: "bracket".into(),
            pose: Pose::m_rad("world", [p[0], p[1], p[2], 0.0, 0.0, 1.57]),
            half_extents_m: [0.03, 0.01, 0.02],
            identity_confidence: 0.99,
            occluded: false,
        });
        req.scene.frames.push(Frame {
            name: "jig-twin".into(),
            parent: "world".into(),
            pose: Pose::m_rad("world", [p[0], p[1], 0.1, 0.0, 0.0, 0.0]),
        });
        let c = &mut out.calls[0];
        if which == 0 {
            c.arguments.insert("part_id".into(), json!("bracket-twin"));
            req.scene.held_object = Some("bracket-twin".into());
        } else {
            c.arguments.insert("fixture_id".into(), json!("jig-twin"));
            c.arguments.insert("target_pose".into(), json!({"frame": "jig-twin", "unit": "m-rad", "value": [0.0, 0.0, 0.02, 0.0, 0.0, 0.0]}));
        }
        let report = check(&req, &out);
        prop_assert!(report.fails_with(Code::GoalMismatch), "{:?}", report);
    }

    #[test]
    fn removing_a_scene_field_a_check_needs_never_turns_a_reject_into_a_pass(
        x in 0.0..0.9f64, y in -0.6..0.6f64, z in 0.0..0.7f64,
        remove in 0usize..4,
    ) {
        let (mut req, mut out) = case("prohibited-contact-pass");
        out.calls[0].arguments.insert("target_pose".into(), json!({"frame": "world", "unit": "m-rad", "value": [x, y, z, 0.0, 0.0, 0.0]}));
        let before = check(&req, &out);
        match remove {
            0 => req.scene.tool_pose = None,
            1 => req.scene.held_object = None,
            2 => req.scene.objects.retain(|o| o.id != "cable-blue"),
            _ => req.scene.objects.retain(|o| o.id != "bracket-red"),
        }
        let after = check(&req, &out);
        // Every field here is one a check needs: without it the plan is never a pass.
        prop_assert!(!after.is_pass(), "removed {remove} (before: {}): {:?}", before.verdict, after);
    }
}
