//! Build-time facts of the `airlock` binary:
//!
//! - `AIRLOCK_GIT_COMMIT`: `git rev-parse --short HEAD` of the checkout (or `unknown` without
//!   git), for `airlock --version`. The script reruns only when `HEAD` or the branch it points
//!   to moves (never on every build).
//! - `$OUT_DIR/corpus.rs`: the default corpus (`corpus/held-out/*.json`,
//!   `corpus/counterexamples/*.json`, `corpus/request-logs/*.jsonl`) as `(file name, bytes)` tables, so a binary installed
//!   with `cargo install` carries the corpus its gates replay by default.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let root = manifest.parent().map(Path::to_path_buf).unwrap_or_default();
    commit(&root);
    corpus(&root);
}

/// `git -C root ARGS` when it succeeds, trimmed.
fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(root)
        .args(args)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?;
    let s = s.trim();
    (!s.is_empty()).then(|| s.to_owned())
}

fn commit(root: &Path) {
    let commit =
        git(root, &["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=AIRLOCK_GIT_COMMIT={commit}");
    // Rerun when HEAD moves: the HEAD file (a branch switch or a detached commit), the loose
    // ref it names, and packed-refs. Only files that exist are named: cargo reruns a script
    // on every build for a missing one.
    let absolute = |p: String| {
        let p = PathBuf::from(p);
        if p.is_absolute() { p } else { root.join(p) }
    };
    let (Some(git_dir), Some(common)) = (
        git(root, &["rev-parse", "--git-dir"]).map(absolute),
        git(root, &["rev-parse", "--git-common-dir"]).map(absolute),
    ) else {
        return;
    };
    let mut watch = vec![git_dir.join("HEAD"), common.join("packed-refs")];
    if let Some(branch) = git(root, &["symbolic-ref", "-q", "HEAD"]) {
        watch.push(common.join(branch));
    }
    for p in watch {
        if p.is_file() {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
}

fn corpus(root: &Path) {
    let mut code = String::from(
        "/// One built-in file: its name and bytes.\n\
         pub type File = (&'static str, &'static [u8]);\n\
         /// One built-in directory (`corpus/held-out`) and its files.\n\
         pub type Dir = (&'static str, &'static [File]);\n\
         /// The default corpus built into the binary.\n\
         pub const BUILT_IN: &[Dir] = &[\n",
    );
    for dir in [
        "corpus/held-out",
        "corpus/counterexamples",
        "corpus/request-logs",
    ] {
        let path = root.join(dir);
        println!("cargo:rerun-if-changed={}", path.display());
        let mut files: Vec<PathBuf> = std::fs::read_dir(&path)
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| {
                        p.is_file() && p.extension().is_some_and(|e| e == "json" || e == "jsonl")
                    })
                    .collect()
            })
            .unwrap_or_default();
        files.sort();
        let _ = writeln!(code, "    ({dir:?}, &[");
        for f in files {
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let _ = writeln!(
                code,
                "        ({name:?}, include_bytes!({:?})),",
                f.display().to_string()
            );
        }
        code.push_str("    ]),\n");
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default()).join("corpus.rs");
    if let Err(e) = std::fs::write(&out, code) {
        println!("cargo:warning=cannot write {}: {e}", out.display());
    }
}
