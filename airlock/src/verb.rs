//! What every verb takes and returns: the global flags and the verdict.

use std::path::PathBuf;

use clap::Args;

/// Flags every verb takes.
#[derive(Debug, Clone, Args)]
pub(crate) struct Global {
    /// Print one JSON document on stdout instead of the human summary.
    #[arg(long, global = true)]
    pub(crate) json: bool,
    /// Read the policies from DIR instead of the ones built into the binary.
    #[arg(long, global = true, value_name = "DIR", env = "AIRLOCK_POLICIES")]
    pub(crate) policies: Option<PathBuf>,
}

/// What a verb found: pass (exit 0) or the checked thing failed (exit 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verdict {
    Pass,
    Fail,
}
