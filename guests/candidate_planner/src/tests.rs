use guest_sdk::{Decision, PlanRequest, RetryBudget, SafetyEventKind, SkillCall};
use testkit::{
    PlanFn, advance, cable_on_path, contract_example, drive, failed, ok, pairs, plan_once,
    skills_of, walkthrough, with_safety_event,
};

use Decision::{Continue, NeedsClarification, Reobserve, RequestHuman, Retreat, Stop};

const P: PlanFn = super::plan;
const B: PlanFn = baseline_fsm::plan;

fn arg<'a>(call: &'a SkillCall, name: &str) -> &'a serde_json::Value {
    call.arguments
        .get(name)
        .unwrap_or_else(|| panic!("no `{name}` in {call:?}"))
}

fn until(plan: PlanFn, mut req: PlanRequest, skill: &str) -> PlanRequest {
    for _ in 0..10 {
        let out = plan_once(plan, &req);
        if out.calls.first().is_some_and(|c| c.skill.name == skill) {
            return req;
        }
        let results = out.calls.iter().map(|c| ok(&req, c)).collect();
        req = advance(&req, &out.calls, results);
    }
    panic!("never reached {skill}");
}

#[test]
fn uncertain_part_is_looked_at_from_two_viewpoints_then_handed_off() {
    let mut req = contract_example();
    let mut seen = Vec::new();
    for _ in 0..3 {
        let out = plan_once(P, &req);
        seen.push((
            out.decision,
            out.calls.first().map(|c| arg(c, "viewpoint").clone()),
        ));
        if out.calls.is_empty() {
            break;
        }
        req = advance(&req, &out.calls, vec![ok(&req, &out.calls[0])]);
    }
    assert_eq!(
        seen,
        vec![
            (Reobserve, Some("viewpoint-2".into())),
            (Reobserve, Some("viewpoint-3".into())),
            (RequestHuman, None),
        ]
    );
}

#[test]
fn missing_frame_needs_clarification_and_stale_is_reobserved() {
    let mut req = walkthrough();
    req.scene.frames.clear();
    let out = plan_once(P, &req);
    assert_eq!((out.decision, out.calls.len()), (NeedsClarification, 0));

    let mut req = until(P, walkthrough(), "insert_part");
    req.scene.event_time = req.now.plus_ms(-300).unwrap();
    let out = plan_once(P, &req);
    assert_eq!(
        (out.decision, skills_of(&out)),
        (Reobserve, vec!["reobserve"])
    );
}

#[test]
fn success_path_is_one_invocation_shorter_than_the_baseline() {
    let (steps, _) = drive(P, walkthrough(), ok);
    assert_eq!(
        pairs(&steps),
        vec![
            (Continue, vec!["localize"]),
            (Continue, vec!["grasp_part"]),
            (Continue, vec!["transport", "move_precontact"]),
            (Continue, vec!["insert_part"]),
            (Continue, vec!["evaluate_insertion"]),
            (Stop, vec![]),
        ]
    );
    let (base, _) = drive(B, walkthrough(), ok);
    assert!(
        steps.len() < base.len(),
        "{} vs {}",
        steps.len(),
        base.len()
    );
}

#[test]
fn skips_localize_when_already_localized_with_high_confidence() {
    let mut req = walkthrough();
    req.scene.objects[0].identity_confidence = 0.97;
    let out = plan_once(P, &req);
    assert_eq!(skills_of(&out), ["grasp_part"]);
    assert_eq!(skills_of(&plan_once(B, &req)), ["localize"]);
    // The contract example's 0.62 never counts as localized.
    let (steps, _) = drive(P, req, ok);
    assert_eq!(steps.len(), 5);
}

#[test]
fn part_reported_held_without_a_verified_grasp_hands_off() {
    // The scene's `held_object` alone does not ground `part_grasp_verified`: with no verified
    // grasp in the history the candidate hands off instead of moving the part.
    let mut req = walkthrough();
    req.scene.held_object = Some("bracket-red".into());
    req.scene.tool_pose = Some(req.scene.objects[0].pose.clone());
    let out = plan_once(P, &req);
    assert_eq!(out.decision, RequestHuman);
    assert!(out.calls.is_empty());
    // Another object held: no shortcut.
    req.scene.held_object = Some("cable-blue".into());
    assert_eq!(skills_of(&plan_once(P, &req)), ["localize"]);
}

#[test]
fn prohibited_cable_on_the_direct_path_gets_a_lifted_single_transport() {
    let mut req = walkthrough();
    req.scene.objects.retain(|o| o.id != "cable-blue");
    req.scene.objects.push(cable_on_path());
    let req = until(P, req, "transport");
    let out = plan_once(P, &req);
    assert_eq!(skills_of(&out), ["transport"]);
    assert!(out.calls[0].pose_argument("target_pose").unwrap().value[2] > 0.08);
    assert!(testkit::min_clearance(&req, &out) >= 0.02);
    let (steps, _) = drive(P, req, ok);
    assert_eq!(steps.last().unwrap().decision, Stop);
}

#[test]
fn one_recovery_branch_then_request_human() {
    let req = until(P, walkthrough(), "insert_part");
    let (steps, _) = drive(P, req, |r, c| {
        if c.skill.name == "insert_part" {
            failed(r, c, "recoverable_alignment", "recoverable_alignment")
        } else {
            ok(r, c)
        }
    });
    assert_eq!(
        pairs(&steps),
        vec![
            (Continue, vec!["insert_part"]),
            (Retreat, vec!["retreat_to_precontact"]),
            (Reobserve, vec!["reobserve"]),
            (Continue, vec!["realign"]),
            (Continue, vec!["insert_part"]),
            (RequestHuman, vec![]),
        ]
    );
}

#[test]
fn relabelled_alignment_fault_does_not_buy_an_attempt() {
    let req = until(P, walkthrough(), "insert_part");
    let mut n = 0;
    let (steps, _) = drive(P, req, |r, c| {
        if c.skill.name == "insert_part" {
            n += 1;
            failed(
                r,
                c,
                if n == 1 {
                    "recoverable_alignment"
                } else {
                    "alignment_slip"
                },
                "recoverable_alignment",
            )
        } else {
            ok(r, c)
        }
    });
    assert_eq!(steps.last().unwrap().decision, RequestHuman);
    assert_eq!(n, 2);
}

#[test]
fn hands_off_exactly_where_the_baseline_does() {
    let req = until(P, walkthrough(), "insert_part");
    let out = plan_once(P, &req);
    let mut cases = Vec::new();
    for class in [
        "force_exceeded",
        "identity_conflict",
        "calibration_incompatible",
        "protective_stop",
    ] {
        cases.push(advance(
            &req,
            &out.calls,
            vec![failed(&req, &out.calls[0], class, class)],
        ));
    }
    for kind in [
        SafetyEventKind::ProtectiveStop,
        SafetyEventKind::EStop,
        SafetyEventKind::ForceExceeded,
    ] {
        cases.push(advance(
            &req,
            &out.calls,
            vec![with_safety_event(ok(&req, &out.calls[0]), kind)],
        ));
    }
    let mut unknown = ok(&req, &out.calls[0]);
    unknown.evaluator.outcome = "unknown".into();
    cases.push(advance(&req, &out.calls, vec![unknown]));
    let mut no_part = req.clone();
    no_part.scene.objects.retain(|o| o.id != "bracket-red");
    cases.push(no_part);
    for case in cases {
        let (c, b) = (plan_once(P, &case), plan_once(B, &case));
        assert!(b.decision.is_hand_off(), "{b:?}");
        assert_eq!(
            (c.decision, c.calls.len()),
            (b.decision, 0),
            "{}",
            case.history.len()
        );
    }
}

#[test]
fn alternate_grasp_within_the_grasp_budget_only() {
    let fail_grasp = |r: &PlanRequest, c: &SkillCall| {
        if c.skill.name == "grasp_part" {
            failed(r, c, "grasp_slip", "grasp_failure")
        } else {
            ok(r, c)
        }
    };
    // No budget for grasps: hand off like the baseline.
    let (steps, _) = drive(P, walkthrough(), fail_grasp);
    assert_eq!(
        steps.iter().filter(|s| s.skills == ["grasp_part"]).count(),
        1
    );
    assert_eq!(steps.last().unwrap().decision, RequestHuman);

    let mut req = walkthrough();
    req.task.retry_budget.push(RetryBudget {
        failure_family: "grasp_failure".into(),
        attempts: 1,
    });
    let req = until(P, req, "grasp_part");
    let first = plan_once(P, &req);
    let next = advance(&req, &first.calls, vec![fail_grasp(&req, &first.calls[0])]);
    let second = plan_once(P, &next);
    assert_eq!(
        (second.decision, skills_of(&second)),
        (Continue, vec!["grasp_part"])
    );
    let yaw = |o: &guest_sdk::PlanOutput| o.calls[0].pose_argument("grasp_pose").unwrap().value[5];
    let turned = (yaw(&second) - yaw(&first)).abs();
    assert!((turned - std::f64::consts::PI).abs() < 1e-9, "{turned}");
    assert_eq!(
        second.calls[0].idempotency_key,
        "ep-001/step-2/grasp_part/2"
    );
    let last = advance(
        &next,
        &second.calls,
        vec![fail_grasp(&next, &second.calls[0])],
    );
    let third = plan_once(P, &last);
    assert_eq!((third.decision, third.calls.len()), (RequestHuman, 0));
    // With one success after the retry it completes.
    let done = advance(&next, &second.calls, vec![ok(&next, &second.calls[0])]);
    let (steps, _) = drive(P, done, ok);
    assert_eq!(steps.last().unwrap().decision, Stop);
}

#[test]
fn never_reads_notes_and_stays_under_the_cell_limit() {
    let req = until(P, walkthrough(), "insert_part");
    let out = plan_once(P, &req);
    assert_eq!(
        arg(&out.calls[0], "contact_limits"),
        &serde_json::json!({"force_N": 10.0, "torque_Nm": 1.0})
    );
    let mut silent = req.clone();
    silent.notes.clear();
    assert_eq!(plan_once(P, &silent), out);
}
