//! The crate's modules form no cycle, the crate root included: each one's `crate::…`
//! references (in `use` items and in paths) point only at modules below it, so every module can
//! be read knowing only those. The graph is read by the workspace's one module-graph reader
//! (`promotion/tests/it/module_graph.rs`).

use std::path::Path;

#[path = "../../../promotion/tests/it/module_graph.rs"]
#[allow(dead_code)]
mod module_graph;

use module_graph::{Graph, assert_acyclic, find_cycle};

#[test]
fn the_module_graph_of_replay_is_acyclic() {
    let g = assert_acyclic(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    // The reader sees the modules it is meant to: a rename that loses them fails here.
    for m in [
        "corpus",
        "counterexample",
        "engine",
        "report",
        "recovery",
        "prepared",
    ] {
        assert!(g.contains_key(m), "module `{m}` not found in {g:?}");
    }
    assert!(
        g["counterexample"].contains("prepared") && g["engine"].contains("report"),
        "the references were not read: {g:?}"
    );
}

#[test]
fn the_check_finds_the_cycle_the_leaf_modules_removed() {
    let edges = |pairs: &[(&str, &str)]| {
        let mut g = Graph::new();
        for (a, b) in pairs {
            g.entry((*a).to_owned())
                .or_default()
                .insert((*b).to_owned());
            g.entry((*b).to_owned()).or_default();
        }
        g
    };
    // The shape before the split: corpus → counterexample → report → corpus.
    let c = find_cycle(&edges(&[
        ("corpus", "counterexample"),
        ("counterexample", "report"),
        ("report", "corpus"),
        ("engine", "corpus"),
    ]))
    .expect("a cycle");
    assert_eq!(c.first(), c.last());
    assert_eq!(c.len(), 4, "{c:?}");
    assert_eq!(
        find_cycle(&edges(&[
            ("corpus", "prepared"),
            ("report", "prepared"),
            ("engine", "corpus"),
            ("engine", "report"),
        ])),
        None
    );
}
