//! The clap definition the binary parses with: the top-level flags and one variant per verb.

use clap::{Parser, Subcommand};

use crate::cmd;
use crate::verb::Global;

/// Lets machine-generated planning code earn its way into a robot cell's skill library.
///
/// Generated planners run as pure transforms in a WebAssembly sandbox; their skill-call
/// candidates are checked by a broker against the cell's registry and limits, replayed against
/// held-out episodes, reviewed by a named human and only then promoted, digest-pinned.
#[derive(Debug, Parser)]
#[command(name = "airlock", version = VERSION, propagate_version = true)]
pub(crate) struct Cli {
    #[command(flatten)]
    pub(crate) global: Global,
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// `airlock --version`: the package version and the commit it was built from (`build.rs`;
/// `unknown` when built without git).
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("AIRLOCK_GIT_COMMIT"),
    ")"
);

#[derive(Debug, Subcommand)]
pub(crate) enum Command {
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
