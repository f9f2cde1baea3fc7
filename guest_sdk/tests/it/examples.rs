//! Every example of CONTRACT.md §4 parses, validates against its schema and round-trips.

use serde_json::Value;

use crate::common::{
    DOCS, example_text, example_value, parse, plan_output_with_call, round_trip_doc, schema_errors,
};

#[test]
fn every_example_parses() {
    for name in DOCS {
        if let Err(e) = parse(name, example_text(name).as_bytes()) {
            panic!("{name} example refused: {e} ({:?})", e.kind());
        }
    }
}

#[test]
fn every_example_validates_against_its_schema() {
    for name in DOCS {
        let errors = schema_errors(name, &example_value(name));
        assert!(
            errors.is_empty(),
            "{name} example fails its schema: {errors:#?}"
        );
    }
}

#[test]
fn every_example_round_trips() {
    for name in DOCS {
        let written = round_trip_doc(name, &example_text(name));
        // What we write is itself a valid document.
        let value: Value = serde_json::from_str(&written).expect("written text is JSON");
        let errors = schema_errors(name, &value);
        assert!(
            errors.is_empty(),
            "{name} as written fails its schema: {errors:#?}"
        );
    }
}

/// The skill-call example as a call inside a plan-output, the way a planner sends it.
#[test]
fn plan_output_with_a_call_parses_validates_and_round_trips() {
    let doc = plan_output_with_call();
    let text = doc.to_string();
    parse("plan-output", text.as_bytes()).unwrap_or_else(|e| panic!("{e}"));
    let errors = schema_errors("plan-output", &doc);
    assert!(errors.is_empty(), "{errors:#?}");
    round_trip_doc("plan-output", &text);
}

/// The skill-result example as the history of a plan-request, the way the cell sends it.
#[test]
fn plan_request_with_history_parses_validates_and_round_trips() {
    let mut doc = example_value("plan-request");
    doc["history"] = Value::Array(vec![example_value("skill-result")]);
    let text = doc.to_string();
    parse("plan-request", text.as_bytes()).unwrap_or_else(|e| panic!("{e}"));
    let errors = schema_errors("plan-request", &doc);
    assert!(errors.is_empty(), "{errors:#?}");
    round_trip_doc("plan-request", &text);
}

/// The examples on disk are the ones the contract shows: spot-check a value from each.
#[test]
fn examples_are_the_contract_examples() {
    assert_eq!(example_value("plan-request")["request_id"], "ep-001/step-0");
    assert_eq!(example_value("plan-output")["plan_id"], "plan-0042");
    assert_eq!(example_value("skill-call")["call_id"], "call-0187");
    // skill-result has no full example in the contract: ours lists every field it names.
    let result = example_value("skill-result");
    for field in [
        "call_id",
        "execution_id",
        "skill",
        "status",
        "failure_class",
        "failure_family_id",
        "started_at",
        "ended_at",
        "observation_ids",
        "evaluator",
        "safety_events",
        "residuals",
        "recovery_allowed",
        "idempotency_key",
    ] {
        assert!(
            result.get(field).is_some(),
            "skill-result example lacks `{field}`"
        );
    }
}
