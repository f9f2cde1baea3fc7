//! Tampering and forgery, through the command line: each is refused (`approve`/`promote` exit 1
//! with a one-line reason) or named by `airlock verify` (exit 1, `first bad: …`).
//!
//! The library-level tests in promotion/tests/it/review.rs cover the same store mutations
//! against `promotion::verify`; these check what a user of the binary sees, and add the cases
//! that need a second policy set (a swapped key, a reviewer removed from or narrowed in the
//! authority table) and a forged self-approval.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::{Env, approve_args, copy_policies, guest, json, s, status, stderr, strs};

/// A store with three promoted entries (`planner` 1.0.0 and 1.1.0, `sorter` 1.0.0); returns
/// the environment and the three module digests.
fn promoted_store() -> (Env, Vec<String>) {
    let env = Env::new();
    let mut digests = Vec::new();
    // The third is the baseline again as the first version of another skill: as a third
    // version of `planner` the gates would reject it (it does not beat the promoted candidate).
    for (g, skill) in [
        ("baseline_fsm", "planner@1.0.0"),
        ("candidate_planner", "planner@1.1.0"),
        ("baseline_fsm", "sorter@1.0.0"),
    ] {
        let (d, promoted) = env.promoted(&guest(g), skill);
        assert!(promoted, "{skill} ({g}) did not pass the gates");
        digests.push(d);
    }
    env.verify_ok("fresh promoted store");
    (env, digests)
}

fn blob(env: &Env, digest: &str) -> PathBuf {
    env.store
        .join("blobs/sha256")
        .join(digest.strip_prefix("sha256:").unwrap())
}

/// The problems of a failed verify as `kind name: message` lines.
fn problems(r: &Value) -> String {
    r["problems"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| format!("{} {}: {}", p["kind"], p["name"], p["message"]))
        .collect::<Vec<_>>()
        .join("\n")
}

fn index(env: &Env) -> Value {
    serde_json::from_str(&std::fs::read_to_string(env.store.join("index.json")).unwrap()).unwrap()
}

/// Manifest digests of the artifacts of `kind` whose subject is the candidate of `module`.
fn artifacts(env: &Env, module: &str, kind: &str) -> Vec<String> {
    let idx = index(env);
    let ms = idx["manifests"].as_array().unwrap();
    let cand = ms
        .iter()
        .find(|m| m["annotations"]["dev.airlock.module.digest"] == module)
        .unwrap()["digest"]
        .as_str()
        .unwrap()
        .to_owned();
    ms.iter()
        .filter(|m| {
            m["annotations"]["dev.airlock.subject"] == cand.as_str()
                && m["annotations"]["dev.airlock.kind"] == kind
        })
        .map(|m| m["digest"].as_str().unwrap().to_owned())
        .collect()
}

/// The single layer blob of an artifact manifest.
fn layer(env: &Env, manifest: &str) -> String {
    let m: Value = serde_json::from_slice(&std::fs::read(blob(env, manifest)).unwrap()).unwrap();
    m["layers"][0]["digest"].as_str().unwrap().to_owned()
}

fn log_path(env: &Env) -> PathBuf {
    env.store.join("registry.jsonl")
}

fn edit_log(env: &Env, f: impl FnOnce(&mut Vec<String>)) {
    let mut lines: Vec<String> = std::fs::read_to_string(log_path(env))
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    f(&mut lines);
    std::fs::write(
        log_path(env),
        lines.iter().map(|l| format!("{l}\n")).collect::<String>(),
    )
    .unwrap();
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), &t).unwrap();
        }
    }
}

/// Runs `f` on a fresh copy of the store at `base` and requires verify to fail naming
/// `needle` (in the first bad line on stderr and among the problems).
fn tampered(base: &Env, case: &str, needle: &str, f: impl FnOnce(&Env)) {
    let env = Env::new();
    copy_dir(&base.store, &env.store);
    env.verify_ok(&format!("{case}: the copy"));
    f(&env);
    let (r, err) = env.verify_bad(case);
    let all = problems(&r);
    assert!(
        all.contains(needle),
        "{case}: no problem names `{needle}`:\n{all}"
    );
    eprintln!("{case}: {}", err.trim_end());
}

#[test]
fn verify_names_changed_blobs_receipts_and_registry_lines() {
    let (base, d) = promoted_store();

    tampered(&base, "changed module blob", &d[0], |env| {
        std::fs::write(blob(env, &d[0]), b"another module").unwrap();
    });
    tampered(&base, "changed receipt", "the blob was changed", |env| {
        let r = layer(env, &artifacts(env, &d[1], "receipt")[0]);
        let p = blob(env, &r);
        let text = std::fs::read_to_string(&p).unwrap();
        std::fs::write(&p, text.replacen("\"pass\"", "\"reject\"", 1)).unwrap();
    });
    tampered(
        &base,
        "changed attestation",
        "the blob was changed",
        |env| {
            let a = layer(env, &artifacts(env, &d[1], "attestation")[0]);
            let p = blob(env, &a);
            let mut bytes = std::fs::read(&p).unwrap();
            let at = bytes.len() / 2;
            bytes[at] ^= 1;
            std::fs::write(&p, bytes).unwrap();
        },
    );
    tampered(
        &base,
        "reordered registry lines",
        "registry.jsonl:1",
        |env| {
            edit_log(env, |l| l.swap(0, 1));
        },
    );
    tampered(
        &base,
        "deleted middle registry line",
        "registry.jsonl:2",
        |env| {
            edit_log(env, |l| {
                l.remove(1);
            });
        },
    );
    tampered(
        &base,
        "deleted last registry line",
        "registry.head",
        |env| {
            edit_log(env, |l| {
                l.pop();
            });
        },
    );
    tampered(&base, "edited registry line", "registry.jsonl:2", |env| {
        edit_log(env, |l| l[0] = l[0].replace(&d[0], &d[1]));
    });
    tampered(&base, "deleted registry head", "registry.head", |env| {
        std::fs::remove_file(env.store.join("registry.head")).unwrap();
    });
    tampered(
        &base,
        "candidate dropped from the index",
        "registry.jsonl:1",
        |env| {
            let mut idx = index(env);
            let ms = idx["manifests"].as_array_mut().unwrap();
            ms.retain(|m| m["annotations"]["dev.airlock.module.digest"] != d[0].as_str());
            std::fs::write(env.store.join("index.json"), idx.to_string()).unwrap();
        },
    );
    tampered(&base, "pipeline key replaced", "attestation", |env| {
        let o = env.run(&["keygen", "--out", s(&env.dir.path().join("k")), "--json"]);
        assert_eq!(status(&o), 0);
        std::fs::copy(
            env.dir.path().join("k"),
            env.store.join("keys/pipeline.ed25519"),
        )
        .unwrap();
        let k: Value = json(&o);
        std::fs::write(
            env.store.join("keys/pipeline.pub"),
            k["public_key_pem"].as_str().unwrap(),
        )
        .unwrap();
    });
}

/// The same store, judged with another authority table.
fn verify_with(env: &Env, policies: &Path, case: &str, needle: &str) {
    let o = env
        .cmd(&["verify", "--json"])
        .env("AIRLOCK_POLICIES", policies)
        .output()
        .unwrap();
    assert_eq!(status(&o), 1, "{case}: verify passed");
    let r = json(&o);
    let all = problems(&r);
    assert!(all.contains(needle), "{case}: no `{needle}` in\n{all}");
    eprintln!("{case}: {}", stderr(&o).trim_end());
}

fn authority_variant(env: &Env, name: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
    let dir = env.dir.path().join(name);
    copy_policies(&dir, "");
    let a = dir.join("authority.toml");
    let text = std::fs::read_to_string(&a).unwrap();
    let edited = edit(text.clone());
    assert_ne!(edited, text, "{name}: the edit changed nothing");
    std::fs::write(&a, edited).unwrap();
    dir
}

const DEMO_KEY: &str = "5cd89d210611c8c28b700497d41bad735eb3f76f6df34df5704bb0fa32f23f77";

#[test]
fn policy_changes_after_approval_are_named_by_verify() {
    let (env, _) = promoted_store();
    // The reviewer's key swapped for another one in the policy.
    let swapped = authority_variant(&env, "swapped", |t| t.replace(DEMO_KEY, &"ab".repeat(32)));
    verify_with(&env, &swapped, "key swapped in the policy", "key-mismatch");
    // The reviewer removed from the authority table.
    let removed = authority_variant(&env, "removed", |t| {
        t.replace("name = \"demo-reviewer\"", "name = \"somebody-else\"")
    });
    verify_with(
        &env,
        &removed,
        "reviewer outside the table",
        "reviewer-unknown",
    );
    // The reviewer's risk classes narrowed below what was approved.
    let narrowed = authority_variant(&env, "narrowed", |t| {
        t.replace(
            "risk_classes = [\"observe\", \"free_motion\", \"contact_bounded\"]",
            "risk_classes = [\"observe\"]",
        )
    });
    verify_with(&env, &narrowed, "reviewer scope narrowed", "reviewer-scope");
    // And the approvals made under a swapped policy do not verify under the real one: mallory
    // registers her own key as demo-reviewer's, approves and promotes.
    let mallory_key = env.dir.path().join("mallory.key");
    let o = env.run(&["keygen", "--out", s(&mallory_key), "--json"]);
    assert_eq!(status(&o), 0, "{}", stderr(&o));
    let mallory_pub = json(&o)["public_key"].as_str().unwrap().to_owned();
    let evil = authority_variant(&env, "evil", |t| t.replace(DEMO_KEY, &mallory_pub));
    // A fresh skill: as a new `planner` version the baseline would not pass the gates.
    let r = env.submit(&guest("baseline_fsm"), "gripper@9.0.0");
    assert_eq!(r["status"], "awaiting-review");
    let d = r["digest"].as_str().unwrap().to_owned();
    let approve = |policies: &Path| {
        env.cmd(&[
            "approve",
            &d,
            "--reviewer",
            "demo-reviewer",
            "--key",
            s(&mallory_key),
            "--expires",
            "8h",
        ])
        .env("AIRLOCK_POLICIES", policies)
        .output()
        .unwrap()
    };
    // Under the real policy her key is refused outright.
    let o = approve(&env.policies);
    assert_eq!(status(&o), 1);
    assert!(stderr(&o).contains("key-mismatch"), "{}", stderr(&o));
    let o = approve(&evil);
    assert_eq!(status(&o), 0, "{}", stderr(&o));
    let o = env
        .cmd(&["promote", &d])
        .env("AIRLOCK_POLICIES", &evil)
        .output()
        .unwrap();
    assert_eq!(status(&o), 0, "{}", stderr(&o));
    let o = env.run(&["promote", &d]);
    assert_eq!(status(&o), 1, "the real policy promoted it");
    let (r, err) = env.verify_bad("approval under a swapped key");
    let all = problems(&r);
    assert!(all.contains("key-mismatch"), "{all}");
    assert!(all.contains("registry.jsonl:4"), "{all}");
    eprintln!("approval made under a swapped key: {}", err.trim_end());
}

#[test]
fn approvals_refused_at_the_door() {
    let env = Env::new();
    let r = env.submit(&guest("baseline_fsm"), "planner@1.0.0");
    assert_eq!(r["status"], "awaiting-review");
    let d = r["digest"].as_str().unwrap().to_owned();
    let mallory_key = env.dir.path().join("mallory.key");
    assert_eq!(status(&env.run(&["keygen", "--out", s(&mallory_key)])), 0);
    let refused = |args: &[&str], code: &str| {
        let o = env.run(args);
        let err = stderr(&o);
        assert_eq!(status(&o), 1, "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(code), "{args:?}: want {code}: {err}");
        eprintln!("refused {code}: {}", err.trim_end());
    };
    let key = s(&env.key);
    let mk = s(&mallory_key);
    refused(
        &strs(&approve_args(&d, "mallory", mk, "8h")),
        "reviewer-unknown",
    );
    refused(
        &strs(&approve_args(&d, "demo-reviewer", mk, "8h")),
        "key-mismatch",
    );
    refused(
        &strs(&approve_args(
            &d,
            "demo-reviewer",
            key,
            "2001-01-01T00:00:00Z",
        )),
        "approval-expired",
    );
    refused(&["promote", &d], "approval-missing");
    // An approval for another digest does not count.
    let other = env.submit(&guest("candidate_planner"), "planner@2.0.0");
    let od = other["digest"].as_str().unwrap().to_owned();
    assert_eq!(status(&env.approve(&od)), 0);
    refused(&["promote", &d], "approval-missing");
    // Expired between approve and promote.
    let soon = promotion::approval::rfc3339(
        promotion::approval::now_utc() + std::time::Duration::from_secs(2),
    );
    let o = env.run(&strs(&approve_args(&d, "demo-reviewer", key, &soon)));
    assert_eq!(status(&o), 0, "{}", stderr(&o));
    std::thread::sleep(std::time::Duration::from_secs(3));
    refused(&["promote", &d], "approval-expired");
    // Self-approval: the reviewer submits, then approves. The same module as `d`: once the
    // reviewer has submitted it, approving it is self-approval whichever candidate it is, so
    // this comes last.
    let own = env.submit_as(&guest("baseline_fsm"), "planner@3.0.0", "demo-reviewer");
    let own = own["digest"].as_str().unwrap().to_owned();
    refused(
        &strs(&approve_args(&own, "demo-reviewer", key, "8h")),
        "self-approval",
    );
    env.verify_ok("after the refusals");
}

/// Approvals written into the store by hand (never through `approve`): a forged signature, an
/// approval moved to another candidate, and a self-approval whose `submitter` field lies.
#[test]
fn forged_approvals_in_the_store_are_named_by_verify() {
    use promotion::attest;
    let env = Env::new();
    let a = env.submit(&guest("baseline_fsm"), "planner@1.0.0");
    let da = a["digest"].as_str().unwrap().to_owned();
    let b = env.submit(&guest("candidate_planner"), "planner@2.0.0");
    let db = b["digest"].as_str().unwrap().to_owned();
    let o = env.approve(&db);
    assert_eq!(status(&o), 0, "{}", stderr(&o));
    let approved = json(&o);
    let envelope_b = approved["envelope_digest"].as_str().unwrap().to_owned();
    env.verify_ok("before forging");
    let key = attest::read_key_file(&env.key).unwrap();

    let attach = |env: &Env, module: &str, bytes: &[u8]| {
        let store = promotion::Store::open(&env.store).unwrap();
        let c = store.find_candidate(module).unwrap().unwrap();
        store
            .attach(
                &c.manifest_digest,
                promotion::approval::KIND_APPROVAL,
                attest::DSSE_MEDIA_TYPE,
                bytes,
            )
            .unwrap()
            .to_string()
    };
    let fresh = || {
        let e = Env::new();
        copy_dir(&env.store, &e.store);
        e
    };

    // 1. B's approval copied onto A: approval-scope, and A still cannot be promoted.
    let e = fresh();
    let bytes = std::fs::read(blob(&e, &envelope_b)).unwrap();
    let m = attach(&e, &da, &bytes);
    let (r, err) = e.verify_bad("approval for another digest");
    let all = problems(&r);
    assert!(all.contains(&m) && all.contains("approval-scope"), "{all}");
    eprintln!("approval for another digest: {}", err.trim_end());
    let o = e.run(&["promote", &da]);
    assert_eq!(status(&o), 1);
    assert!(stderr(&o).contains("approval-scope"), "{}", stderr(&o));

    // 2. A forged signature: B's approval re-signed with mallory's key but naming the demo
    //    reviewer's key, widened to a far expiry.
    let e = fresh();
    let env_b: attest::Envelope =
        serde_json::from_slice(&std::fs::read(blob(&e, &envelope_b)).unwrap()).unwrap();
    let payload = String::from_utf8(env_b.payload_bytes().unwrap()).unwrap();
    let expires = approved["approval"]["expires_at"].as_str().unwrap();
    let widened = payload.replace(expires, "2099-01-01T00:00:00Z");
    assert_ne!(widened, payload);
    let mallory = attest::generate_key().unwrap();
    let mut forged =
        attest::sign_envelope(&mallory, attest::IN_TOTO_PAYLOAD_TYPE, widened.as_bytes());
    forged.signatures[0].keyid = env_b.signatures[0].keyid.clone();
    let m = attach(&e, &db, &forged.to_bytes().unwrap());
    let (r, err) = e.verify_bad("forged approval signature");
    let all = problems(&r);
    assert!(all.contains(&m) && all.contains("does not verify"), "{all}");
    eprintln!("forged approval signature: {}", err.trim_end());

    // 3. Self-approval: a candidate submitted by demo-reviewer, an approval signed with the
    //    demo key whose `submitter` field claims agent-7.
    let e = fresh();
    let own = e.submit_as(&guest("baseline_fsm"), "planner@3.0.0", "demo-reviewer");
    let od = own["digest"].as_str().unwrap().to_owned();
    let store = promotion::Store::open(&e.store).unwrap();
    let c = store.find_candidate(&od).unwrap().unwrap();
    let mut ap: promotion::approval::Approval =
        serde_json::from_value(approved["approval"].clone()).unwrap();
    ap.candidate = c.manifest_digest;
    ap.implementation_digest = od.parse().unwrap();
    ap.skill = "planner@3.0.0".to_owned();
    ap.submitter = "agent-7".to_owned();
    let st = attest::Statement::about(
        "planner@3.0.0",
        &od.parse().unwrap(),
        promotion::approval::APPROVAL_PREDICATE,
        serde_json::to_value(&ap).unwrap(),
    )
    .unwrap();
    let signed = attest::sign_envelope(
        &key,
        attest::IN_TOTO_PAYLOAD_TYPE,
        &promotion::store::canonical_json(&st).unwrap(),
    );
    let m = attach(&e, &od, &signed.to_bytes().unwrap());
    let (r, err) = e.verify_bad("forged self-approval");
    let all = problems(&r);
    assert!(all.contains(&m) && all.contains("self-approval"), "{all}");
    eprintln!("forged self-approval: {}", err.trim_end());
    let o = e.run(&["promote", &od]);
    assert_eq!(status(&o), 1);
    assert!(stderr(&o).contains("self-approval"), "{}", stderr(&o));
}
