//! Signed receipts, approvals, the registry and `verify`: the happy path, every refusal, and
//! every kind of tampering, each detected naming what is wrong.

use std::path::{Path, PathBuf};

use ed25519_dalek::SigningKey;
use policy::Digest;
use promotion::approval::{self, ApproveRequest, Refusal, ReviewError};
use promotion::attest::{self, DSSE_MEDIA_TYPE, Envelope, KIND_ATTESTATION};
use promotion::receipt::{GateFinding, GateRun, ReceiptSubject};
use promotion::registry;
use promotion::store::RECEIPT_MEDIA_TYPE;
use promotion::verify::verify;
use promotion::{Receipt, Store};
use time::OffsetDateTime;

const SUBMITTER: &str = "agent-7";

fn t0() -> OffsetDateTime {
    OffsetDateTime::from_unix_timestamp(1_800_000_000).unwrap()
}

fn hours(h: i64) -> time::Duration {
    time::Duration::hours(h)
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn demo_key() -> SigningKey {
    crate::test_key("demo-reviewer")
}

/// The repository's policies plus the test-only demo reviewer and submitters.
fn policies() -> policy::Policies {
    crate::policies()
}

/// [`policies`] with `extra` appended to `authority.toml`.
fn policies_with_authority(extra: &str) -> policy::Policies {
    crate::policies_with_authority(extra)
}

struct Fixture {
    _dir: tempfile::TempDir,
    path: PathBuf,
    store: Store,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("store");
    let store = Store::open_or_init(&path).unwrap();
    Fixture {
        _dir: dir,
        path,
        store,
    }
}

fn receipt(
    module: &[u8],
    skill: &str,
    gate: &str,
    finding: Option<GateFinding>,
    actor: &str,
) -> Receipt {
    let subject = ReceiptSubject {
        skill: skill.to_owned(),
        digest: Some(Digest::of(module)),
    };
    let mut g = GateRun::start(gate, "1");
    g.input("module", Digest::of(module));
    if let Some(f) = finding {
        g.finding(f);
    }
    g.finish(&subject, actor)
}

/// Records `module` as `name@version` with one passing gate (or `finding`), signs its receipts
/// (unless `sign` is false) and returns the module digest.
fn candidate_with(
    f: &Fixture,
    module: &[u8],
    id: &str,
    finding: Option<GateFinding>,
    actor: &str,
    sign: bool,
) -> String {
    let (name, version) = id.split_once('@').unwrap();
    let mut rs = vec![receipt(module, id, "static-analysis", None, actor)];
    for gate in approval::POST_INTAKE_GATES {
        let f = if gate == "property-tests" {
            finding.clone()
        } else {
            None
        };
        rs.push(receipt(module, id, gate, f, actor));
    }
    let status = if rs.iter().all(|r| r.verdict == promotion::Verdict::Pass) {
        promotion::CandidateStatus::AwaitingReview
    } else {
        promotion::CandidateStatus::Rejected
    };
    let rec = f
        .store
        .record_candidate(module, name, version, status, actor, &rs)
        .unwrap();
    // Signed by the actor's own test key, as `submit` does.
    let who = crate::submitter(&policies(), actor);
    promotion::submitter::attach_submission(
        &f.store,
        &rec.candidate,
        &who,
        "module",
        &Digest::of(module),
    )
    .unwrap();
    if sign {
        let a = attest::attest_candidate(&f.store, &rec.candidate.manifest_digest).unwrap();
        assert_eq!(a.len(), rs.len());
    }
    rec.candidate.module_digest.to_string()
}

fn candidate(f: &Fixture, module: &[u8], id: &str) -> String {
    candidate_with(f, module, id, None, SUBMITTER, true)
}

#[allow(clippy::too_many_arguments)] // one helper for every refusal case
fn approve_as(
    f: &Fixture,
    p: &policy::Policies,
    digest: &str,
    reviewer: &str,
    key: &SigningKey,
    classes: &[&str],
    now: OffsetDateTime,
    expires: OffsetDateTime,
) -> Result<approval::Approved, ReviewError> {
    approval::approve(
        &f.store,
        p,
        &ApproveRequest {
            digest,
            reviewer,
            key,
            expires_at: expires,
            risk_classes: classes.iter().map(|s| (*s).to_owned()).collect(),
            now,
            stage: Stage::Replay,
        },
    )
}

fn approve(f: &Fixture, digest: &str) -> approval::Approved {
    approve_as(
        f,
        &policies(),
        digest,
        "demo-reviewer",
        &demo_key(),
        &[],
        t0(),
        t0() + hours(8),
    )
    .unwrap()
}

fn refusal(r: Result<impl std::fmt::Debug, ReviewError>) -> Refusal {
    match r {
        Err(ReviewError::Refused(r)) => r,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

fn promote(
    f: &Fixture,
    digest: &str,
    at: OffsetDateTime,
) -> Result<registry::Appended, ReviewError> {
    registry::promote(&f.store, &policies(), digest, "promoter", at)
}

fn verified(f: &Fixture) -> promotion::verify::VerifyReport {
    verify(&f.store, &policies()).unwrap()
}

fn assert_bad(f: &Fixture, kind: &str, needle: &str) -> promotion::verify::Problem {
    let r = verified(f);
    assert!(!r.ok, "verify passed but should have found {kind} {needle}");
    assert!(r.first_bad.is_some());
    r.problems
        .iter()
        .find(|p| p.kind == kind && (p.name.contains(needle) || p.message.contains(needle)))
        .cloned()
        .unwrap_or_else(|| panic!("no {kind} problem naming `{needle}` in {:#?}", r.problems))
}

fn blob_path(f: &Fixture, digest: &Digest) -> PathBuf {
    f.path.join("blobs/sha256").join(digest.hex())
}

fn receipt_blob(f: &Fixture, digest: &str) -> Digest {
    let c = f.store.find_candidate(digest).unwrap().unwrap();
    attest::stored_receipts(&f.store, &c.manifest_digest).unwrap()[0].blob
}

// ---- signed receipts ----

#[test]
fn every_receipt_is_a_signed_in_toto_statement_about_the_module() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    let c = f.store.find_candidate(&d).unwrap().unwrap();
    let key = attest::pipeline_public_key(&f.store).unwrap().unwrap();
    let envs = attest::stored_envelopes(&f.store, &c.manifest_digest, KIND_ATTESTATION).unwrap();
    // static-analysis + the seven gates after intake.
    assert_eq!(envs.len(), 1 + approval::POST_INTAKE_GATES.len());
    let mut types = Vec::new();
    for e in &envs {
        assert_eq!(e.envelope.payload_type, "application/vnd.in-toto+json");
        assert_eq!(e.envelope.signatures[0].keyid, attest::keyid(&key));
        let s = e.envelope.verified_statement(&key).unwrap();
        assert_eq!(s.statement_type, "https://in-toto.io/Statement/v1");
        assert_eq!(s.subject_digest(), Some(d.parse().unwrap()));
        assert_eq!(s.subject[0].name, "planner@1.0.0");
        types.push(s.predicate_type.clone());
    }
    types.sort();
    types.dedup();
    assert_eq!(
        types,
        [
            "https://in-toto.io/attestation/test-result/v0.1",
            "https://slsa.dev/verification_summary/v1"
        ]
    );
    // Idempotent: signing again adds nothing.
    attest::attest_candidate(&f.store, &c.manifest_digest).unwrap();
    assert_eq!(
        attest::stored_envelopes(&f.store, &c.manifest_digest, KIND_ATTESTATION)
            .unwrap()
            .len(),
        envs.len()
    );
    // The pipeline key is made once per store and kept there, private.
    let meta = std::fs::metadata(f.path.join("keys/pipeline.ed25519")).unwrap();
    use std::os::unix::fs::PermissionsExt;
    assert_eq!(meta.permissions().mode() & 0o777, 0o600);
    assert!(verified(&f).ok, "{:#?}", verified(&f).problems);
}

// ---- approvals ----

#[test]
fn approval_is_bound_to_digest_skill_classes_and_expiry() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    let a = approve_as(
        &f,
        &policies(),
        &d,
        "demo-reviewer",
        &demo_key(),
        &["observe", "free_motion"],
        t0(),
        t0() + hours(2),
    )
    .unwrap();
    assert_eq!(a.approval.implementation_digest, d);
    assert_eq!(a.approval.skill, "planner@1.0.0");
    assert_eq!(a.approval.risk_classes, ["observe", "free_motion"]);
    assert_eq!(a.approval.expires_at, approval::rfc3339(t0() + hours(2)));
    assert_eq!(a.approval.submitter, SUBMITTER);
    // Default: every risk class of the cell registry.
    let b = approve(&f, &d);
    assert_eq!(
        b.approval.risk_classes,
        ["observe", "free_motion", "contact_bounded"]
    );
}

#[test]
fn approval_refusals_name_the_reason() {
    let f = fixture();
    let p = policies();
    let key = demo_key();
    let good = candidate(&f, b"good", "planner@1.0.0");
    let other_key = SigningKey::from_bytes(&[3; 32]);
    let (now, later) = (t0(), t0() + hours(1));

    let r = refusal(approve_as(
        &f,
        &p,
        &good,
        "mallory",
        &other_key,
        &[],
        now,
        later,
    ));
    assert_eq!(r.code, "reviewer-unknown");
    assert!(r.message.contains("`mallory`"), "{r}");

    let r = refusal(approve_as(
        &f,
        &p,
        &good,
        "demo-reviewer",
        &other_key,
        &[],
        now,
        later,
    ));
    assert_eq!(r.code, "key-mismatch");

    let r = refusal(approve_as(
        &f,
        &p,
        &good,
        "demo-reviewer",
        &key,
        &[],
        now,
        now - hours(1),
    ));
    assert_eq!(r.code, "approval-expired");

    let r = refusal(approve_as(
        &f,
        &p,
        &good,
        "demo-reviewer",
        &key,
        &["teleport"],
        now,
        later,
    ));
    assert_eq!(r.code, "unknown-risk-class");

    let r = refusal(approve_as(
        &f,
        &p,
        "sha256:00",
        "demo-reviewer",
        &key,
        &[],
        now,
        later,
    ));
    assert_eq!(r.code, "unknown-candidate");

    // Self-approval: the reviewer submitted it.
    let own = candidate_with(&f, b"own", "planner@1.1.0", None, "demo-reviewer", true);
    let r = refusal(approve_as(
        &f,
        &p,
        &own,
        "demo-reviewer",
        &key,
        &[],
        now,
        later,
    ));
    assert_eq!(r.code, "self-approval");

    // Any non-pass gate, not_measured included.
    let nm = candidate_with(
        &f,
        b"nm",
        "planner@1.2.0",
        Some(GateFinding::not_measured(
            "cargo-deny-missing",
            "cargo-deny not installed",
        )),
        SUBMITTER,
        true,
    );
    let r = refusal(approve_as(
        &f,
        &p,
        &nm,
        "demo-reviewer",
        &key,
        &[],
        now,
        later,
    ));
    assert_eq!(r.code, "gate-not-passed");
    assert!(r.message.contains("not_measured"), "{r}");

    // Unsigned receipts.
    let unsigned = candidate_with(&f, b"unsigned", "planner@1.3.0", None, SUBMITTER, false);
    let r = refusal(approve_as(
        &f,
        &p,
        &unsigned,
        "demo-reviewer",
        &key,
        &[],
        now,
        later,
    ));
    assert_eq!(r.code, "unsigned-receipt");

    // A reviewer outside the authority table for a risk class.
    let observer = SigningKey::from_bytes(&[5; 32]);
    let scoped = policies_with_authority(&format!(
        "[[reviewer]]\nname = \"observer\"\npublic_key = \"{}\"\nrisk_classes = [\"observe\"]\n",
        attest::key_hex(&observer.verifying_key())
    ));
    approve_as(
        &f,
        &scoped,
        &good,
        "observer",
        &observer,
        &["observe"],
        now,
        later,
    )
    .unwrap();
    let r = refusal(approve_as(
        &f,
        &scoped,
        &good,
        "observer",
        &observer,
        &["contact_bounded"],
        now,
        later,
    ));
    assert_eq!(r.code, "reviewer-scope");
    assert!(r.message.contains("contact_bounded"), "{r}");
}

#[test]
fn reviewer_table_is_validated() {
    let bad = |extra: &str| {
        let read = |n: &str| std::fs::read_to_string(repo().join("policies").join(n)).unwrap();
        let sources: Vec<(&str, String)> = policy::FILES
            .iter()
            .map(|n| {
                (
                    *n,
                    if *n == "authority.toml" {
                        format!("{}\n{extra}", read(n))
                    } else {
                        read(n)
                    },
                )
            })
            .collect();
        policy::Policies::from_sources("test", &sources)
            .unwrap_err()
            .to_string()
    };
    let e = bad("[[reviewer]]\nname = \"x\"\npublic_key = \"abc\"\nrisk_classes = [\"observe\"]\n");
    assert!(e.contains("public_key"), "{e}");
    let e = bad(&format!(
        "[[reviewer]]\nname = \"x\"\npublic_key = \"{}\"\nrisk_classes = []\n",
        "ab".repeat(32)
    ));
    assert!(e.contains("risk_classes"), "{e}");
    let e = bad(&format!(
        "[[reviewer]]\nname = \"x\"\npublic_key = \"{}\"\nrisk_classes = [\"observe\"]\n\n[[reviewer]]\nname = \"x\"\npublic_key = \"{}\"\nrisk_classes = [\"observe\"]\n",
        "ab".repeat(32),
        "cd".repeat(32)
    ));
    assert!(e.contains("defined twice"), "{e}");
}

// ---- registry ----

#[test]
fn promote_appends_a_chained_entry_and_verify_passes() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    let r = refusal(promote(&f, &d, t0()));
    assert_eq!(r.code, "approval-missing");
    let a = approve(&f, &d);
    let e = promote(&f, &d, t0() + hours(1)).unwrap();
    assert_eq!(e.entry.seq, 0);
    assert_eq!(e.entry.prev, registry::GENESIS);
    assert_eq!(e.entry.implementation_digest, d);
    assert_eq!(e.entry.schema_version, registry::PLANNER_SCHEMA_VERSION);
    assert_eq!(e.entry.approval.approval_id, a.approval.approval_id);
    assert_eq!(
        e.entry.receipts.len(),
        1 + approval::POST_INTAKE_GATES.len()
    );
    assert_eq!(
        e.entry.attestations.len(),
        1 + approval::POST_INTAKE_GATES.len()
    );
    assert_eq!(e.entry.rollback_target, None);
    let d2 = candidate(&f, b"module-b", "planner@1.1.0");
    approve(&f, &d2);
    let e2 = promote(&f, &d2, t0() + hours(2)).unwrap();
    assert_eq!(e2.entry.prev, e.hash);
    assert_eq!(e2.entry.rollback_target.as_deref(), Some("1.0.0"));
    let r = verified(&f);
    assert!(r.ok, "{:#?}", r.problems);
    assert_eq!(r.entries, 2);
    let list = registry::list(&f.store).unwrap();
    assert_eq!(list[0].current.as_deref(), Some("1.1.0"));
    assert_eq!(
        list[0].versions[1].status,
        registry::VersionStatus::Superseded
    );
    assert_eq!(
        f.store.find_candidate(&d).unwrap().unwrap().status,
        "promoted"
    );
}

#[test]
fn a_version_is_immutable() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    approve(&f, &d);
    promote(&f, &d, t0() + hours(1)).unwrap();
    let r = refusal(promote(&f, &d, t0() + hours(1)));
    assert_eq!(r.code, "already-promoted");
    let other = candidate(&f, b"module-z", "planner@1.0.0");
    approve(&f, &other);
    let r = refusal(promote(&f, &other, t0() + hours(1)));
    assert_eq!(r.code, "version-immutable");
    assert!(r.message.contains(&d), "{r}");
    assert!(verified(&f).ok);
}

#[test]
fn expired_approval_is_refused_at_promote() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    approve_as(
        &f,
        &policies(),
        &d,
        "demo-reviewer",
        &demo_key(),
        &[],
        t0(),
        t0() + hours(1),
    )
    .unwrap();
    let r = refusal(promote(&f, &d, t0() + hours(2)));
    assert_eq!(r.code, "approval-expired");
    // The same approval was fine in time.
    promote(&f, &d, t0() + hours(1) - time::Duration::minutes(1)).unwrap();
    assert!(verified(&f).ok);
}

#[test]
fn an_approval_for_another_digest_does_not_count() {
    let f = fixture();
    let a = candidate(&f, b"module-a", "planner@1.0.0");
    let b = candidate(&f, b"module-b", "planner@2.0.0");
    let approved_b = approve(&f, &b);
    // Copy B's signed approval onto A.
    let bytes = std::fs::read(blob_path(&f, &approved_b.envelope)).unwrap();
    let ca = f.store.find_candidate(&a).unwrap().unwrap();
    let moved = f
        .store
        .attach(
            &ca.manifest_digest,
            approval::KIND_APPROVAL,
            DSSE_MEDIA_TYPE,
            &bytes,
        )
        .unwrap();
    let r = refusal(promote(&f, &a, t0() + hours(1)));
    assert_eq!(r.code, "approval-scope");
    assert!(r.message.contains(&b), "{r}");
    let p = assert_bad(&f, "approval", &moved.to_string());
    assert!(p.message.contains("approval-scope"), "{p}");
}

#[test]
fn forged_approvals_are_detected() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    let good = approve(&f, &d);
    let c = f.store.find_candidate(&d).unwrap().unwrap();
    // Same signature, widened payload (a later expiry).
    let env: Envelope =
        serde_json::from_slice(&std::fs::read(blob_path(&f, &good.envelope)).unwrap()).unwrap();
    let payload = String::from_utf8(env.payload_bytes().unwrap()).unwrap();
    let widened = payload.replace(&good.approval.expires_at, "2099-01-01T00:00:00Z");
    assert_ne!(widened, payload);
    let forged = Envelope {
        payload: attest::b64_encode(widened.as_bytes()),
        ..env.clone()
    };
    let forged_m = f
        .store
        .attach(
            &c.manifest_digest,
            approval::KIND_APPROVAL,
            DSSE_MEDIA_TYPE,
            &forged.to_bytes().unwrap(),
        )
        .unwrap();
    let p = assert_bad(&f, "approval", &forged_m.to_string());
    assert!(p.message.contains("does not verify"), "{p}");

    // Signed by a key that is not the reviewer's registered one, naming that key.
    let f2 = fixture();
    let d2 = candidate(&f2, b"module-a", "planner@1.0.0");
    let c2 = f2.store.find_candidate(&d2).unwrap().unwrap();
    let mallory = SigningKey::from_bytes(&[4; 32]);
    let mut ap = good.approval.clone();
    ap.candidate = c2.manifest_digest;
    ap.implementation_digest = d2.parse().unwrap();
    ap.reviewer_key = attest::key_hex(&mallory.verifying_key());
    let st = attest::Statement::about(
        "planner@1.0.0",
        &ap.implementation_digest,
        approval::APPROVAL_PREDICATE,
        serde_json::to_value(&ap).unwrap(),
    )
    .unwrap();
    let env = attest::sign_envelope(
        &mallory,
        attest::IN_TOTO_PAYLOAD_TYPE,
        &promotion::store::canonical_json(&st).unwrap(),
    );
    let m = f2
        .store
        .attach(
            &c2.manifest_digest,
            approval::KIND_APPROVAL,
            DSSE_MEDIA_TYPE,
            &env.to_bytes().unwrap(),
        )
        .unwrap();
    let r = refusal(promote(&f2, &d2, t0() + hours(1)));
    assert_eq!(r.code, "key-mismatch");
    let p = {
        let rep = verify(&f2.store, &policies()).unwrap();
        rep.problems.into_iter().find(|p| m == p.name).unwrap()
    };
    assert!(p.message.contains("key-mismatch"), "{p}");
}

/// The DSSE keyid is a hint: an approval whose envelope has no keyid, an empty or a foreign
/// one, or fields DSSE does not define, verifies by the reviewer's registered key; one signed
/// by another key is refused whatever keyid it names.
#[test]
fn approvals_verify_by_the_registered_key_not_the_keyid() {
    let f = fixture();
    let d = candidate(&f, b"module-a", "planner@1.0.0");
    let good = approve(&f, &d);
    let c = f.store.find_candidate(&d).unwrap().unwrap();
    let bytes = std::fs::read(blob_path(&f, &good.envelope)).unwrap();
    let check = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        edit(&mut v);
        let m = f
            .store
            .attach(
                &c.manifest_digest,
                approval::KIND_APPROVAL,
                DSSE_MEDIA_TYPE,
                &serde_json::to_vec(&v).unwrap(),
            )
            .unwrap();
        let stored =
            attest::stored_envelopes(&f.store, &c.manifest_digest, approval::KIND_APPROVAL)
                .unwrap()
                .into_iter()
                .find(|e| e.manifest == m)
                .unwrap();
        approval::check_approval(&f.store, &policies(), &c, &stored, t0() + hours(1))
    };
    type Edit<'a> = &'a dyn Fn(&mut serde_json::Value);
    let cases: [(&str, Edit<'_>); 4] = [
        ("no keyid", &|v| {
            v["signatures"][0].as_object_mut().unwrap().remove("keyid");
        }),
        ("empty keyid", &|v| v["signatures"][0]["keyid"] = "".into()),
        ("a wrong keyid", &|v| {
            v["signatures"][0]["keyid"] =
                attest::keyid(&crate::test_key("agent-8").verifying_key()).into();
        }),
        ("unknown fields", &|v| {
            v["signatures"][0]["extension"] = serde_json::json!({"kind": "x"});
            v["extra"] = true.into();
        }),
    ];
    for (name, edit) in cases {
        let a = check(edit).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert_eq!(a, good.approval, "{name}");
    }
    // Promote takes such an approval as any other.
    promote(&f, &d, t0() + hours(1)).unwrap();
    assert!(verified(&f).ok, "{:#?}", verified(&f).problems);

    // Another key signs the same approval (naming the reviewer's key and keyid): refused.
    let mallory = SigningKey::from_bytes(&[4; 32]);
    let env: Envelope = serde_json::from_slice(&bytes).unwrap();
    let forged = attest::sign_envelope(&mallory, &env.payload_type, &env.payload_bytes().unwrap());
    let forged_keyid = attest::keyid(&demo_key().verifying_key());
    let r = refusal(check(&|v| {
        v["signatures"][0]["sig"] = forged.signatures[0].sig.clone().into();
        v["signatures"][0]["keyid"] = forged_keyid.clone().into();
    }));
    assert_eq!(r.code, "approval-signature", "{r}");
    assert!(r.message.contains("does not verify"), "{r}");
}

#[test]
fn rollback_appends_and_never_returns_to_a_bad_version() {
    let f = fixture();
    let d1 = candidate(&f, b"v1", "planner@1.0.0");
    approve(&f, &d1);
    promote(&f, &d1, t0() + hours(1)).unwrap();
    let r = refusal(registry::rollback(
        &f.store,
        "planner",
        None,
        "ops",
        t0() + hours(2),
    ));
    assert_eq!(r.code, "no-rollback-target");
    let d2 = candidate(&f, b"v2", "planner@1.1.0");
    approve(&f, &d2);
    promote(&f, &d2, t0() + hours(2)).unwrap();
    let back = registry::rollback(&f.store, "planner", None, "ops", t0() + hours(3)).unwrap();
    assert_eq!(back.entry.version, "1.0.0");
    assert_eq!(back.entry.implementation_digest, d1);
    assert_eq!(back.entry.marked_bad.as_deref(), Some("1.1.0"));
    assert_eq!(back.entry.seq, 2);
    let r = refusal(registry::rollback(
        &f.store,
        "planner",
        Some("1.1.0"),
        "ops",
        t0() + hours(3),
    ));
    assert_eq!(r.code, "marked-bad");
    let r = refusal(promote(&f, &d2, t0() + hours(3)));
    assert_eq!(r.code, "marked-bad");
    let list = registry::list(&f.store).unwrap();
    assert_eq!(list[0].current.as_deref(), Some("1.0.0"));
    let statuses: Vec<_> = list[0]
        .versions
        .iter()
        .map(|v| (v.version.as_str(), v.status))
        .collect();
    assert_eq!(
        statuses,
        [
            ("1.1.0", registry::VersionStatus::Bad),
            ("1.0.0", registry::VersionStatus::Current)
        ]
    );
    // Roll forward with a new version, then back to 1.0.0 explicitly.
    let d3 = candidate(&f, b"v3", "planner@1.2.0");
    approve(&f, &d3);
    let e3 = promote(&f, &d3, t0() + hours(4)).unwrap();
    assert_eq!(e3.entry.rollback_target.as_deref(), Some("1.0.0"));
    registry::rollback(&f.store, "planner", Some("1.0.0"), "ops", t0() + hours(5)).unwrap();
    let r = verified(&f);
    assert!(r.ok, "{:#?}", r.problems);
    assert_eq!(r.entries, 5);
}

// ---- tampering ----

fn promoted_store() -> (Fixture, String, String) {
    let f = fixture();
    let d1 = candidate(&f, b"v1", "planner@1.0.0");
    approve(&f, &d1);
    promote(&f, &d1, t0() + hours(1)).unwrap();
    let d2 = candidate(&f, b"v2", "planner@1.1.0");
    approve(&f, &d2);
    promote(&f, &d2, t0() + hours(2)).unwrap();
    let d3 = candidate(&f, b"v3", "planner@1.2.0");
    approve(&f, &d3);
    promote(&f, &d3, t0() + hours(3)).unwrap();
    assert!(verified(&f).ok);
    (f, d1, d2)
}

#[test]
fn changed_blob_is_named() {
    let (f, d1, _) = promoted_store();
    std::fs::write(blob_path(&f, &d1.parse().unwrap()), b"another module").unwrap();
    let p = assert_bad(&f, "blob", &d1);
    assert_eq!(p.name, d1);
    assert!(p.message.contains("changed"), "{p}");
}

#[test]
fn changed_receipt_is_named() {
    let (f, d1, _) = promoted_store();
    let blob = receipt_blob(&f, &d1);
    let text = std::fs::read_to_string(blob_path(&f, &blob)).unwrap();
    std::fs::write(blob_path(&f, &blob), text.replace("\"pass\"", "\"reject\"")).unwrap();
    let p = assert_bad(&f, "blob", &blob.to_string());
    assert_eq!(p.name, blob.to_string());
    // A new receipt slipped in beside the signed ones has no pipeline signature.
    let (f, d1, _) = promoted_store();
    let c = f.store.find_candidate(&d1).unwrap().unwrap();
    let forged = receipt(b"v1", "planner@1.0.0", "held-out-replay", None, SUBMITTER);
    let m = f
        .store
        .attach(
            &c.manifest_digest,
            "receipt",
            RECEIPT_MEDIA_TYPE,
            &forged.to_bytes().unwrap(),
        )
        .unwrap();
    let p = assert_bad(&f, "receipt", &m.to_string());
    assert!(p.message.contains("no valid pipeline signature"), "{p}");
}

#[test]
fn forged_attestation_signature_is_named() {
    let (f, d1, _) = promoted_store();
    let c = f.store.find_candidate(&d1).unwrap().unwrap();
    let env = &attest::stored_envelopes(&f.store, &c.manifest_digest, KIND_ATTESTATION).unwrap()[0];
    let mut forged = env.envelope.clone();
    forged.signatures[0].sig = attest::b64_encode(&[0u8; 64]);
    let m = f
        .store
        .attach(
            &c.manifest_digest,
            KIND_ATTESTATION,
            DSSE_MEDIA_TYPE,
            &forged.to_bytes().unwrap(),
        )
        .unwrap();
    let p = assert_bad(&f, "attestation", &m.to_string());
    assert!(p.message.contains("does not verify"), "{p}");
}

fn log_lines(f: &Fixture) -> Vec<String> {
    std::fs::read_to_string(f.path.join(registry::LOG_FILE))
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect()
}

fn write_log(f: &Fixture, lines: &[String]) {
    std::fs::write(
        f.path.join(registry::LOG_FILE),
        lines.iter().map(|l| format!("{l}\n")).collect::<String>(),
    )
    .unwrap();
}

#[test]
fn reordered_registry_lines_are_named() {
    let (f, _, _) = promoted_store();
    let mut lines = log_lines(&f);
    lines.swap(0, 1);
    write_log(&f, &lines);
    let p = assert_bad(&f, "registry", "registry.jsonl:1");
    assert_eq!(p.name, "registry.jsonl:1");
    assert!(p.message.contains("seq"), "{p}");
}

#[test]
fn deleted_registry_lines_are_named() {
    let (f, _, _) = promoted_store();
    let mut lines = log_lines(&f);
    lines.remove(1);
    write_log(&f, &lines);
    let p = assert_bad(&f, "registry", "registry.jsonl:2");
    assert_eq!(p.name, "registry.jsonl:2");
    // Cutting the last line off is seen through the head.
    let (f, _, _) = promoted_store();
    let mut lines = log_lines(&f);
    lines.pop();
    write_log(&f, &lines);
    let p = assert_bad(&f, "registry", "registry.head");
    assert!(p.message.contains("cut off"), "{p}");
    // And nothing is appended to a registry that does not verify.
    let d = candidate(&f, b"v9", "planner@9.0.0");
    approve(&f, &d);
    assert_eq!(
        refusal(promote(&f, &d, t0() + hours(4))).code,
        "registry-tampered"
    );
}

#[test]
fn edited_registry_line_is_named() {
    let (f, d1, d2) = promoted_store();
    // Point the first entry at another module: the chain breaks at the next line.
    let mut lines = log_lines(&f);
    lines[0] = lines[0].replace(&d1, &d2);
    write_log(&f, &lines);
    let p = assert_bad(&f, "registry", "registry.jsonl:2");
    assert!(p.message.contains("prev"), "{p}");
    // Edit the last line and its head together: the entry no longer matches the store.
    let (f, _, _) = promoted_store();
    let mut lines = log_lines(&f);
    let last = lines.pop().unwrap();
    let mut e: registry::Entry = serde_json::from_str(&last).unwrap();
    e.approval.reviewer = "someone-else".to_owned();
    let line = String::from_utf8(promotion::store::canonical_json(&e).unwrap()).unwrap();
    let head = registry::Head {
        seq: e.seq,
        hash: Digest::of(line.as_bytes()).to_string(),
    };
    lines.push(line);
    write_log(&f, &lines);
    std::fs::write(
        f.path.join(registry::HEAD_FILE),
        serde_json::to_vec(&head).unwrap(),
    )
    .unwrap();
    let p = assert_bad(&f, "registry", "registry.jsonl:3");
    assert!(p.message.contains("someone-else"), "{p}");
}

// ---- crash safety and concurrency ----

#[test]
fn an_interrupted_promote_leaves_a_registry_that_verifies() {
    let (f, _, _) = promoted_store();
    // Crash after the log was renamed into place but before the head: head one behind.
    let lines = log_lines(&f);
    let prev = lines.get(lines.len() - 2).unwrap();
    let head = registry::Head {
        seq: (lines.len() - 2) as u64,
        hash: Digest::of(prev.as_bytes()).to_string(),
    };
    std::fs::write(
        f.path.join(registry::HEAD_FILE),
        promotion::store::canonical_json(&head).unwrap(),
    )
    .unwrap();
    // Crash while writing a temporary file (log, head or a blob).
    std::fs::write(f.path.join(".tmp-1-0-registry.jsonl"), b"{\"partial").unwrap();
    std::fs::write(f.path.join("blobs/sha256/.tmp-1-1-abc"), b"partial").unwrap();
    let r = verified(&f);
    assert!(r.ok, "{:#?}", r.problems);
    assert!(
        r.notes.iter().any(|n| n.contains("interrupted")),
        "{:?}",
        r.notes
    );
    // The next promote repairs the head.
    let d = candidate(&f, b"v4", "planner@1.3.0");
    approve(&f, &d);
    promote(&f, &d, t0() + hours(4)).unwrap();
    let r = verified(&f);
    assert!(
        r.ok && r.notes.iter().all(|n| !n.contains("registry.head")),
        "{r:#?}"
    );
    // Crash after approval/attestation blobs were written but before the entry: nothing lost.
    let d = candidate(&f, b"v5", "planner@1.4.0");
    approve(&f, &d);
    assert!(verified(&f).ok);
}

#[test]
fn concurrent_promotes_are_serialized() {
    let f = fixture();
    let digests: Vec<String> = (0..4)
        .map(|i| {
            let d = candidate(
                &f,
                format!("module-{i}").as_bytes(),
                &format!("planner@1.{i}.0"),
            );
            approve(&f, &d);
            d
        })
        .collect();
    let path = f.path.clone();
    std::thread::scope(|s| {
        for d in &digests {
            let path = path.clone();
            s.spawn(move || {
                let store = Store::open(&path).unwrap();
                registry::promote(&store, &policies(), d, "promoter", t0() + hours(1)).unwrap();
            });
        }
    });
    let r = verified(&f);
    assert!(r.ok, "{:#?}", r.problems);
    assert_eq!(r.entries, 4);
    let (entries, lags) = registry::check_chain(&registry::read_log(&f.store).unwrap()).unwrap();
    assert!(!lags);
    let mut promoted: Vec<_> = entries.iter().map(|e| e.implementation_digest).collect();
    promoted.sort();
    let mut want = digests.clone();
    want.sort();
    assert_eq!(promoted, want);
    // Every entry's rollback target is the one before it.
    for w in entries.windows(2) {
        assert_eq!(w[1].rollback_target.as_deref(), Some(w[0].version.as_str()));
    }
}

// ---- a store for the independent DSSE check (.ci/verify_dsse.py) ----

/// Builds a store with promoted, rolled-back, rejected and unsigned-free candidates and checks
/// it verifies. With `AIRLOCK_KEEP_STORE=DIR` the store is copied to DIR so CI can check it with
/// an independent DSSE implementation (`python3 .ci/verify_dsse.py DIR`).
#[test]
fn dsse_fixture_store() {
    let (f, _, _) = promoted_store();
    registry::rollback(&f.store, "planner", None, "ops", t0() + hours(4)).unwrap();
    candidate_with(
        &f,
        b"rejected",
        "planner@3.0.0",
        Some(GateFinding::reject(
            "non-reproducible-build",
            "two builds differ",
        )),
        SUBMITTER,
        true,
    );
    let r = verified(&f);
    assert!(r.ok, "{:#?}", r.problems);
    assert_eq!(r.attestations, 4 * (1 + approval::POST_INTAKE_GATES.len()));
    assert_eq!(r.approvals, 3);
    if let Some(dir) = std::env::var_os("AIRLOCK_KEEP_STORE") {
        crate::copy_tree(&f.path, Path::new(&dir));
    }
}

// ---- evidence stages ----------------------------------------------------------------------

use promotion::stage::{Stage, StageStatus};

fn approve_at(f: &Fixture, digest: &str, stage: Stage) -> Result<approval::Approved, ReviewError> {
    approval::approve(
        &f.store,
        &policies(),
        &ApproveRequest {
            digest,
            reviewer: "demo-reviewer",
            key: &demo_key(),
            expires_at: t0() + hours(8),
            risk_classes: Vec::new(),
            now: t0(),
            stage,
        },
    )
}

/// Attaches a `shadow` receipt (passing, or with `finding`) to the candidate and signs it with
/// the pipeline key, as `airlock shadow` does.
fn shadowed(f: &Fixture, module: &[u8], id: &str, finding: Option<GateFinding>) {
    let (name, version) = id.split_once('@').unwrap();
    let subject = ReceiptSubject {
        skill: id.to_owned(),
        digest: Some(Digest::of(module)),
    };
    let mut g = GateRun::start("shadow", "1");
    g.input("log", Digest::of(b"log"))
        .input("policies", Digest::of(b"p"));
    g.fact("requests", 64u64).fact("same", 60u64);
    if let Some(x) = finding {
        g.finding(x);
    }
    let r = g.finish(&subject, "airlock-shadow");
    let rec = f
        .store
        .record_candidate(
            module,
            name,
            version,
            promotion::CandidateStatus::AwaitingReview,
            "airlock-shadow",
            &[r],
        )
        .unwrap();
    attest::attest_candidate(&f.store, &rec.candidate.manifest_digest).unwrap();
}

#[test]
fn a_stage_is_approved_only_on_its_evidence_and_recorded_on_promotion() {
    let f = fixture();
    let module = b"\0asm\x01\0\0\0stage".to_vec();
    let id = "tabletop-planner@2.0.0";
    let digest = candidate(&f, &module, id);
    // Stages this airlock never measures cannot be approved, whatever the gates say.
    for s in [Stage::Simulation, Stage::BoundedTrial] {
        assert_eq!(
            refusal(approve_at(&f, &digest, s)).code,
            "stage-not-measured"
        );
    }
    // Shadow needs a shadow receipt: the automated gates alone are the replay stage.
    let r = refusal(approve_at(&f, &digest, Stage::Shadow));
    assert_eq!(r.code, "stage-evidence-missing");
    assert!(r.message.contains("no `shadow` receipt"), "{}", r.message);
    // A replay approval does not promote to shadow, and is what a bare promote records.
    approve_at(&f, &digest, Stage::Replay).unwrap();
    let r = refusal(registry::promote_to(
        &f.store,
        &policies(),
        &digest,
        "promoter",
        t0() + hours(1),
        Some(Stage::Shadow),
    ));
    assert_eq!(r.code, "approval-stage");
    shadowed(&f, &module, id, None);
    let a = approve_at(&f, &digest, Stage::Shadow).unwrap();
    assert_eq!(a.approval.stage, Stage::Shadow);
    let done = promote(&f, &digest, t0() + hours(1)).unwrap();
    let ev = done
        .entry
        .evidence
        .clone()
        .expect("the entry records its evidence");
    assert_eq!(ev.stage, Stage::Shadow);
    let status: Vec<(Stage, StageStatus)> = ev.stages.iter().map(|s| (s.stage, s.status)).collect();
    assert_eq!(
        status,
        [
            (Stage::Replay, StageStatus::Passed),
            (Stage::Simulation, StageStatus::NotMeasured),
            (Stage::Shadow, StageStatus::Passed),
            (Stage::BoundedTrial, StageStatus::NotMeasured),
        ]
    );
    let shadow = &ev.stages[2];
    assert_eq!(shadow.denominators.get("requests"), Some(&64));
    assert_eq!(shadow.receipts.len(), 1);
    let t = done
        .entry
        .rollback_tuple
        .clone()
        .expect("the rollback tuple");
    assert_eq!(t.skill, id);
    assert_eq!(t.implementation_digest, digest);
    assert_eq!(t.shadow_log_digest, Some(Digest::of(b"log")));
    assert_eq!(t.frame_tree, policies().cell.frame_tree);
    assert!(verified(&f).ok, "the registry with evidence verifies");
}

#[test]
fn a_failed_shadow_blocks_every_stage_and_an_unsigned_one_counts_for_nothing() {
    let f = fixture();
    let module = b"\0asm\x01\0\0\0shadow-bad".to_vec();
    let id = "tabletop-planner@2.1.0";
    let digest = candidate(&f, &module, id);
    shadowed(
        &f,
        &module,
        id,
        Some(GateFinding::reject(
            "shadow-rejected",
            "the broker rejected it",
        )),
    );
    // A failed receipt of any gate blocks approval, of every stage.
    for s in [Stage::Replay, Stage::Shadow] {
        assert_eq!(refusal(approve_at(&f, &digest, s)).code, "gate-not-passed");
    }
    // A passing shadow receipt nobody signed (attached by hand, no pipeline attestation).
    let g = fixture();
    let digest = candidate(&g, &module, id);
    let subject = ReceiptSubject {
        skill: id.to_owned(),
        digest: Some(Digest::of(&module)),
    };
    let r = GateRun::start("shadow", "1").finish(&subject, "airlock-shadow");
    g.store
        .record_candidate(
            &module,
            "tabletop-planner",
            "2.1.0",
            promotion::CandidateStatus::AwaitingReview,
            "x",
            &[r],
        )
        .unwrap();
    assert_eq!(
        refusal(approve_at(&g, &digest, Stage::Shadow)).code,
        "unsigned-receipt"
    );
}
