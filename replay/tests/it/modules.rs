//! The crate's modules form no cycle: each one's `crate::…` references (in `use` items and in
//! paths) point only at modules below it, so every module can be read knowing only those.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The source text with comments removed (line, doc and block comments) and string and
/// character literals emptied, so only code names a module.
fn code_of(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '/' if chars.peek() == Some(&'/') => {
                for c in chars.by_ref() {
                    if c == '\n' {
                        out.push('\n');
                        break;
                    }
                }
            }
            '/' if chars.peek() == Some(&'*') => {
                chars.next();
                let mut depth = 1;
                let mut prev = ' ';
                while depth > 0 {
                    let Some(c) = chars.next() else { break };
                    match (prev, c) {
                        ('/', '*') => {
                            depth += 1;
                            prev = ' ';
                            continue;
                        }
                        ('*', '/') => {
                            depth -= 1;
                            prev = ' ';
                            continue;
                        }
                        _ => {}
                    }
                    prev = c;
                }
                out.push(' ');
            }
            '"' => {
                let mut escaped = false;
                for c in chars.by_ref() {
                    match c {
                        '\\' if !escaped => escaped = true,
                        '"' if !escaped => break,
                        _ => escaped = false,
                    }
                }
                out.push_str("\"\"");
            }
            _ => out.push(c),
        }
    }
    out
}

/// The top-level modules `code` names through `crate::`: `crate::m::…`, and each `m` of
/// `crate::{m::…, n, …}`.
fn references(code: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        let before = rest.get(..at).and_then(|b| b.chars().last());
        rest = rest.get(at + "crate::".len()..).unwrap_or("");
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_') {
            continue; // `mycrate::`, not `crate::`
        }
        let tail = rest.trim_start();
        if let Some(group) = tail.strip_prefix('{') {
            // The names at depth 0 of the group.
            let mut depth = 0;
            let mut start = true;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => start = true,
                    c if start && depth == 0 && !c.is_whitespace() => {
                        start = false;
                        let name = ident(group.get(i..).unwrap_or(""));
                        if !name.is_empty() {
                            out.insert(name);
                        }
                    }
                    _ => {}
                }
            }
        } else {
            let name = ident(tail);
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Module → the modules it references, over `src/` (a file `src/m.rs` or `src/m/…` is
/// module `m`; the crate root only declares and re-exports, so it is left out). Items that are
/// not modules (`crate::Checker`, a root re-export) are left out as well.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    sources(src, &mut files);
    let module = |p: &Path| -> Option<String> {
        let rel = p.strip_prefix(src).ok()?;
        let first = rel.components().next()?.as_os_str().to_str()?;
        let name = first.strip_suffix(".rs").unwrap_or(first);
        (name != "lib" && name != "main").then(|| name.to_owned())
    };
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        if let Some(m) = module(f) {
            g.entry(m).or_default();
        }
    }
    let modules: BTreeSet<String> = g.keys().cloned().collect();
    for f in &files {
        let Some(m) = module(f) else { continue };
        let text = std::fs::read_to_string(f).unwrap();
        let refs = references(&code_of(&text));
        let edges = g.entry(m.clone()).or_default();
        edges.extend(refs.into_iter().filter(|r| *r != m && modules.contains(r)));
    }
    g
}

/// A cycle of `g`, if it has one (as the modules along it, the first repeated at the end).
fn cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        Open,
        Done,
    }
    fn visit(
        g: &BTreeMap<String, BTreeSet<String>>,
        m: &str,
        marks: &mut BTreeMap<String, Mark>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        match marks.get(m) {
            Some(Mark::Done) => return None,
            Some(Mark::Open) => {
                let from = path.iter().position(|p| p == m).unwrap_or(0);
                let mut c = path.get(from..).unwrap_or_default().to_vec();
                c.push(m.to_owned());
                return Some(c);
            }
            None => {}
        }
        marks.insert(m.to_owned(), Mark::Open);
        path.push(m.to_owned());
        for n in g.get(m).into_iter().flatten() {
            if let Some(c) = visit(g, n, marks, path) {
                return Some(c);
            }
        }
        path.pop();
        marks.insert(m.to_owned(), Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    g.keys()
        .find_map(|m| visit(g, m, &mut marks, &mut Vec::new()))
}

#[test]
fn the_module_graph_of_replay_is_acyclic() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let g = graph(&src);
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
    if let Some(c) = cycle(&g) {
        panic!("the modules of replay form a cycle: {}", c.join(" → "));
    }
}

#[test]
fn the_reader_finds_every_form_of_reference_and_the_check_finds_a_cycle() {
    let code = code_of(
        "use crate::a::X;\nuse crate::{b::Y, c, d::{e, f}};\n\
         // use crate::commented;\n/* crate::blocked */ let s = \"crate::quoted\";\n\
         fn f() -> crate::g::Z { mycrate::h::W }\n",
    );
    let refs = references(&code);
    assert_eq!(
        refs.into_iter().collect::<Vec<_>>(),
        ["a", "b", "c", "d", "g"],
        "{code}"
    );
    let edges = |pairs: &[(&str, &str)]| {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in pairs {
            g.entry((*a).to_owned())
                .or_default()
                .insert((*b).to_owned());
            g.entry((*b).to_owned()).or_default();
        }
        g
    };
    // The shape before the split: corpus → counterexample → report → corpus.
    let c = cycle(&edges(&[
        ("corpus", "counterexample"),
        ("counterexample", "report"),
        ("report", "corpus"),
        ("engine", "corpus"),
    ]))
    .expect("a cycle");
    assert_eq!(c.first(), c.last());
    assert_eq!(c.len(), 4, "{c:?}");
    assert_eq!(
        cycle(&edges(&[
            ("corpus", "prepared"),
            ("report", "prepared"),
            ("engine", "corpus"),
            ("engine", "report"),
        ])),
        None
    );
}
