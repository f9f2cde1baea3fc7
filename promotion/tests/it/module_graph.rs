//! The `use crate::…` graph between the top-level modules of a crate, read from its sources,
//! and the check that it has no cycle. Only `std`: another crate's tests can include this file
//! (`#[path = "…/promotion/tests/it/module_graph.rs"] mod module_graph;`) and point
//! [`assert_acyclic`] at their own `src`.
//!
//! A node is a top-level module (`src/a.rs` or `src/a/mod.rs`, with everything under
//! `src/a/`), or `crate` for what the crate root itself defines. An edge `a → b` is a
//! `crate::b…` path in `a`'s code (comments and string literals are skipped), including each
//! item of a `use crate::{…}` group; a `crate::Name` that the root re-exports (`pub use b::…`)
//! is an edge to `b`, one the root defines is an edge to `crate`. The root's own edges are the
//! paths to modules in its code outside `mod` and `pub use` items (a re-export is a name, not
//! a dependency). `super::` paths stay inside one top-level module and are not edges.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The node of what the crate root defines.
pub const ROOT: &str = "crate";

/// Module → the modules it uses (no self edges).
pub type Graph = BTreeMap<String, BTreeSet<String>>;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The source with comments and the contents of string and char literals blanked.
pub fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == b'/' && next == Some(b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if c == b'/' && next == Some(b'*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            out.push(' ');
        } else if c == b'r'
            && (i == 0 || !ident(b[i - 1]) || (b[i - 1] == b'b' && (i < 2 || !ident(b[i - 2]))))
            && matches!(next, Some(b'"' | b'#'))
            && {
                let hashes = b[i + 1..].iter().take_while(|&&h| h == b'#').count();
                b.get(i + 1 + hashes) == Some(&b'"')
            }
        {
            // A raw string: r"…", r#"…"#, br"…".
            let hashes = b[i + 1..].iter().take_while(|&&h| h == b'#').count();
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            i += 2 + hashes;
            while i < b.len() && !b[i..].starts_with(&close) {
                i += 1;
            }
            i += close.len();
            out.push_str("\"\"");
        } else if c == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == b'\'' && next == Some(b'\\') {
            // An escaped char literal: '\n', '\'', '\u{1b}'.
            i += 3;
            while i < b.len() && b[i] != b'\'' {
                i += 1;
            }
            i += 1;
            out.push_str("' '");
        } else if c == b'\'' && next.is_some() && {
            let len = src[i + 1..].chars().next().map_or(1, char::len_utf8);
            b.get(i + 1 + len) == Some(&b'\'')
        } {
            // A char literal ('"', 'a'); otherwise a lifetime, kept.
            let len = src[i + 1..].chars().next().map_or(1, char::len_utf8);
            i += 2 + len;
            out.push_str("' '");
        } else {
            let len = src[i..].chars().next().map_or(1, char::len_utf8);
            out.push_str(&src[i..i + len]);
            i += len;
        }
    }
    out
}

fn identifier(s: &str) -> &str {
    let end = s
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    &s[..end]
}

/// The first path segment of each item of the `{…}` group at the start of `s`.
fn group_heads(s: &str) -> Vec<String> {
    let mut heads = Vec::new();
    let mut depth = 0;
    let mut item_start = true;
    for (i, c) in s.char_indices() {
        match c {
            '{' => {
                depth += 1;
                if depth == 1 {
                    item_start = true;
                    continue;
                }
            }
            '}' => {
                depth -= 1;
                if depth == 0 {
                    break;
                }
            }
            ',' if depth == 1 => {
                item_start = true;
                continue;
            }
            _ => {}
        }
        if depth == 1 && item_start && !c.is_whitespace() {
            item_start = false;
            heads.push(identifier(&s[i..]).to_owned());
        }
    }
    heads
}

/// The first segment after every `crate::` of `code`.
fn crate_paths(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (at, _) in code.match_indices("crate::") {
        let before = code[..at].chars().next_back();
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '$') {
            continue;
        }
        let rest = code[at + "crate::".len()..].trim_start();
        if rest.starts_with('{') {
            out.extend(group_heads(rest));
        } else {
            out.push(identifier(rest).to_owned());
        }
    }
    out.retain(|s| !s.is_empty() && s != "self");
    out
}

/// The `pub use MODULE::…;` items of the crate root: exported name → module.
fn root_reexports(root: &str, modules: &BTreeSet<String>) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for (at, _) in root.match_indices("pub use ") {
        let item = &root[at + "pub use ".len()..];
        let item = &item[..item.find(';').unwrap_or(item.len())];
        let item = item.strip_prefix("crate::").unwrap_or(item);
        let module = identifier(item);
        if !modules.contains(module) {
            continue; // another crate's item
        }
        let rest = item[module.len()..].trim_start_matches("::");
        let names: Vec<&str> = if let Some(group) = rest.strip_prefix('{') {
            group.trim_end_matches('}').split(',').collect()
        } else {
            vec![rest]
        };
        for name in names {
            // `a::b::C as D` exports `D`; `a::b::C` exports `C`.
            let name = name.rsplit(" as ").next().unwrap_or(name);
            let name = name.rsplit("::").next().unwrap_or(name);
            let name = name.trim_matches(|c: char| c.is_whitespace() || c == '{' || c == '}');
            if !name.is_empty() && name != "*" {
                out.insert(name.to_owned(), module.to_owned());
            }
        }
    }
    out
}

/// The code of the crate root without its `mod` and `use` items.
fn root_body(root: &str) -> String {
    let mut out = String::new();
    let mut rest = root;
    loop {
        let next = ["mod ", "use "]
            .iter()
            .filter_map(|k| {
                rest.match_indices(k)
                    .find(|(at, _)| {
                        rest[..*at]
                            .chars()
                            .next_back()
                            .is_none_or(|c| c.is_whitespace() || matches!(c, ';' | '}' | ')' | ']'))
                    })
                    .map(|(at, _)| (at, *k))
            })
            .min();
        let Some((at, keyword)) = next else {
            out.push_str(rest);
            return out;
        };
        out.push_str(&rest[..at]);
        // `use …;` and `mod x;` are dropped; an inline `mod x { … }` keeps its body (root code).
        let stops: &[char] = if keyword == "use " {
            &[';']
        } else {
            &[';', '{']
        };
        let end = rest[at..].find(stops).map_or(rest.len(), |e| at + e);
        rest = if rest[end..].starts_with(';') {
            &rest[end + 1..]
        } else {
            &rest[end..]
        };
    }
}

/// `code` (already [`code_only`]) without its inline `#[cfg(test)] mod NAME { … }` blocks: a
/// unit-test module is not part of the crate's structure (it may use any sibling to build its
/// fixtures), so its paths are no edges.
pub fn without_test_modules(code: &str) -> String {
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(at) = rest.find("#[cfg(test)]") {
        let (before, after) = rest.split_at(at);
        out.push_str(before);
        let tail = after["#[cfg(test)]".len()..].trim_start();
        let is_mod = tail
            .strip_prefix("mod ")
            .or_else(|| tail.strip_prefix("pub(crate) mod "))
            .map(|t| {
                t.trim_start()
                    .trim_start_matches(|c: char| c.is_alphanumeric() || c == '_')
            })
            .map(str::trim_start)
            .filter(|t| t.starts_with('{'));
        let Some(body) = is_mod else {
            out.push_str("#[cfg(test)]");
            rest = &after["#[cfg(test)]".len()..];
            continue;
        };
        // Skip to the brace that closes the module (strings and comments are blanked already).
        let mut depth = 0usize;
        let mut end = body.len();
        for (i, c) in body.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = i + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        rest = &body[end..];
    }
    out.push_str(rest);
    out
}

/// The module graph of the crate whose sources are under `src` (`lib.rs` or `main.rs` the
/// root). Unit-test modules are left out ([`without_test_modules`]).
pub fn module_graph(src: &Path) -> Graph {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let top = |f: &Path| -> String {
        let rel = f.strip_prefix(src).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let first = first.trim_end_matches(".rs");
        if rel.components().count() == 1 && matches!(first, "lib" | "main") {
            ROOT.to_owned()
        } else {
            first.to_owned()
        }
    };
    let modules: BTreeSet<String> = files.iter().map(|f| top(f)).filter(|m| m != ROOT).collect();
    let root_src = ["lib.rs", "main.rs"]
        .iter()
        .find_map(|n| std::fs::read_to_string(src.join(n)).ok())
        .unwrap_or_else(|| panic!("{}: no lib.rs or main.rs", src.display()));
    let reexports = root_reexports(&code_only(&root_src), &modules);
    let mut graph: Graph = modules
        .iter()
        .chain([&ROOT.to_owned()])
        .map(|m| (m.clone(), BTreeSet::new()))
        .collect();
    for f in &files {
        let from = top(f);
        let mut code = without_test_modules(&code_only(&std::fs::read_to_string(f).unwrap()));
        if from == ROOT {
            code = root_body(&code);
        }
        let mut targets: Vec<String> = crate_paths(&code)
            .into_iter()
            .map(|head| {
                if modules.contains(&head) {
                    head
                } else {
                    reexports
                        .get(&head)
                        .cloned()
                        .unwrap_or_else(|| ROOT.to_owned())
                }
            })
            .collect();
        if from == ROOT {
            targets.retain(|t| t != ROOT);
            for m in &modules {
                let used = code.match_indices(&format!("{m}::")).any(|(at, _)| {
                    code[..at]
                        .chars()
                        .next_back()
                        .is_none_or(|c| !(c.is_ascii_alphanumeric() || c == '_' || c == ':'))
                });
                if used {
                    targets.push(m.clone());
                }
            }
        }
        let edges = graph.entry(from.clone()).or_default();
        edges.extend(targets.into_iter().filter(|t| *t != from));
    }
    graph
}

/// A cycle of `graph`, as the path `a → b → … → a`, if there is one.
pub fn find_cycle(graph: &Graph) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    fn visit<'g>(
        n: &'g str,
        graph: &'g Graph,
        marks: &mut BTreeMap<&'g str, Mark>,
        path: &mut Vec<&'g str>,
    ) -> Option<Vec<String>> {
        marks.insert(n, Mark::Open);
        path.push(n);
        for m in graph.get(n).into_iter().flatten() {
            match marks.get(m.as_str()).copied().unwrap_or(Mark::New) {
                Mark::Open => {
                    let start = path.iter().position(|p| *p == m).unwrap();
                    let mut cycle: Vec<String> =
                        path[start..].iter().map(|s| (*s).to_owned()).collect();
                    cycle.push(m.clone());
                    return Some(cycle);
                }
                Mark::New => {
                    if let Some(c) = visit(m, graph, marks, path) {
                        return Some(c);
                    }
                }
                Mark::Done => {}
            }
        }
        path.pop();
        marks.insert(n, Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    for n in graph.keys() {
        if marks.get(n.as_str()).copied().unwrap_or(Mark::New) == Mark::New
            && let Some(c) = visit(n, graph, &mut marks, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

/// Panics naming a cycle when the modules under `src` use each other in one; returns the
/// graph otherwise.
pub fn assert_acyclic(src: &Path) -> Graph {
    let graph = module_graph(src);
    if let Some(cycle) = find_cycle(&graph) {
        panic!(
            "the modules of `{}` use each other in a cycle: {}\n\ngraph:\n{}",
            src.display(),
            cycle.join(" → "),
            graph
                .iter()
                .map(|(m, to)| format!(
                    "  {m} → {}",
                    to.iter().cloned().collect::<Vec<_>>().join(", ")
                ))
                .collect::<Vec<_>>()
                .join("\n")
        );
    }
    graph
}
