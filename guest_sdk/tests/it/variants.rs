//! Documents one edit away from a contract example. Each must be refused with the JSON path of
//! the offending field and the kind of problem; where the edit is still JSON, the schema must
//! refuse it too.

use guest_sdk::DocErrorKind::{self, *};
use serde_json::{Value, json};

use crate::common::{example_text, example_value, parse, plan_output_with_call, schema_errors};

/// How a variant is made from its base document.
enum Edit {
    /// Replace text that occurs exactly once in the base (compact JSON for derived bases).
    /// Used for what a JSON value cannot hold: `NaN`, `Infinity`, `1e400`.
    Text(&'static str, &'static str),
    /// Set the value at a JSON pointer (the parent must exist).
    Set(&'static str, Value),
    /// Remove the member at a JSON pointer.
    Remove(&'static str),
}

struct Case {
    doc: &'static str,
    what: &'static str,
    edit: Edit,
    kind: DocErrorKind,
    path: &'static str,
    /// A fragment the one-line reason must contain.
    reason: &'static str,
}

fn case(
    doc: &'static str,
    what: &'static str,
    edit: Edit,
    kind: DocErrorKind,
    path: &'static str,
    reason: &'static str,
) -> Case {
    Case {
        doc,
        what,
        edit,
        kind,
        path,
        reason,
    }
}

use Edit::{Remove, Set, Text};

#[rustfmt::skip]
fn cases() -> Vec<Case> {
    const NO_OFFSET: &str = "2026-07-16T10:22:31.450";
    vec![
        // plan-request
        case("plan-request", "unknown top-level field", Set("/priority", json!(1)), UnknownField, "priority", "unknown field `priority`"),
        case("plan-request", "unknown field in an array element", Set("/scene/objects/0/colour", json!("red")), UnknownField, "scene.objects[0].colour", "unknown field `colour`"),
        case("plan-request", "unknown field in a nested object", Set("/task/goal/negated", json!(true)), UnknownField, "task.goal.negated", "unknown field `negated`"),
        case("plan-request", "unknown field in a note", Set("/notes/0/force_N", json!(20)), UnknownField, "notes[0].force_N", "unknown field `force_N`"),
        case("plan-request", "NaN", Text("\"identity_confidence\": 0.62", "\"identity_confidence\": NaN"), NonFinite, "scene.objects[0].identity_confidence", "not a finite number"),
        case("plan-request", "Infinity in a pose", Text("[0.42, -0.1, 0.31, 0, 0, 1.57]", "[0.42, -0.1, Infinity, 0, 0, 1.57]"), NonFinite, "scene.objects[0].pose.value[2]", "not a finite number"),
        case("plan-request", "-Infinity", Text("[0.03, 0.01, 0.02]", "[0.03, -Infinity, 0.02]"), NonFinite, "scene.objects[0].half_extents_m[1]", "not a finite number"),
        case("plan-request", "huge exponent", Text("\"identity_confidence\": 0.62", "\"identity_confidence\": 1e400"), NonFinite, "scene.objects[0].identity_confidence", "not a finite number"),
        case("plan-request", "huge negative exponent in a pose", Text("[0.5, 0.2, 0.1, 0, 0, 0]", "[0.5, -2.5e999, 0.1, 0, 0, 0]"), NonFinite, "scene.frames[0].pose.value[1]", "not a finite number"),
        case("plan-request", "time without offset", Set("/now", json!(NO_OFFSET)), InvalidValue, "now", "invalid time"),
        case("plan-request", "nested time without offset", Set("/approvals/0/valid_until", json!("2026-07-16T12:00:00")), InvalidValue, "approvals[0].valid_until", "with an offset"),
        case("plan-request", "date without time", Set("/scene/event_time", json!("2026-07-16")), InvalidValue, "scene.event_time", "invalid time"),
        case("plan-request", "wrong schema version", Set("/schema", json!("airlock.plan-request/v2")), WrongSchema, "schema", "airlock.plan-request/v1"),
        case("plan-request", "another document's schema id", Set("/schema", json!("airlock.plan-output/v1")), WrongSchema, "schema", "wrong schema version"),
        case("plan-request", "missing schema id", Remove("/schema"), MissingField, "schema", "missing field `schema`"),
        case("plan-request", "missing top-level field", Remove("/request_id"), MissingField, "request_id", "missing field `request_id`"),
        case("plan-request", "missing nested field", Remove("/scene/calibration"), MissingField, "scene.calibration", "missing field `calibration`"),
        case("plan-request", "missing field in an array element", Remove("/skills/0/version"), MissingField, "skills[0].version", "missing field `version`"),
        case("plan-request", "string for an integer", Set("/scene/max_age_ms", json!("120")), InvalidValue, "scene.max_age_ms", "invalid type"),
        case("plan-request", "float for an integer", Set("/scene/max_age_ms", json!(120.5)), InvalidValue, "scene.max_age_ms", "invalid type"),
        case("plan-request", "negative duration", Set("/scene/max_age_ms", json!(-5)), InvalidValue, "scene.max_age_ms", "invalid value"),
        case("plan-request", "string for a number", Set("/scene/objects/0/identity_confidence", json!("high")), InvalidValue, "scene.objects[0].identity_confidence", "invalid type"),
        case("plan-request", "object for a list", Set("/skills", json!({"name": "reobserve"})), InvalidValue, "skills", "invalid type"),
        case("plan-request", "short pose", Set("/scene/frames/0/pose/value", json!([0.5, 0.2, 0.1, 0, 0])), InvalidValue, "scene.frames[0].pose.value", "invalid length"),
        case("plan-request", "unknown decision", Set("/task/on_terminal_failure", json!("panic")), InvalidValue, "task.on_terminal_failure", "unknown variant `panic`"),
        case("plan-request", "null for a required field", Set("/scene/frame_tree", Value::Null), InvalidValue, "scene.frame_tree", "invalid type"),
        // plan-output
        case("plan-output", "unknown top-level field", Set("/authority", json!("root")), UnknownField, "authority", "unknown field `authority`"),
        case("plan-output", "unknown decision", Set("/decision", json!("proceed")), InvalidValue, "decision", "unknown variant `proceed`"),
        case("plan-output", "time without offset", Set("/expires_at", json!(NO_OFFSET)), InvalidValue, "expires_at", "invalid time"),
        case("plan-output", "wrong schema id", Set("/schema", json!("airlock.plan-request/v1")), WrongSchema, "schema", "airlock.plan-output/v1"),
        case("plan-output", "missing field", Remove("/plan_id"), MissingField, "plan_id", "missing field `plan_id`"),
        case("plan-output", "wrong type", Set("/assumptions", json!("none")), InvalidValue, "assumptions", "invalid type"),
        // plan-output with the skill-call example as its call
        case("plan-output+call", "unknown field in a call", Set("/calls/0/implementation_digest", json!("sha256:00")), UnknownField, "calls[0].implementation_digest", "unknown field `implementation_digest`"),
        case("plan-output+call", "unknown field deep in a call", Set("/calls/0/scene_receipt/approved", json!(true)), UnknownField, "calls[0].scene_receipt.approved", "unknown field `approved`"),
        case("plan-output+call", "NaN in a call argument", Text("\"force_N\":12", "\"force_N\":NaN"), NonFinite, "calls[0].arguments.contact_limits.force_N", "not a finite number"),
        case("plan-output+call", "call deadline without offset", Set("/calls/0/deadline", json!(NO_OFFSET)), InvalidValue, "calls[0].deadline", "invalid time"),
        // skill-call
        case("skill-call", "planner-written digest", Set("/implementation_digest", json!("sha256:00")), UnknownField, "implementation_digest", "unknown field `implementation_digest`"),
        case("skill-call", "planner-written approval", Set("/approval_id", json!("approval-73")), UnknownField, "approval_id", "unknown field `approval_id`"),
        case("skill-call", "unknown field in the skill", Set("/skill/digest", json!("sha256:00")), UnknownField, "skill.digest", "unknown field `digest`"),
        case("skill-call", "Infinity in an argument", Text("\"torque_Nm\": 1.2", "\"torque_Nm\": Infinity"), NonFinite, "arguments.contact_limits.torque_Nm", "not a finite number"),
        case("skill-call", "huge exponent in an argument", Text("\"force_N\": 12", "\"force_N\": 1e400"), NonFinite, "arguments.contact_limits.force_N", "not a finite number"),
        case("skill-call", "time without offset", Set("/scene_receipt/event_time", json!(NO_OFFSET)), InvalidValue, "scene_receipt.event_time", "invalid time"),
        case("skill-call", "missing field", Remove("/idempotency_key"), MissingField, "idempotency_key", "missing field `idempotency_key`"),
        case("skill-call", "missing nested field", Remove("/failure_policy/on_failure"), MissingField, "failure_policy.on_failure", "missing field `on_failure`"),
        case("skill-call", "negative retry budget", Set("/failure_policy/retry_budget", json!(-1)), InvalidValue, "failure_policy.retry_budget", "invalid value"),
        // skill-result
        case("skill-result", "unknown status", Set("/status", json!("success")), InvalidValue, "status", "unknown variant `success`"),
        case("skill-result", "unknown field in the evaluator", Set("/evaluator/score", json!(0.9)), UnknownField, "evaluator.score", "unknown field `score`"),
        case("skill-result", "unknown safety event", Set("/safety_events/0/kind", json!("fire")), InvalidValue, "safety_events[0].kind", "unknown variant `fire`"),
        case("skill-result", "NaN residual", Text("\"peak_force_N\": 9.4", "\"peak_force_N\": NaN"), NonFinite, "residuals.peak_force_N", "not a finite number"),
        case("skill-result", "string residual", Set("/residuals/peak_force_N", json!("9.4 N")), InvalidValue, "residuals.peak_force_N", "invalid type"),
        case("skill-result", "time without offset", Set("/started_at", json!(NO_OFFSET)), InvalidValue, "started_at", "invalid time"),
        case("skill-result", "missing field", Remove("/ended_at"), MissingField, "ended_at", "missing field `ended_at`"),
    ]
}

/// The base text of a case and the document it is parsed as.
fn base(doc: &str) -> (&'static str, String, Value) {
    match doc {
        "plan-output+call" => {
            let v = plan_output_with_call();
            ("plan-output", v.to_string(), v)
        }
        "plan-request" => ("plan-request", example_text(doc), example_value(doc)),
        "plan-output" => ("plan-output", example_text(doc), example_value(doc)),
        "skill-call" => ("skill-call", example_text(doc), example_value(doc)),
        "skill-result" => ("skill-result", example_text(doc), example_value(doc)),
        other => panic!("no base `{other}`"),
    }
}

/// The variant's text, and its JSON value when it is still JSON.
fn apply(doc: &str, edit: &Edit) -> (String, Option<Value>) {
    let (_, text, mut value) = base(doc);
    match edit {
        Text(from, to) => {
            assert_eq!(
                text.matches(from).count(),
                1,
                "`{from}` must occur once in {doc}"
            );
            (text.replacen(from, to, 1), None)
        }
        Set(pointer, new) => {
            let (parent, key) = pointer.rsplit_once('/').expect("pointer has a parent");
            match value.pointer_mut(parent) {
                Some(Value::Object(map)) => {
                    map.insert(key.to_owned(), new.clone());
                }
                Some(Value::Array(items)) => {
                    let i: usize = key.parse().expect("array index");
                    items[i] = new.clone();
                }
                _ => panic!("{doc}: no container at `{parent}`"),
            }
            (value.to_string(), Some(value))
        }
        Remove(pointer) => {
            let (parent, key) = pointer.rsplit_once('/').expect("pointer has a parent");
            let map = value
                .pointer_mut(parent)
                .and_then(Value::as_object_mut)
                .unwrap_or_else(|| panic!("{doc}: no object at `{parent}`"));
            assert!(map.remove(key).is_some(), "{doc}: nothing at `{pointer}`");
            (value.to_string(), Some(value))
        }
    }
}

#[test]
fn every_variant_is_refused_with_field_and_reason() {
    let mut failures = Vec::new();
    for c in cases() {
        let (as_doc, _, _) = base(c.doc);
        let (text, _) = apply(c.doc, &c.edit);
        let label = format!("{} / {}", c.doc, c.what);
        match parse(as_doc, text.as_bytes()) {
            Ok(()) => failures.push(format!("{label}: accepted")),
            Err(e) => {
                if e.kind() != c.kind || e.path() != c.path || !e.message().contains(c.reason) {
                    failures.push(format!(
                        "{label}: got {:?} at `{}`: {}; want {:?} at `{}` containing `{}`",
                        e.kind(),
                        e.path(),
                        e.message(),
                        c.kind,
                        c.path,
                        c.reason
                    ));
                }
                // The rendered error names the field, and its kind has a stable code.
                let shown = e.to_string();
                if !shown.contains(c.path) || e.kind().code().is_empty() {
                    failures.push(format!("{label}: `{shown}` does not name `{}`", c.path));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} variants misjudged:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The published schemas refuse the same variants (all of those that are still JSON).
#[test]
fn schemas_refuse_the_variants_too() {
    let mut accepted = Vec::new();
    let mut checked = 0;
    for c in cases() {
        let (as_doc, _, _) = base(c.doc);
        let (_, value) = apply(c.doc, &c.edit);
        let Some(value) = value else { continue };
        checked += 1;
        if schema_errors(as_doc, &value).is_empty() {
            accepted.push(format!("{} / {}", c.doc, c.what));
        }
    }
    assert!(checked >= 30, "only {checked} variants checked");
    assert!(accepted.is_empty(), "schemas accept: {accepted:#?}");
}

/// Codes the broker reports for schema findings (CONTRACT.md §5) are the kinds' codes.
#[test]
fn kinds_map_to_the_contract_codes() {
    assert_eq!(UnknownField.code(), "unknown-field");
    assert_eq!(MissingField.code(), "missing-field");
    assert_eq!(InvalidValue.code(), "invalid-value");
    assert_eq!(WrongSchema.code(), "wrong-schema-version");
    assert_eq!(NonFinite.code(), "non-finite-number");
}
