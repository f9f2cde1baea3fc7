//! Integration tests of the proposal store and the intake gates.

mod intake_bundled;
mod intake_skopeo;
mod intake_source;
mod intake_store;
mod intake_wasm;
mod review;

use std::path::{Path, PathBuf};

use promotion::{SkillId, SourcePolicy, Submission, SubmitContext};

/// Built-in policies, shared by the tests.
pub fn policies() -> policy::Policies {
    policy::Policies::builtin().unwrap()
}

/// Submits `source` as `skill` into `store` with the built-in policies.
pub fn submit(
    store: &Path,
    source: &Path,
    skill: &str,
) -> Result<Submission, promotion::PromotionError> {
    let p = policies();
    let sp = SourcePolicy::builtin();
    let ctx = SubmitContext {
        policies: &p,
        source_policy: &sp,
        actor: "test".to_owned(),
    };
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
