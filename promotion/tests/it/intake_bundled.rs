//! The bundled guests submitted as crate source.
//!
//! As they sit in the repository (`guests/<name>`) they are workspace members: no Cargo.lock of
//! their own, keys inherited from the repository's workspace, path dependencies on
//! `../planner_core` and friends. Intake refuses that at the `source-tree` gate, naming each
//! escaping path. A self-contained snapshot of the same guest (the crate, its path crates
//! vendored under `vendor/`, the repository's pinned versions in its own Cargo.lock) passes every
//! source check, its registry build scripts and proc-macros matched against the audited lists
//! by name, version and checksum; one snapshot (baseline_fsm) is built twice for real.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use promotion::receipt::ReceiptSubject;
use promotion::source::snapshot::{self, standalone_manifest};
use promotion::source::{AuditedCrate, SourcePolicy, check_crate};
use promotion::{Status, Verdict};

use crate::{codes, submit, tree};

const GUESTS: [&str; 7] = [
    "baseline_fsm",
    "candidate_planner",
    "echo",
    "flawed_no_contact",
    "flawed_note_force",
    "flawed_retry_budget",
    "flawed_stale",
];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn read_toml(path: &Path) -> toml::Table {
    std::fs::read_to_string(path).unwrap().parse().unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// The directory of a workspace crate named `name` (guest_sdk or a crate under guests/).
fn crate_dir(name: &str) -> PathBuf {
    let top = repo().join(name);
    if top.join("Cargo.toml").is_file() {
        top
    } else {
        repo().join("guests").join(name)
    }
}

/// The names of the path crates `manifest` depends on (normal dependencies only).
fn path_deps(manifest: &toml::Table, ws_deps: &toml::Table) -> Vec<String> {
    let Some(deps) = manifest.get("dependencies").and_then(|d| d.as_table()) else {
        return Vec::new();
    };
    deps.iter()
        .filter(|(name, spec)| {
            spec.get("optional").and_then(|o| o.as_bool()) != Some(true)
                && (spec.get("path").is_some()
                    || (spec.get("workspace").and_then(|w| w.as_bool()) == Some(true)
                        && ws_deps
                            .get(name.as_str())
                            .is_some_and(|d| d.get("path").is_some())))
        })
        .map(|(name, _)| name.clone())
        .collect()
}

/// Writes a self-contained snapshot of bundled guest `guest` into `out`: the form a generator
/// submits (the library's [`standalone_manifest`] for every crate, the path crates under
/// `vendor/`, guest_sdk as [`snapshot::guest_sdk`] vendors it). Returns `out`.
pub fn snapshot(guest: &str, out: &Path) -> PathBuf {
    let root = read_toml(&repo().join("Cargo.toml"));
    let ws_deps = root["workspace"]["dependencies"].as_table().unwrap();
    // The closure of path crates.
    let mut local = vec![guest.to_owned()];
    let mut i = 0;
    while let Some(name) = local.get(i).cloned() {
        for d in path_deps(&read_toml(&crate_dir(&name).join("Cargo.toml")), ws_deps) {
            if !local.contains(&d) {
                local.push(d);
            }
        }
        i += 1;
    }
    let vendored: Vec<String> = local[1..].to_vec();
    for name in &vendored {
        let dir = out.join("vendor").join(name);
        if name == "guest_sdk" {
            snapshot::guest_sdk().unwrap().write_to(&dir).unwrap();
            continue;
        }
        copy_dir(&crate_dir(name).join("src"), &dir.join("src"));
        let m = standalone_manifest(
            &read_toml(&crate_dir(name).join("Cargo.toml")),
            &root,
            &vendored,
            "../",
        )
        .unwrap();
        std::fs::write(dir.join("Cargo.toml"), toml::to_string(&m).unwrap()).unwrap();
    }
    copy_dir(&crate_dir(guest).join("src"), &out.join("src"));
    let mut m = standalone_manifest(
        &read_toml(&crate_dir(guest).join("Cargo.toml")),
        &root,
        &vendored,
        "vendor/",
    )
    .unwrap();
    m.insert(
        "workspace".to_owned(),
        toml::Value::Table(toml::Table::new()),
    );
    let mut profile = toml::Table::new();
    profile.insert("release".to_owned(), root["profile"]["release"].clone());
    m.insert("profile".to_owned(), toml::Value::Table(profile));
    std::fs::write(out.join("Cargo.toml"), toml::to_string(&m).unwrap()).unwrap();
    // The repository's pinned versions, pruned to this graph by cargo (offline, no upgrade).
    std::fs::copy(repo().join("Cargo.lock"), out.join("Cargo.lock")).unwrap();
    let o = Command::new("cargo")
        .args([
            "metadata",
            "--offline",
            "--format-version",
            "1",
            "--manifest-path",
        ])
        .arg(out.join("Cargo.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out.to_path_buf()
}

fn subject(guest: &str) -> ReceiptSubject {
    ReceiptSubject {
        skill: format!("{guest}@1.0.0"),
        digest: None,
    }
}

fn deny_installed() -> bool {
    crate::cargo_deny_installed()
}

/// The snapshots of every bundled guest, taken once per test run (under the test target's
/// temporary directory, replaced each run).
fn snapshots() -> &'static [(String, PathBuf)] {
    static S: OnceLock<Vec<(String, PathBuf)>> = OnceLock::new();
    S.get_or_init(|| {
        let base = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bundled-guest-snapshots");
        let _ = std::fs::remove_dir_all(&base);
        GUESTS
            .iter()
            .map(|g| (g.to_string(), snapshot(g, &base.join(g))))
            .collect()
    })
}

#[test]
fn bundled_guests_in_the_repository_are_refused_as_not_self_contained() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    for g in GUESTS {
        let s = submit(
            &store,
            &repo().join("guests").join(g),
            &format!("{g}@1.0.0"),
        )
        .unwrap();
        assert_eq!(s.status, Status::Rejected, "{g}");
        assert!(s.recorded.is_none() && s.digest.is_none(), "{g}");
        assert_eq!(s.gates.len(), 1, "{g}: only source-tree runs");
        let gate = &s.gates[0];
        assert_eq!(gate.gate.name, "source-tree");
        let mut got = codes(&s);
        got.sort();
        got.dedup();
        let want = if g == "echo" {
            vec!["missing-lockfile", "workspace-outside-submission"]
        } else {
            vec![
                "missing-lockfile",
                "path-outside-submission",
                "workspace-outside-submission",
            ]
        };
        assert_eq!(got, want, "{g}: {:?}", gate.findings);
        let messages: Vec<&str> = gate.findings.iter().map(|f| f.message.as_str()).collect();
        // Each escaping path is named with its dependency.
        let escapes: Vec<&&str> = messages
            .iter()
            .filter(|m| m.contains("outside the submitted directory"))
            .collect();
        let manifest = read_toml(&repo().join("guests").join(g).join("Cargo.toml"));
        for table in ["dependencies", "dev-dependencies"] {
            for (dep, spec) in manifest
                .get(table)
                .and_then(|t| t.as_table())
                .into_iter()
                .flatten()
            {
                if let Some(p) = spec.get("path").and_then(|p| p.as_str()) {
                    let line = format!("dependency `{dep}` in `Cargo.toml` has path `{p}`");
                    assert!(
                        escapes.iter().any(|m| m.starts_with(&line)),
                        "{g}: {line}: {messages:?}"
                    );
                }
            }
        }
        // Inheriting from the repository's workspace is named, key by key.
        let ws = messages
            .iter()
            .find(|m| m.contains("no `[workspace]` root"))
            .unwrap();
        assert!(
            ws.contains("`package.version`") && ws.contains("`dependencies.guest_sdk`"),
            "{ws}"
        );
    }
    assert!(!store.exists(), "{:?}", tree(&store));
}

#[test]
fn bundled_guest_snapshots_pass_every_source_check() {
    let list = snapshots();
    let policy = SourcePolicy::builtin();
    for (g, dir) in list {
        let out = check_crate(dir, &subject(g), &policy, "test").unwrap();
        assert!(out.module.is_none());
        let names: Vec<&str> = out.receipts.iter().map(|r| r.gate.name.as_str()).collect();
        assert_eq!(
            names,
            ["source-tree", "dependencies", "forbid-unsafe", "cargo-deny"],
            "{g}"
        );
        for r in &out.receipts[..3] {
            assert_eq!(
                r.verdict,
                Verdict::Pass,
                "{g} {}: {:?}",
                r.gate.name,
                r.findings
            );
        }
        if deny_installed() {
            let r = &out.receipts[3];
            assert_eq!(r.verdict, Verdict::Pass, "{g} cargo-deny: {:?}", r.findings);
        }
        let deps = &out.receipts[1];
        // The audited build-time code the guest needs, matched by name, version and checksum.
        let audited: Vec<&str> = deps.facts["audited_build_time_code"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        for want in [
            "build-script serde 1.0.228",
            "build-script serde_json 1.0.157",
            "build-script proc-macro2 1.0.107",
            "proc-macro serde_derive 1.0.228",
            "proc-macro time-macros 0.2.32",
        ] {
            assert!(audited.contains(&want), "{g}: {want} not in {audited:?}");
        }
        // guest_sdk is carried by the submission (a path crate inside it), pinned crates by
        // checksum.
        let list = deps.facts["dependencies"].as_array().unwrap();
        let sdk = list.iter().find(|d| d["name"] == "guest_sdk").unwrap();
        assert_eq!(sdk["source"], "path:vendor/guest_sdk", "{g}");
        // ... and recognised as the guest SDK this airlock was built with.
        let fact = &deps.facts["guest_sdk"];
        assert_eq!(fact["recognised"], true, "{g}: {fact}");
        assert_eq!(fact["path"], "vendor/guest_sdk");
        assert_eq!(
            fact["digest"],
            snapshot::guest_sdk().unwrap().digest().to_string(),
            "{g}"
        );
        let serde = list.iter().find(|d| d["name"] == "serde").unwrap();
        assert_eq!(serde["version"], "1.0.228");
        assert_eq!(serde["checksum"].as_str().unwrap().len(), 64);
        // Every crate of the submission is under the unsafe rule (guest_sdk by its [lints]).
        let roots = out.receipts[2].facts["crate_roots"].as_array().unwrap();
        assert!(
            roots.iter().any(|r| r == "vendor/guest_sdk/src/lib.rs"),
            "{g}: {roots:?}"
        );
        assert!(roots.iter().any(|r| r == "src/main.rs"), "{g}: {roots:?}");
    }
}

#[test]
fn unaudited_build_time_code_is_refused_naming_crate_and_rule() {
    let list = snapshots();
    let dir = &list.iter().find(|(g, _)| g == "echo").unwrap().1;
    let mut policy = SourcePolicy::builtin();
    // One audited checksum wrong, one version the lock does not have, one crate missing.
    let tamper = |list: &mut Vec<AuditedCrate>, name: &str, f: &dyn Fn(&mut AuditedCrate)| {
        f(list.iter_mut().find(|c| c.name == name).unwrap());
    };
    tamper(&mut policy.build_scripts, "serde_json", &|c| {
        c.checksum = "0".repeat(64)
    });
    tamper(&mut policy.build_scripts, "zmij", &|c| {
        c.version = "1.0.0".to_owned()
    });
    policy.proc_macros.retain(|c| c.name != "time-macros");
    let out = check_crate(dir, &subject("echo"), &policy, "test").unwrap();
    let deps = &out.receipts[1];
    assert_eq!(deps.gate.name, "dependencies");
    assert_eq!(deps.verdict, Verdict::Reject);
    let got: Vec<(&str, &str)> = deps
        .findings
        .iter()
        .map(|f| (f.code.as_str(), f.message.as_str()))
        .collect();
    assert_eq!(got.len(), 3, "{got:?}");
    assert!(
        got.contains(&(
            "build-script",
            "`serde_json 1.0.157` has a build script: its Cargo.lock checksum \
         `debc07d7854b58dfc9e9b75c1ed833dbc8fa7e5a1458fc0c7e33d217567eb9cc` differs from the \
         audited `0000000000000000000000000000000000000000000000000000000000000000`"
        )),
        "{got:?}"
    );
    assert!(got.contains(&(
        "build-script",
        "`zmij 1.0.23` has a build script: `[[airlock.build-script]]` in guest-deny.toml audits `zmij` 1.0.0 only"
    )), "{got:?}");
    assert!(got.contains(&(
        "proc-macro",
        "`time-macros 0.2.32` is a proc-macro crate: `time-macros` is not on `[[airlock.proc-macro]]` in guest-deny.toml"
    )), "{got:?}");
}

#[test]
fn a_build_script_in_a_crate_the_submission_carries_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = snapshot("echo", &tmp.path().join("echo"));
    // Even on the audited list by name, a crate of the submission has no checksum to audit.
    std::fs::write(dir.join("vendor/guest_sdk/build.rs"), "fn main() {}\n").unwrap();
    let out = check_crate(&dir, &subject("echo"), &SourcePolicy::builtin(), "test").unwrap();
    let deps = &out.receipts[1];
    assert_eq!(deps.findings.len(), 1, "{:?}", deps.findings);
    assert_eq!(deps.findings[0].code, "build-script");
    assert!(
        deps.findings[0]
            .message
            .starts_with("`guest_sdk 0.1.0` has a build script: a crate of the submission may not"),
        "{}",
        deps.findings[0].message
    );
}

#[test]
fn a_changed_vendored_guest_sdk_is_recorded_as_not_recognised() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = snapshot("echo", &tmp.path().join("echo"));
    let lib = dir.join("vendor/guest_sdk/src/lib.rs");
    let text =
        std::fs::read_to_string(&lib).unwrap() + "\n/// One more line.\npub const EXTRA: u8 = 1;\n";
    std::fs::write(&lib, text).unwrap();
    let out = check_crate(&dir, &subject("echo"), &SourcePolicy::builtin(), "test").unwrap();
    let deps = &out.receipts[1];
    // Still first-party code under every rule, and no refusal: the receipt says what it is.
    assert_eq!(deps.verdict, Verdict::Pass, "{:?}", deps.findings);
    let fact = &deps.facts["guest_sdk"];
    assert_eq!(fact["recognised"], false, "{fact}");
    assert_eq!(fact["version"], "0.1.0");
    let ours = snapshot::guest_sdk().unwrap();
    assert_eq!(
        fact["airlock_guest_sdk"]["digest"],
        ours.digest().to_string()
    );
    assert_ne!(fact["digest"], ours.digest().to_string());
}

#[test]
fn baseline_fsm_snapshot_builds_twice_identically_and_awaits_review() {
    if !deny_installed() {
        println!("cargo-deny is not installed: the source build did NOT run");
        return;
    }
    let list = snapshots();
    let dir = &list.iter().find(|(g, _)| g == "baseline_fsm").unwrap().1;
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    let s = submit(&store, dir, "tabletop-planner@1.0.0").unwrap();
    assert_eq!(s.status, Status::AwaitingReview, "{:?}", s.gates);
    let build = s
        .gates
        .iter()
        .find(|g| g.gate.name == "reproducible-build")
        .unwrap();
    let digests = build.facts["build_digests"].as_array().unwrap();
    assert_eq!(digests[0], digests[1]);
    assert_eq!(digests[0], s.digest.unwrap().to_string());
    assert!(
        build.facts["rustflags"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "--forbid=unsafe_code")
    );
    let analysis = s.gates.last().unwrap();
    assert_eq!(analysis.gate.name, "static-analysis");
    assert_eq!(analysis.verdict, Verdict::Pass, "{:?}", analysis.findings);
    assert!(s.recorded.is_some());
}
