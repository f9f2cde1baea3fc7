//! The command line as the docs and the packaging promise it: every `airlock …` command of
//! README.md, BENCHMARKS.md, RELIABILITY.md and fuzz/README.md parses with the real clap
//! definition; `--version` names the commit; completions and man pages cover every verb.

use clap::{CommandFactory, Parser};

use crate::cli::Cli;
use crate::doc_commands::{self, Program};

fn built() -> clap::Command {
    let mut c = Cli::command();
    c.build();
    c
}

/// For a fragment (`airlock run … | head -1`): its verbs exist and every `--flag` it names is
/// a flag of the verb it reaches.
fn fragment_problem(words: &[String]) -> Option<String> {
    let root = built();
    let mut cmd = &root;
    let mut path = vec!["airlock".to_owned()];
    let mut positional = false;
    for w in words.iter().filter(|w| !w.contains('…')) {
        if let Some(flag) = w.strip_prefix("--") {
            let flag = flag.split('=').next().unwrap_or_default();
            if !cmd.get_arguments().any(|a| a.get_long() == Some(flag)) {
                return Some(format!("`{}` has no flag `--{flag}`", path.join(" ")));
            }
        } else if !positional && !w.starts_with('-') {
            match cmd.find_subcommand(w) {
                Some(sub) => {
                    cmd = sub;
                    path.push(w.clone());
                }
                None if cmd.has_subcommands() && path.len() == 1 => {
                    return Some(format!("no verb `{w}`"));
                }
                None => positional = true,
            }
        }
    }
    None
}

#[test]
fn every_airlock_command_the_docs_give_parses() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let found: Vec<doc_commands::DocCommand> = doc_commands::commands(&root)
        .into_iter()
        .filter(|c| c.program == Program::Airlock)
        .collect();
    let mut bad = Vec::new();
    let mut parsed = 0;
    for c in &found {
        // `airlock <verb> --help`: a pattern, not a command.
        if c.words.first().is_some_and(|w| w.starts_with('<')) {
            continue;
        }
        if c.elided {
            if let Some(p) = fragment_problem(&c.words) {
                bad.push(format!("{}: `{}`: {p}", c.at, c.text));
            }
            continue;
        }
        for form in c.forms() {
            let argv = std::iter::once("airlock".to_owned()).chain(form.iter().cloned());
            match Cli::try_parse_from(argv) {
                Ok(_) => parsed += 1,
                // `--version` and `--help` are commands that succeed by printing.
                Err(e)
                    if matches!(
                        e.kind(),
                        clap::error::ErrorKind::DisplayVersion
                            | clap::error::ErrorKind::DisplayHelp
                    ) =>
                {
                    parsed += 1;
                }
                // Prose naming a verb (`airlock submit` is started and killed …): the verb
                // must exist; its arguments are not the point.
                Err(e)
                    if c.mention()
                        && e.kind() == clap::error::ErrorKind::MissingRequiredArgument =>
                {
                    if let Some(p) = fragment_problem(&form) {
                        bad.push(format!("{}: `{}`: {p}", c.at, c.text));
                    }
                }
                Err(e) => {
                    let first = e.to_string().lines().next().unwrap_or_default().to_owned();
                    bad.push(format!("{}: `airlock {}`: {first}", c.at, form.join(" ")));
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "commands in the docs that airlock refuses:\n{}",
        bad.join("\n")
    );
    // README's table alone gives a dozen; a doc losing them would lose their check too.
    assert!(
        parsed >= 12,
        "only {parsed} airlock commands parsed: {found:#?}"
    );
}

#[test]
fn a_fragment_is_checked_for_its_verbs_and_flags() {
    let w = |s: &str| s.split_whitespace().map(str::to_owned).collect::<Vec<_>>();
    assert_eq!(fragment_problem(&w("verify --store …")), None);
    assert_eq!(fragment_problem(&w("counterexample add …")), None);
    assert_eq!(fragment_problem(&w("replay … --json")), None);
    assert!(fragment_problem(&w("verify --stor …")).is_some());
    assert!(fragment_problem(&w("verfy …")).is_some());
}

#[test]
fn version_names_the_commit() {
    let v = Cli::command().render_version();
    assert!(
        v.starts_with(&format!("airlock {} (commit ", env!("CARGO_PKG_VERSION"))),
        "{v}"
    );
    let commit = env!("AIRLOCK_GIT_COMMIT");
    assert!(
        commit == "unknown" || commit.chars().all(|c| c.is_ascii_hexdigit()),
        "{commit}"
    );
    // Every verb says the same (propagate_version).
    let e = Cli::try_parse_from(["airlock", "submit", "--version"]).unwrap_err();
    assert!(e.to_string().contains(commit), "{e}");
}

#[test]
fn completions_and_man_pages_cover_every_verb() {
    let verbs: Vec<String> = Cli::command()
        .get_subcommands()
        .map(|s| s.get_name().to_owned())
        .collect();
    assert!(verbs.len() >= 15, "{verbs:?}");
    for shell in [
        clap_complete::Shell::Bash,
        clap_complete::Shell::Zsh,
        clap_complete::Shell::Fish,
    ] {
        let script = crate::cmd::completions::script(Cli::command(), shell).unwrap();
        for v in &verbs {
            assert!(script.contains(v.as_str()), "{shell}: no `{v}`");
        }
        assert!(script.contains("policies"), "{shell}");
    }
    let page = crate::cmd::man::page(Cli::command()).unwrap();
    assert!(
        page.starts_with(".ie \\n(.g .ds Aq") || page.contains(".TH airlock 1"),
        "{page}"
    );
    for v in &verbs {
        assert!(page.contains(v.as_str()), "man page lacks `{v}`");
    }
    let dir = tempfile::tempdir().unwrap();
    let written = crate::cmd::man::write_pages(Cli::command(), dir.path()).unwrap();
    assert_eq!(written[0], dir.path().join("airlock.1"));
    for v in &verbs {
        let p = dir.path().join(format!("airlock-{v}.1"));
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(
            text.contains(&format!(".TH airlock-{v} 1")),
            "{}",
            p.display()
        );
    }
    // Sub-verbs get their own page too.
    assert!(dir.path().join("airlock-replay-merge.1").is_file());
    // The argument parser takes the verbs as the CLI section of CONTRACT.md lists them.
    assert!(Cli::try_parse_from(["airlock", "completions", "bash"]).is_ok());
    assert!(Cli::try_parse_from(["airlock", "completions", "tcsh"]).is_err());
    assert!(Cli::try_parse_from(["airlock", "man", "--out", "x"]).is_ok());
}
