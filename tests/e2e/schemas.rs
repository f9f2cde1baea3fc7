//! `schemas/`: every file is a JSON Schema (draft 2020-12) that parses, `schemas/index.json`
//! names only files that exist, every `$ref` lands on something, and every closed set a schema
//! lists as an `enum` is exactly the code's set (outcome codes, finding codes, gate names …),
//! so the schemas cannot drift from the types. `.ci/validate_schemas.py` then checks real
//! stores against them with Python `jsonschema`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use serde_json::Value;

const DRAFT: &str = "https://json-schema.org/draft/2020-12/schema";

fn dir() -> PathBuf {
    super::root().join("schemas")
}

fn read(name: &str) -> Value {
    let path = dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name} is not JSON: {e}"))
}

/// Every `*.schema.json` file, by name.
fn schemas() -> BTreeMap<String, Value> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir()).expect("schemas/") {
        let name = e.expect("entry").file_name().to_string_lossy().into_owned();
        if name.ends_with(".schema.json") {
            let v = read(&name);
            out.insert(name, v);
        }
    }
    assert!(out.len() >= 20, "only {} schema files", out.len());
    out
}

fn index() -> Value {
    read("index.json")
}

/// `(table, key, file)` for every non-null entry of index.json.
fn index_entries() -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    let index = index();
    let tables = index.as_object().expect("index.json is an object");
    for (table, entries) in tables {
        if table.starts_with('$') {
            continue;
        }
        let entries = entries
            .as_object()
            .unwrap_or_else(|| panic!("index.json `{table}` is not an object"));
        for (key, file) in entries {
            match file {
                Value::Null => {}
                Value::String(f) => out.push((table.clone(), key.clone(), f.clone())),
                other => panic!("index.json {table}.{key} is {other}, not a file name"),
            }
        }
    }
    out
}

fn walk<'a>(node: &'a Value, f: &mut dyn FnMut(&'a serde_json::Map<String, Value>)) {
    match node {
        Value::Object(map) => {
            f(map);
            map.values().for_each(|v| walk(v, f));
        }
        Value::Array(items) => items.iter().for_each(|v| walk(v, f)),
        _ => {}
    }
}

/// Every `$ref` of a schema, as (file or "" for itself, JSON pointer).
fn refs(schema: &Value) -> Vec<(String, String)> {
    let mut out = Vec::new();
    walk(schema, &mut |map| {
        if let Some(Value::String(r)) = map.get("$ref") {
            let (file, pointer) = r.split_once('#').unwrap_or((r.as_str(), ""));
            out.push((file.to_owned(), pointer.to_owned()));
        }
    });
    out
}

#[test]
fn every_schema_file_is_a_draft_2020_12_schema() {
    for (name, s) in schemas() {
        assert_eq!(s["$schema"], DRAFT, "{name}: $schema");
        assert!(
            s["title"].as_str().is_some_and(|t| !t.is_empty()),
            "{name}: no title"
        );
        assert!(
            s.get("description").is_some() || s.get("$defs").is_some(),
            "{name}: neither a description nor definitions"
        );
        // Keywords only where JSON Schema puts them: a typo such as `require` or
        // `additionalProperty` would silently accept anything.
        walk(&s, &mut |map| {
            if map.contains_key("properties") {
                for k in map.keys() {
                    assert!(
                        OBJECT_KEYWORDS.contains(&k.as_str()),
                        "{name}: unknown keyword `{k}` beside `properties`"
                    );
                }
                if let Some(Value::Array(req)) = map.get("required") {
                    let props = map["properties"].as_object().expect("properties object");
                    for r in req {
                        let r = r.as_str().expect("required names are strings");
                        assert!(
                            props.contains_key(r) || map.contains_key("allOf"),
                            "{name}: `{r}` is required but not a property"
                        );
                    }
                }
            }
        });
    }
}

const OBJECT_KEYWORDS: [&str; 14] = [
    "type",
    "title",
    "description",
    "additionalProperties",
    "required",
    "properties",
    "$defs",
    "$schema",
    "allOf",
    "minProperties",
    "maxProperties",
    "propertyNames",
    "patternProperties",
    "$comment",
];

#[test]
fn index_names_existing_schemas_and_every_schema_is_reachable() {
    let files = schemas();
    let entries = index_entries();
    assert!(!entries.is_empty());
    let mut reached: BTreeSet<String> = BTreeSet::new();
    for (table, key, file) in &entries {
        assert!(
            files.contains_key(file),
            "index.json {table}.`{key}` names `{file}`, which is not in schemas/"
        );
        reached.insert(file.clone());
    }
    // Follow `$ref`s: every file is named by the index or referred to by one that is.
    let mut todo: Vec<String> = reached.iter().cloned().collect();
    while let Some(f) = todo.pop() {
        for (target, _) in refs(&files[&f]) {
            if !target.is_empty() && reached.insert(target.clone()) {
                todo.push(target);
            }
        }
    }
    let orphans: Vec<&String> = files.keys().filter(|f| !reached.contains(*f)).collect();
    assert!(
        orphans.is_empty(),
        "schemas nothing names or refers to: {orphans:?}"
    );
}

#[test]
fn every_ref_lands_on_a_definition() {
    let files = schemas();
    for (name, s) in &files {
        for (file, pointer) in refs(s) {
            let target = if file.is_empty() {
                s
            } else {
                files
                    .get(&file)
                    .unwrap_or_else(|| panic!("{name}: $ref to missing file `{file}`"))
            };
            assert!(
                target.pointer(&pointer).is_some(),
                "{name}: $ref `{file}#{pointer}` points at nothing"
            );
        }
    }
}

/// The documents whose `schema` field names them have that id as a `const`.
#[test]
fn schema_ids_are_the_codes_constants() {
    let ids: [(&str, &str); 12] = [
        (promotion::receipt::RECEIPT_SCHEMA, "receipt.schema.json"),
        (promotion::approval::APPROVAL_SCHEMA, "approval.schema.json"),
        (
            promotion::submitter::SUBMISSION_SCHEMA,
            "submission.schema.json",
        ),
        (
            promotion::registry::ENTRY_SCHEMA,
            "registry-entry.schema.json",
        ),
        (replay::report::REPORT_SCHEMA, "replay-report.schema.json"),
        (
            replay::counterexample::BUNDLE_SCHEMA,
            "counterexample.schema.json",
        ),
        (replay::episode::EPISODE_SCHEMA, "episode.schema.json"),
        (review::CARD_SCHEMA, "review-card.schema.json"),
        ("airlock.plan-request/v1", "plan-request.schema.json"),
        (
            replay::shadow::SHADOW_REPORT_SCHEMA,
            "shadow-report.schema.json",
        ),
        (
            replay::shadow::REQUEST_LOG_SCHEMA,
            "request-log.schema.json",
        ),
        (replay::recovery::TRACE_SCHEMA, "recovery-trace.schema.json"),
    ];
    let index = index();
    for (id, file) in ids {
        assert_eq!(index["schemas"][id], file, "index.json schemas.`{id}`");
        let s = read(file);
        assert_eq!(s["title"], id, "{file}: title");
        assert_eq!(s["properties"]["schema"]["const"], id, "{file}: schema");
        assert!(
            s["required"]
                .as_array()
                .is_some_and(|r| r.contains(&Value::from("schema"))),
            "{file}: `schema` is not required"
        );
    }
    let listed = index["schemas"].as_object().expect("schemas table").len();
    assert_eq!(
        listed,
        ids.len() + 1,
        "index.json schemas: a new id needs its constant here"
    );
}

/// Media types, predicate types, payload types and store files are the code's constants.
#[test]
fn index_keys_are_the_codes_constants() {
    let index = index();
    let keys = |table: &str| -> BTreeSet<String> {
        index[table]
            .as_object()
            .unwrap_or_else(|| panic!("index.json has no `{table}`"))
            .keys()
            .cloned()
            .collect()
    };
    let set =
        |items: &[&str]| -> BTreeSet<String> { items.iter().map(|s| (*s).to_owned()).collect() };
    assert_eq!(
        keys("mediaTypes"),
        set(&[
            "application/vnd.oci.image.manifest.v1+json",
            promotion::store::EMPTY_MEDIA_TYPE,
            promotion::store::WASM_CONFIG_MEDIA_TYPE,
            promotion::store::WASM_LAYER_MEDIA_TYPE,
            promotion::store::RECEIPT_MEDIA_TYPE,
            promotion::attest::DSSE_MEDIA_TYPE,
            replay::report::REPORT_MEDIA_TYPE,
            gates::COUNTEREXAMPLE_MEDIA_TYPE,
            gates::shadow::SHADOW_REPORT_MEDIA_TYPE,
        ])
    );
    assert_eq!(
        index["mediaTypes"][promotion::store::WASM_LAYER_MEDIA_TYPE],
        Value::Null,
        "the wasm layer is not JSON"
    );
    assert_eq!(
        keys("predicateTypes"),
        set(&[
            promotion::attest::TEST_RESULT_PREDICATE,
            promotion::attest::VERIFICATION_PREDICATE,
            promotion::approval::APPROVAL_PREDICATE,
            promotion::submitter::SUBMISSION_PREDICATE,
            promotion::receipt::RECEIPT_PREDICATE_TYPE,
        ])
    );
    assert_eq!(
        keys("payloadTypes"),
        set(&[promotion::attest::IN_TOTO_PAYLOAD_TYPE])
    );
    assert_eq!(
        keys("files"),
        set(&[
            "oci-layout",
            "index.json",
            promotion::registry::LOG_FILE,
            promotion::registry::HEAD_FILE,
        ])
    );
    let statement = read("in-toto-statement.schema.json");
    assert_eq!(
        statement["properties"]["_type"]["const"],
        promotion::receipt::IN_TOTO_STATEMENT_TYPE
    );
    // The statement schema dispatches on exactly the predicate types the index lists.
    let dispatched: BTreeSet<String> = statement["allOf"]
        .as_array()
        .expect("allOf")
        .iter()
        .map(|c| {
            c["if"]["properties"]["predicateType"]["const"]
                .as_str()
                .expect("predicateType const")
                .to_owned()
        })
        .collect();
    assert_eq!(dispatched, keys("predicateTypes"));
    for c in statement["allOf"].as_array().expect("allOf") {
        let t = c["if"]["properties"]["predicateType"]["const"].clone();
        assert_eq!(
            c["then"]["properties"]["predicate"]["$ref"],
            index["predicateTypes"][t.as_str().expect("string")],
            "{t}"
        );
    }
}

fn enum_of(file: &str, pointer: &str) -> BTreeSet<String> {
    let s = read(file);
    let list = s
        .pointer(pointer)
        .and_then(|n| n.get("enum"))
        .and_then(Value::as_array)
        .unwrap_or_else(|| panic!("{file}#{pointer} has no enum"));
    let set: BTreeSet<String> = list
        .iter()
        .map(|v| v.as_str().expect("enum of strings").to_owned())
        .collect();
    assert_eq!(set.len(), list.len(), "{file}#{pointer}: duplicates");
    set
}

fn owned<'a>(items: impl IntoIterator<Item = &'a str>) -> BTreeSet<String> {
    items.into_iter().map(str::to_owned).collect()
}

#[test]
fn closed_sets_equal_the_codes_sets() {
    let common = |def: &str| enum_of("common.schema.json", &format!("/$defs/{def}"));
    assert_eq!(
        common("Verdict"),
        owned(guest_sdk::Verdict::BY_SEVERITY.map(guest_sdk::Verdict::as_str))
    );
    assert_eq!(
        common("Outcome"),
        owned(runner::Outcome::ALL.map(runner::Outcome::code))
    );
    assert_eq!(
        common("FindingCode"),
        owned(broker::Code::ALL.iter().map(|c| c.code()))
    );
    assert_eq!(
        common("AnalysisCode"),
        owned(analysis::Code::ALL.map(analysis::Code::as_str))
    );
    assert_eq!(
        common("IntakeCode"),
        owned(promotion::codes::CODES.map(|(c, _)| c))
    );
    assert_eq!(
        common("GateCode"),
        owned(gates::Code::ALL.iter().map(|c| c.code()))
    );
    assert_eq!(
        common("GateName"),
        owned(promotion::Gate::ALL.map(promotion::Gate::name))
    );
    assert_eq!(
        common("Stage"),
        owned(promotion::stage::Stage::ALL.map(promotion::stage::Stage::name))
    );
    assert_eq!(
        common("RefusalCode"),
        owned(promotion::approval::REFUSAL_CODES.map(|(c, _)| c))
    );
    assert_eq!(
        common("ArtifactKind"),
        owned([
            "candidate",
            "receipt",
            promotion::attest::KIND_ATTESTATION,
            promotion::approval::KIND_APPROVAL,
            promotion::submitter::KIND_SUBMISSION,
            gates::KIND_REPLAY_REPORT,
            gates::KIND_COUNTEREXAMPLE,
            gates::shadow::KIND_SHADOW_REPORT,
        ])
    );
    let mut statuses = owned([
        promotion::Status::AwaitingReview.as_str(),
        promotion::Status::Rejected.as_str(),
    ]);
    assert_eq!(
        enum_of("submit-report.schema.json", "/properties/status"),
        statuses
    );
    statuses.extend(owned(["promoted", "rolled-back"]));
    assert_eq!(common("CandidateStatus"), statuses);
    let actions: BTreeSet<String> = [
        promotion::registry::Action::Promote,
        promotion::registry::Action::Rollback,
    ]
    .iter()
    .map(|a| {
        serde_json::to_value(a)
            .expect("action")
            .as_str()
            .expect("a string")
            .to_owned()
    })
    .collect();
    assert_eq!(
        enum_of("registry-entry.schema.json", "/properties/action"),
        actions
    );
    assert_eq!(
        enum_of(
            "registry-entry.schema.json",
            "/$defs/StageRecord/properties/status"
        ),
        owned(promotion::stage::StageStatus::ALL.map(promotion::stage::StageStatus::as_str))
    );
    assert_eq!(
        enum_of(
            "registry-list.schema.json",
            "/properties/skills/items/properties/versions/items/properties/status"
        ),
        owned(
            promotion::registry::VersionStatus::ALL.map(promotion::registry::VersionStatus::as_str)
        )
    );
    // The receipt's finding code is any of the five sets, and nothing else.
    let s = read("common.schema.json");
    let any: BTreeSet<String> = s["$defs"]["GateFindingCode"]["anyOf"]
        .as_array()
        .expect("anyOf")
        .iter()
        .map(|r| r["$ref"].as_str().expect("$ref").to_owned())
        .collect();
    assert_eq!(
        any,
        owned([
            "#/$defs/AnalysisCode",
            "#/$defs/IntakeCode",
            "#/$defs/GateCode",
            "#/$defs/FindingCode",
            "#/$defs/Outcome",
        ])
    );
}

/// The schema object at `pointer` of `file`, following a `$ref` (to the same or another file).
fn object_schema(file: &str, pointer: &str) -> (String, Value) {
    let s = read(file);
    let node = s
        .pointer(pointer)
        .unwrap_or_else(|| panic!("{file}#{pointer} is missing"))
        .clone();
    if let Some(Value::String(r)) = node.get("$ref") {
        let (f, p) = r.split_once('#').unwrap_or((r.as_str(), ""));
        let f = if f.is_empty() { file } else { f };
        return object_schema(f, p);
    }
    (format!("{file}#{pointer}"), node)
}

/// The fields the Rust type writes are the schema's properties, and every property the schema
/// requires is written: a field renamed, added or dropped on either side fails here.
fn same_fields(doc: &Value, file: &str, pointer: &str) {
    let (at, node) = object_schema(file, pointer);
    let props: BTreeSet<String> = node["properties"]
        .as_object()
        .unwrap_or_else(|| panic!("{at} has no properties"))
        .keys()
        .cloned()
        .collect();
    let written: BTreeSet<String> = doc
        .as_object()
        .unwrap_or_else(|| panic!("{at}: the document is not an object: {doc}"))
        .keys()
        .cloned()
        .collect();
    let unknown: Vec<&String> = written.difference(&props).collect();
    assert!(
        unknown.is_empty(),
        "{at}: the Rust type writes {unknown:?}, which the schema does not declare"
    );
    for r in node["required"].as_array().into_iter().flatten() {
        let r = r.as_str().expect("required names");
        assert!(
            written.contains(r),
            "{at}: requires `{r}`, which the Rust type does not write"
        );
    }
}

/// `doc` parses as `T`, and with one field more it does not: the schema's
/// `additionalProperties: false` mirrors the type's `deny_unknown_fields`.
fn refuses_unknown_fields<T: serde::de::DeserializeOwned>(doc: &Value, file: &str) {
    assert!(
        serde_json::from_value::<T>(doc.clone()).is_ok(),
        "{file}: the Rust type does not read back what it wrote"
    );
    let mut extra = doc.clone();
    extra
        .as_object_mut()
        .expect("object")
        .insert("field-nobody-writes".to_owned(), Value::from(1));
    assert!(
        serde_json::from_value::<T>(extra).is_err(),
        "{file}: the Rust type accepts an unknown field"
    );
    assert_eq!(
        read(file)["additionalProperties"],
        Value::Bool(false),
        "{file} is not closed"
    );
}

const D1: policy::Digest = policy::Digest::from_bytes([0x11; 32]);
const D2: policy::Digest = policy::Digest::from_bytes([0x22; 32]);

fn receipt(gate: promotion::Gate) -> promotion::Receipt {
    let mut run = promotion::receipt::GateRun::start(gate.name(), "1");
    run.input("policies", D2)
        .fact("wall_ms", 3)
        .finding(promotion::GateFinding::reject(
            "checkpoint-failed",
            "ep-1/cp-1: wrong decision",
        ));
    run.finish(
        &promotion::ReceiptSubject {
            skill: "tabletop-planner@1.0.0".to_owned(),
            digest: Some(D1),
        },
        "agent-7",
    )
}

#[test]
fn receipts_statements_and_envelopes_have_the_schemas_fields() {
    let r = receipt(promotion::Gate::HeldOutReplay);
    let doc = serde_json::to_value(&r).expect("receipt");
    same_fields(&doc, "receipt.schema.json", "");
    same_fields(&doc["gate"], "receipt.schema.json", "/$defs/GateId");
    same_fields(
        &doc["subject"],
        "receipt.schema.json",
        "/properties/subject",
    );
    same_fields(
        &doc["findings"][0],
        "receipt.schema.json",
        "/$defs/GateFinding",
    );
    refuses_unknown_fields::<promotion::Receipt>(&doc, "receipt.schema.json");

    for (gate, predicate) in [
        (
            promotion::Gate::HeldOutReplay,
            "predicate-test-result.schema.json",
        ),
        (
            promotion::Gate::StaticAnalysis,
            "predicate-verification-summary.schema.json",
        ),
    ] {
        let st = promotion::attest::receipt_statement(&receipt(gate), &D2).expect("statement");
        let doc = serde_json::to_value(&st).expect("statement");
        same_fields(&doc, "in-toto-statement.schema.json", "");
        same_fields(
            &doc["subject"][0],
            "in-toto-statement.schema.json",
            "/$defs/Subject",
        );
        refuses_unknown_fields::<promotion::attest::Statement>(
            &doc,
            "in-toto-statement.schema.json",
        );
        assert_eq!(
            index()["predicateTypes"][&st.predicate_type],
            predicate,
            "{}",
            gate.name()
        );
        same_fields(&doc["predicate"], predicate, "");
        same_fields(
            &doc["predicate"]["airlock"],
            "predicate-test-result.schema.json",
            "/$defs/Airlock",
        );
    }

    let key = promotion::attest::generate_key().expect("key");
    let env =
        promotion::attest::sign_envelope(&key, promotion::attest::IN_TOTO_PAYLOAD_TYPE, b"{}");
    let doc = serde_json::to_value(&env).expect("envelope");
    same_fields(&doc, "dsse-envelope.schema.json", "");
    same_fields(
        &doc["signatures"][0],
        "dsse-envelope.schema.json",
        "/$defs/Signature",
    );
}

#[test]
fn approvals_submissions_and_registry_lines_have_the_schemas_fields() {
    let approval = promotion::approval::Approval {
        schema: promotion::approval::APPROVAL_SCHEMA.to_owned(),
        approval_id: "approval-0123456789abcdef".to_owned(),
        candidate: D1,
        implementation_digest: D2,
        skill: "tabletop-planner@1.1.0".to_owned(),
        risk_classes: vec!["contact_bounded".to_owned()],
        reviewer: "reviewer".to_owned(),
        reviewer_key: "00".repeat(32),
        submitter: "agent-7".to_owned(),
        issued_at: "2026-07-16T10:00:00Z".to_owned(),
        expires_at: "2026-07-16T12:00:00Z".to_owned(),
        stage: promotion::stage::Stage::Shadow,
    };
    let doc = serde_json::to_value(&approval).expect("approval");
    same_fields(&doc, "approval.schema.json", "");
    refuses_unknown_fields::<promotion::approval::Approval>(&doc, "approval.schema.json");

    let submission = promotion::submitter::SubmissionPredicate {
        schema: promotion::submitter::SUBMISSION_SCHEMA.to_owned(),
        skill: "tabletop-planner@1.1.0".to_owned(),
        submitter: "agent-7".to_owned(),
        submitter_key: "00".repeat(32),
        source_kind: "module".to_owned(),
        source_digest: D1,
        submitted_at: "2026-07-16T10:00:00Z".to_owned(),
    };
    let doc = serde_json::to_value(&submission).expect("submission");
    same_fields(&doc, "submission.schema.json", "");
    refuses_unknown_fields::<promotion::submitter::SubmissionPredicate>(
        &doc,
        "submission.schema.json",
    );

    let entry = promotion::registry::Entry {
        schema: promotion::registry::ENTRY_SCHEMA.to_owned(),
        seq: 0,
        action: promotion::registry::Action::Promote,
        skill: "tabletop-planner".to_owned(),
        version: "1.1.0".to_owned(),
        implementation_digest: D1,
        manifest_digest: D2,
        schema_version: promotion::registry::PLANNER_SCHEMA_VERSION.to_owned(),
        approval: promotion::registry::ApprovalRef {
            approval_id: "approval-0123456789abcdef".to_owned(),
            manifest: D1,
            envelope: D2,
            reviewer: "reviewer".to_owned(),
            risk_classes: vec![],
            expires_at: "2026-07-16T12:00:00Z".to_owned(),
        },
        receipts: vec![D1],
        attestations: vec![D2],
        replaces: None,
        rollback_target: None,
        marked_bad: None,
        at: "2026-07-16T10:00:00Z".to_owned(),
        actor: "promoter".to_owned(),
        prev: promotion::registry::GENESIS,
        evidence: Some(promotion::stage::Evidence {
            stage: promotion::stage::Stage::Shadow,
            stages: vec![promotion::stage::StageRecord {
                stage: promotion::stage::Stage::Simulation,
                status: promotion::stage::StageStatus::NotMeasured,
                denominators: [("requests".to_owned(), 64)].into_iter().collect(),
                receipts: vec![D1],
                reason: Some("this airlock does not measure this stage".to_owned()),
            }],
        }),
        rollback_tuple: Some(promotion::registry::RollbackTuple {
            skill: "tabletop-planner@1.1.0".to_owned(),
            implementation_digest: D1,
            schema_version: promotion::registry::PLANNER_SCHEMA_VERSION.to_owned(),
            policies_digest: Some(D2),
            corpus_digest: Some(D2),
            counterexamples_digest: Some(D2),
            shadow_log_digest: Some(D1),
            frame_tree: "cell-tf@11".to_owned(),
            calibration: "wrist-cam@8".to_owned(),
            policies_unchanged: true,
            evidence_generations: promotion::registry::Generations {
                frame_trees: vec!["cell-tf@11".to_owned()],
                calibrations: vec!["wrist-cam@8".to_owned()],
                evaluators: vec!["insertion-eval@4".to_owned()],
            },
        }),
    };
    let doc = serde_json::to_value(&entry).expect("entry");
    same_fields(&doc, "registry-entry.schema.json", "");
    same_fields(
        &doc["evidence"],
        "registry-entry.schema.json",
        "/$defs/Evidence",
    );
    same_fields(
        &doc["evidence"]["stages"][0],
        "registry-entry.schema.json",
        "/$defs/StageRecord",
    );
    same_fields(
        &doc["rollback_tuple"],
        "registry-entry.schema.json",
        "/$defs/RollbackTuple",
    );
    same_fields(
        &doc["rollback_tuple"]["evidence_generations"],
        "registry-entry.schema.json",
        "/$defs/Generations",
    );
    same_fields(
        &doc["approval"],
        "registry-entry.schema.json",
        "/properties/approval",
    );
    refuses_unknown_fields::<promotion::registry::Entry>(&doc, "registry-entry.schema.json");

    let head = promotion::registry::Head {
        seq: 0,
        hash: D1.to_string(),
    };
    let doc = serde_json::to_value(&head).expect("head");
    same_fields(&doc, "registry-head.schema.json", "");
    refuses_unknown_fields::<promotion::registry::Head>(&doc, "registry-head.schema.json");
}

fn checkpoint_result(episode: &str, passed: bool) -> replay::report::CheckpointResult {
    replay::report::CheckpointResult {
        episode: episode.to_owned(),
        checkpoint: "cp-1".to_owned(),
        index: 0,
        file: format!("{episode}.json"),
        cases: vec!["occluded-target".to_owned()],
        request_digest: D1,
        outcome: runner::Outcome::Completed,
        fuel_used: 100,
        wall_us: 10,
        decision: Some(guest_sdk::Decision::Reobserve),
        calls: vec!["reobserve@1.2.0".to_owned()],
        verdict: Some(guest_sdk::Verdict::Pass),
        codes: vec![],
        passing_codes: vec![],
        missing_preconditions: 0,
        output_digest: D2,
        deterministic: true,
        decision_agreed: passed,
        passed,
        reasons: if passed {
            vec![]
        } else {
            vec!["wrong decision".to_owned()]
        },
        recovery: Some(replay::recovery::Checkpoint {
            machine: "1.0.0".to_owned(),
            state: "RECEIVED".to_owned(),
            rule: "nothing_executed".to_owned(),
            event: Some(if passed { "reobserve" } else { "act" }.to_owned()),
            to: Some(if passed { "REOBSERVE" } else { "PLANNED" }.to_owned()),
            legal: Some(passed),
            why: (!passed).then(|| "guard `no_stop`".to_owned()),
            path: if passed {
                vec![replay::recovery::Step {
                    from: "PLANNED".to_owned(),
                    event: "plan_valid".to_owned(),
                    to: "PROJECTED".to_owned(),
                }]
            } else {
                vec![]
            },
            end: if passed { "PROJECTED" } else { "PLANNED" }.to_owned(),
        }),
    }
}

#[test]
fn replay_reports_and_bundles_have_the_schemas_fields() {
    let report = replay::report::Report::from_results(
        D1.into(),
        D2,
        Some(replay::Shard { k: 1, n: 2 }),
        vec![
            checkpoint_result("ep-1", false),
            checkpoint_result("ep-2", true),
        ],
    )
    .with_baseline(
        D2.into(),
        vec![
            checkpoint_result("ep-1", true),
            checkpoint_result("ep-2", true),
        ],
    );
    let doc = serde_json::to_value(&report).expect("report");
    let f = "replay-report.schema.json";
    same_fields(&doc, f, "");
    same_fields(&doc["shard"], f, "/$defs/Shard");
    same_fields(&doc["metrics"], f, "/$defs/Metrics");
    same_fields(&doc["metrics"]["fuel"], f, "/$defs/Percentiles");
    same_fields(&doc["metrics"]["decision_agreement"], f, "/$defs/Ratio");
    same_fields(&doc["failures"][0], f, "/$defs/Failure");
    same_fields(&doc["determinism"], f, "/$defs/Determinism");
    same_fields(&doc["results"][0], f, "/$defs/CheckpointResult");
    same_fields(&doc["baseline"], f, "/$defs/BaselineReport");
    same_fields(&doc["comparison"], f, "/$defs/Comparison");
    same_fields(&doc["comparison"]["axes"][0], f, "/$defs/Axis");
    refuses_unknown_fields::<replay::report::Report>(&doc, f);
    // The recovery state machine's fields and the trace document.
    let t = "recovery-trace.schema.json";
    same_fields(&doc["metrics"]["recovery"], t, "/$defs/Metrics");
    same_fields(
        &doc["metrics"]["recovery"]["transitions"][0],
        t,
        "/$defs/TransitionCount",
    );
    same_fields(&doc["results"][1]["recovery"], t, "/$defs/Checkpoint");
    same_fields(&doc["results"][1]["recovery"]["path"][0], t, "/$defs/Step");
    same_fields(&doc["recovery_traces"][0], t, "");
    same_fields(
        &doc["recovery_traces"][0]["checkpoints"][0],
        t,
        "/$defs/TraceEntry",
    );
    refuses_unknown_fields::<replay::recovery::Trace>(&doc["recovery_traces"][0], t);

    let request_text =
        std::fs::read_to_string(super::root().join("guest_sdk/tests/examples/plan-request.json"))
            .expect("the contract's plan-request example");
    let request: guest_sdk::PlanRequest =
        guest_sdk::from_json_str(&request_text).expect("the example parses");
    let expect = replay::Expectation {
        decisions: vec![guest_sdk::Decision::Reobserve],
        ..Default::default()
    };
    let bundle = replay::Bundle {
        schema: replay::counterexample::BUNDLE_SCHEMA.to_owned(),
        bundle_id: "cx-ep-1-cp-1-111111111111".to_owned(),
        cases: vec!["counterexample".to_owned()],
        source: replay::counterexample::Source {
            episode_id: "ep-1".to_owned(),
            checkpoint_id: "cp-1".to_owned(),
            corpus_digest: D2,
        },
        module_digest: D1,
        request,
        finding: replay::counterexample::BundleFinding {
            outcome: runner::Outcome::Completed,
            decision: Some(guest_sdk::Decision::Continue),
            calls: vec!["insert_part@2.3.1".to_owned()],
            verdict: Some(guest_sdk::Verdict::Reject),
            codes: vec!["force-limit-exceeded".to_owned()],
            reasons: vec!["force".to_owned()],
        },
        expect: expect.clone(),
        alternatives: vec![expect],
    };
    let doc = serde_json::to_value(&bundle).expect("bundle");
    let f = "counterexample.schema.json";
    same_fields(&doc, f, "");
    same_fields(&doc["source"], f, "/properties/source");
    same_fields(&doc["finding"], f, "/properties/finding");
    refuses_unknown_fields::<replay::Bundle>(&doc, f);
}

#[test]
fn shadow_reports_and_request_logs_have_the_schemas_fields() {
    let text = std::fs::read_to_string(super::root().join("corpus/request-logs/cell.jsonl"))
        .expect("the bundled request log");
    let log = replay::shadow::read_log(&text).expect("the bundled log reads");
    let line: Value =
        serde_json::from_str(text.lines().next().expect("a first line")).expect("json");
    same_fields(&line, "request-log.schema.json", "");
    refuses_unknown_fields::<replay::shadow::LogEntry>(&line, "request-log.schema.json");
    let side = |decision| replay::shadow::Side {
        outcome: runner::Outcome::Completed,
        decision: Some(decision),
        calls: vec!["transport@2.0.0".to_owned()],
        verdict: Some(guest_sdk::Verdict::Pass),
        codes: vec!["stale-observation".to_owned()],
        acting_calls: 1,
        fuel_used: 7,
    };
    let result = replay::shadow::ShadowResult {
        seq: log[0].seq,
        source: log[0].source.clone(),
        request_id: log[0].request.request_id.clone(),
        candidate: side(guest_sdk::Decision::Continue),
        reference: side(guest_sdk::Decision::Reobserve),
        difference: Some(replay::shadow::Difference {
            kind: "decision".to_owned(),
            detail: "`continue` where the reference `reobserve`".to_owned(),
        }),
        candidate_more_cautious: false,
    };
    let report = replay::shadow::ShadowReport {
        schema: replay::shadow::SHADOW_REPORT_SCHEMA.to_owned(),
        candidate_digest: D1.into(),
        reference_digest: D2.into(),
        log_digest: D2,
        requests: 1,
        same: 0,
        outcome_differences: 0,
        decision_differences: 1,
        call_differences: 0,
        broker_differences: 0,
        candidate_more_cautious: 0,
        candidate_not_completed: 0,
        candidate_rejected: 0,
        reference_rejected: 0,
        candidate_rejected_alone: 0,
        shadow_hardware_command_count: 0,
        results: vec![result],
    };
    let doc = serde_json::to_value(&report).expect("report");
    let f = "shadow-report.schema.json";
    same_fields(&doc, f, "");
    same_fields(&doc["results"][0], f, "/$defs/Result");
    same_fields(&doc["results"][0]["candidate"], f, "/$defs/Side");
    same_fields(
        &doc["results"][0]["difference"],
        f,
        "/$defs/Result/properties/difference",
    );
    refuses_unknown_fields::<replay::shadow::ShadowReport>(&doc, f);
}

#[test]
fn verify_and_registry_outputs_have_the_schemas_fields() {
    let problem = promotion::verify::Problem {
        kind: "blob",
        name: D1.to_string(),
        message: "does not match its digest".to_owned(),
    };
    let report = promotion::verify::VerifyReport {
        ok: false,
        pipeline_key: Some("00".repeat(32)),
        blobs: 1,
        candidates: 1,
        receipts: 0,
        attestations: 0,
        approvals: 0,
        submissions: 0,
        entries: 0,
        head: Some(promotion::registry::Head {
            seq: 0,
            hash: D2.to_string(),
        }),
        notes: vec![],
        problems: vec![problem.clone()],
        first_bad: Some(problem),
    };
    let doc = serde_json::to_value(&report).expect("verify report");
    same_fields(&doc, "verify-report.schema.json", "");
    same_fields(
        &doc["problems"][0],
        "verify-report.schema.json",
        "/$defs/Problem",
    );
    assert_eq!(index()["verbs"]["verify"], "verify-report.schema.json");

    let view = promotion::registry::SkillView {
        skill: "tabletop-planner".to_owned(),
        current: Some("1.1.0".to_owned()),
        rollback_target: Some("1.0.0".to_owned()),
        versions: vec![promotion::registry::VersionView {
            version: "1.1.0".to_owned(),
            status: promotion::registry::VersionStatus::Current,
            implementation_digest: D1,
            schema_version: promotion::registry::PLANNER_SCHEMA_VERSION.to_owned(),
            reviewer: "reviewer".to_owned(),
            approval_id: "approval-0123456789abcdef".to_owned(),
            promoted_at: "2026-07-16T10:00:00Z".to_owned(),
            rollback_target: Some("1.0.0".to_owned()),
        }],
    };
    let doc = serde_json::to_value(&view).expect("skill view");
    let f = "registry-list.schema.json";
    same_fields(&doc, f, "/properties/skills/items");
    same_fields(
        &doc["versions"][0],
        f,
        "/properties/skills/items/properties/versions/items",
    );
    assert_eq!(index()["verbs"]["registry"], f);
}
