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

/// `println!` for the verbs' output: a reader that went away (`airlock … | head`) is not an
/// error and never a panic (std's `println!` panics on a broken pipe); the verb finishes and
/// exits with its verdict. Any other failure to write stdout is a host error: one line, exit 2.
///
/// Every line goes through the one sanitizer ([`promotion::sanitize::text`]): guest and store
/// text (call ids, skill names, producers, messages) can never reach the terminal as an escape
/// sequence; control characters are shown as `\u{1b}`.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::stdout_text(&format!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` counterpart of [`outln!`].
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::stdout_text(&format!($($arg)*))
    };
}

/// `eprintln!` through the same sanitizer, every message on one line.
macro_rules! errln {
    ($($arg:tt)*) => {
        ::std::eprintln!("{}", ::promotion::sanitize::line(&format!($($arg)*)))
    };
}

#[cfg(test)]
mod cli_tests;
mod cmd;
mod corpus;
#[cfg(test)]
#[path = "../../xtask/src/doc_commands.rs"]
mod doc_commands;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

/// Lets machine-generated planning code earn its way into a robot cell's skill library.
///
/// Generated planners run as pure transforms in a WebAssembly sandbox; their skill-call
/// candidates are checked by a broker against the cell's registry and limits, replayed against
/// held-out episodes, reviewed by a named human and only then promoted, digest-pinned.
#[derive(Debug, Parser)]
#[command(name = "airlock", version = VERSION, propagate_version = true)]
struct Cli {
    #[command(flatten)]
    global: Global,
    #[command(subcommand)]
    command: Command,
}

/// `airlock --version`: the package version and the commit it was built from (`build.rs`;
/// `unknown` when built without git).
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("AIRLOCK_GIT_COMMIT"),
    ")"
);

/// Flags every verb takes.
#[derive(Debug, Clone, Args)]
struct Global {
    /// Print one JSON document on stdout instead of the human summary.
    #[arg(long, global = true)]
    json: bool,
    /// Read the policies from DIR instead of the ones built into the binary.
    #[arg(long, global = true, value_name = "DIR", env = "AIRLOCK_POLICIES")]
    policies: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Validate the policy set and print a summary (registry, cell limits, sandbox limits).
    Policies(cmd::policies::PoliciesArgs),
    /// Print the shell completion script for SHELL (bash, zsh, fish, elvish, powershell).
    Completions(cmd::completions::CompletionsArgs),
    /// Print the manual page (roff), or write one page per verb with `--out DIR`.
    Man(cmd::man::ManArgs),
    /// Run a guest module once in the sandbox (`{outcome, fuel_used, peak_memory_bytes, …}`).
    Run(cmd::run::RunArgs),
    /// Replay a module on a corpus, event by event, through the runner and the broker.
    Replay(cmd::replay::ReplayArgs),
    /// Save a failing checkpoint as a counterexample bundle.
    Counterexample(cmd::counterexample::CounterexampleArgs),
    /// Check a plan-output against the policies and its plan-request (`{verdict, findings}`).
    Check(cmd::check::CheckArgs),
    /// Run a candidate beside the promoted version over a log of plan requests; send nothing.
    Shadow(cmd::shadow::ShadowArgs),
    /// Take a module or guest crate into the proposal store (`{digest, status, gates}`).
    Submit(cmd::submit::SubmitArgs),
    /// The review card of a candidate: gates, side-by-side replay, plot, approvals, rollback.
    Review(cmd::review::ReviewArgs),
    /// Write a new ed25519 key file (PKCS#8 PEM, 0600) and print its public key (SPKI PEM, hex).
    Keygen(cmd::keygen::KeygenArgs),
    /// Sign an approval of a candidate: digest, skill@version, risk classes, expiry.
    Approve(cmd::approve::ApproveArgs),
    /// Append an approved candidate to the hash-chained registry.
    Promote(cmd::promote::PromoteArgs),
    /// Make an earlier good version of a skill current again (appends; never deletes).
    Rollback(cmd::rollback::RollbackArgs),
    /// List current and past versions of every promoted skill.
    Registry(cmd::registry::RegistryArgs),
    /// Recompute every digest, signature and the registry chain; name the first bad thing.
    Verify(cmd::verify::VerifyArgs),
    /// The whole path on the bundled guests, policies and corpus, kept in ./airlock-demo/.
    Demo(cmd::demo::DemoArgs),
    /// Scaffold a new planner guest (Rust or C) that passes intake as it stands.
    New(cmd::new::NewArgs),
}

/// What a verb found: pass (exit 0) or the checked thing failed (exit 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Pass,
    Fail,
}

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

/// Writes `text` to stdout sanitized ([`promotion::sanitize::text`]).
fn stdout_text(text: &str) {
    stdout_raw(&promotion::sanitize::text(text));
}

/// Writes `text` to stdout as it is (JSON documents, already escaped).
fn stdout_raw(text: &str) {
    stdout_result(std::io::Write::write_all(
        &mut std::io::stdout().lock(),
        text.as_bytes(),
    ));
}

/// What [`outln!`] does with the result of a write to stdout.
fn stdout_result(r: std::io::Result<()>) {
    match r {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        Err(e) => {
            eprintln!("airlock: cannot write to stdout: {e}");
            std::process::exit(2);
        }
    }
}

fn dispatch(cli: &Cli) -> anyhow::Result<Verdict> {
    match &cli.command {
        Command::Policies(a) => cmd::policies::run(&cli.global, a),
        Command::Completions(a) => cmd::completions::run(&cli.global, a),
        Command::Man(a) => cmd::man::run(&cli.global, a),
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
