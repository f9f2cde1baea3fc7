//! Shared helpers: where the examples and schemas live, and typed parsing by document name.

use std::fmt::Debug;
use std::path::{Path, PathBuf};

use guest_sdk::{DocError, PlanOutput, PlanRequest, SkillCall, SkillResult, from_json};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// The documents of CONTRACT.md §4, by short name (the schema file is `<name>.schema.json`).
pub const DOCS: [&str; 4] = ["plan-request", "plan-output", "skill-call", "skill-result"];

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("guest_sdk sits inside the workspace")
        .to_path_buf()
}

pub fn schema_path(name: &str) -> PathBuf {
    workspace_root()
        .join("schemas")
        .join(format!("{name}.schema.json"))
}

pub fn example_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/examples")
        .join(format!("{name}.json"))
}

/// The example text as copied from CONTRACT.md.
pub fn example_text(name: &str) -> String {
    let path = example_path(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

pub fn example_value(name: &str) -> Value {
    serde_json::from_str(&example_text(name)).expect("examples are JSON")
}

/// The plan-output example with the skill-call example as its one call.
pub fn plan_output_with_call() -> Value {
    let mut out = example_value("plan-output");
    out["calls"] = Value::Array(vec![example_value("skill-call")]);
    out
}

/// The schema on disk, compiled with format checks on (`date-time` needs an offset).
pub fn validator(name: &str) -> jsonschema::Validator {
    let path = schema_path(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("read {} (run with AIRLOCK_BLESS=1): {e}", path.display()));
    let schema: Value = serde_json::from_str(&text).expect("schema files are JSON");
    jsonschema::options()
        .should_validate_formats(true)
        .build(&schema)
        .unwrap_or_else(|e| panic!("{} does not compile: {e}", path.display()))
}

/// Schema violations of `instance`, one line each (empty when it validates).
pub fn schema_errors(name: &str, instance: &Value) -> Vec<String> {
    validator(name)
        .iter_errors(instance)
        .map(|e| format!("{}: {e}", e.instance_path()))
        .collect()
}

/// Parses `bytes` strictly as the document `name`.
pub fn parse(name: &str, bytes: &[u8]) -> Result<(), DocError> {
    match name {
        "plan-request" => from_json::<PlanRequest>(bytes).map(drop),
        "plan-output" => from_json::<PlanOutput>(bytes).map(drop),
        "skill-call" => from_json::<SkillCall>(bytes).map(drop),
        "skill-result" => from_json::<SkillResult>(bytes).map(drop),
        other => panic!("no document named `{other}`"),
    }
}

/// Parses, serializes and parses again; both parses must agree. Returns the serialized text.
pub fn round_trip<T>(text: &str) -> String
where
    T: DeserializeOwned + Serialize + PartialEq + Debug,
{
    let first: T = from_json(text.as_bytes()).unwrap_or_else(|e| panic!("first parse: {e}"));
    let written = serde_json::to_string(&first).expect("documents serialize");
    let second: T =
        from_json(written.as_bytes()).unwrap_or_else(|e| panic!("parse of `{written}`: {e}"));
    assert_eq!(first, second, "round trip changed the document");
    let rewritten = serde_json::to_string(&second).expect("documents serialize");
    assert_eq!(written, rewritten, "serialization is not stable");
    written
}

/// Round-trips `text` as the document `name`; returns the serialized text.
pub fn round_trip_doc(name: &str, text: &str) -> String {
    match name {
        "plan-request" => round_trip::<PlanRequest>(text),
        "plan-output" => round_trip::<PlanOutput>(text),
        "skill-call" => round_trip::<SkillCall>(text),
        "skill-result" => round_trip::<SkillResult>(text),
        other => panic!("no document named `{other}`"),
    }
}
