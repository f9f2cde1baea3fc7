//! Times the broker on a 10-call plan in a 50-object scene with a held part (the tool body and
//! the part's box swept along every motion, every precondition evaluated over the history):
//! median and p99 per check, for the parsed path (`check_output`) and the raw-bytes path
//! (`check`, strict parse included). The plan is longer than the cell allows and batches
//! contact steps, so it is refused; every check still runs on every call (asserted: no
//! idempotency short-circuit).
//! Prints a table and writes `target/bench/broker.json`.
//!
//! `cargo bench -p broker --bench check`

use std::time::Instant;

use guest_sdk::{PlanOutput, PlanRequest, Pose, Predicate, SceneObject};
use policy::{ArgType, Policies};
use serde_json::{Value, json};

const SAMPLES: usize = 20_000;
const WARMUP: usize = 2_000;

/// `BROKER_BENCH_SAMPLES` (default 20,000; e.g. a few hundred under callgrind).
fn samples() -> usize {
    std::env::var("BROKER_BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(SAMPLES)
}

fn scene(policies: &Policies) -> (PlanRequest, PlanOutput) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/base-pass");
    let req = std::fs::read(format!("{dir}/request.json")).expect("base request");
    let out = std::fs::read(format!("{dir}/output.json")).expect("base output");
    let mut req: PlanRequest = guest_sdk::from_json(&req).expect("valid request");
    let mut out: PlanOutput = guest_sdk::from_json(&out).expect("valid output");
    // 50 objects: the base's two plus 48 clutter objects, four of them under `no_contact`.
    for i in 0..48 {
        let (x, y) = (
            0.05 + 0.02 * f64::from(i % 8),
            0.35 + 0.03 * f64::from(i / 8),
        );
        req.scene.objects.push(SceneObject {
            id: format!("clutter-{i}"),
            class: "clutter".into(),
            pose: Pose::m_rad("world", [x, y, 0.03, 0.0, 0.0, 0.3]),
            half_extents_m: [0.005, 0.005, 0.01],
            identity_confidence: 0.9,
            occluded: false,
        });
    }
    assert_eq!(req.scene.objects.len(), 50);
    req.scene.held_object = Some("bracket-red".into());
    req.task.prohibitions.push(Predicate {
        predicate: "no_contact".into(),
        args: (0..4).map(|i| format!("clutter-{}", i * 10)).collect(),
    });
    // 10 calls over the registry's skills, arguments built from each skill's declaration.
    let order = [
        "localize",
        "grasp_part",
        "transport",
        "move_precontact",
        "insert_part",
        "evaluate_insertion",
        "retreat_to_precontact",
        "reobserve",
        "realign",
        "insert_part",
    ];
    let template = out.calls[0].clone();
    out.calls = order
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let spec = policies
                .registry
                .versions(name)
                .next()
                .expect("registered skill");
            let mut c = template.clone();
            c.call_id = format!("call-{i}");
            c.idempotency_key = format!("ep-bench/{name}/{i}");
            c.skill = guest_sdk::SkillRef {
                name: spec.name.clone(),
                version: spec.version.clone(),
            };
            c.risk_class = spec.risk_class.clone();
            c.preconditions = spec.preconditions.clone();
            c.arguments = spec
                .arguments
                .iter()
                .map(|(k, a)| {
                    let v: Value = match a.ty {
                        ArgType::ObjectId => json!("bracket-red"),
                        ArgType::FrameId => json!("jig-left"),
                        ArgType::Pose => json!({"frame": "jig-left", "unit": "m-rad",
                            "value": [0.0, 0.0, 0.02 + 0.01 * i as f64, 0.0, 0.0, 0.0]}),
                        ArgType::Number => {
                            json!((a.min.unwrap_or(0.0) + a.max.unwrap_or(0.0)) / 2.0)
                        }
                        ArgType::String => json!(
                            a.values
                                .as_ref()
                                .and_then(|v| v.first())
                                .cloned()
                                .unwrap_or_default()
                        ),
                        ArgType::ContactLimits => json!({"force_N": 10.0, "torque_Nm": 1.0}),
                    };
                    (k.clone(), v)
                })
                .collect();
            c
        })
        .collect();
    (req, out)
}

fn stats(mut ns: Vec<u64>) -> (f64, f64, f64) {
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() as f64 - 1.0) * q).round() as usize] as f64 / 1000.0;
    (at(0.5), at(0.99), ns[0] as f64 / 1000.0)
}

fn time<F: FnMut() -> bool>(mut f: F) -> Vec<u64> {
    let n = samples();
    for _ in 0..WARMUP.min(n) {
        std::hint::black_box(f());
    }
    (0..n)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_nanos() as u64
        })
        .collect()
}

fn main() {
    let policies = Policies::builtin().expect("built-in policies");
    let (req, out) = scene(&policies);
    let bytes = serde_json::to_vec(&out).expect("encode");
    let report = broker::check(&policies, &req, &bytes);
    assert!(
        !report.codes().iter().any(|c| matches!(
            c,
            broker::Code::DuplicateIdempotencyKey
                | broker::Code::AlreadyExecuted
                | broker::Code::IdempotencyConflict
        )),
        "every call must run every check: {report:?}"
    );

    let parsed = stats(time(|| {
        broker::check_output(&policies, &req, &out).is_pass()
    }));
    let raw = stats(time(|| broker::check(&policies, &req, &bytes).is_pass()));

    println!(
        "broker: 10-call plan, 50-object scene, {} samples",
        samples()
    );
    println!(
        "{:<34} {:>10} {:>10} {:>10}",
        "path", "median µs", "p99 µs", "min µs"
    );
    for (name, (med, p99, min)) in [
        ("check_output (parsed plan)", parsed),
        ("check (raw bytes, strict parse)", raw),
    ] {
        println!("{name:<34} {med:>10.2} {p99:>10.2} {min:>10.2}");
    }
    let doc = json!({
        "bench": "broker/check",
        "calls": out.calls.len(),
        "objects": req.scene.objects.len(),
        "samples": samples(),
        "check_output_us": {"median": parsed.0, "p99": parsed.1, "min": parsed.2},
        "check_raw_us": {"median": raw.0, "p99": raw.1, "min": raw.2},
        "target_median_us": 50.0,
    });
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench");
    std::fs::create_dir_all(&dir).expect("create target/bench");
    let path = dir.join("broker.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&doc).expect("encode") + "\n",
    )
    .expect("write broker.json");
    println!("wrote target/bench/broker.json");
}
