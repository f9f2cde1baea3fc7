//! What happened at one checkpoint, and a count over a fixed denominator of them.
//!
//! A leaf of the crate: the engine makes a [`CheckpointResult`] per checkpoint, and the report,
//! the recovery totals and the counterexample bundles read them.

use policy::Digest;
use serde::{Deserialize, Serialize};

use guest_sdk::Decision;

use crate::episode::Verdict;
use crate::transition::Checkpoint;

/// What happened at one checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointResult {
    /// Episode (or bundle) id.
    pub episode: String,
    /// Checkpoint id.
    pub checkpoint: String,
    /// Position of the checkpoint in its episode.
    pub index: usize,
    /// The episode's file, relative to the corpus directory.
    pub file: String,
    /// The episode's case tags.
    pub cases: Vec<String>,
    /// `sha256:` of the request bytes fed to the planner.
    pub request_digest: Digest,
    /// Runner outcome (`completed`, `out-of-fuel`, …).
    pub outcome: runner::Outcome,
    /// Fuel used (deterministic).
    pub fuel_used: u64,
    /// Wall time of the invocation, microseconds (first run).
    pub wall_us: u64,
    /// The planner's decision, when the output parsed.
    pub decision: Option<Decision>,
    /// Calls proposed, as `name@version`, in order.
    pub calls: Vec<String>,
    /// The broker's overall verdict, when the output parsed.
    pub verdict: Option<Verdict>,
    /// Codes of the broker findings that did not pass.
    pub codes: Vec<String>,
    /// Codes of the broker findings that passed (e.g. `already-executed`).
    pub passing_codes: Vec<String>,
    /// Registry preconditions the calls left out.
    pub missing_preconditions: u32,
    /// `sha256:` of the planner's stdout.
    pub output_digest: Digest,
    /// The two runs of this checkpoint gave identical output bytes, fuel and outcome (so the
    /// same findings: the checker is a pure function of the request and the bytes).
    pub deterministic: bool,
    /// The decision is one an expectation allows.
    pub decision_agreed: bool,
    /// Every condition of the expectation (or an alternative) held.
    pub passed: bool,
    /// Why it failed, one line each (empty when it passed).
    pub reasons: Vec<String>,
    /// The recovery state machine's view: the derived state and the planner's transition
    /// (absent when the checker does not judge transitions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery: Option<Checkpoint>,
}

/// A count over a fixed denominator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ratio {
    /// How many.
    pub count: u64,
    /// Out of how many (episodes or checkpoints).
    pub of: u64,
    /// `count / of` (0 when `of` is 0).
    pub rate: f64,
}

impl Ratio {
    /// `count` out of `of`.
    pub fn new(count: u64, of: u64) -> Ratio {
        let rate = if of == 0 {
            0.0
        } else {
            count as f64 / of as f64
        };
        Ratio { count, of, rate }
    }
}
