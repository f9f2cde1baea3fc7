//! The `cargo xtask …` and `airlock …` commands the user-facing docs give, so a test can parse
//! each one with the real argument parser: xtask's own (`xtask/src/main.rs`) and airlock's
//! clap definition (`airlock/src/main.rs` includes this file with `#[path]`). A doc that gives
//! a command the tools no longer accept fails a test instead of a reader.
//!
//! What counts as a command: a line of a fenced code block, or an inline code span, that starts
//! with `cargo xtask`, `airlock`, a path ending in `/airlock`, or `cargo run … -p airlock --`;
//! pipes, `&&`, `;`, redirections and `# comments` end it. `[…]` groups are optional: both the
//! command without them and with all of them are parsed. Upper-case placeholders stay as
//! written except where the parser checks the value (`K/N`, `N`, `S`, `NAME@VERSION`, `TIME`,
//! `SHELL`, `VERSION`), which get an example. A command with `…` in it is a fragment: only its
//! verb and flags can be checked.

use std::path::Path;

/// The docs whose commands are checked.
pub const DOCS: [&str; 4] = [
    "README.md",
    "BENCHMARKS.md",
    "RELIABILITY.md",
    "fuzz/README.md",
];

/// Which tool a command runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Program {
    Xtask,
    Airlock,
}

/// One command as a doc gives it.
#[derive(Clone, Debug)]
pub struct DocCommand {
    /// `README.md:26`.
    pub at: String,
    pub program: Program,
    /// The command as written (from the program name on).
    pub text: String,
    /// The arguments after the program name, as written.
    pub words: Vec<String>,
    /// True when the doc elides part of it with `…`.
    pub elided: bool,
    /// True for an inline code span (prose may name a verb there: `airlock submit` is run …),
    /// false for a line of a fenced block (always a whole command).
    pub inline: bool,
}

impl DocCommand {
    /// An inline span that only names verbs (`airlock replay merge`): no flag, no value.
    pub fn mention(&self) -> bool {
        self.inline
            && self.words.iter().all(|w| {
                w.chars().all(|c| c.is_ascii_lowercase() || c == '-') && !w.starts_with('-')
            })
    }
}

impl DocCommand {
    /// The argument lists to parse: without the optional `[…]` groups and with all of them,
    /// placeholders the parser checks replaced by examples, `…` dropped.
    pub fn forms(&self) -> Vec<Vec<String>> {
        let mut bare = Vec::new();
        let mut full = Vec::new();
        let mut depth = 0usize;
        for w in &self.words {
            let opens = w.starts_with('[');
            let core = w.trim_start_matches('[');
            let closes = core.contains(']');
            let core = core.split(']').next().unwrap_or_default();
            if opens {
                depth += 1;
            }
            if !core.is_empty() && !core.contains('…') {
                // `rust|c`: alternatives; the first one stands for them.
                let v = example(core.split('|').next().unwrap_or(core));
                if depth == 0 {
                    bare.push(v.clone());
                }
                full.push(v);
            }
            if closes {
                depth = depth.saturating_sub(1);
            }
        }
        if bare == full {
            vec![bare]
        } else {
            vec![bare, full]
        }
    }
}

/// An example value for a placeholder the parser checks; any other word as it is.
fn example(word: &str) -> String {
    match word {
        "K/N" => "1/2",
        "N" | "S" => "7",
        "NAME@VERSION" => "planner@1.0.0",
        "TIME" => "8h",
        "SHELL" => "bash",
        "VERSION" => "1.0.0",
        other => other,
    }
    .to_owned()
}

/// Every command of [`DOCS`] under the workspace `root`.
pub fn commands(root: &Path) -> Vec<DocCommand> {
    let mut out = Vec::new();
    for doc in DOCS {
        let path = root.join(doc);
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        for (line, snippet, inline) in snippets(&text) {
            for piece in pieces(&snippet) {
                if let Some(c) = command(&format!("{doc}:{line}"), &piece, inline) {
                    out.push(c);
                }
            }
        }
    }
    out
}

/// `(line, text, inline)` of every fenced code line and inline code span (a span may cross
/// lines).
pub fn snippets(text: &str) -> Vec<(usize, String, bool)> {
    let mut out = Vec::new();
    let mut fenced = false;
    let mut prose = String::new();
    let mut prose_lines = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            // A trailing `\` continues the command on the next line.
            let (start, mut acc) = pending.take().unwrap_or((n, String::new()));
            acc.push_str(line.trim());
            if let Some(head) = acc.strip_suffix('\\') {
                pending = Some((start, format!("{} ", head.trim_end())));
            } else {
                out.push((start, acc, false));
            }
            continue;
        }
        prose.push_str(line);
        prose.push('\n');
        prose_lines.resize(prose.len(), n);
    }
    // Inline spans: text between pairs of single backticks.
    let mut open: Option<usize> = None;
    let mut previous = ' ';
    for (at, c) in prose.char_indices() {
        let blank_line = c == '\n' && previous == '\n';
        previous = c;
        if blank_line {
            // A span never crosses a paragraph: an unpaired backtick ends with it.
            open = None;
        }
        if c != '`' {
            continue;
        }
        match open.take() {
            None => open = Some(at + 1),
            Some(start) => {
                let span = prose[start..at].replace('\n', " ").replace("\\|", "|");
                let line = prose_lines.get(start).copied().unwrap_or(0);
                out.push((line, span, true));
            }
        }
    }
    out
}

/// The commands of one snippet, split at `&&`, `||`, `;` and a ` | ` pipe (a `|` without
/// spaces, `--lang rust|c`, separates alternatives), each cut at a `#` comment.
fn pieces(snippet: &str) -> Vec<String> {
    let mut s = snippet.to_owned();
    if let Some(i) = s.find(" #") {
        s.truncate(i);
    }
    s.replace("&&", "\u{0}")
        .replace("||", "\u{0}")
        .replace(" | ", "\u{0}")
        .replace(';', "\u{0}")
        .split('\u{0}')
        .map(|p| p.trim().to_owned())
        .filter(|p| !p.is_empty())
        .collect()
}

fn command(at: &str, piece: &str, inline: bool) -> Option<DocCommand> {
    let mut words: Vec<&str> = piece.split_whitespace().collect();
    // `time target/debug/airlock …`, `nice -n 5 …`: the timing wrappers.
    if words.first() == Some(&"time") {
        words.remove(0);
    }
    let first = *words.first()?;
    let (program, rest): (Program, &[&str]) = if first == "cargo" && words.get(1) == Some(&"xtask")
    {
        (Program::Xtask, &words[2..])
    } else if first == "airlock" || first.ends_with("/airlock") {
        (Program::Airlock, &words[1..])
    } else if first == "cargo"
        && words.get(1) == Some(&"run")
        && words
            .windows(2)
            .any(|w| matches!(w[0], "-p" | "--package") && w[1] == "airlock")
    {
        let dash = words.iter().position(|w| *w == "--")?;
        (Program::Airlock, &words[dash + 1..])
    } else {
        return None;
    };
    // Redirections end the arguments.
    let rest: Vec<String> = rest
        .iter()
        .take_while(|w| !w.starts_with('>') && !w.starts_with("2>"))
        .map(|w| (*w).to_owned())
        .collect();
    // `airlock` alone names the program, not a command.
    if rest.is_empty() && program == Program::Airlock {
        return None;
    }
    Some(DocCommand {
        at: at.to_owned(),
        program,
        text: piece.to_owned(),
        elided: rest.iter().any(|w| w.contains('…')),
        words: rest,
        inline,
    })
}

#[cfg(test)]
mod extraction {
    use super::*;

    #[test]
    fn spans_fences_and_pipes_are_split_into_commands() {
        let md = "Run `cargo xtask bench --\n--json out.json` then:\n\n```sh\ncargo xtask build-guests && cargo run --release -p airlock -- demo  # main\nairlock run m.wasm \\\n  --request r.json > out\n```\n| `airlock run … \\| head -1` | x |\n| `airlock new N [--lang rust\\|c]` | `airlock replay merge` joins |\n";
        let found: Vec<DocCommand> = snippets(md)
            .into_iter()
            .flat_map(|(n, s, inline)| {
                pieces(&s)
                    .into_iter()
                    .filter_map(move |p| command(&format!("t:{n}"), &p, inline))
            })
            .collect();
        let got: Vec<(String, Program, Vec<String>, bool)> = found
            .iter()
            .map(|c| (c.at.clone(), c.program, c.words.clone(), c.elided))
            .collect();
        let w = |s: &str| s.split_whitespace().map(str::to_owned).collect::<Vec<_>>();
        assert_eq!(
            got,
            [
                ("t:5".into(), Program::Xtask, w("build-guests"), false),
                ("t:5".into(), Program::Airlock, w("demo"), false),
                (
                    "t:6".into(),
                    Program::Airlock,
                    w("run m.wasm --request r.json"),
                    false
                ),
                (
                    "t:1".into(),
                    Program::Xtask,
                    w("bench -- --json out.json"),
                    false
                ),
                ("t:9".into(), Program::Airlock, w("run …"), true),
                (
                    "t:10".into(),
                    Program::Airlock,
                    w("new N [--lang rust|c]"),
                    false
                ),
                ("t:10".into(), Program::Airlock, w("replay merge"), false),
            ]
        );
        let mentions: Vec<bool> = found.iter().map(DocCommand::mention).collect();
        assert_eq!(mentions, [false, false, false, false, false, false, true]);
    }

    #[test]
    fn optional_groups_give_a_bare_and_a_full_form() {
        let c = DocCommand {
            at: String::new(),
            program: Program::Airlock,
            text: String::new(),
            words: "replay M --corpus D [--shard K/N] [--lang rust|c]"
                .split_whitespace()
                .map(str::to_owned)
                .collect(),
            elided: false,
            inline: true,
        };
        assert!(!c.mention());
        let w = |s: &str| s.split_whitespace().map(str::to_owned).collect::<Vec<_>>();
        assert_eq!(
            c.forms(),
            [
                w("replay M --corpus D"),
                w("replay M --corpus D --shard 1/2 --lang rust")
            ]
        );
    }
}
