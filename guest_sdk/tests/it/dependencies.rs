//! What a guest links by depending on `guest_sdk`: the contract's types and JSON, nothing of
//! the host. Every crate `cargo tree` finds under `guest_sdk` (default features, normal and
//! build edges, for `wasm32-wasip1`) must be on the list below; a new one (a filesystem, clock,
//! network or runtime crate, or wasmtime) fails here until it is reviewed and listed.

use std::collections::BTreeSet;
use std::process::Command;

/// Reviewed: serde and serde_json with their helpers, strict-parse paths, RFC 3339 time, and
/// the proc-macro toolchain of the derives (build-time only).
const ALLOWED: [&str; 16] = [
    "guest_sdk",
    "serde",
    "serde_core",
    "serde_derive",
    "serde_json",
    "serde_path_to_error",
    "itoa",
    "memchr",
    "ryu",
    "zmij",
    "time",
    "time-core",
    "time-macros",
    "deranged",
    "num-conv",
    "powerfmt",
];
/// What the derives (serde_derive, time-macros) are built with: they run on the build
/// machine, never in the guest.
const PROC_MACRO_TOOLCHAIN: [&str; 4] = ["proc-macro2", "quote", "syn", "unicode-ident"];

#[test]
fn guest_sdk_pulls_in_no_host_dependency() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "tree",
            "--package",
            "guest_sdk",
            "--edges",
            "normal,build",
            "--target",
            "wasm32-wasip1",
            "--prefix",
            "none",
            "--format",
            "{p}",
            "--locked",
            "--offline",
        ])
        .output()
        .expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let names: BTreeSet<String> = String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect();
    assert!(names.contains("serde_json"), "the tree was read: {names:?}");
    let unreviewed: Vec<&String> = names
        .iter()
        .filter(|n| !ALLOWED.contains(&n.as_str()) && !PROC_MACRO_TOOLCHAIN.contains(&n.as_str()))
        .collect();
    assert!(
        unreviewed.is_empty(),
        "guest_sdk pulls in {unreviewed:?}: a guest would link them; review and list them in \
         guest_sdk/tests/it/dependencies.rs, or keep them out"
    );
}
