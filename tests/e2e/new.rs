//! `airlock new`: scaffolds that pass intake as they stand. Rust: scaffold → `airlock submit
//! DIR` → every intake gate passes, the vendored guest SDK recognised; C: scaffold → `build.sh`
//! (clang + wasi-libc) → `airlock run` completes with a plan the broker passes.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

use crate::{airlock, airlock_in, intake_gate, json, root, s, status};

/// `airlock new NAME --lang LANG --dir DIR --json`, which must succeed.
fn scaffold(dir: &Path, name: &str, lang: &str) -> Value {
    let o = airlock(&["new", name, "--lang", lang, "--dir", s(dir), "--json"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    // The files listed are the files written, and nothing else.
    let mut listed: Vec<String> = r["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_owned())
        .collect();
    listed.sort();
    assert_eq!(listed, files_under(dir), "{r}");
    // The document has exactly the fields of its schema (schemas/index.json `verbs.new`).
    let index: Value =
        serde_json::from_slice(&std::fs::read(root().join("schemas/index.json")).unwrap()).unwrap();
    assert_eq!(index["verbs"]["new"], "new-report.schema.json");
    let schema: Value = serde_json::from_slice(
        &std::fs::read(root().join("schemas/new-report.schema.json")).unwrap(),
    )
    .unwrap();
    let keys = |v: &Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(&r), keys(&schema["properties"]), "{r}");
    let sdk_schema = &schema["properties"]["guest_sdk"]["oneOf"][1]["properties"];
    if !r["guest_sdk"].is_null() {
        assert_eq!(keys(&r["guest_sdk"]), keys(sdk_schema), "{r}");
    }
    r
}

/// Every file under `dir`, relative, sorted.
fn files_under(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().display().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// `(name, version, checksum)` of the registry packages of a Cargo.lock.
fn lock_pins(path: &Path) -> Vec<(String, String, String)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = Vec::new();
    for block in text.split("[[package]]").skip(1) {
        let field = |key: &str| {
            block
                .lines()
                .find_map(|l| l.strip_prefix(&format!("{key} = \"")))
                .and_then(|v| v.strip_suffix('"'))
                .map(str::to_owned)
        };
        if let (Some(n), Some(v), Some(c)) = (field("name"), field("version"), field("checksum")) {
            out.push((n, v, c));
        }
    }
    out.sort();
    out
}

/// How to rewrite the lock template from the workspace's pins.
const STALE: &str =
    "AIRLOCK_BLESS=1 cargo test -p airlock --test e2e new_rust rewrites the template";

/// Rewrites `airlock/templates/rust/Cargo.lock.in` from the workspace's Cargo.lock: cargo prunes
/// it to the scaffold at `dir` (offline, nothing upgraded), and the scaffold's own entry is
/// dropped (`airlock new` adds it under the new crate's name).
fn bless_lock_template(dir: &Path) {
    std::fs::copy(root().join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();
    let o = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--offline",
            "--format-version",
            "1",
            "--manifest-path",
        ])
        .arg(dir.join("Cargo.toml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lock = std::fs::read_to_string(dir.join("Cargo.lock")).unwrap();
    let root_entry = "[[package]]\nname = \"probe-planner\"\n";
    let kept: Vec<&str> = lock
        .trim_end()
        .split("\n\n")
        .filter(|b| !b.starts_with(root_entry))
        .collect();
    let path = root().join("airlock/templates/rust/Cargo.lock.in");
    std::fs::write(&path, kept.join("\n\n") + "\n").unwrap();
    println!("rewrote {}: rebuild and run the test again", path.display());
}

/// Whether cargo-deny is installed; under CI (`CI` set) it must be (`.ci/run` installs it).
fn deny_installed() -> bool {
    let ok = Command::new("cargo-deny")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "cargo-deny is not installed but CI is set: .ci/run installs it before the tests"
    );
    ok
}

#[test]
fn new_rust_scaffold_passes_every_intake_gate_as_it_stands() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("probe");
    let r = scaffold(&dir, "probe-planner", "rust");
    assert_eq!(r["lang"], "rust");
    for f in [
        "Cargo.toml",
        "Cargo.lock",
        "src/lib.rs",
        "src/main.rs",
        "request.json",
        "vendor/guest_sdk/Cargo.toml",
        "vendor/guest_sdk/src/lib.rs",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    // The vendored SDK is the repository's, byte for byte.
    for e in std::fs::read_dir(root().join("guest_sdk/src")).unwrap() {
        let p = e.unwrap().path();
        let vendored = dir
            .join("vendor/guest_sdk/src")
            .join(p.file_name().unwrap());
        assert_eq!(
            std::fs::read(&p).unwrap(),
            std::fs::read(&vendored).unwrap(),
            "{}",
            p.display()
        );
    }
    if std::env::var_os("AIRLOCK_BLESS").is_some() {
        bless_lock_template(&dir);
        return;
    }
    // The lock is exactly what cargo resolves (nothing to change under `--locked`), and pins
    // what the workspace pins: the versions and checksums intake's audited lists cover.
    let lock = std::fs::read(dir.join("Cargo.lock")).unwrap();
    let o = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--locked",
            "--offline",
            "--format-version",
            "1",
            "--manifest-path",
        ])
        .arg(dir.join("Cargo.toml"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the scaffold's Cargo.lock is stale against its manifests \
         (airlock/templates/rust/Cargo.lock.in must be the guest SDK's locked graph; \
         `{STALE}`): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(std::fs::read(dir.join("Cargo.lock")).unwrap(), lock);
    let repo_pins = lock_pins(&root().join("Cargo.lock"));
    for pin in lock_pins(&dir.join("Cargo.lock")) {
        assert!(
            repo_pins.contains(&pin),
            "{pin:?} is not what the workspace's Cargo.lock pins: `{STALE}`"
        );
    }

    let store = tmp.path().join("store");
    let o = airlock_in(
        tmp.path(),
        &[
            "submit",
            s(&dir),
            "--skill",
            "probe_planner@0.1.0",
            "--store",
            s(&store),
            "--json",
        ],
    );
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    let r2 = json(&o);
    let verdict = |gate: &str| intake_gate(&r2, gate)["verdict"].clone();
    for gate in ["source-tree", "dependencies", "forbid-unsafe"] {
        assert_eq!(verdict(gate), "pass", "{gate}: {}", intake_gate(&r2, gate));
    }
    let sdk = &intake_gate(&r2, "dependencies")["facts"]["guest_sdk"];
    assert_eq!(sdk["recognised"], true, "{sdk}");
    assert_eq!(sdk["path"], "vendor/guest_sdk");
    assert_eq!(sdk["digest"], r["guest_sdk"]["digest"]);
    if !deny_installed() {
        println!(
            "cargo-deny is not installed: the cargo-deny gate is not measured and the scaffold was NOT built"
        );
        assert_eq!(verdict("cargo-deny"), "not_measured");
        return;
    }
    for gate in [
        "cargo-deny",
        "reproducible-build",
        "static-analysis",
        "smoke",
        "resource-profile",
        "determinism",
    ] {
        assert_eq!(
            verdict(gate),
            "pass",
            "{gate}: {}\n{stderr}",
            intake_gate(&r2, gate)
        );
    }
    assert_eq!(r2["recorded"], true, "{stderr}");
    // A hand-off to a human is the floor every candidate must beat: the gates that measure the
    // planner refuse it until it plans better, so the submission as a whole is rejected.
    assert_eq!(status(&o), 1, "{stderr}");
    assert_eq!(r2["status"], "rejected");
    assert_eq!(verdict("held-out-replay"), "reject");
}

#[test]
fn new_refuses_a_bad_name_a_used_directory_and_an_unknown_language() {
    let tmp = tempfile::tempdir().unwrap();
    let used = tmp.path().join("used");
    std::fs::create_dir_all(&used).unwrap();
    std::fs::write(used.join("keep.txt"), "mine").unwrap();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    for (args, want) in [
        (
            vec!["new", "2fast", "--dir", s(&tmp.path().join("x"))],
            "airlock: invalid name `2fast`: it must start with a lowercase ASCII letter",
        ),
        (
            vec!["new", "fn", "--dir", s(&tmp.path().join("x"))],
            "airlock: invalid name `fn`: it is a Rust keyword",
        ),
        (
            vec!["new", "serde", "--dir", s(&tmp.path().join("x"))],
            "airlock: invalid name `serde`: a crate of that name is already in the scaffold's dependencies",
        ),
        (
            vec!["new", "ok", "--dir", s(&used)],
            "exists and is not empty",
        ),
        (
            vec!["new", "ok", "--lang", "c", "--dir", s(&file)],
            "exists and is not a directory",
        ),
        (vec!["new", "ok", "--lang", "go"], "invalid value 'go'"),
    ] {
        let o = airlock_in(tmp.path(), &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(status(&o), 2, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?}");
    }
    // Nothing was written anywhere.
    assert_eq!(files_under(tmp.path()), ["a-file", "used/keep.txt"]);
    assert!(!tmp.path().join("x").exists());
    // The default directory is `./NAME`; an empty directory is fine.
    let o = airlock_in(tmp.path(), &["new", "plain", "--lang", "c"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("wrote c guest `plain`"), "{out}");
    assert!(tmp.path().join("plain/planner.c").is_file());
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = airlock_in(tmp.path(), &["new", "e", "--dir", s(&empty), "--lang", "c"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
}

/// Whether clang can build a C program for wasm32-wasip1 against wasi-libc. Under CI (`CI`
/// set) it must (`.ci/run` installs clang, lld, wasi-libc and the wasm32 compiler-rt).
fn c_toolchain(dir: &Path) -> bool {
    let probe = dir.join("probe.c");
    std::fs::write(&probe, "#include <stdio.h>\nint main(void) { return 0; }\n").unwrap();
    let ok = Command::new("clang")
        .args(["--target=wasm32-wasi", "-o"])
        .arg(dir.join("probe.wasm"))
        .arg(&probe)
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "clang cannot build for wasm32-wasi against wasi-libc but CI is set: .ci/run installs clang, lld, wasi-libc and libclang-rt-dev-wasm32"
    );
    ok
}

/// `airlock run MODULE --request REQUEST --json`: its report, after checking it completed.
fn run_completed(module: &Path, request: &Path) -> Value {
    let o = airlock(&["run", s(module), "--request", s(request), "--json"]);
    let r = json(&o);
    assert_eq!(status(&o), 0, "{r}");
    assert_eq!(r["outcome"], "completed", "{r}");
    r
}

#[test]
fn new_c_scaffold_builds_with_clang_and_wasi_libc_and_runs_to_completed() {
    let tmp = tempfile::tempdir().unwrap();
    if !c_toolchain(tmp.path()) {
        println!("clang with wasi-libc is not installed: the C scaffold was NOT built");
        return;
    }
    let dir = tmp.path().join("cplanner");
    let r = scaffold(&dir, "cplanner", "c");
    assert_eq!(r["guest_sdk"], Value::Null);
    let o = Command::new("sh")
        .arg(dir.join("build.sh"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "build.sh: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let module = dir.join("cplanner.wasm");
    let request = dir.join("request.json");
    let report = run_completed(&module, &request);
    let out = &report["output"];
    assert_eq!(out["decision"], "request_human", "{report}");
    assert_eq!(out["plan_id"], "ep-001/step-0/cplanner");
    assert_eq!(out["calls"], serde_json::json!([]));
    // `now` 10:22:31.450+09:00 plus one second, in UTC.
    assert_eq!(out["expires_at"], "2026-07-16T01:22:32.450Z");
    // The broker passes the plan for its request.
    let plan = tmp.path().join("plan.json");
    std::fs::write(&plan, serde_json::to_vec(out).unwrap()).unwrap();
    let o = airlock(&[
        "check",
        "--request",
        s(&request),
        "--output",
        s(&plan),
        "--json",
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(json(&o)["verdict"], "pass");

    // Another `now`: a leap day, a negative offset, a fraction beyond ms, a request id that
    // needs escaping; the time arithmetic and the copied id hold.
    let mut req: Value = serde_json::from_slice(&std::fs::read(&request).unwrap()).unwrap();
    req["now"] = "2024-02-29T23:59:59.5009-00:30".into();
    req["request_id"] = "ep-\"9\"/step-1".into();
    let other: PathBuf = tmp.path().join("other.json");
    std::fs::write(&other, serde_json::to_vec_pretty(&req).unwrap()).unwrap();
    let report = run_completed(&module, &other);
    assert_eq!(
        report["output"]["expires_at"], "2024-03-01T00:30:00.500Z",
        "{report}"
    );
    assert_eq!(report["output"]["plan_id"], "ep-\"9\"/step-1/cplanner");
    // Only allowlisted imports were linked (the run would be `forbidden-import` otherwise),
    // and the run is deterministic.
    let again = run_completed(&module, &other);
    assert_eq!(again["output"], report["output"]);
    assert_eq!(again["fuel_used"], report["fuel_used"]);
}
