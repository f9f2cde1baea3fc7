//! Every whole `airlock …` command the user-facing docs give (README.md, BENCHMARKS.md,
//! RELIABILITY.md, fuzz/README.md) is run exactly as written, from the checkout's root, and must
//! succeed. "Whole": nothing elided (`…`), no placeholder (`MODULE`, `FILE`, `<verb>`), no
//! optional `[…]` group, and not an inline span that only names a verb. The other commands are
//! parsed by `airlock`'s own test (`cli_tests.rs`); the `cargo xtask …` ones are what CI runs
//! (`.ci/run`: `cargo xtask test`, `repro`, `mutants --sample …`), and `airlock demo` is run by
//! `review_demo.rs` and by CI.

#[path = "../../xtask/src/doc_commands.rs"]
#[allow(
    dead_code,
    reason = "shared with xtask and airlock's own test; not every item is used here"
)]
mod doc_commands;

use super::{airlock, root, status};

fn whole(c: &doc_commands::DocCommand) -> bool {
    let placeholder = |w: &str| {
        w.contains(['[', ']', '<', '>', '…'])
            || w.chars().filter(|ch| ch.is_ascii_uppercase()).count() >= 2
    };
    c.program == doc_commands::Program::Airlock
        && !c.elided
        && !c.mention()
        && !c.words.is_empty()
        && !c.words.iter().any(|w| placeholder(w))
}

#[test]
fn every_whole_airlock_command_in_the_docs_runs_as_written() {
    let commands: Vec<doc_commands::DocCommand> = doc_commands::commands(&root())
        .into_iter()
        .filter(whole)
        .filter(|c| c.words.first().map(String::as_str) != Some("demo"))
        .collect();
    assert!(
        commands
            .iter()
            .any(|c| c.words.first().map(String::as_str) == Some("replay")),
        "the README's replay command is among them: {:?}",
        commands.iter().map(|c| &c.text).collect::<Vec<_>>()
    );
    for c in &commands {
        let args: Vec<&str> = c.words.iter().map(String::as_str).collect();
        let o = airlock(&args);
        assert_eq!(
            status(&o),
            0,
            "{}: `{}` exited {}: {}",
            c.at,
            c.text,
            status(&o),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            !o.stdout.is_empty(),
            "{}: `{}` printed nothing",
            c.at,
            c.text
        );
    }
}
