//! Guest crate submissions: refusals before any build, and one locked, reproducible build.

use std::path::{Path, PathBuf};

use promotion::{Status, Verdict};

use crate::{codes, submit, tree};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

use crate::cargo_deny_installed;

/// A copy of fixture `name` under `dir`, to alter.
fn copy_fixture(name: &str, dir: &Path) -> PathBuf {
    let to = dir.join(name);
    for f in ["Cargo.toml", "Cargo.lock", "src/main.rs"] {
        let target = to.join(f);
        std::fs::create_dir_all(target.parent().unwrap()).unwrap();
        std::fs::copy(fixture(name).join(f), target).unwrap();
    }
    to
}

fn gate_names(s: &promotion::Submission) -> Vec<&str> {
    s.gates.iter().map(|g| g.gate.name.as_str()).collect()
}

/// A refusal before building: rejected, no module, store untouched, no build gate ran.
fn assert_refused_before_build(s: &promotion::Submission, store: &Path) {
    assert_eq!(s.status, Status::Rejected);
    assert!(s.digest.is_none());
    assert!(s.recorded.is_none());
    assert!(
        !gate_names(s).contains(&"reproducible-build"),
        "{:?}",
        gate_names(s)
    );
    assert!(!store.exists(), "{:?}", tree(store));
}

#[test]
fn crate_with_a_denied_dependency_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    let s = submit(&store, &fixture("denied_dep"), "denied_dep@0.1.0").unwrap();
    assert_refused_before_build(&s, &store);
    let deny = s
        .gates
        .iter()
        .find(|g| g.gate.name == "cargo-deny")
        .unwrap();
    if cargo_deny_installed() {
        assert_eq!(deny.verdict, Verdict::Reject);
        assert_eq!(codes(&s), ["denied-crate"], "{:?}", s.gates);
        assert!(
            deny.findings[0].message.contains("hex"),
            "{:?}",
            deny.findings
        );
        assert!(
            deny.facts["cargo_deny"]
                .as_str()
                .unwrap()
                .contains("cargo-deny")
        );
    } else {
        println!("cargo-deny is not installed: its gate was not measured (and that rejects)");
        assert_eq!(deny.verdict, Verdict::NotMeasured);
        assert_eq!(codes(&s), ["cargo-deny-missing"]);
    }
    // The dependency list is recorded.
    let deps = &s.gates[1].facts["dependencies"];
    assert_eq!(deps[0]["name"], "hex", "{deps}");
    assert_eq!(deps[0]["version"], "0.4.3");
}

#[test]
fn crate_with_a_build_script_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    let s = submit(&store, &fixture("build_script"), "build_script@0.1.0").unwrap();
    assert_refused_before_build(&s, &store);
    let deps = s
        .gates
        .iter()
        .find(|g| g.gate.name == "dependencies")
        .unwrap();
    assert_eq!(deps.verdict, Verdict::Reject);
    assert_eq!(deps.findings[0].code, "build-script");
    assert!(deps.findings[0].message.contains("`build_script 0.1.0`"));
    assert!(
        codes(&s).iter().all(|c| c == "build-script"),
        "{:?}",
        codes(&s)
    );
}

#[test]
fn crate_without_forbid_unsafe_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    let s = submit(&store, &fixture("unsafe_code"), "unsafe_code@0.1.0").unwrap();
    assert_refused_before_build(&s, &store);
    let g = s
        .gates
        .iter()
        .find(|g| g.gate.name == "forbid-unsafe")
        .unwrap();
    let got: Vec<&str> = g.findings.iter().map(|f| f.code.as_str()).collect();
    assert_eq!(
        got,
        ["unsafe-not-forbidden", "unsafe-token"],
        "{:?}",
        g.findings
    );
    assert!(g.findings[0].message.contains("src/main.rs"));
    // The token names its file and line (line 6: `let y = unsafe { … }`), not the comment's.
    assert!(
        g.findings[1].message.contains("`src/main.rs:6`"),
        "{}",
        g.findings[1].message
    );
    assert_eq!(g.facts["unsafe_tokens"], 1);
}

#[test]
fn crate_tree_refusals() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    // No Cargo.lock.
    let c = copy_fixture("tiny_guest", &tmp.path().join("nolock"));
    std::fs::remove_file(c.join("Cargo.lock")).unwrap();
    let s = submit(&store, &c, "tiny_guest@0.1.0").unwrap();
    assert_refused_before_build(&s, &store);
    assert_eq!(codes(&s), ["missing-lockfile"]);
    assert_eq!(gate_names(&s), ["source-tree"]);
    // A symlink out of the crate, and a cargo configuration.
    let c = copy_fixture("tiny_guest", &tmp.path().join("escape"));
    std::os::unix::fs::symlink("/etc/passwd", c.join("src/secrets.rs")).unwrap();
    std::os::unix::fs::symlink("../../..", c.join("up")).unwrap();
    std::fs::create_dir_all(c.join(".cargo")).unwrap();
    std::fs::write(
        c.join(".cargo/config.toml"),
        "[build]\nrustc-wrapper = \"/bin/sh\"\n",
    )
    .unwrap();
    std::fs::write(
        c.join("rust-toolchain.toml"),
        "[toolchain]\nchannel = \"nightly\"\n",
    )
    .unwrap();
    let s = submit(&store, &c, "tiny_guest@0.1.0").unwrap();
    assert_refused_before_build(&s, &store);
    let mut got = codes(&s);
    got.sort();
    assert_eq!(
        got,
        [
            "cargo-config",
            "symlink-outside-crate",
            "symlink-outside-crate",
            "toolchain-override"
        ]
    );
    // A symlink inside the crate to a file is fine (copied as a file).
    let c = copy_fixture("unsafe_code", &tmp.path().join("inside"));
    std::os::unix::fs::symlink("main.rs", c.join("src/alias.rs")).unwrap();
    let s = submit(&store, &c, "unsafe_code@0.1.0").unwrap();
    assert_eq!(
        s.gates[0].verdict,
        Verdict::Pass,
        "{:?}",
        s.gates[0].findings
    );
}

#[test]
fn tiny_guest_builds_twice_identically_and_awaits_review() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    let s = submit(&store, &fixture("tiny_guest"), "tiny_guest@0.1.0").unwrap();
    if !cargo_deny_installed() {
        println!("cargo-deny is not installed: the source build did NOT run (gate not measured)");
        assert_eq!(s.status, Status::Rejected);
        assert_eq!(codes(&s), ["cargo-deny-missing"]);
        return;
    }
    assert_eq!(
        gate_names(&s),
        [
            "source-tree",
            "dependencies",
            "forbid-unsafe",
            "cargo-deny",
            "reproducible-build",
            "static-analysis"
        ]
    );
    assert_eq!(s.status, Status::AwaitingReview, "{:?}", s.gates);
    let build = &s.gates[4];
    let digests = build.facts["build_digests"].as_array().unwrap();
    assert_eq!(digests[0], digests[1]);
    assert_eq!(digests[0], s.digest.unwrap().to_string());
    assert!(
        build.facts["toolchain"]["release"].is_string(),
        "{}",
        build.facts
    );
    assert_eq!(
        build.inputs["Cargo.lock"],
        policy::Digest::of(&std::fs::read(fixture("tiny_guest").join("Cargo.lock")).unwrap()),
        "the build names the Cargo.lock it was given"
    );
    assert_eq!(build.facts["dependencies"], serde_json::json!([]));
    // No build path leaks into the module.
    let module = promotion::Store::open(&store)
        .unwrap()
        .read_blob(&s.digest.unwrap())
        .unwrap();
    let text = String::from_utf8_lossy(&module);
    assert!(
        !text.contains("airlock-intake-"),
        "a temporary path is in the module"
    );
    // Every receipt names the built module as its subject.
    for g in &s.gates {
        assert_eq!(g.subject.digest, s.digest, "{}", g.gate.name);
    }
}
