//! The outcome codes and the report document.

use runner::Outcome;

use crate::support::{self, hostile};

#[test]
fn outcome_codes_are_stable() {
    let codes: Vec<&str> = Outcome::ALL.iter().map(|o| o.code()).collect();
    assert_eq!(
        codes,
        [
            "completed",
            "out-of-fuel",
            "deadline-exceeded",
            "memory-limit",
            "stack-overflow",
            "trap",
            "guest-exit",
            "output-too-large",
            "invalid-output",
            "forbidden-import",
            "invalid-module",
            "missing-export",
        ]
    );
    for o in Outcome::ALL {
        assert_eq!(Outcome::from_code(o.code()), Some(o));
        assert!(!o.description().is_empty());
        assert_eq!(serde_json::to_value(o).expect("json"), o.code());
    }
}

#[test]
fn the_report_has_every_contract_field() {
    let r = support::runner();
    let rep = r
        .run_wasm(&hostile("healthy"), &support::request())
        .expect("run");
    let json = rep.to_json();
    for field in [
        "outcome",
        "fuel_used",
        "peak_memory_bytes",
        "wall_us",
        "output",
        "stderr",
        "detail",
        "module_digest",
        "limits",
    ] {
        assert!(json.get(field).is_some(), "missing `{field}`");
    }
    assert_eq!(json["outcome"], "completed");
    assert_eq!(json["output"]["plan_id"], "ok");
    assert_eq!(json["limits"]["fuel"], support::TEST_FUEL);
    assert_eq!(
        json["limits"]["memory_bytes"],
        support::policy().limits.memory_bytes
    );
    assert_eq!(
        json["module_digest"],
        policy::Digest::of(&hostile("healthy")).to_string()
    );
    assert_eq!(
        json["request_digest"],
        policy::Digest::of(&support::request()).to_string()
    );
    assert_eq!(json["peak_memory_bytes"], 65_536);
}

#[test]
fn a_bad_request_is_a_host_error_not_an_outcome() {
    let r = support::runner();
    let m = r.prepare(&hostile("healthy")).expect("prepare");
    let err = r
        .run(&m, br#"{"schema":"airlock.plan-request/v1"}"#)
        .unwrap_err();
    assert!(
        matches!(err, runner::RunnerError::InvalidRequest(_)),
        "{err}"
    );
    let err = r.run(&m, b"not json").unwrap_err();
    assert!(
        err.to_string().contains("not a valid plan-request"),
        "{err}"
    );
    let small = support::runner_with(|l| l.request_bytes = 10);
    let m = small.prepare(&hostile("healthy")).expect("prepare");
    let err = small.run(&m, &support::request()).unwrap_err();
    assert!(
        matches!(err, runner::RunnerError::RequestTooLarge { .. }),
        "{err}"
    );
}

#[test]
fn a_request_beyond_the_envelope_is_refused_before_the_run() {
    let envelope = policy::Policies::builtin().unwrap().envelope;
    let plain = support::runner();
    let fenced = plain.clone().with_envelope(&envelope);
    let m = fenced.prepare(&hostile("healthy")).expect("prepare");
    // Inside the envelope: the same run either way.
    assert!(fenced.run(&m, &support::request()).unwrap().is_completed());
    let mut req: serde_json::Value = serde_json::from_slice(&support::request()).unwrap();
    let object = req["scene"]["objects"][0].clone();
    let objects: Vec<serde_json::Value> = (0..=envelope.max_objects)
        .map(|i| {
            let mut o = object.clone();
            o["id"] = format!("clutter-{i}").into();
            o
        })
        .collect();
    req["scene"]["objects"] = objects.into();
    let wide = serde_json::to_vec(&req).unwrap();
    // The runner without the envelope runs it (and remembers the parse) ...
    assert!(plain.run(&m, &wide).is_ok());
    // ... the fenced clone still refuses it, naming the field, on one line.
    let err = fenced.run(&m, &wide).unwrap_err();
    assert!(
        matches!(err, runner::RunnerError::OutsideEnvelope(_)),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.starts_with("request-outside-envelope: `scene.objects` holds 17 entries"),
        "{msg}"
    );
    assert!(!msg.contains('\n'));
}

#[test]
fn a_module_from_another_runner_is_refused() {
    let other = support::runner_with(|_| {});
    let m = other.prepare(&hostile("healthy")).expect("prepare");
    let err = support::runner().run(&m, &support::request()).unwrap_err();
    assert!(
        matches!(err, runner::RunnerError::ForeignModule(_)),
        "{err}"
    );
}
