//! No module cycle between the modules of any crate of the workspace (ARCHITECTURE.md's
//! invariant): each crate's `src` is read with the module-graph reader of
//! `promotion/tests/it/module_graph.rs` (which `promotion` and `replay` also run on themselves,
//! root included), and a cycle fails with its path.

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

/// The graph between a crate's modules: the crate root (`lib.rs`/`main.rs`, which declares
/// the modules and re-exports their items) is left out, so what this checks is that no two
/// sibling modules need each other, directly or around a loop. `promotion` and `replay` are
/// also checked with the root included (their own `tests/it/modules.rs`).
fn between_modules(mut graph: module_graph::Graph) -> module_graph::Graph {
    graph.remove(module_graph::ROOT);
    for uses in graph.values_mut() {
        uses.remove(module_graph::ROOT);
    }
    graph
}

#[test]
fn no_crate_of_the_workspace_has_a_module_cycle() {
    let crates = crates();
    for must in [
        "airlock",
        "broker",
        "gates",
        "promotion",
        "replay",
        "review",
        "runner",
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
            let graph = between_modules(module_graph::module_graph(&dir.join("src")));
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
