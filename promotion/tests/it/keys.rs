//! Keys as standard files (PKCS#8 / SPKI PEM, the older JSON and hex still read), read by
//! openssl in both directions, and DSSE envelopes from other tools: the keyid is a hint,
//! verification is by the trusted key set.

use std::path::Path;
use std::process::Command;

use ed25519_dalek::SigningKey;
use promotion::approval::{self, Approval};
use promotion::attest::{self, DSSE_MEDIA_TYPE, Envelope, IN_TOTO_PAYLOAD_TYPE};
use promotion::{PromotionError, Store};

fn private_file(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt as _;
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

fn usage_message(e: PromotionError) -> String {
    match e {
        PromotionError::Usage { message } => message,
        other => panic!("expected a usage error, got {other:?}"),
    }
}

#[test]
fn pem_key_files_round_trip_with_mode_0600() {
    use std::os::unix::fs::PermissionsExt as _;
    let dir = tempfile::tempdir().unwrap();
    let key = attest::generate_key().unwrap();
    let path = dir.path().join("reviewer.key");
    attest::write_key_file(&path, &key).unwrap();
    let meta = std::fs::metadata(&path).unwrap();
    assert_eq!(meta.permissions().mode() & 0o777, 0o600);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(
        text.starts_with("-----BEGIN PRIVATE KEY-----\n")
            && text.ends_with("-----END PRIVATE KEY-----\n"),
        "{text}"
    );
    assert_eq!(
        attest::read_key_file(&path).unwrap().to_bytes(),
        key.to_bytes()
    );
    // Never overwritten.
    let again = usage_message(attest::write_key_file(&path, &key).unwrap_err());
    assert!(again.contains("cannot write key"), "{again}");

    // The public half as SPKI PEM: read back by airlock and by the policy's own decoder, which
    // agree with each other and with the hex form, for many keys.
    for _ in 0..32 {
        let k = attest::generate_key().unwrap().verifying_key();
        let pem = attest::public_key_pem(&k).unwrap();
        assert!(pem.starts_with(attest::PUBLIC_KEY_PEM_BEGIN), "{pem}");
        assert_eq!(attest::public_key_from_text(&pem).unwrap(), k);
        assert_eq!(
            attest::public_key_from_text(&attest::key_hex(&k)).unwrap(),
            k
        );
        assert_eq!(policy::public_key_hex(&pem).unwrap(), attest::key_hex(&k));
    }
    let pub_path = dir.path().join("reviewer.pub");
    std::fs::write(
        &pub_path,
        attest::public_key_pem(&key.verifying_key()).unwrap(),
    )
    .unwrap();
    assert_eq!(
        attest::read_public_key_file(&pub_path).unwrap(),
        key.verifying_key()
    );
}

#[test]
fn old_json_key_files_and_hex_keys_are_still_read() {
    // The committed old-format fixture, registered in hex.
    let agent7 = crate::test_key("agent-7");
    let text = std::fs::read_to_string(
        crate::repo().join("promotion/tests/fixtures/submitters/agent-7.key"),
    )
    .unwrap();
    assert!(
        text.starts_with("{\"public_key\":"),
        "agent-7.key is the old-format fixture"
    );
    let p = crate::policies();
    let hex7 = attest::key_hex(&agent7.verifying_key());
    assert_eq!(p.authority.submitter_by_key(&hex7).unwrap().name, "agent-7");
    // agent-8 is registered as SPKI PEM, its private key is PKCS#8 PEM.
    let agent8 = crate::test_key("agent-8");
    let hex8 = attest::key_hex(&agent8.verifying_key());
    assert_eq!(p.authority.submitter_by_key(&hex8).unwrap().name, "agent-8");
    // An old JSON key file read from disk, through the same door as a PEM one.
    let dir = tempfile::tempdir().unwrap();
    let old = private_file(
        dir.path(),
        "old.key",
        &attest::legacy_key_file_bytes(&agent7).unwrap(),
    );
    assert_eq!(
        attest::read_key_file(&old).unwrap().to_bytes(),
        agent7.to_bytes()
    );
    // Old stores: a hex `keys/pipeline.pub` beside a JSON pipeline key still verifies.
    let store_dir = dir.path().join("store");
    let store = Store::open_or_init(&store_dir).unwrap();
    let pipeline = attest::pipeline_key(&store).unwrap();
    assert!(
        std::fs::read_to_string(store_dir.join("keys/pipeline.pub"))
            .unwrap()
            .starts_with(attest::PUBLIC_KEY_PEM_BEGIN)
    );
    assert!(
        std::fs::read_to_string(store_dir.join("keys/pipeline.ed25519"))
            .unwrap()
            .starts_with(attest::PRIVATE_KEY_PEM_BEGIN)
    );
    std::fs::write(
        store_dir.join("keys/pipeline.ed25519"),
        attest::legacy_key_file_bytes(&pipeline).unwrap(),
    )
    .unwrap();
    std::fs::write(
        store_dir.join("keys/pipeline.pub"),
        attest::key_hex(&pipeline.verifying_key()),
    )
    .unwrap();
    assert_eq!(
        attest::pipeline_public_key(&store).unwrap(),
        Some(pipeline.verifying_key())
    );
    assert_eq!(
        attest::pipeline_key(&store).unwrap().to_bytes(),
        pipeline.to_bytes()
    );
    // A .pub that names another key is still caught, in either form.
    let other = SigningKey::from_bytes(&[5; 32]).verifying_key();
    std::fs::write(
        store_dir.join("keys/pipeline.pub"),
        attest::public_key_pem(&other).unwrap(),
    )
    .unwrap();
    assert!(attest::pipeline_public_key(&store).is_err());
}

#[test]
fn bad_key_files_get_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let key = SigningKey::from_bytes(&[9; 32]);
    let good = String::from_utf8(attest::key_file_bytes(&key).unwrap()).unwrap();
    let body = good.lines().nth(1).unwrap().to_owned();
    let public = attest::public_key_pem(&key.verifying_key()).unwrap();
    let cases: [(&str, String, &str); 7] = [
        (
            "truncated",
            good.replace(&body, &body[..body.len() - 8]),
            "not a PKCS#8 ed25519 private key",
        ),
        (
            "bad base64",
            good.replace(&body, &body.replace('C', "*")),
            "not a PKCS#8 ed25519 private key",
        ),
        (
            "public key",
            public.clone(),
            "is not `-----BEGIN PRIVATE KEY-----` (an unencrypted PKCS#8 ed25519 key): a public key",
        ),
        (
            "encrypted",
            good.replace("PRIVATE KEY", "ENCRYPTED PRIVATE KEY"),
            "an encrypted key; decrypt it first",
        ),
        (
            "openssh",
            "-----BEGIN OPENSSH PRIVATE KEY-----\nb3BlbnNzaC1rZXktdjEAAAAA\n-----END OPENSSH PRIVATE KEY-----\n".to_owned(),
            "PEM `-----BEGIN OPENSSH PRIVATE KEY-----` is not",
        ),
        (
            "not a key",
            "hello\n".to_owned(),
            "neither PKCS#8 PEM (`-----BEGIN PRIVATE KEY-----`) nor an airlock JSON key file",
        ),
        (
            // A P-256 PKCS#8 key: valid PEM and DER, another algorithm.
            "p-256",
            "-----BEGIN PRIVATE KEY-----\nMIGHAgEAMBMGByqGSM49AgEGCCqGSM49AwEHBG0wawIBAQQgs5d1OoaizXJamZ4X\nfdKFAHGHrismvvfLgtLej1BZfhShRANCAARRqTT2XAmbzKWtXR8uUlgwKpBhBhgH\np6qea8mqffVyPGxOePHQxffiKVnUJ8hWWcFjYW122aQvVDv5k0rCYKJQ\n-----END PRIVATE KEY-----\n".to_owned(),
            "not a PKCS#8 ed25519 private key",
        ),
    ];
    for (name, text, needle) in cases {
        let path = private_file(dir.path(), name, text.as_bytes());
        let e = usage_message(attest::read_key_file(&path).unwrap_err());
        assert!(
            e.starts_with(&format!("key `{}`: ", path.display())) && e.contains(needle),
            "{name}: want `{needle}`: {e}"
        );
        assert!(!e.contains('\n'), "{name}: {e}");
    }
    // A PKCS#8 v2 file whose public key is not its private key's.
    let dalek = ed25519_dalek::pkcs8::KeypairBytes {
        secret_key: key.to_bytes(),
        public_key: Some(ed25519_dalek::pkcs8::PublicKeyBytes(
            SigningKey::from_bytes(&[1; 32]).verifying_key().to_bytes(),
        )),
    };
    let v2 = ed25519_dalek::pkcs8::EncodePrivateKey::to_pkcs8_pem(
        &dalek,
        ed25519_dalek::pkcs8::spki::der::pem::LineEnding::LF,
    )
    .unwrap();
    let e = attest::parse_key_file(v2.as_bytes())
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not belong"), "{e}");
}

/// An envelope signed by `signer` about `payload`, as JSON text with its signature's `keyid`
/// set by `edit_sig`.
fn envelope_json(
    signer: &SigningKey,
    payload: &[u8],
    edit_sig: impl FnOnce(&mut serde_json::Map<String, serde_json::Value>),
) -> Vec<u8> {
    let env = attest::sign_envelope(signer, IN_TOTO_PAYLOAD_TYPE, payload);
    let mut v = serde_json::to_value(&env).unwrap();
    edit_sig(v["signatures"][0].as_object_mut().unwrap());
    serde_json::to_vec(&v).unwrap()
}

#[test]
fn envelopes_verify_by_the_trusted_key_set_not_the_keyid() {
    let trusted_key = crate::test_key("demo-reviewer");
    let trusted = [
        crate::test_key("agent-8").verifying_key(),
        trusted_key.verifying_key(),
    ];
    // No keyid at all (DSSE: optional), and an unknown field.
    let no_keyid = envelope_json(&trusted_key, b"{}", |s| {
        s.remove("keyid");
        s.insert(
            "extension".to_owned(),
            serde_json::json!({"kind": "other-tool"}),
        );
    });
    let env = Envelope::from_bytes(&no_keyid).unwrap();
    assert_eq!(env.signatures[0].keyid, "");
    let (payload, by) = env.verify_trusted(&trusted).unwrap();
    assert_eq!((payload.as_slice(), by), (&b"{}"[..], &trusted[1]));
    // A keyid that names no trusted key (here: the other trusted key's), valid signature.
    let wrong = envelope_json(&trusted_key, b"{}", |s| {
        s.insert(
            "keyid".to_owned(),
            serde_json::Value::String(attest::keyid(&trusted[0])),
        );
    });
    let env = Envelope::from_bytes(&wrong).unwrap();
    assert_eq!(env.verify_trusted(&trusted).unwrap().1, &trusted[1]);
    assert!(env.verify(&trusted[1]).is_ok());
    // An untrusted signer, even one whose envelope names a trusted keyid: refused.
    let mallory = SigningKey::from_bytes(&[4; 32]);
    let forged = envelope_json(&mallory, b"{}", |s| {
        s.insert(
            "keyid".to_owned(),
            serde_json::Value::String(attest::keyid(&trusted[1])),
        );
    });
    let env = Envelope::from_bytes(&forged).unwrap();
    let e = env.verify_trusted(&trusted).unwrap_err().to_string();
    assert_eq!(e, "no signature verifies under any of the 2 trusted keys");
    assert!(env.verify(&trusted[1]).is_err());
    assert!(env.verify(&mallory.verifying_key()).is_ok());
}

/// Whether the openssl CLI is on PATH. Under CI (`CI` set) it must be; elsewhere its absence
/// skips the interop test with a notice.
fn openssl_present() -> bool {
    let ok = Command::new("openssl")
        .arg("version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "openssl is not installed but CI is set: the key interop test needs the openssl CLI"
    );
    if !ok {
        eprintln!(
            "skipped: no `openssl` on PATH (install it to check that openssl reads airlock keys)"
        );
    }
    ok
}

fn openssl(args: &[&str]) -> std::process::Output {
    Command::new("openssl").args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn openssl_reads_airlock_keys_and_verifies_its_dsse_signatures() {
    if !openssl_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let key = attest::generate_key().unwrap();
    let key_path = dir.path().join("airlock.key");
    attest::write_key_file(&key_path, &key).unwrap();
    // openssl reads airlock's private key and derives the same SPKI PEM airlock prints.
    let o = openssl(&["pkey", "-in", s(&key_path), "-pubout"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let airlock_pem = attest::public_key_pem(&key.verifying_key()).unwrap();
    assert_eq!(String::from_utf8(o.stdout).unwrap(), airlock_pem);

    // A DSSE signature by airlock verifies with openssl over the PAE bytes (ed25519 signs the
    // message itself: -rawin).
    let payload = br#"{"_type":"https://in-toto.io/Statement/v1"}"#;
    let env = attest::sign_envelope(&key, IN_TOTO_PAYLOAD_TYPE, payload);
    let pae = dir.path().join("pae.bin");
    std::fs::write(&pae, attest::pae(&env.payload_type, payload)).unwrap();
    let sig = dir.path().join("sig.bin");
    std::fs::write(&sig, attest::b64_decode(&env.signatures[0].sig).unwrap()).unwrap();
    let pub_path = dir.path().join("airlock.pub");
    std::fs::write(&pub_path, &airlock_pem).unwrap();
    let verify = |msg: &Path| {
        openssl(&[
            "pkeyutl",
            "-verify",
            "-pubin",
            "-inkey",
            s(&pub_path),
            "-rawin",
            "-in",
            s(msg),
            "-sigfile",
            s(&sig),
        ])
    };
    let o = verify(&pae);
    assert!(
        o.status.success(),
        "openssl refused airlock's signature: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    // The negative control: one changed byte of the PAE and openssl refuses.
    let mut changed = attest::pae(&env.payload_type, payload);
    if let Some(b) = changed.last_mut() {
        *b ^= 1;
    }
    let bad = dir.path().join("changed.bin");
    std::fs::write(&bad, changed).unwrap();
    assert!(
        !verify(&bad).status.success(),
        "openssl accepted a changed payload"
    );

    // And the other way: a key openssl generates is an airlock key.
    let theirs = dir.path().join("openssl.key");
    let o = openssl(&["genpkey", "-algorithm", "ed25519", "-out", s(&theirs)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::set_permissions(&theirs, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
    let k = attest::read_key_file(&theirs).unwrap();
    let o = openssl(&["pkey", "-in", s(&theirs), "-pubout"]);
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        attest::public_key_pem(&k.verifying_key()).unwrap()
    );
}

/// An approval signed by securesystemslib (`.ci/sslib_approval.py`, run by `.ci/run`'s dsse
/// step over the store `review::dsse_fixture_store` keeps) verifies with airlock: attached to
/// its candidate it passes `check_approval`, though its keyid is securesystemslib's own; the
/// same envelope with a changed payload does not. Without `AIRLOCK_SSLIB_STORE` and
/// `AIRLOCK_SSLIB_APPROVAL` there is nothing to check (a notice says so).
#[test]
fn securesystemslib_approval_verifies() {
    let (Some(kept), Some(envelope)) = (
        std::env::var_os("AIRLOCK_SSLIB_STORE"),
        std::env::var_os("AIRLOCK_SSLIB_APPROVAL"),
    ) else {
        eprintln!(
            "skipped: AIRLOCK_SSLIB_STORE and AIRLOCK_SSLIB_APPROVAL are not set (.ci/run's dsse step sets them)"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("store");
    crate::copy_tree(Path::new(&kept), &path);
    let store = Store::open(&path).unwrap();
    let bytes = std::fs::read(&envelope).unwrap();
    let env = Envelope::from_bytes(&bytes).unwrap();
    let reviewer = crate::test_key("demo-reviewer").verifying_key();
    assert_ne!(
        env.signatures[0].keyid,
        attest::keyid(&reviewer),
        "securesystemslib's keyid, not airlock's"
    );
    let statement = env.unverified_statement().unwrap();
    let approval: Approval = serde_json::from_value(statement.predicate.clone()).unwrap();
    assert!(
        approval.approval_id.starts_with("approval-sslib-"),
        "{approval:?}"
    );
    let c = store
        .find_candidate(&approval.candidate.to_string())
        .unwrap()
        .unwrap();
    let at = time::OffsetDateTime::parse(
        &approval.issued_at,
        &time::format_description::well_known::Rfc3339,
    )
    .unwrap();
    let policies = crate::policies();
    let check = |bytes: &[u8]| {
        let m = store
            .attach(
                &c.manifest_digest,
                approval::KIND_APPROVAL,
                DSSE_MEDIA_TYPE,
                bytes,
            )
            .unwrap();
        let stored = attest::stored_envelopes(&store, &c.manifest_digest, approval::KIND_APPROVAL)
            .unwrap()
            .into_iter()
            .find(|e| e.manifest == m)
            .unwrap();
        approval::check_approval(&store, &policies, &c, &stored, at)
    };
    let ok = check(&bytes).unwrap();
    assert_eq!(ok, approval);
    eprintln!(
        "securesystemslib approval {} (keyid {}) verified by airlock",
        ok.approval_id, env.signatures[0].keyid
    );
    // The same signature over a widened payload is refused.
    let payload = String::from_utf8(env.payload_bytes().unwrap()).unwrap();
    let widened = payload.replace(&approval.expires_at, "2099-01-01T00:00:00Z");
    assert_ne!(widened, payload);
    let forged = Envelope {
        payload: attest::b64_encode(widened.as_bytes()),
        ..env.clone()
    };
    match check(&forged.to_bytes().unwrap()) {
        Err(approval::ReviewError::Refused(r)) => {
            assert_eq!(r.code, "approval-signature", "{r}");
        }
        other => panic!("a widened securesystemslib approval was not refused: {other:?}"),
    }
}
