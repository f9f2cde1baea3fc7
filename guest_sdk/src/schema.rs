//! JSON Schemas for the contract documents, generated from the types (feature `schema`).
//!
//! The files under `schemas/` are these schemas, written by the guest_sdk integration test
//! (`AIRLOCK_BLESS=1 cargo test -p guest_sdk --test it` rewrites them); the same test fails when
//! a file on disk differs from what the types generate. Every object is closed
//! (`additionalProperties: false`, from `deny_unknown_fields`).

use schemars::generate::SchemaSettings;
use serde_json::Value;

use crate::{PlanOutput, PlanRequest, SkillCall, SkillResult};

/// One contract document and its schema.
#[derive(Clone, Debug, PartialEq)]
pub struct DocumentSchema {
    /// Short name, e.g. `plan-request`; the file is `schemas/<name>.schema.json`.
    pub name: &'static str,
    /// The document id it describes, e.g. `airlock.plan-request/v1`.
    pub id: &'static str,
    /// The JSON Schema (draft 2020-12).
    pub schema: Value,
}

impl DocumentSchema {
    /// `<name>.schema.json`.
    pub fn file_name(&self) -> String {
        format!("{}.schema.json", self.name)
    }

    /// The schema as written on disk: pretty JSON with a final newline.
    pub fn to_file_text(&self) -> String {
        format!("{:#}\n", self.schema)
    }
}

/// The schemas of every document of the contract (CONTRACT.md §4), in contract order.
pub fn documents() -> Vec<DocumentSchema> {
    vec![
        document::<PlanRequest>("plan-request", "airlock.plan-request/v1"),
        document::<PlanOutput>("plan-output", "airlock.plan-output/v1"),
        document::<SkillCall>("skill-call", "airlock.skill-call/v1"),
        document::<SkillResult>("skill-result", "airlock.skill-result/v1"),
    ]
}

fn document<T: schemars::JsonSchema>(name: &'static str, id: &'static str) -> DocumentSchema {
    let generator = SchemaSettings::draft2020_12().into_generator();
    let schema = generator.into_root_schema_for::<T>();
    let mut schema = schema.to_value();
    if let Value::Object(map) = &mut schema {
        map.insert("title".to_owned(), Value::String(id.to_owned()));
    }
    DocumentSchema { name, id, schema }
}
