//! Integration tests of the proposal store and the intake gates.

mod codes;
mod intake_bundled;
mod intake_jail;
mod intake_skopeo;
mod intake_source;
mod intake_store;
mod intake_wasm;
mod keys;
mod module_graph;
mod modules;
mod review;

use std::path::{Path, PathBuf};

use promotion::{SkillId, SourcePolicy, Submission, SubmitContext, Submitter};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The built-in policies plus the test-only demo reviewer and test submitters
/// (`tests/fixtures/submitters`), shared by the tests.
/// Copies the directory tree `from` to `to` (files and directories only).
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}

pub fn policies() -> policy::Policies {
    policies_with_authority("")
}

/// [`policies`] with `extra` appended to `authority.toml`.
pub fn policies_with_authority(extra: &str) -> policy::Policies {
    let fixture = |rel: &str| std::fs::read_to_string(repo().join(rel)).unwrap();
    let sources: Vec<(&str, String)> = policy::Policies::builtin_sources()
        .iter()
        .map(|(n, t)| {
            let t = if *n == "authority.toml" {
                format!(
                    "{t}\n{}\n{}\n{extra}",
                    fixture("promotion/tests/fixtures/reviewers/demo-reviewer.toml"),
                    fixture("promotion/tests/fixtures/submitters/submitters.toml")
                )
            } else {
                (*t).to_owned()
            };
            (*n, t)
        })
        .collect();
    policy::Policies::from_sources("test", &sources).unwrap()
}

/// The test key of `name` (`agent-7`, `agent-8` or `demo-reviewer`). The fixture files are
/// world-readable in a checkout, so they are parsed, not read as private key files.
pub fn test_key(name: &str) -> ed25519_dalek::SigningKey {
    let rel = if name == "demo-reviewer" {
        "promotion/tests/fixtures/reviewers/demo-reviewer.key".to_owned()
    } else {
        format!("promotion/tests/fixtures/submitters/{name}.key")
    };
    promotion::attest::parse_key_file(&std::fs::read(repo().join(rel)).unwrap()).unwrap()
}

/// The authenticated test submitter `name` under `p`.
pub fn submitter(p: &policy::Policies, name: &str) -> Submitter {
    Submitter::authenticate(p, test_key(name)).unwrap()
}

/// Submits `source` as `skill` into `store` with [`policies`], signed by `agent-7`.
pub fn submit(
    store: &Path,
    source: &Path,
    skill: &str,
) -> Result<Submission, promotion::PromotionError> {
    let p = policies();
    let sp = SourcePolicy::builtin();
    let who = submitter(&p, "agent-7");
    let ctx = SubmitContext::new(&p, &sp, &who);
    promotion::submit(store, source, &SkillId::parse(skill)?, &ctx)
}

/// Writes the module of `wat_text` to `dir/name.wasm`.
pub fn module(dir: &Path, name: &str, wat_text: &str) -> PathBuf {
    let path = dir.join(format!("{name}.wasm"));
    std::fs::write(&path, wat::parse_str(wat_text).unwrap()).unwrap();
    path
}

/// A minimal valid guest.
pub const GOOD: &str = r#"(module
  (import "wasi_snapshot_preview1" "fd_write" (func (param i32 i32 i32 i32) (result i32)))
  (memory (export "memory") 1)
  (func (export "_start")))"#;

/// A valid guest whose body differs by `n` (so each has its own digest).
pub fn good_variant(n: u32) -> String {
    format!(
        r#"(module (memory (export "memory") 1) (func (export "_start") (drop (i32.const {n}))))"#
    )
}

/// The codes of every finding of every gate.
pub fn codes(s: &Submission) -> Vec<String> {
    s.gates
        .iter()
        .flat_map(|g| g.findings.iter().map(|f| f.code.clone()))
        .collect()
}

/// Files under `dir`, relative, sorted (empty when `dir` does not exist).
pub fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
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

/// Whether cargo-deny is on `PATH`. Under CI (`CI` set) it must be: `.ci/run` installs it, so
/// its absence fails the test that needs it instead of skipping what it checks.
pub fn cargo_deny_installed() -> bool {
    let ok = std::process::Command::new("cargo-deny")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "cargo-deny is not installed but CI is set: .ci/run installs it before the tests"
    );
    ok
}
