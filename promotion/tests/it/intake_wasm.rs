//! `.wasm` submissions: bundled guests, hostile modules, bad input.

use promotion::{Status, Store};

use crate::{GOOD, codes, module, submit, tree};

#[test]
fn each_bundled_guest_ends_awaiting_review() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../guests/wasm");
    let mut modules: Vec<_> = std::fs::read_dir(&dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "wasm"))
                .collect()
        })
        .unwrap_or_default();
    modules.sort();
    assert!(
        !modules.is_empty(),
        "no bundled guest modules in guests/wasm: run `cargo xtask build-guests` first"
    );
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    for m in &modules {
        let stem = m.file_stem().unwrap().to_string_lossy().into_owned();
        let s = submit(&store_path, m, &format!("{stem}@0.1.0")).unwrap();
        assert_eq!(s.status, Status::AwaitingReview, "{stem}: {:?}", codes(&s));
        let r = s.recorded.as_ref().unwrap();
        assert_eq!(r.candidate.status, "awaiting-review");
        assert_eq!(s.gates.len(), 1);
        assert_eq!(s.gates[0].gate.name, "static-analysis");
        let facts = &s.gates[0].facts["analysis"];
        assert!(
            facts["producers"]["processed-by"].is_array(),
            "{stem}: producers not recorded: {facts}"
        );
    }
    let store = Store::open(&store_path).unwrap();
    assert_eq!(store.candidates().unwrap().len(), modules.len());
}

#[test]
fn hostile_module_is_rejected_and_recorded_as_evidence() {
    let tmp = tempfile::tempdir().unwrap();
    let m = module(
        tmp.path(),
        "hostile",
        r#"(module
  (import "wasi_snapshot_preview1" "sock_send" (func (param i32 i32 i32 i32 i32) (result i32)))
  (import "env" "robot_move" (func))
  (memory 1 1 shared)
  (func $s) (start $s))"#,
    );
    let store_path = tmp.path().join("store");
    let s = submit(&store_path, &m, "grab@1.0.0").unwrap();
    assert_eq!(s.status, Status::Rejected);
    assert_eq!(
        codes(&s),
        [
            "forbidden-import",
            "forbidden-import",
            "missing-export",
            "missing-export",
            "start-section",
            "refused-feature"
        ]
    );
    let msgs: Vec<&str> = s.gates[0]
        .findings
        .iter()
        .map(|f| f.message.as_str())
        .collect();
    assert!(
        msgs[0].contains("`wasi_snapshot_preview1::sock_send`"),
        "{msgs:?}"
    );
    assert!(msgs[1].contains("`env::robot_move`"), "{msgs:?}");
    assert!(msgs[5].contains("shared-memory"), "{msgs:?}");
    assert!(s.cause.as_deref().unwrap().contains("forbidden-import"));
    let r = s.recorded.unwrap();
    assert_eq!(r.candidate.status, "rejected");
    let store = Store::open(&store_path).unwrap();
    let receipts = store.receipts(&r.candidate.manifest_digest).unwrap();
    assert_eq!(receipts.len(), 1);
    assert_eq!(receipts[0].verdict, promotion::Verdict::Reject);
    assert_eq!(receipts[0].subject.digest, s.digest);
}

#[test]
fn bad_input_leaves_the_store_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let good = module(tmp.path(), "good", GOOD);
    // Missing file: a usage error.
    let e = submit(&store_path, &tmp.path().join("absent.wasm"), "a@1.0.0").unwrap_err();
    assert!(matches!(e, promotion::PromotionError::Usage { .. }), "{e}");
    // Bad skill ids: usage errors, whatever the module.
    for bad in [
        "../x@1.0.0",
        "x@../1",
        "x/y@1",
        "X@1",
        "a@",
        "a",
        "a@1.0.0/..",
        "a__b@1",
        "@1",
    ] {
        let e = submit(&store_path, &good, bad).unwrap_err();
        assert!(
            matches!(e, promotion::PromotionError::Usage { .. }),
            "{bad}: {e}"
        );
        assert!(e.to_string().contains(bad), "{e}");
    }
    // Not wasm: refused, nothing recorded.
    let text = tmp.path().join("plan.py");
    std::fs::write(&text, "print('hello')\n").unwrap();
    let s = submit(&store_path, &text, "a@1.0.0").unwrap();
    assert_eq!(s.status, Status::Rejected);
    assert_eq!(codes(&s), ["not-wasm"]);
    assert!(s.recorded.is_none());
    // A directory that is not a crate: usage error.
    let e = submit(&store_path, tmp.path(), "a@1.0.0").unwrap_err();
    assert!(matches!(e, promotion::PromotionError::Usage { .. }), "{e}");
    assert!(!store_path.exists(), "{:?}", tree(&store_path));
    // With a store present, a refusal of bad input leaves every file as it was.
    submit(&store_path, &good, "a@1.0.0").unwrap();
    let before: Vec<(String, Vec<u8>)> = tree(&store_path)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(store_path.join(&f)).unwrap()))
        .collect();
    submit(&store_path, &good, "../a@1.0.0").unwrap_err();
    submit(&store_path, &text, "a@1.0.0").unwrap();
    let after: Vec<(String, Vec<u8>)> = tree(&store_path)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(store_path.join(&f)).unwrap()))
        .collect();
    assert_eq!(before, after);
}

#[test]
fn resubmitting_the_same_module_keeps_one_candidate() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let good = module(tmp.path(), "good", GOOD);
    let a = submit(&store_path, &good, "echo@1.0.0").unwrap();
    let b = submit(&store_path, &good, "echo@1.0.0").unwrap();
    let (ra, rb) = (a.recorded.unwrap(), b.recorded.unwrap());
    assert!(!ra.existed);
    assert!(rb.existed);
    assert_eq!(ra.candidate.manifest_digest, rb.candidate.manifest_digest);
    let store = Store::open(&store_path).unwrap();
    assert_eq!(store.candidates().unwrap().len(), 1);
    assert_eq!(
        store.receipts(&ra.candidate.manifest_digest).unwrap().len(),
        2
    );
    // Another version of the same module is another candidate.
    let c = submit(&store_path, &good, "echo@1.0.1").unwrap();
    assert_ne!(
        c.recorded.unwrap().candidate.manifest_digest,
        ra.candidate.manifest_digest
    );
    assert_eq!(store.candidates().unwrap().len(), 2);
    let found = store
        .find_candidate(&a.digest.unwrap().to_string())
        .unwrap()
        .unwrap();
    assert_eq!(found.skill_version, "1.0.1");
}

#[test]
fn a_skill_version_is_a_semantic_version() {
    let tmp = tempfile::tempdir().unwrap();
    let store_path = tmp.path().join("store");
    let good = module(tmp.path(), "good", GOOD);
    for (bad, why) in [
        (
            "a@1.0",
            "unexpected end of input while parsing minor version number",
        ),
        ("a@01.2.3", "invalid leading zero in major version number"),
        (
            "a@1",
            "unexpected end of input while parsing major version number",
        ),
        (
            "a@latest",
            "unexpected character 'l' while parsing major version number",
        ),
    ] {
        let e = submit(&store_path, &good, bad).unwrap_err();
        assert!(
            matches!(e, promotion::PromotionError::Usage { .. }),
            "{bad}: {e}"
        );
        assert_eq!(
            e.to_string(),
            format!(
                "invalid skill `{bad}`: the version must be {}: {why}",
                policy::skill_id::VERSION_FORM
            )
        );
    }
    assert!(!store_path.exists());
    for ok in ["a@1.0.0", "a@1.1.0-flawed", "a@2.0.0-rc.1+build.5"] {
        let s = submit(&store_path, &good, ok).unwrap();
        assert_eq!(s.status, Status::AwaitingReview, "{ok}");
        let id = promotion::SkillId::parse(ok).unwrap();
        assert_eq!(id.id(), ok);
    }
}
