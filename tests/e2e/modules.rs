//! No module cycle between the modules of any crate of the workspace, the crate root included
//! (ARCHITECTURE.md's invariant): each crate's `src` is read with the module-graph reader of
//! `promotion/tests/it/module_graph.rs` (which `promotion` and `replay` also run on themselves),
//! and a cycle fails with its path.

use std::path::{Path, PathBuf};

#[path = "../../promotion/tests/it/module_graph.rs"]
#[allow(dead_code)]
mod module_graph;

/// Every crate of the workspace with a `src` directory: the members of the root manifest
/// (read from `Cargo.toml`, so a new crate is checked without editing this test).
fn crates() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let manifest: toml::Table = std::fs::read_to_string(root.join("Cargo.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let members = manifest["workspace"]["members"].as_array().unwrap();
    let mut out: Vec<PathBuf> = Vec::new();
    for m in members {
        let m = m.as_str().unwrap();
        match m.strip_suffix("/*") {
            Some(parent) => {
                for e in std::fs::read_dir(root.join(parent)).unwrap() {
                    out.push(e.unwrap().path());
                }
            }
            None => out.push(root.join(m)),
        }
    }
    out.retain(|d| d.join("src").is_dir());
    out.sort();
    out
}

#[test]
fn no_crate_of_the_workspace_has_a_module_cycle() {
    let crates = crates();
    for must in [
        "airlock",
        "analysis",
        "broker",
        "gates",
        "policy",
        "promotion",
        "replay",
        "review",
        "runner",
        "xtask",
        "guests/candidate_planner",
    ] {
        assert!(
            crates.iter().any(|c| c.ends_with(must)),
            "workspace member `{must}` not found: {crates:?}"
        );
    }
    let cycles: Vec<String> = crates
        .iter()
        .filter_map(|dir| {
            // The root (`crate`: what lib.rs/main.rs defines) is a node like any module: a module
            // that uses it while it uses that module is a cycle.
            let graph = module_graph::module_graph(&dir.join("src"));
            module_graph::find_cycle(&graph).map(|cycle| {
                format!(
                    "`{}`: {}",
                    dir.file_name().unwrap().to_string_lossy(),
                    cycle.join(" → ")
                )
            })
        })
        .collect();
    assert!(cycles.is_empty(), "module cycles: {}", cycles.join("; "));
}
