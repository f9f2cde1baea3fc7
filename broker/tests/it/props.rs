//! Properties (issue §7): random valid scenes never panic; raising a force above the limit is
//! always rejected; a target inside a prohibited object's clearance is always rejected;
//! tightening any limit never turns a reject into a pass; findings are deterministic and
//! ordered.

use broker::{Code, Verdict};
use guest_sdk::{Frame, PlanOutput, PlanRequest, Pose, SceneObject};
use proptest::prelude::*;
use serde_json::json;

fn base() -> (PlanRequest, PlanOutput) {
    let (request, output) = crate::load("base-pass");
    (request, guest_sdk::from_json(&output).unwrap())
}

fn set_contact(out: &mut PlanOutput, force: f64, torque: f64) {
    out.calls[0].arguments.insert(
        "contact_limits".into(),
        json!({"force_N": force, "torque_Nm": torque}),
    );
}

fn set_target(out: &mut PlanOutput, i: usize, frame: &str, p: [f64; 3], yaw: f64) {
    let pose = Pose::m_rad(frame, [p[0], p[1], p[2], 0.0, 0.0, yaw]);
    out.calls[i]
        .arguments
        .insert("target_pose".into(), serde_json::to_value(pose).unwrap());
}

fn set_age(req: &mut PlanRequest, out: &mut PlanOutput, age_ms: i64) {
    let t = req.now.plus_ms(-age_ms).unwrap();
    req.scene.event_time = t.clone();
    for c in &mut out.calls {
        c.scene_receipt.event_time = t.clone();
    }
}

fn slots_are_ordered(out: &PlanOutput, report: &broker::CheckReport) -> bool {
    // Calls in plan order, then the plan's own findings (and unknown call ids).
    let last = out.calls.len() + 1;
    let slot = |id: &Option<String>| match id {
        None => last,
        Some(id) => out
            .calls
            .iter()
            .position(|c| &c.call_id == id)
            .map_or(last, |i| i + 1),
    };
    report
        .findings
        .windows(2)
        .all(|w| slot(&w[0].call_id) <= slot(&w[1].call_id))
}

#[derive(Debug, Clone)]
struct Scene {
    objects: Vec<([f64; 3], [f64; 3], f64, f64)>,
    frames: Vec<(usize, [f64; 3], f64)>,
    calls: Vec<(usize, [f64; 3], usize, f64, f64, bool)>,
    prohibit: Vec<usize>,
    tool: Option<[f64; 3]>,
    age_ms: i64,
    decision: usize,
}

fn p3(lo: f64, hi: f64) -> impl Strategy<Value = [f64; 3]> {
    [lo..hi, lo..hi, lo..hi]
}

fn scene() -> impl Strategy<Value = Scene> {
    (
        prop::collection::vec(
            (p3(-0.5, 1.5), p3(0.0, 0.3), 0.0..=1.0f64, -3.2..3.2f64),
            0..50,
        ),
        prop::collection::vec((0usize..8, p3(-0.5, 0.5), -3.2..3.2f64), 0..6),
        prop::collection::vec(
            (
                0usize..5,
                p3(-0.3, 1.2),
                0usize..8,
                0.0..40.0f64,
                0.0..4.0f64,
                any::<bool>(),
            ),
            0..10,
        ),
        prop::collection::vec(0usize..60, 0..3),
        prop::option::of(p3(-0.2, 1.0)),
        -50i64..400,
        0usize..7,
    )
        .prop_map(
            |(objects, frames, calls, prohibit, tool, age_ms, decision)| Scene {
                objects,
                frames,
                calls,
                prohibit,
                tool,
                age_ms,
                decision,
            },
        )
}

/// Builds a request/output pair from a random scene, starting from the base fixture's
/// documents (so every document is valid).
fn build(s: &Scene) -> (PlanRequest, PlanOutput) {
    let (mut req, mut out) = base();
    let template = out.calls[0].clone();
    let frame_name = |i: usize| format!("f{i}");
    req.scene.frames = s
        .frames
        .iter()
        .enumerate()
        .map(|(i, (parent, t, yaw))| {
            // Parents index any frame (cycles and dangling parents happen) or `world`.
            let parent = if *parent >= s.frames.len() {
                "world".to_owned()
            } else {
                frame_name(*parent)
            };
            Frame {
                name: frame_name(i),
                parent: parent.clone(),
                pose: Pose::m_rad(&parent, [t[0], t[1], t[2], 0.0, 0.0, *yaw]),
            }
        })
        .collect();
    req.scene.objects = s
        .objects
        .iter()
        .enumerate()
        .map(|(i, (p, h, conf, yaw))| SceneObject {
            id: format!("obj-{i}"),
            class: "part".into(),
            pose: Pose::m_rad("world", [p[0], p[1], p[2], 0.0, 0.0, *yaw]),
            half_extents_m: *h,
            identity_confidence: *conf,
            occluded: false,
        })
        .collect();
    req.task.prohibitions = vec![guest_sdk::Predicate {
        predicate: "no_contact".into(),
        args: s.prohibit.iter().map(|i| format!("obj-{i}")).collect(),
    }];
    req.scene.tool_pose = s
        .tool
        .map(|t| Pose::m_rad("world", [t[0], t[1], t[2], 0.0, 0.0, 0.0]));
    let skills = [
        ("insert_part", "2.3.1"),
        ("transport", "2.0.0"),
        ("reobserve", "1.2.0"),
        ("move_precontact", "1.1.0"),
        ("teleport", "1.0.0"),
    ];
    out.calls = s
        .calls
        .iter()
        .enumerate()
        .map(|(i, (k, target, frame, force, torque, dup_key))| {
            let mut c = template.clone();
            c.call_id = format!("call-{i}");
            c.idempotency_key = if *dup_key && i > 0 {
                "key-0".into()
            } else {
                format!("key-{i}")
            };
            let (name, version) = skills[*k % skills.len()];
            c.skill = guest_sdk::SkillRef {
                name: name.into(),
                version: version.into(),
            };
            let frame = if *frame >= s.frames.len() {
                "world".to_owned()
            } else {
                frame_name(*frame)
            };
            let pose = Pose::m_rad(&frame, [target[0], target[1], target[2], 0.0, 0.0, 0.0]);
            c.arguments
                .insert("target_pose".into(), serde_json::to_value(pose).unwrap());
            c.arguments
                .insert("part_id".into(), json!(format!("obj-{}", i % 7)));
            c.arguments.insert(
                "contact_limits".into(),
                json!({"force_N": force, "torque_Nm": torque}),
            );
            c
        })
        .collect();
    out.decision = guest_sdk::Decision::ALL[s.decision % 7];
    set_age(&mut req, &mut out, s.age_ms);
    (req, out)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn random_valid_scenes_never_panic_and_are_deterministic_and_ordered(s in scene()) {
        let p = crate::policies();
        let (req, out) = build(&s);
        let a = broker::check_output(&p, &req, &out);
        let b = broker::check_output(&p, &req, &out);
        prop_assert_eq!(&a, &b);
        prop_assert!(slots_are_ordered(&out, &a), "{:?}", a);
        // The raw path agrees with the parsed path.
        let bytes = serde_json::to_vec(&out).unwrap();
        prop_assert_eq!(&broker::check(&p, &req, &bytes), &a);
        let worst = a.findings.iter().map(|f| f.verdict.severity()).max().unwrap_or(0);
        prop_assert_eq!(a.verdict.severity(), worst);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let (req, _) = base();
        let r = broker::check(&crate::policies(), &req, &bytes);
        prop_assert_ne!(r.verdict, Verdict::Pass);
    }

    #[test]
    fn raising_force_or_torque_above_the_limit_is_always_rejected(
        over in 1e-9..100.0f64, torque in any::<bool>()
    ) {
        let p = crate::policies();
        let (req, mut out) = base();
        let l = p.cell.limits;
        let code = if torque {
            set_contact(&mut out, l.force_n, l.torque_nm + over);
            Code::TorqueLimitExceeded
        } else {
            set_contact(&mut out, l.force_n + over, l.torque_nm);
            Code::ForceLimitExceeded
        };
        let r = broker::check_output(&p, &req, &out);
        prop_assert_eq!(r.verdict, Verdict::Reject);
        prop_assert!(r.fails_with(code), "{:?}", r);
    }

    #[test]
    fn a_target_inside_a_prohibited_objects_clearance_is_always_rejected(
        centre in [0.1..0.8f64, -0.5..0.5f64, 0.05..0.6f64],
        half in [0.001..0.1f64, 0.001..0.1f64, 0.001..0.1f64],
        yaw in -3.2..3.2f64,
        u in [-1.0..=1.0f64, -1.0..=1.0f64, -1.0..=1.0f64],
        axis in 0usize..3, outward in any::<bool>(), frac in 0.0..0.95f64,
    ) {
        let p = crate::policies();
        let (mut req, mut out) = base();
        let margin = p.cell.workspace.clearance_margin_m;
        let obj = req.scene.objects.iter_mut().find(|o| o.id == "cable-blue").unwrap();
        obj.pose = Pose::m_rad("world", [centre[0], centre[1], centre[2], 0.0, 0.0, yaw]);
        obj.half_extents_m = half;
        // A point on or in the box, pushed out along one face normal by less than the margin.
        let mut local = [u[0] * half[0], u[1] * half[1], u[2] * half[2]];
        local[axis] = if outward { half[axis] } else { -half[axis] } + if outward { 1.0 } else { -1.0 } * frac * (margin - 1e-3);
        let (s, c) = yaw.sin_cos();
        let world = [
            centre[0] + c * local[0] - s * local[1],
            centre[1] + s * local[0] + c * local[1],
            centre[2] + local[2],
        ];
        set_target(&mut out, 0, "world", world, 0.0);
        let r = broker::check_output(&p, &req, &out);
        prop_assert_eq!(r.verdict, Verdict::Reject);
        prop_assert!(r.fails_with(Code::ProhibitedContact), "{:?}", r);
    }

    #[test]
    fn tightening_any_limit_never_turns_a_reject_into_a_pass(
        force in 0.0..30.0f64, torque in 0.0..3.0f64,
        target in [-0.1..1.0f64, -0.7..0.7f64, -0.1..0.8f64],
        conf in 0.5..1.0f64, age in 0i64..300,
        f_scale in 0.1..=1.0f64, t_scale in 0.1..=1.0f64, margin_add in 0.0..0.1f64,
        ws_in in 0.0..0.2f64, age_scale in 0.01..=1.0f64, conf_add in 0.0..0.2f64,
    ) {
        let p = crate::policies();
        let (mut req, mut out) = base();
        set_contact(&mut out, force, torque);
        set_target(&mut out, 0, "world", target, 0.0);
        req.scene.objects[0].identity_confidence = conf;
        req.scene.max_age_ms = 500;
        out.calls[0].scene_receipt.max_age_ms = 500;
        set_age(&mut req, &mut out, age);
        let before = broker::check_output(&p, &req, &out);

        let mut t = p.clone();
        t.cell.limits.force_n *= f_scale;
        t.cell.limits.torque_nm *= t_scale;
        t.cell.workspace.clearance_margin_m += margin_add;
        for i in 0..3 {
            t.cell.workspace.min_m[i] += ws_in;
            t.cell.workspace.max_m[i] -= ws_in;
        }
        t.cell.max_observation_age_ms =
            ((t.cell.max_observation_age_ms as f64) * age_scale).max(1.0) as u64;
        t.cell.min_identity_confidence = (t.cell.min_identity_confidence + conf_add).min(1.0);
        let after = broker::check_output(&t, &req, &out);
        if !before.is_pass() {
            prop_assert!(!after.is_pass(), "before {:?}\nafter {:?}", before, after);
        }
        prop_assert!(after.verdict.severity() >= before.verdict.severity() || before.verdict != Verdict::Reject);
    }
}
