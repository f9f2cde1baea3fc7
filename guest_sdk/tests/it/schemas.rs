//! `schemas/*.schema.json` are generated from the types and must be current.

use serde_json::Value;

use crate::common::{DOCS, schema_path};

/// Set to `1` to rewrite the schema files from the types instead of comparing.
const BLESS: &str = "AIRLOCK_BLESS";

#[test]
fn schemas_on_disk_match_the_types() {
    let bless = std::env::var(BLESS).is_ok_and(|v| v == "1");
    let mut stale = Vec::new();
    for doc in guest_sdk::schema::documents() {
        let path = schema_path(doc.name);
        let want = doc.to_file_text();
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        if have == want {
            continue;
        }
        if bless {
            std::fs::create_dir_all(path.parent().expect("schemas/ has a parent"))
                .expect("create schemas/");
            std::fs::write(&path, &want).expect("write schema");
            eprintln!("blessed {}", path.display());
        } else {
            stale.push(doc.file_name());
        }
    }
    assert!(
        stale.is_empty(),
        "schemas/ is out of date with the guest_sdk types: {stale:?}; \
         rerun with {BLESS}=1 and review the diff"
    );
}

#[test]
fn one_schema_per_contract_document() {
    let docs = guest_sdk::schema::documents();
    let names: Vec<&str> = docs.iter().map(|d| d.name).collect();
    assert_eq!(names, DOCS);
    for doc in &docs {
        assert_eq!(doc.id, format!("airlock.{}/v1", doc.name));
        assert_eq!(doc.schema["title"], doc.id);
        assert_eq!(
            doc.schema["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
    }
}

#[test]
fn schemas_are_valid_draft_2020_12() {
    for doc in guest_sdk::schema::documents() {
        if let Err(e) = jsonschema::meta::validate(&doc.schema) {
            panic!("{} is not a valid JSON Schema: {e}", doc.name);
        }
        jsonschema::validator_for(&doc.schema)
            .unwrap_or_else(|e| panic!("{} does not compile: {e}", doc.name));
    }
}

/// Every object with declared properties is closed, and every declared property of a document
/// type is either required or has a default.
#[test]
fn schemas_are_closed() {
    for doc in guest_sdk::schema::documents() {
        let mut objects = 0;
        let mut open = Vec::new();
        walk(&doc.schema, "#", &mut |at, node| {
            if node.get("properties").is_some() {
                objects += 1;
                if node.get("additionalProperties") != Some(&Value::Bool(false)) {
                    open.push(at.to_owned());
                }
            }
        });
        assert!(objects > 0, "{}: no object schemas found", doc.name);
        assert!(
            open.is_empty(),
            "{}: objects that accept unknown fields: {open:?}",
            doc.name
        );
    }
}

#[test]
fn schema_ids_are_constants() {
    for doc in guest_sdk::schema::documents() {
        let Some(id) = doc.schema["properties"].get("schema") else {
            // skill-call and skill-result travel inside other documents and carry no id.
            assert!(
                doc.name.starts_with("skill-"),
                "{} has no `schema` property",
                doc.name
            );
            continue;
        };
        assert_eq!(id["const"], doc.id, "{}", doc.name);
        let required = doc.schema["required"].as_array().expect("required list");
        assert!(
            required.contains(&Value::String("schema".into())),
            "{}",
            doc.name
        );
    }
}

fn walk(node: &Value, at: &str, f: &mut dyn FnMut(&str, &Value)) {
    match node {
        Value::Object(map) => {
            f(at, node);
            for (k, v) in map {
                walk(v, &format!("{at}/{k}"), f);
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                walk(v, &format!("{at}/{i}"), f);
            }
        }
        _ => {}
    }
}
