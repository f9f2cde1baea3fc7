//! The unsafe rule, on tokens rather than text: every first-party file is lexed as Rust
//! (proc-macro2, the lexer proc-macros use) and any `unsafe` identifier token is refused, in
//! macro bodies too (`macro_rules!` in a second crate of the submission is where
//! `--forbid=unsafe_code` cannot see it: the lint skips code expanded from another crate's
//! macro). Strings and comments are not tokens of that kind, so neither hides nor fakes
//! anything: `"#![forbid(unsafe_code)]"` in a string literal is not the attribute.

use std::path::Path;
use std::str::FromStr;

use proc_macro2::{Delimiter, TokenStream, TokenTree};

use crate::receipt::{GateFinding, GateRun};

use super::manifest::{manifest_forbids_unsafe, read_manifest};
use super::metadata::LocalCrate;

/// Most `unsafe-token` findings one receipt lists (the fact `unsafe_tokens` counts them all).
const MAX_LISTED: usize = 32;

/// Where an `unsafe` token is (1-based line, 0-based column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnsafeToken {
    /// Line, from 1.
    pub line: usize,
    /// Column, from 0.
    pub column: usize,
}

/// Every `unsafe` token of `text` (macro bodies and attribute arguments included); `Err` when
/// `text` is not Rust tokens.
pub fn unsafe_tokens(text: &str) -> Result<Vec<UnsafeToken>, String> {
    let ts = TokenStream::from_str(text).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    walk(ts, &mut out);
    Ok(out)
}

fn walk(ts: TokenStream, out: &mut Vec<UnsafeToken>) {
    for t in ts {
        match t {
            TokenTree::Ident(i) if i == "unsafe" => {
                let at = i.span().start();
                out.push(UnsafeToken {
                    line: at.line,
                    column: at.column,
                });
            }
            TokenTree::Group(g) => walk(g.stream(), out),
            _ => {}
        }
    }
}

/// True when `text` (a crate root) has the inner attribute `#![forbid(unsafe_code)]` (possibly
/// among other lints) at its top level, as tokens: never a comment or a string literal.
pub fn forbids_unsafe(text: &str) -> bool {
    let Ok(ts) = TokenStream::from_str(text) else {
        return false;
    };
    let tokens: Vec<TokenTree> = ts.into_iter().collect();
    tokens.windows(3).any(|w| match w {
        [
            TokenTree::Punct(hash),
            TokenTree::Punct(bang),
            TokenTree::Group(attr),
        ] => {
            hash.as_char() == '#'
                && bang.as_char() == '!'
                && attr.delimiter() == Delimiter::Bracket
                && is_forbid_unsafe(attr.stream())
        }
        _ => false,
    })
}

/// `forbid(…, unsafe_code, …)`.
fn is_forbid_unsafe(attr: TokenStream) -> bool {
    let parts: Vec<TokenTree> = attr.into_iter().collect();
    match parts.as_slice() {
        [TokenTree::Ident(name), TokenTree::Group(args)]
            if name == "forbid" && args.delimiter() == Delimiter::Parenthesis =>
        {
            args.stream()
                .into_iter()
                .any(|t| matches!(t, TokenTree::Ident(i) if i == "unsafe_code"))
        }
        _ => false,
    }
}

/// The `forbid-unsafe` gate over the copy at `root`: every crate of the submission (`local`, or
/// the root's `src/main.rs` when the graph is unknown) forbids `unsafe_code` by attribute or
/// `[lints]`, and no file of `paths` holds an `unsafe` token. `.rs` files that are not Rust
/// tokens are refused; other files are lexed too (an `include!` or `#[path]` may pull them in)
/// and refused only when they lex and hold `unsafe`.
pub(crate) fn forbid_unsafe_gate(
    root: &Path,
    paths: &[String],
    local: &mut Vec<LocalCrate>,
    g: &mut GateRun,
) {
    if local.is_empty() {
        local.push(LocalCrate {
            name: "(root)".to_owned(),
            manifest: root.join("Cargo.toml"),
            roots: vec![root.join("src/main.rs")],
        });
    }
    let ws_root = read_manifest(&root.join("Cargo.toml"));
    let mut checked = Vec::new();
    for c in local.iter() {
        let manifest = read_manifest(&c.manifest);
        let by_manifest = manifest
            .as_ref()
            .is_some_and(|m| manifest_forbids_unsafe(m, ws_root.as_ref()));
        for src in &c.roots {
            let rel = src.strip_prefix(root).unwrap_or(src).display().to_string();
            let text = std::fs::read_to_string(src).unwrap_or_default();
            if by_manifest || forbids_unsafe(&text) {
                checked.push(rel);
            } else {
                g.finding(GateFinding::reject(
                    "unsafe-not-forbidden",
                    format!(
                        "`{rel}` (crate `{}`) lacks `#![forbid(unsafe_code)]` (or `unsafe_code = \"forbid\"` in its `[lints.rust]`)",
                        c.name
                    ),
                ));
            }
        }
    }
    g.fact("crate_roots", &checked);
    let (mut lexed, mut found) = (0u64, 0usize);
    for rel in paths {
        let is_rs = rel.ends_with(".rs");
        let bytes = std::fs::read(root.join(rel)).unwrap_or_default();
        let tokens = match std::str::from_utf8(&bytes) {
            Ok(text) => unsafe_tokens(text),
            Err(_) => Err("not UTF-8".to_owned()),
        };
        match tokens {
            Err(why) if is_rs => {
                g.finding(GateFinding::reject(
                    "unlexable-source",
                    format!("`{rel}` is not Rust tokens: {why}"),
                ));
            }
            Err(_) => {}
            Ok(list) => {
                lexed += 1;
                for t in list {
                    found += 1;
                    if found <= MAX_LISTED {
                        g.finding(GateFinding::reject(
                            "unsafe-token",
                            format!("`{rel}:{}`: an `unsafe` token", t.line),
                        ));
                    }
                }
            }
        }
    }
    g.fact("lexed_files", lexed).fact("unsafe_tokens", found);
}

#[cfg(test)]
mod tests {
    use super::{forbids_unsafe, unsafe_tokens};

    #[test]
    fn forbid_unsafe_is_the_attribute_never_a_comment_or_a_string() {
        assert!(forbids_unsafe(
            "//! doc\n#![forbid(unsafe_code)]\nfn main() {}"
        ));
        assert!(forbids_unsafe("#![ forbid ( missing_docs, unsafe_code ) ]"));
        assert!(!forbids_unsafe("// #![forbid(unsafe_code)]\nfn main() {}"));
        assert!(!forbids_unsafe(
            "/* #![forbid(unsafe_code)] */ fn main() {}"
        ));
        assert!(!forbids_unsafe("#![deny(unsafe_code)]"));
        assert!(!forbids_unsafe("#![forbid(unsafe_op_in_unsafe_fn)]"));
        assert!(!forbids_unsafe(
            "const S: &str = \"#![forbid(unsafe_code)]\";\nfn main() {}"
        ));
        assert!(!forbids_unsafe(
            "const S: &str = r#\"\n#![forbid(unsafe_code)]\n\"#;\nfn main() {}"
        ));
        assert!(!forbids_unsafe(
            "macro_rules! m { () => { #![forbid(unsafe_code)] } }"
        ));
    }

    #[test]
    fn unsafe_is_found_in_macro_bodies_and_not_in_strings() {
        let text = "macro_rules! peek {\n    ($p:expr) => { unsafe { *$p } };\n}\nfn f() { let _ = \"unsafe\"; } // unsafe\n/* unsafe */";
        let found = unsafe_tokens(text).unwrap();
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].line, 2);
        assert!(
            unsafe_tokens("#[doc = \"unsafe\"] fn f() {}")
                .unwrap()
                .is_empty()
        );
        assert_eq!(
            unsafe_tokens("#[cfg_attr(all(), unsafe(no_mangle))] fn f() {}")
                .unwrap()
                .len(),
            1
        );
        assert!(unsafe_tokens("fn r#unsafe() {}").unwrap().is_empty());
        assert!(unsafe_tokens("fn f() { \"unterminated }").is_err());
    }
}
