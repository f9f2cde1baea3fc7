//! The store as an OCI image layout: structure, content addressing, tampering, concurrency.

use policy::Digest;
use promotion::Store;
use promotion::store::{RECEIPT_MEDIA_TYPE, WASM_CONFIG_MEDIA_TYPE, WASM_LAYER_MEDIA_TYPE};
use serde_json::Value;

use crate::{GOOD, good_variant, module, submit, tree};

fn json(path: &std::path::Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn blob(store: &std::path::Path, digest: &str) -> Vec<u8> {
    let hex = Digest::hex_of(digest).unwrap();
    let bytes = std::fs::read(store.join("blobs/sha256").join(hex)).unwrap();
    assert_eq!(
        Digest::of(&bytes),
        digest,
        "blob content does not match its name"
    );
    bytes
}

/// Every descriptor in the index, and every descriptor of every manifest, names a blob whose
/// content matches its digest and size.
fn assert_layout_valid(store: &std::path::Path) -> Value {
    assert_eq!(
        json(&store.join("oci-layout")),
        serde_json::json!({"imageLayoutVersion": "1.0.0"})
    );
    let index = json(&store.join("index.json"));
    assert_eq!(index["schemaVersion"], 2);
    for d in index["manifests"].as_array().unwrap() {
        let bytes = blob(store, d["digest"].as_str().unwrap());
        assert_eq!(bytes.len() as u64, d["size"].as_u64().unwrap());
        let m: Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(m["mediaType"], "application/vnd.oci.image.manifest.v1+json");
        let config = &m["config"];
        assert_eq!(
            blob(store, config["digest"].as_str().unwrap()).len() as u64,
            config["size"].as_u64().unwrap()
        );
        for l in m["layers"].as_array().unwrap() {
            assert_eq!(
                blob(store, l["digest"].as_str().unwrap()).len() as u64,
                l["size"].as_u64().unwrap()
            );
        }
    }
    index
}

#[test]
fn candidate_is_a_wasm_artifact_with_receipts_as_referrers() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let m = module(tmp.path(), "good", GOOD);
    let s = submit(&store_path, &m, "insert_part@2.3.1").unwrap();
    let r = s.recorded.unwrap();
    let index = assert_layout_valid(&store_path);
    let entries = index["manifests"].as_array().unwrap();
    assert_eq!(
        entries.len(),
        4,
        "candidate + one receipt + its signed attestation + the signed submission"
    );
    assert_eq!(entries[3]["annotations"]["dev.airlock.kind"], "submission");
    let cand = &entries[0];
    assert_eq!(cand["digest"], r.candidate.manifest_digest.to_string());
    assert_eq!(
        cand["annotations"]["org.opencontainers.image.ref.name"],
        "insert-part-2.3.1-".to_owned() + &s.digest.unwrap().hex()[..12]
    );
    assert_eq!(cand["annotations"]["dev.airlock.status"], "awaiting-review");
    let manifest: Value =
        serde_json::from_slice(&blob(&store_path, &r.candidate.manifest_digest.to_string()))
            .unwrap();
    assert_eq!(manifest["config"]["mediaType"], WASM_CONFIG_MEDIA_TYPE);
    assert_eq!(manifest["layers"][0]["mediaType"], WASM_LAYER_MEDIA_TYPE);
    assert_eq!(
        manifest["layers"][0]["digest"],
        s.digest.unwrap().to_string()
    );
    assert_eq!(
        blob(&store_path, &s.digest.unwrap().to_string()),
        std::fs::read(&m).unwrap()
    );
    let ann = &manifest["annotations"];
    assert_eq!(ann["org.opencontainers.image.title"], "insert_part");
    assert_eq!(ann["org.opencontainers.image.version"], "2.3.1");
    assert!(ann["org.opencontainers.image.created"].is_string());
    assert_eq!(ann["dev.airlock.skill.name"], "insert_part");
    assert_eq!(ann["dev.airlock.skill.version"], "2.3.1");
    let config: Value = serde_json::from_slice(&blob(
        &store_path,
        manifest["config"]["digest"].as_str().unwrap(),
    ))
    .unwrap();
    assert_eq!(config["architecture"], "wasm");
    assert_eq!(config["layerDigests"][0], s.digest.unwrap().to_string());
    // The receipt: an artifact whose subject is the candidate manifest.
    let rec = &entries[1];
    assert_eq!(rec["artifactType"], RECEIPT_MEDIA_TYPE);
    let rm: Value =
        serde_json::from_slice(&blob(&store_path, rec["digest"].as_str().unwrap())).unwrap();
    assert_eq!(rm["artifactType"], RECEIPT_MEDIA_TYPE);
    assert_eq!(
        rm["subject"]["digest"],
        r.candidate.manifest_digest.to_string()
    );
    assert_eq!(rm["subject"]["size"], cand["size"]);
    assert_eq!(
        rm["config"]["mediaType"],
        "application/vnd.oci.empty.v1+json"
    );
    let receipt: Value = serde_json::from_slice(&blob(
        &store_path,
        rm["layers"][0]["digest"].as_str().unwrap(),
    ))
    .unwrap();
    assert_eq!(receipt["schema"], "airlock.receipt/v1");
    assert_eq!(receipt["gate"]["name"], "static-analysis");
    assert_eq!(receipt["verdict"], "pass");
    assert_eq!(
        receipt["actor"], "agent-7",
        "the receipt names the authenticated submitter"
    );
    assert_eq!(receipt["inputs"]["module"], s.digest.unwrap().to_string());
    assert!(receipt["started_at"].is_string() && receipt["ended_at"].is_string());
    // The in-toto wrapping names the module as the subject.
    let st = s.gates[0].statement();
    assert_eq!(st["_type"], "https://in-toto.io/Statement/v1");
    assert_eq!(
        st["subject"][0]["digest"]["sha256"],
        s.digest.unwrap().hex()
    );
    assert_eq!(st["predicate"]["gate"]["name"], "static-analysis");
    // No temporary file is left behind.
    assert!(
        tree(&store_path).iter().all(|f| !f.contains(".tmp-")),
        "{:?}",
        tree(&store_path)
    );
}

#[test]
fn a_tampered_blob_is_detected() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let m = module(tmp.path(), "good", GOOD);
    let s = submit(&store_path, &m, "echo@1.0.0").unwrap();
    let digest = s.digest.unwrap();
    let path = store_path.join("blobs/sha256").join(digest.hex());
    let store = Store::open(&store_path).unwrap();
    assert!(store.read_blob(&digest).is_ok());
    std::fs::write(&path, b"\0asm\x01\0\0\0").unwrap();
    let e = store.read_blob(&digest).unwrap_err().to_string();
    assert!(e.contains("does not match"), "{e}");
    // And a resubmission refuses to build on it (immutability: an existing blob must match).
    let e = submit(&store_path, &m, "echo@1.0.1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not match"), "{e}");
    // Digests from outside never become paths that leave the store: such a text is no
    // digest (so no `read_blob` argument), and no candidate is found by it.
    for outside in ["sha256:../../etc/passwd", "../index.json"] {
        assert!(outside.parse::<Digest>().is_err(), "{outside}");
        assert_eq!(store.find_candidate(outside).unwrap(), None, "{outside}");
    }
}

#[test]
fn two_concurrent_writers_are_both_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let mods: Vec<_> = (0..8)
        .map(|i| module(tmp.path(), &format!("m{i}"), &good_variant(i)))
        .collect();
    std::thread::scope(|s| {
        for (t, chunk) in mods.chunks(4).enumerate() {
            let store_path = &store_path;
            s.spawn(move || {
                for (i, m) in chunk.iter().enumerate() {
                    let r = submit(store_path, m, &format!("w{t}@1.0.{i}")).unwrap();
                    assert!(r.recorded.is_some());
                }
            });
        }
    });
    let index = assert_layout_valid(&store_path);
    // Each of the 8 candidates carries one receipt, one signed attestation and its signed
    // submission.
    assert_eq!(index["manifests"].as_array().unwrap().len(), 32);
    let store = Store::open(&store_path).unwrap();
    let mut ids: Vec<String> = store
        .candidates()
        .unwrap()
        .iter()
        .map(|c| format!("{}@{}", c.skill_name, c.skill_version))
        .collect();
    ids.sort();
    assert_eq!(
        ids,
        [
            "w0@1.0.0", "w0@1.0.1", "w0@1.0.2", "w0@1.0.3", "w1@1.0.0", "w1@1.0.1", "w1@1.0.2",
            "w1@1.0.3"
        ]
    );
    for c in store.candidates().unwrap() {
        assert_eq!(store.receipts(&c.manifest_digest).unwrap().len(), 1);
    }
}

#[test]
fn a_non_empty_directory_is_not_taken_for_a_store() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("notes.txt"), "mine").unwrap();
    let e = Store::open_or_init(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("not a store"), "{e}");
    assert!(!tmp.path().join("index.json").exists());
    let e = Store::open(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("not a store"), "{e}");
}

#[test]
fn a_status_annotation_that_is_no_candidate_status_is_a_store_error() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let m = module(tmp.path(), "m", GOOD);
    submit(&store_path, &m, "planner@1.0.0").unwrap();
    let store = Store::open(&store_path).unwrap();
    let c = store.candidates().unwrap().remove(0);
    assert_eq!(c.status, promotion::CandidateStatus::AwaitingReview);
    // Set and read back through the enum: the annotation is the kebab-case string.
    store
        .set_status(&c.manifest_digest, promotion::CandidateStatus::RolledBack)
        .unwrap();
    let index = json(&store_path.join("index.json"));
    let cand = index["manifests"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["annotations"]["dev.airlock.kind"] == "candidate")
        .unwrap();
    assert_eq!(cand["annotations"]["dev.airlock.status"], "rolled-back");
    assert_eq!(
        store.candidates().unwrap()[0].status,
        promotion::CandidateStatus::RolledBack
    );
    // Another writer's (or a tamperer's) status: every read of the candidates says so.
    let text = std::fs::read_to_string(store_path.join("index.json")).unwrap();
    for (bad, shown) in [
        ("approved", "approved"),
        ("evil\u{1b}[2J", "evil\\u{1b}[2J"),
    ] {
        let entry = serde_json::to_string(&serde_json::json!({"dev.airlock.status": bad})).unwrap();
        let tampered = text.replace(
            r#""dev.airlock.status":"rolled-back""#,
            entry.trim_matches(['{', '}']),
        );
        assert_ne!(tampered, text);
        std::fs::write(store_path.join("index.json"), tampered).unwrap();
        for e in [
            store.candidates().unwrap_err(),
            store
                .find_candidate(&c.manifest_digest.to_string())
                .unwrap_err(),
            Store::open(&store_path)
                .unwrap()
                .record_candidate(
                    b"other",
                    "planner",
                    "1.0.1",
                    promotion::CandidateStatus::AwaitingReview,
                    "x",
                    &[],
                )
                .unwrap_err(),
        ] {
            assert!(matches!(e, promotion::PromotionError::Store { .. }), "{e}");
            let e = e.to_string();
            assert_eq!(
                e,
                format!(
                    "store: index.json: candidate `{}`: unknown candidate status `{shown}` (expected one of awaiting-review, rejected, promoted, rolled-back)",
                    c.manifest_digest
                )
            );
        }
    }
}
