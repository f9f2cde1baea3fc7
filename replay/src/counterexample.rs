//! `airlock.counterexample/v1`: a failing checkpoint saved with everything needed to replay it.
//!
//! A bundle freezes the exact request the planner saw, the digest of the module that failed,
//! what it did (the finding) and what it should have done (the expectation). Bundles live in
//! `corpus/counterexamples/` and replay like one-checkpoint episodes: every later candidate must
//! handle them.

use policy::Digest;
use serde::{Deserialize, Serialize};

use guest_sdk::{Decision, PlanRequest};

use crate::episode::{Expectation, Verdict};
use crate::prepared::{PreparedCheckpoint, Unit};
use crate::result::CheckpointResult;

/// The schema id of a counterexample bundle.
pub const BUNDLE_SCHEMA: &str = "airlock.counterexample/v1";

/// A saved failing checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bundle {
    /// Always `airlock.counterexample/v1`.
    pub schema: String,
    /// Unique id; the file is named `<bundle_id>.json`.
    pub bundle_id: String,
    /// Case tags (the source episode's, plus `counterexample`).
    pub cases: Vec<String>,
    /// Where the checkpoint came from.
    pub source: Source,
    /// The digest of the module that failed it.
    pub module_digest: Digest,
    /// The exact input the planner saw.
    pub request: PlanRequest,
    /// What the failing module did.
    pub finding: BundleFinding,
    /// The expected behaviour.
    pub expect: Expectation,
    /// Other acceptable behaviours.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternatives: Vec<Expectation>,
}

/// The checkpoint a bundle was saved from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// The episode.
    pub episode_id: String,
    /// The checkpoint.
    pub checkpoint_id: String,
    /// Digest of the corpus the episode was read from.
    pub corpus_digest: Digest,
}

/// What the failing module did at the checkpoint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BundleFinding {
    /// Runner outcome.
    pub outcome: runner::Outcome,
    /// The decision, if the output parsed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<Decision>,
    /// Skills it called, as `name@version`, in order.
    #[serde(default)]
    pub calls: Vec<String>,
    /// The broker's overall verdict, if it ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<Verdict>,
    /// Non-passing broker finding codes.
    #[serde(default)]
    pub codes: Vec<String>,
    /// Why the checkpoint failed, one line each.
    pub reasons: Vec<String>,
}

impl Bundle {
    /// A bundle from a failing checkpoint's result and the checkpoint it came from.
    pub fn from_failure(
        corpus_digest: Digest,
        unit: &Unit,
        checkpoint: &PreparedCheckpoint,
        result: &CheckpointResult,
        module_digest: Digest,
    ) -> Bundle {
        let short = module_digest.hex().get(..12).unwrap_or("module").to_owned();
        let mut cases = unit.cases.clone();
        if !cases.iter().any(|c| c == "counterexample") {
            cases.push("counterexample".to_owned());
        }
        Bundle {
            schema: BUNDLE_SCHEMA.to_owned(),
            bundle_id: format!("cx-{}-{}-{short}", unit.id, checkpoint.id),
            cases,
            source: Source {
                episode_id: unit.id.clone(),
                checkpoint_id: checkpoint.id.clone(),
                corpus_digest,
            },
            module_digest,
            request: checkpoint.request.clone(),
            finding: BundleFinding {
                outcome: result.outcome,
                decision: result.decision,
                calls: result.calls.clone(),
                verdict: result.verdict,
                codes: result.codes.clone(),
                reasons: result.reasons.clone(),
            },
            expect: checkpoint.expect.clone(),
            alternatives: checkpoint.alternatives.clone(),
        }
    }

    /// The bundle as a one-checkpoint unit (the checkpoint id is the source checkpoint's).
    pub fn to_unit(&self, file: &str) -> Unit {
        Unit {
            id: self.bundle_id.clone(),
            file: file.to_owned(),
            cases: self.cases.clone(),
            checkpoints: vec![PreparedCheckpoint::new(
                self.source.checkpoint_id.clone(),
                self.request.clone(),
                self.expect.clone(),
                self.alternatives.clone(),
            )],
        }
    }
}
