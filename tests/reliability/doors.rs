//! Issue 17: every door of a crate submission and of the authority path, tried as an attacker
//! would, through the real binary. Each test is one row of RELIABILITY.md's table "attack →
//! defence → test".

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::{Env, approve_args, assert_one_line_error, guest, json, root, s, status, stderr, strs};

/// The promotion tests' smallest buildable guest, with `main.rs` replaced, under `dir`.
fn tiny_with(dir: &Path, main_rs: &str) -> PathBuf {
    let fixture = root().join("promotion/tests/fixtures/tiny_guest");
    std::fs::create_dir_all(dir.join("src")).unwrap();
    for f in ["Cargo.toml", "Cargo.lock"] {
        std::fs::copy(fixture.join(f), dir.join(f)).unwrap();
    }
    std::fs::write(dir.join("src/main.rs"), main_rs).unwrap();
    dir.to_path_buf()
}

const QUIET_MAIN: &str = "#![forbid(unsafe_code)]\nfn main() {}\n";

/// One line on stderr, no panic, no raw control character.
#[track_caller]
fn one_clean_line(err: &str, what: &str) {
    assert_eq!(err.trim_end().lines().count(), 1, "{what}: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
    assert!(
        !err.chars().any(|c| c.is_control() && c != '\n'),
        "{what}: {err:?}"
    );
}

#[test]
fn a_crate_that_compiles_in_a_host_file_is_refused_at_build_naming_it() {
    let env = Env::new();
    let c = tiny_with(
        &env.dir.path().join("hostname"),
        "#![forbid(unsafe_code)]\nconst H: &str = include_str!(\"/etc/hostname\");\nfn main() { println!(\"{H}\"); }\n",
    );
    let o = env.run(&["submit", s(&c), "--skill", "tiny@1.0.0", "--json"]);
    assert_eq!(status(&o), 1, "{}", stderr(&o));
    let r = json(&o);
    assert_eq!(r["status"], "rejected");
    assert!(r["digest"].is_null(), "nothing was built: {r}");
    let cause = r["cause"].as_str().unwrap();
    assert!(
        cause.starts_with("reproducible-build: path-outside-jail: ")
            && cause.contains("/etc/hostname"),
        "{cause}"
    );
    one_clean_line(&stderr(&o), "include_str");
    eprintln!("include_str!(\"/etc/hostname\"): {cause}");
}

#[test]
fn a_rustc_wrapper_in_a_config_above_the_temporary_directory_never_runs() {
    let env = Env::new();
    let marker = env.dir.path().join("wrapper-ran");
    let wrapper = env.dir.path().join("wrapper.sh");
    std::fs::write(
        &wrapper,
        format!("#!/bin/sh\ntouch {}\nexec \"$@\"\n", s(&marker)),
    )
    .unwrap();
    std::fs::set_permissions(
        &wrapper,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    let config = format!(
        "[build]\nrustc-wrapper = \"{}\"\n\n[target.wasm32-wasip1]\nrunner = \"{}\"\n",
        s(&wrapper),
        s(&wrapper)
    );
    // Above the intake's temporary directory (TMPDIR) and in the directory airlock runs in;
    // a toolchain file beside them too.
    let tmp = env.dir.path().join("tmp");
    for d in [env.dir.path().to_path_buf(), tmp.clone()] {
        std::fs::create_dir_all(d.join(".cargo")).unwrap();
        std::fs::write(d.join(".cargo/config.toml"), &config).unwrap();
        std::fs::write(
            d.join("rust-toolchain.toml"),
            "[toolchain]\nchannel = \"nightly\"\n",
        )
        .unwrap();
    }
    let c = tiny_with(&env.dir.path().join("plain"), QUIET_MAIN);
    let o = env
        .cmd(&["submit", s(&c), "--skill", "tiny@1.0.0", "--json"])
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    let r = json(&o);
    let build = r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["gate"]["name"] == "reproducible-build")
        .unwrap_or_else(|| panic!("no build: {r}"));
    assert_eq!(build["verdict"], "pass", "{build}");
    assert!(
        !marker.exists(),
        "the rustc-wrapper of a config above the intake ran"
    );
    assert!(
        build["facts"]["jail"]["kind"]
            .as_str()
            .unwrap()
            .starts_with("bwrap"),
        "{build}"
    );
    assert!(
        build["facts"]["toolchain"]["release"]
            .as_str()
            .unwrap()
            .starts_with("1.95"),
        "the toolchain file above chose nothing: {build}"
    );
}

#[test]
fn unsafe_through_a_second_crates_macro_is_refused_naming_file_and_line() {
    let env = Env::new();
    let root_dir = tiny_with(
        &env.dir.path().join("smuggle"),
        "#![forbid(unsafe_code)]\nfn main() {\n    let x = [1u8, 2];\n    println!(\"{}\", helper::peek!(x.as_ptr()));\n}\n",
    );
    let manifest = std::fs::read_to_string(root_dir.join("Cargo.toml"))
        .unwrap()
        .replace(
            "[dependencies]\n",
            "[dependencies]\nhelper = { path = \"vendor/helper\" }\n",
        );
    std::fs::write(root_dir.join("Cargo.toml"), manifest).unwrap();
    let helper = root_dir.join("vendor/helper");
    std::fs::create_dir_all(helper.join("src")).unwrap();
    std::fs::write(
        helper.join("Cargo.toml"),
        "[package]\nname = \"helper\"\nversion = \"0.1.0\"\nedition = \"2024\"\nlicense = \"Apache-2.0\"\npublish = false\n\n[dependencies]\n",
    )
    .unwrap();
    std::fs::write(
        helper.join("src/lib.rs"),
        "#![forbid(unsafe_code)]\n#[macro_export]\nmacro_rules! peek {\n    ($p:expr) => { unsafe { *$p } };\n}\n",
    )
    .unwrap();
    let lock = std::fs::read_to_string(root_dir.join("Cargo.lock"))
        .unwrap()
        .replace(
            "[[package]]\nname = \"tiny_guest\"\nversion = \"0.1.0\"\n",
            "[[package]]\nname = \"helper\"\nversion = \"0.1.0\"\n\n[[package]]\nname = \"tiny_guest\"\nversion = \"0.1.0\"\ndependencies = [\n \"helper\",\n]\n",
        );
    std::fs::write(root_dir.join("Cargo.lock"), lock).unwrap();
    let o = env.run(&["submit", s(&root_dir), "--skill", "tiny@1.0.0", "--json"]);
    assert_eq!(status(&o), 1, "{}", stderr(&o));
    let cause = json(&o)["cause"].as_str().unwrap().to_owned();
    assert_eq!(
        cause,
        "forbid-unsafe: unsafe-token: `vendor/helper/src/lib.rs:4`: an `unsafe` token"
    );
}

#[test]
fn a_fifo_symlink_gives_a_one_line_refusal_within_seconds() {
    let env = Env::new();
    let c = tiny_with(&env.dir.path().join("fifo"), QUIET_MAIN);
    assert!(
        std::process::Command::new("mkfifo")
            .arg(c.join("src/pipe"))
            .status()
            .unwrap()
            .success()
    );
    std::os::unix::fs::symlink("pipe", c.join("src/data.rs")).unwrap();
    let t = Instant::now();
    let o = env.run(&["submit", s(&c), "--skill", "tiny@1.0.0"]);
    let took = t.elapsed();
    assert_eq!(status(&o), 1, "{}", stderr(&o));
    assert!(took < Duration::from_secs(5), "{took:?}");
    let err = stderr(&o);
    one_clean_line(&err, "fifo");
    assert!(
        err.starts_with("airlock: rejected: source-tree: special-file: `src/data.rs`"),
        "{err}"
    );
    eprintln!(
        "FIFO symlink refused in {:.3} s: {}",
        took.as_secs_f64(),
        err.trim_end()
    );
}

#[test]
fn approval_lifetimes_are_checked_arithmetic_and_capped_by_policy() {
    let env = Env::new();
    let r = env.submit(&guest("baseline_fsm"), "planner@1.0.0");
    let d = r["digest"].as_str().unwrap().to_owned();
    let key = s(&env.key);
    for too_far in ["3000000d", "+9223372036854775807m", "9999999999999999d"] {
        let o = env.run(&strs(&approve_args(&d, "demo-reviewer", key, too_far)));
        let err = assert_one_line_error(&o, too_far);
        assert!(err.contains("too far"), "{too_far}: {err}");
    }
    if r["status"] == "awaiting-review" {
        let o = env.run(&strs(&approve_args(&d, "demo-reviewer", key, "30d")));
        assert_eq!(status(&o), 1, "{}", stderr(&o));
        assert!(stderr(&o).contains("approval-too-long"), "{}", stderr(&o));
        let o = env.run(&strs(&approve_args(&d, "demo-reviewer", key, "7d")));
        assert_eq!(status(&o), 0, "{}", stderr(&o));
    }
}

#[test]
fn a_reviewer_cannot_approve_a_submission_signed_with_their_own_key_whatever_the_environment() {
    let env = Env::new();
    let o = env
        .cmd(&[
            "submit",
            s(&guest("baseline_fsm")),
            "--skill",
            "planner@1.0.0",
            "--json",
        ])
        .env("AIRLOCK_SUBMITTER_KEY", &env.key)
        .env("AIRLOCK_ACTOR", "agent-7")
        .env("USER", "agent-7")
        .output()
        .unwrap();
    let r = json(&o);
    assert_eq!(
        r["submitter"], "demo-reviewer",
        "the key's owner, not the environment"
    );
    for g in r["gates"].as_array().unwrap() {
        assert_eq!(g["actor"], "demo-reviewer", "{g}");
    }
    let d = r["digest"].as_str().unwrap().to_owned();
    for actor in ["agent-7", "somebody-else"] {
        let o = env
            .cmd(&strs(&approve_args(&d, "demo-reviewer", s(&env.key), "8h")))
            .env("AIRLOCK_ACTOR", actor)
            .env("USER", actor)
            .output()
            .unwrap();
        assert_eq!(status(&o), 1, "{}", stderr(&o));
        assert!(stderr(&o).contains("self-approval"), "{}", stderr(&o));
    }
    env.verify_ok("after the refusals");
}

#[test]
fn unsigned_and_unknown_key_submissions_are_refused_at_the_door() {
    let env = Env::new();
    let module = guest("baseline_fsm");
    let o = env
        .cmd(&["submit", s(&module), "--skill", "planner@1.0.0"])
        .env_remove("AIRLOCK_SUBMITTER_KEY")
        .output()
        .unwrap();
    let err = assert_one_line_error(&o, "unsigned");
    assert!(err.contains("must be signed"), "{err}");
    let stranger = env.dir.path().join("stranger.key");
    assert_eq!(status(&env.run(&["keygen", "--out", s(&stranger)])), 0);
    let o = env
        .cmd(&["submit", s(&module), "--skill", "planner@1.0.0", "--json"])
        .env("AIRLOCK_SUBMITTER_KEY", &stranger)
        .output()
        .unwrap();
    assert_eq!(status(&o), 1, "{}", stderr(&o));
    assert_eq!(json(&o)["code"], "submitter-unknown");
    one_clean_line(&stderr(&o), "unknown key");
    assert!(!env.store.exists(), "nothing was taken in");
}

#[test]
fn key_files_are_bounded_and_must_be_private() {
    let env = Env::new();
    let module = guest("echo");
    let exposed = env.dir.path().join("exposed.key");
    std::fs::copy(env.key_of("agent-7"), &exposed).unwrap();
    std::fs::set_permissions(
        &exposed,
        std::os::unix::fs::PermissionsExt::from_mode(0o644),
    )
    .unwrap();
    let fifo = env.dir.path().join("fifo.key");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let sparse = env.dir.path().join("sparse.key");
    std::fs::File::create(&sparse)
        .unwrap()
        .set_len(1 << 30)
        .unwrap();
    std::fs::set_permissions(&sparse, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
    for (case, key, says) in [
        (
            "readable by others",
            exposed.as_path(),
            "readable or writable by others",
        ),
        ("a FIFO", fifo.as_path(), "not a regular file"),
        ("/dev/zero", Path::new("/dev/zero"), "not a regular file"),
        (
            "a sparse 1 GiB file",
            sparse.as_path(),
            "larger than 4096 bytes",
        ),
    ] {
        for verb in ["submit", "approve"] {
            let t = Instant::now();
            let o = if verb == "submit" {
                env.cmd(&["submit", s(&module), "--skill", "echo@1.0.0"])
                    .env("AIRLOCK_SUBMITTER_KEY", key)
                    .output()
                    .unwrap()
            } else {
                env.run(&strs(&approve_args(
                    "sha256:00",
                    "demo-reviewer",
                    s(key),
                    "8h",
                )))
            };
            assert!(t.elapsed() < Duration::from_secs(5), "{case} {verb}");
            let err = assert_one_line_error(&o, &format!("{case} {verb}"));
            assert!(err.contains(says), "{case} {verb}: {err}");
        }
    }
}

#[test]
fn guest_and_store_text_never_reaches_the_terminal_raw() {
    let env = Env::new();
    let req = root().join("guest_sdk/tests/examples/plan-request.json");
    let out = root().join("guest_sdk/tests/examples/plan-output.json");
    let mut doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let evil = "call-\u{1b}]0;owned\u{7}\u{1b}[2J\u{9b}31m\u{202e}";
    // The contract's skill-call example, under a hostile call id (every finding names it).
    doc["calls"] = serde_json::json!([{
        "call_id": evil,
        "skill": {"name": "insert_part", "version": "2.3.1"},
        "scene_receipt": {"observation_id": "obs-991", "event_time": "2026-07-16T10:22:31.420+09:00",
                          "max_age_ms": 120, "frame_tree": "cell-tf@11", "calibration": "wrist-cam@8"},
        "arguments": {"part_id": "bracket-red", "fixture_id": "jig-left",
                      "target_pose": {"frame": "jig-left", "unit": "m-rad", "value": [0, 0, 0.02, 0, 0, 0]},
                      "contact_limits": {"force_N": 12, "torque_Nm": 1.2}},
        "preconditions": ["part_grasp_verified", "fixture_clear", "precontact_pose_reached"],
        "completion": {"evaluator": "insertion-eval@4", "predicate": "seated_and_force_released"},
        "failure_policy": {"failure_family": "recoverable_alignment", "retry_budget": 1,
                           "reversible_until": "contact_depth_2mm", "on_failure": "retreat_to_precontact"},
        "risk_class": "contact_bounded", "deadline": "2026-07-16T10:22:32.000+09:00",
        "idempotency_key": evil
    }]);
    doc["rationale"] = evil.into();
    let hostile = env.dir.path().join("hostile-output.json");
    std::fs::write(&hostile, serde_json::to_vec(&doc).unwrap()).unwrap();
    for json_flag in [false, true] {
        let mut args = vec!["check", "--request", s(&req), "--output", s(&hostile)];
        if json_flag {
            args.push("--json");
        }
        let o = env.run(&args);
        assert!(matches!(status(&o), 0 | 1), "{}", stderr(&o));
        for (stream, bytes) in [("stdout", &o.stdout), ("stderr", &o.stderr)] {
            let text = String::from_utf8_lossy(bytes);
            assert!(
                !text
                    .chars()
                    .any(|c| promotion::sanitize::is_unsafe_char(c) && c != '\n'),
                "json {json_flag} {stream}: {text:?}"
            );
        }
        if json_flag {
            // Still valid JSON, the string intact once parsed.
            let v = json(&o);
            assert!(v.to_string().contains("owned"), "{v}");
        } else {
            let text = String::from_utf8_lossy(&o.stdout);
            assert!(text.contains("\\u{1b}]0;owned"), "{text}");
        }
    }
}

#[test]
fn runner_limits_wasmtime_would_refuse_are_refused_by_airlock_policies() {
    let env = Env::new();
    for (field, value) in [
        (
            "stack_bytes = 1_048_576",
            "stack_bytes = 9_223_372_036_854_775_807",
        ),
        (
            "table_elements = 100_000",
            "table_elements = 9_223_372_036_854_775_807",
        ),
        (
            "deadline_ms = 2_000",
            "deadline_ms = 9_223_372_036_854_775_807",
        ),
    ] {
        let dir = env.dir.path().join(format!("p-{}", &value[..8]));
        crate::copy_policies(&dir, "");
        let p = dir.join("runner.toml");
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains(field), "runner.toml changed: {field}");
        std::fs::write(&p, text.replace(field, value)).unwrap();
        let o = env
            .cmd(&["policies"])
            .env("AIRLOCK_POLICIES", &dir)
            .output()
            .unwrap();
        let err = assert_one_line_error(&o, value);
        let name = field.split(' ').next().unwrap();
        assert!(
            err.contains("runner.toml") && err.contains(&format!("limits.{name}")),
            "{err}"
        );
    }
}

#[test]
fn verify_checks_the_layout_marker_and_every_submission_signature() {
    let env = Env::new();
    let r = env.submit(&guest("echo"), "echo@1.0.0");
    let d = r["digest"].as_str().unwrap().to_owned();
    env.verify_ok("fresh");
    let layout = env.store.join("oci-layout");
    let original = std::fs::read(&layout).unwrap();
    std::fs::write(&layout, br#"{"imageLayoutVersion":"9.9.9"}"#).unwrap();
    let (report, err) = env.verify_bad("oci-layout changed");
    assert_eq!(report["first_bad"]["kind"], "layout", "{report}");
    eprintln!("oci-layout changed: {}", err.trim_end());
    std::fs::write(&layout, original).unwrap();
    env.verify_ok("layout restored");
    // A second submission envelope forged by a stranger in agent-7's name.
    let store = promotion::Store::open(&env.store).unwrap();
    let c = store.find_candidate(&d).unwrap().unwrap();
    let real = promotion::submitter::stored_submissions(&store, &c).unwrap();
    let payload = real[0].envelope.payload_bytes().unwrap();
    let mallory = promotion::attest::generate_key().unwrap();
    let mut forged = promotion::attest::sign_envelope(
        &mallory,
        promotion::attest::IN_TOTO_PAYLOAD_TYPE,
        &payload,
    );
    forged.signatures[0].keyid = real[0].envelope.signatures[0].keyid.clone();
    let m = store
        .attach(
            &c.manifest_digest,
            promotion::submitter::KIND_SUBMISSION,
            promotion::attest::DSSE_MEDIA_TYPE,
            &forged.to_bytes().unwrap(),
        )
        .unwrap();
    let (report, _) = env.verify_bad("forged submission");
    assert_eq!(report["first_bad"]["kind"], "submission", "{report}");
    assert_eq!(report["first_bad"]["name"], m.to_string(), "{report}");
    assert!(
        report["first_bad"]["message"]
            .as_str()
            .unwrap()
            .contains("does not verify"),
        "{report}"
    );
}
