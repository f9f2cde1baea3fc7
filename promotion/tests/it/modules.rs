//! The modules of `promotion` use each other without a cycle: the shared leaves (canonical
//! JSON, the atomic write, media types, time, the candidate status, refusals) depend on
//! nothing else in the crate, and the store, receipts and attestations are layered on them.

use std::path::Path;

use crate::module_graph::{ROOT, assert_acyclic, code_only, find_cycle, module_graph};

#[test]
fn the_modules_of_promotion_use_each_other_without_a_cycle() {
    let graph = assert_acyclic(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    for leaf in [
        "atomic",
        "canonical",
        "clock",
        "media",
        "status",
        "refusal",
        "gate",
    ] {
        let uses: Vec<&String> = graph[leaf].iter().filter(|m| *m != ROOT).collect();
        assert!(uses.is_empty(), "`{leaf}` is a leaf but uses {uses:?}");
    }
    // The edges that made the old cycles are gone, and the graph is the real one.
    for (from, to) in [
        ("store", "attest"),
        ("receipt", "store"),
        ("stage", "approval"),
        ("submitter", "approval"),
    ] {
        assert!(!graph[from].contains(to), "`{from}` uses `{to}`");
    }
    for (from, to) in [
        ("attest", "store"),
        ("store", "receipt"),
        ("store", "atomic"),
        ("approval", "stage"),
        ("intake", "gate"),
        ("registry", "store"),
    ] {
        assert!(
            graph[from].contains(to),
            "`{from}` should use `{to}`: {graph:#?}"
        );
    }
}

/// Writes `files` (path under `src`, text) into a fresh directory and returns it.
fn tree(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (path, text) in files {
        let p = dir.path().join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    dir
}

const LIB: &str = "//! Root.\nmod a;\npub mod b;\npub mod c;\n\
    pub use b::{Bee, inner::Deep as Renamed};\npub use c::Sea;\npub use other_crate::Thing;\n\
    pub enum Error { X }\n";

#[test]
fn every_form_of_a_crate_path_is_an_edge_and_comments_and_strings_are_not() {
    let dir = tree(&[
        ("lib.rs", LIB),
        (
            "a.rs",
            "use crate::{Bee, c::{self, Sea as S}};\nuse crate::Error;\n\
             // crate::d::x in a comment\n/* crate::d::y /* nested */ */\n\
             const S: &str = \"crate::d::z\"; const R: &str = r#\"crate::d::w\"#;\n\
             const Q: char = '\"'; const E: char = '\\''; fn f<'x>(_: &'x str) {}\n\
             fn g() { let _ = crate::b::inner::Deep; let _ = $crate::d::v; }\n",
        ),
        ("b/mod.rs", "pub mod inner;\npub struct Bee;\n"),
        ("b/inner.rs", "pub struct Deep;\nuse super::Bee;\n"),
        ("c.rs", "pub struct Sea;\n"),
        ("d.rs", "pub fn x() {}\n"),
    ]);
    let g = module_graph(dir.path());
    let edges = |m: &str| g[m].iter().cloned().collect::<Vec<_>>();
    assert_eq!(edges("a"), ["b", "c", ROOT]);
    assert_eq!(edges("b"), Vec::<String>::new());
    assert!(edges(ROOT).is_empty(), "{g:#?}");
    assert_eq!(find_cycle(&g), None);
    assert!(code_only("x /* a \"b */ y").contains('y'));
}

#[test]
fn a_cycle_through_a_group_a_reexport_or_the_root_is_found() {
    // b → a through a grouped use, a → b through a name the root re-exports.
    let dir = tree(&[
        ("lib.rs", LIB),
        ("a.rs", "use crate::Renamed;\n"),
        (
            "b/mod.rs",
            "pub mod inner;\npub struct Bee;\nuse crate::{c::Sea, a::f};\n",
        ),
        ("b/inner.rs", "pub struct Deep;\n"),
        ("c.rs", "pub struct Sea;\n"),
    ]);
    let cycle = find_cycle(&module_graph(dir.path())).unwrap();
    assert_eq!(cycle, ["a", "b", "a"]);
    let panicked = std::panic::catch_unwind(|| assert_acyclic(dir.path())).unwrap_err();
    let text = panicked.downcast_ref::<String>().unwrap();
    assert!(text.contains("a → b → a"), "{text}");
    // Root code that uses a module which uses what the root defines.
    let dir = tree(&[
        (
            "lib.rs",
            "mod a;\npub use a::A;\npub struct Error;\nimpl From<a::A> for Error { fn from(_: a::A) -> Error { Error } }\n",
        ),
        ("a.rs", "pub struct A(crate::Error);\n"),
    ]);
    let cycle = find_cycle(&module_graph(dir.path())).unwrap();
    assert_eq!(cycle, ["a", ROOT, "a"]);
}

#[test]
fn a_unit_test_module_is_no_edge_but_the_code_after_it_is() {
    let dir = tree(&[
        ("lib.rs", "mod a;\nmod b;\n"),
        (
            "a.rs",
            "pub fn f() {}\n#[cfg(test)]\nmod tests {\n    use crate::b::g;\n    fn h() { if true { g() } }\n}\n",
        ),
        (
            "b.rs",
            "pub fn g() { crate::a::f() }\n#[cfg(test)]\nfn only_a_test_fn() { crate::a::f() }\n",
        ),
    ]);
    let g = module_graph(dir.path());
    assert!(g["a"].is_empty(), "{g:#?}");
    assert_eq!(g["b"].iter().collect::<Vec<_>>(), ["a"]);
    assert_eq!(find_cycle(&g), None);
    // The same use outside the test module is an edge, and makes the cycle.
    let dir = tree(&[
        ("lib.rs", "mod a;\nmod b;\n"),
        (
            "a.rs",
            "#[cfg(test)]\nmod tests {}\npub fn f() { crate::b::g() }\n",
        ),
        ("b.rs", "pub fn g() { crate::a::f() }\n"),
    ]);
    assert!(find_cycle(&module_graph(dir.path())).is_some());
}
