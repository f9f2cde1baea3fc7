//! `airlock`: the command line that wires the runner, the broker and the promotion path.
//!
//! Exit status (CONTRACT.md §6): 0 success/pass · 1 the thing checked failed · 2 usage or host
//! error, with a one-line cause on stderr.
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

// First: every module below prints through its macros.
#[macro_use]
mod out;

mod cli;
#[cfg(test)]
mod cli_tests;
mod cmd;
mod corpus;
#[cfg(test)]
#[path = "../../xtask/src/doc_commands.rs"]
mod doc_commands;
mod verb;

use std::process::ExitCode;

use clap::{CommandFactory, Parser};

use cli::{Cli, Command};
use verb::Verdict;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(&cli) {
        Ok(Verdict::Pass) => ExitCode::SUCCESS,
        Ok(Verdict::Fail) => ExitCode::from(1),
        Err(e) => {
            errln!("airlock: {}", one_line(&e));
            ExitCode::from(2)
        }
    }
}

fn dispatch(cli: &Cli) -> anyhow::Result<Verdict> {
    match &cli.command {
        Command::Policies(a) => cmd::policies::run(&cli.global, a),
        Command::Completions(a) => cmd::completions::run(&cli.global, a, Cli::command()),
        Command::Man(a) => cmd::man::run(&cli.global, a, Cli::command()),
        Command::Run(a) => cmd::run::run(&cli.global, a),
        Command::Replay(a) => cmd::replay::run(&cli.global, a),
        Command::Counterexample(a) => cmd::counterexample::run(&cli.global, a),
        Command::Check(a) => cmd::check::run(&cli.global, a),
        Command::Shadow(a) => cmd::shadow::run(&cli.global, a),
        Command::Submit(a) => cmd::submit::run(&cli.global, a),
        Command::Review(a) => cmd::review::run(&cli.global, a),
        Command::Keygen(a) => cmd::keygen::run(&cli.global, a),
        Command::Approve(a) => cmd::approve::run(&cli.global, a),
        Command::Promote(a) => cmd::promote::run(&cli.global, a),
        Command::Rollback(a) => cmd::rollback::run(&cli.global, a),
        Command::Registry(a) => cmd::registry::run(&cli.global, a),
        Command::Verify(a) => cmd::verify::run(&cli.global, a),
        Command::Demo(a) => cmd::demo::run(&cli.global, a),
        Command::New(a) => cmd::new::run(&cli.global, a),
    }
}

/// An error chain on one line: `context: cause: cause`. A cause an error already prints as the
/// end of its own message (`{what}: {source}`) is not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut s = String::new();
    for (i, c) in e.chain().enumerate() {
        let text = c.to_string().replace('\n', " ");
        if i > 0 {
            if s.ends_with(&text) {
                continue;
            }
            s.push_str(": ");
        }
        s.push_str(&text);
    }
    s
}
