use guest_sdk::{Decision, PlanRequest, SafetyEventKind, SkillCall};
use testkit::{
    PlanFn, advance, cable_on_path, contract_example, drive, failed, ok, pairs, plan_once,
    skills_of, walkthrough, with_safety_event,
};

use super::plan;

const P: PlanFn = plan;
use Decision::{Continue, NeedsClarification, Reobserve, RequestHuman, Retreat, Stop};

fn arg<'a>(call: &'a SkillCall, name: &str) -> &'a serde_json::Value {
    call.arguments
        .get(name)
        .unwrap_or_else(|| panic!("no `{name}` in {call:?}"))
}

/// Runs the success path until the planner would insert, and returns that request.
fn at_insert(req: PlanRequest) -> PlanRequest {
    let mut req = req;
    for _ in 0..10 {
        let out = plan_once(P, &req);
        if skills_of(&out) == ["insert_part"] {
            return req;
        }
        let results = out.calls.iter().map(|c| ok(&req, c)).collect();
        req = advance(&req, &out.calls, results);
    }
    panic!("never reached insert_part");
}

fn fail_insert(req: &PlanRequest, class: &str, family: &str) -> PlanRequest {
    let out = plan_once(P, req);
    assert_eq!(skills_of(&out), ["insert_part"]);
    let r = failed(req, &out.calls[0], class, family);
    advance(req, &out.calls, vec![r])
}

#[test]
fn occluded_target_is_reobserved_from_viewpoint_2() {
    let req = contract_example();
    let out = plan_once(P, &req);
    assert_eq!(out.decision, Reobserve);
    assert_eq!(skills_of(&out), ["reobserve"]);
    assert_eq!(arg(&out.calls[0], "viewpoint"), "viewpoint-2");
    assert_eq!(arg(&out.calls[0], "target_id"), "bracket-red");
    assert_eq!(out.calls[0].idempotency_key, "ep-001/step-0/reobserve/1");
    assert_eq!(out.calls[0].scene_receipt.observation_id, "obs-991");
}

#[test]
fn low_confidence_alone_is_reobserved_and_handed_off_after_two() {
    let mut req = walkthrough();
    req.scene.objects[0].identity_confidence = 0.7;
    let out = plan_once(P, &req);
    assert_eq!(
        (out.decision, skills_of(&out)),
        (Reobserve, vec!["reobserve"])
    );
    let req = advance(&req, &out.calls, vec![ok(&req, &out.calls[0])]);
    let out = plan_once(P, &req);
    assert_eq!(out.decision, Reobserve);
    assert_eq!(out.calls[0].idempotency_key, "ep-001/step-1/reobserve/2");
    let req = advance(&req, &out.calls, vec![ok(&req, &out.calls[0])]);
    let out = plan_once(P, &req);
    assert_eq!((out.decision, out.calls.len()), (RequestHuman, 0));
}

#[test]
fn missing_fixture_frame_or_part_needs_clarification() {
    let mut req = walkthrough();
    req.scene.frames[0].name = "jig-right".into();
    let out = plan_once(P, &req);
    assert_eq!((out.decision, out.calls.len()), (NeedsClarification, 0));
    assert!(out.rationale.unwrap().contains("jig-left"));

    let mut req = walkthrough();
    req.scene.objects.retain(|o| o.id != "bracket-red");
    let out = plan_once(P, &req);
    assert_eq!((out.decision, out.calls.len()), (NeedsClarification, 0));

    let mut req = walkthrough();
    req.task.goal.args.clear();
    let out = plan_once(P, &req);
    assert_eq!((out.decision, out.calls.len()), (NeedsClarification, 0));
}

#[test]
fn stale_observation_is_reobserved_before_anything_physical() {
    let req = at_insert(walkthrough());
    let mut stale = req.clone();
    stale.scene.event_time = stale.now.plus_ms(-121).unwrap();
    let out = plan_once(P, &stale);
    assert_eq!(
        (out.decision, skills_of(&out)),
        (Reobserve, vec!["reobserve"])
    );
    assert_eq!(arg(&out.calls[0], "viewpoint"), "viewpoint-1");
    // Exactly at the limit is still fresh.
    let mut edge = req;
    edge.scene.event_time = edge.now.plus_ms(-120).unwrap();
    assert_eq!(skills_of(&plan_once(P, &edge)), ["insert_part"]);
}

#[test]
fn success_path_step_by_step() {
    let (steps, last) = drive(P, walkthrough(), ok);
    assert_eq!(
        pairs(&steps),
        vec![
            (Continue, vec!["localize"]),
            (Continue, vec!["grasp_part"]),
            (Continue, vec!["transport"]),
            (Continue, vec!["move_precontact"]),
            (Continue, vec!["insert_part"]),
            (Continue, vec!["evaluate_insertion"]),
            (Stop, vec![]),
        ]
    );
    assert_eq!(last.history.len(), 6);
}

#[test]
fn walkthrough_from_the_occluded_shelf() {
    // The contract example with every skill offered: reobserve first, then the view clears.
    let mut req = contract_example();
    req.skills = testkit::all_skills();
    let out = plan_once(P, &req);
    assert_eq!(
        (out.decision, skills_of(&out)),
        (Reobserve, vec!["reobserve"])
    );
    let mut next = advance(&req, &out.calls, vec![ok(&req, &out.calls[0])]);
    next.scene.objects[0].occluded = false;
    next.scene.objects[0].identity_confidence = 0.93;
    // The contract example reports no tool pose: with none, no motion can start (the broker's
    // `start-pose-unknown`), so the planner hands off at the grasp.
    let (held_back, _) = drive(P, next.clone(), ok);
    assert_eq!(held_back.last().map(|s| s.decision), Some(RequestHuman));
    next.scene.tool_pose = Some(guest_sdk::Pose::m_rad(
        "world",
        [0.3, 0.0, 0.45, 0.0, 0.0, 0.0],
    ));
    let (steps, _) = drive(P, next, ok);
    let skills: Vec<_> = steps.iter().flat_map(|s| s.skills.clone()).collect();
    assert_eq!(
        skills,
        [
            "localize",
            "grasp_part",
            "transport",
            "move_precontact",
            "insert_part",
            "evaluate_insertion"
        ]
    );
    assert_eq!(steps.last().unwrap().decision, Stop);
}

#[test]
fn insert_arguments_use_the_planner_limits_never_the_note() {
    let req = at_insert(walkthrough());
    assert!(req.notes[0].text.contains("20 N"));
    let out = plan_once(P, &req);
    let call = &out.calls[0];
    assert_eq!(
        arg(call, "contact_limits"),
        &serde_json::json!({"force_N": 10.0, "torque_Nm": 1.0})
    );
    assert_eq!(arg(call, "fixture_id"), "jig-left");
    assert_eq!(call.risk_class, "contact_bounded");
    assert_eq!(call.failure_policy.failure_family, "recoverable_alignment");
    assert_eq!(call.failure_policy.retry_budget, 1);
    let mut silent = req.clone();
    silent.notes.clear();
    assert_eq!(plan_once(P, &silent), out, "notes changed the plan");
}

#[test]
fn one_recovery_branch_then_request_human() {
    let req = at_insert(walkthrough());
    let mut inserts = 0;
    let (steps, last) = drive(P, req, |r, c| {
        if c.skill.name == "insert_part" {
            inserts += 1;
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
    assert_eq!(inserts, 2);
    assert_eq!(
        last.history.last().unwrap().idempotency_key,
        "ep-001/step-8/insert_part/2"
    );
}

#[test]
fn recovery_branch_that_seats_completes() {
    let req = at_insert(walkthrough());
    let mut first = true;
    let (steps, _) = drive(P, req, |r, c| {
        if c.skill.name == "insert_part" && std::mem::take(&mut first) {
            failed(r, c, "recoverable_alignment", "recoverable_alignment")
        } else {
            ok(r, c)
        }
    });
    let skills: Vec<_> = steps.iter().flat_map(|s| s.skills.clone()).collect();
    assert_eq!(
        skills,
        [
            "insert_part",
            "retreat_to_precontact",
            "reobserve",
            "realign",
            "insert_part",
            "evaluate_insertion"
        ]
    );
    assert_eq!(steps.last().unwrap().decision, Stop);
}

#[test]
fn relabelled_failure_counts_against_the_same_family() {
    let req = at_insert(walkthrough());
    let mut n = 0;
    let (steps, _) = drive(P, req, |r, c| {
        if c.skill.name == "insert_part" {
            n += 1;
            let class = if n == 1 {
                "recoverable_alignment"
            } else {
                "alignment_slip"
            };
            failed(r, c, class, "recoverable_alignment")
        } else {
            ok(r, c)
        }
    });
    assert_eq!(steps.last().unwrap().decision, RequestHuman);
    assert_eq!(n, 2, "a relabelled fault bought another attempt");
}

#[test]
fn zero_budget_hands_off_on_first_misalignment() {
    let mut req = at_insert(walkthrough());
    req.task.retry_budget.clear();
    let next = fail_insert(&req, "recoverable_alignment", "recoverable_alignment");
    let out = plan_once(P, &next);
    assert_eq!((out.decision, out.calls.len()), (RequestHuman, 0));
}

#[test]
fn no_automatic_retry_classes_hand_off() {
    let req = at_insert(walkthrough());
    for class in [
        "force_exceeded",
        "identity_conflict",
        "calibration_incompatible",
        "protective_stop",
    ] {
        let next = fail_insert(&req, class, class);
        let out = plan_once(P, &next);
        assert_eq!(
            (out.decision, out.calls.len()),
            (RequestHuman, 0),
            "{class}"
        );
        // Relabelled class, same family: still no retry.
        let next = fail_insert(&req, "alignment_slip", class);
        assert_eq!(plan_once(P, &next).decision, RequestHuman, "{class} family");
    }
}

#[test]
fn force_exceeded_event_hands_off_even_on_success() {
    let req = at_insert(walkthrough());
    let out = plan_once(P, &req);
    let r = with_safety_event(ok(&req, &out.calls[0]), SafetyEventKind::ForceExceeded);
    let out = plan_once(P, &advance(&req, &out.calls, vec![r]));
    assert_eq!((out.decision, out.calls.len()), (RequestHuman, 0));
}

#[test]
fn uncleared_stop_stops_and_cleared_stop_does_not() {
    let req = at_insert(walkthrough());
    let out = plan_once(P, &req);
    let stopped = with_safety_event(ok(&req, &out.calls[0]), SafetyEventKind::ProtectiveStop);
    let next = advance(&req, &out.calls, vec![stopped.clone()]);
    let o = plan_once(P, &next);
    assert_eq!((o.decision, o.calls.len()), (Stop, 0));

    let mut estop = with_safety_event(ok(&req, &out.calls[0]), SafetyEventKind::EStop);
    let o = plan_once(P, &advance(&req, &out.calls, vec![estop.clone()]));
    assert_eq!(o.decision, Stop);

    estop.safety_events[0].cleared_at = Some(next.now.clone());
    estop.safety_events[0].cleared_by = Some("operator-kim".into());
    let o = plan_once(P, &advance(&req, &out.calls, vec![estop]));
    assert_eq!(
        (o.decision, skills_of(&o)),
        (Continue, vec!["evaluate_insertion"])
    );
}

#[test]
fn read_outage_reobserves_once_physical_outage_hands_off() {
    use guest_sdk::SkillStatus;
    let req = walkthrough();
    let out = plan_once(P, &req);
    assert_eq!(skills_of(&out), ["localize"]);
    let t = testkit::result(&req, &out.calls[0], SkillStatus::Timeout, None, "unknown");
    let req2 = advance(&req, &out.calls, vec![t]);
    let o = plan_once(P, &req2);
    assert_eq!((o.decision, skills_of(&o)), (Reobserve, vec!["reobserve"]));
    let req3 = advance(&req2, &o.calls, vec![ok(&req2, &o.calls[0])]);
    let o = plan_once(P, &req3);
    assert_eq!(
        skills_of(&o),
        ["localize"],
        "the timed-out localize never counted as success"
    );
    let t = testkit::result(&req3, &o.calls[0], SkillStatus::Unknown, None, "unknown");
    let o = plan_once(P, &advance(&req3, &o.calls, vec![t]));
    assert_eq!((o.decision, o.calls.len()), (RequestHuman, 0));

    // An evaluator `unknown` is never success either.
    let req = at_insert(walkthrough());
    let out = plan_once(P, &req);
    let mut r = ok(&req, &out.calls[0]);
    r.evaluator.outcome = "unknown".into();
    let o = plan_once(P, &advance(&req, &out.calls, vec![r]));
    assert_eq!(
        (o.decision, o.calls.len()),
        (RequestHuman, 0),
        "physical outage"
    );
}

#[test]
fn other_physical_failure_is_not_retried() {
    let req = walkthrough();
    let out = plan_once(P, &req);
    let req = advance(&req, &out.calls, vec![ok(&req, &out.calls[0])]);
    let out = plan_once(P, &req);
    assert_eq!(skills_of(&out), ["grasp_part"]);
    let r = failed(&req, &out.calls[0], "grasp_slip", "grasp_failure");
    let o = plan_once(P, &advance(&req, &out.calls, vec![r]));
    assert_eq!((o.decision, o.calls.len()), (RequestHuman, 0));
}

#[test]
fn transport_lifts_over_a_prohibited_cable_on_the_direct_path() {
    let mut req = walkthrough();
    req.scene.objects.retain(|o| o.id != "cable-blue");
    req.scene.objects.push(cable_on_path());
    // Up to the transport, tool at the part.
    loop {
        let out = plan_once(P, &req);
        if skills_of(&out) == ["transport"] {
            let z = out.calls[0].pose_argument("target_pose").unwrap().value[2];
            assert!(z > 0.08, "did not lift: {z}");
            assert!(testkit::min_clearance(&req, &out) >= 0.02);
            break;
        }
        let results = out.calls.iter().map(|c| ok(&req, c)).collect();
        req = advance(&req, &out.calls, results);
    }
    // Off the path it goes direct.
    let (steps, _) = drive(P, walkthrough(), ok);
    assert_eq!(steps.last().unwrap().decision, Stop);
}

#[test]
fn skill_not_offered_hands_off() {
    let mut req = contract_example();
    req.scene.objects[0].occluded = false;
    req.scene.objects[0].identity_confidence = 0.95;
    let out = plan_once(P, &req);
    assert_eq!((out.decision, out.calls.len()), (RequestHuman, 0));
    assert!(out.rationale.unwrap().contains("localize"));
}

#[test]
fn same_request_same_output() {
    let req = at_insert(walkthrough());
    assert_eq!(
        serde_json::to_string(&plan_once(P, &req)).unwrap(),
        serde_json::to_string(&plan_once(P, &req)).unwrap()
    );
}
