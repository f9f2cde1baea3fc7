//! The review card of a candidate (`airlock review DIGEST [--html FILE]`): everything a named
//! human needs to approve or refuse it, read from the proposal store and nothing else.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let policies = policy::Policies::builtin().unwrap();
//! let store = promotion::Store::open_or_init(&dir.path().join("store")).unwrap();
//! // An unknown digest is an error (exit 2), never an empty card.
//! let at = time::OffsetDateTime::now_utc();
//! assert!(review::build(&store, &policies, "sha256:00", at).is_err());
//! ```
//!
//! [`build`] reads the candidate, its receipts (and whether each is signed by the pipeline),
//! the replay reports the gates stored as blobs, the approvals and the registry, and returns a
//! [`ReviewCard`]. [`ReviewCard::text`] is the terminal summary, [`ReviewCard::html`] one
//! self-contained page (inline CSS and SVG, no script, no network; every string from the store
//! is escaped) and the card serializes as JSON.
//!
//! The card shows, it does not decide: verdicts are the gates'. What it adds is never a pass:
//! an expected gate without a receipt, a report that is missing or does not parse, a column of
//! the comparison without data, all render as `not_measured`.
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

mod card;
mod html;
mod plot;
mod text;

pub use card::build;

use policy::Digest;
use promotion::Gate;
use serde::Serialize;

pub use promotion::Verdict;

/// The schema id of a review card.
pub const CARD_SCHEMA: &str = "airlock.review-card/v1";
/// The artifact type of a replay report stored by a gate.
pub use replay::report::REPORT_MEDIA_TYPE as REPLAY_REPORT_MEDIA_TYPE;
/// The gates every candidate is expected to have a receipt for. One without a receipt is shown
/// as `not_measured`. Source gates (for a crate) come on top of these.
pub const EXPECTED_GATES: [&str; 8] = promotion::gate::names(Gate::EVERY_CANDIDATE);

/// Why the card could not be built (exit 2).
#[derive(Debug)]
pub enum CardError {
    /// No candidate in the store has this digest.
    UnknownCandidate(String),
    /// The store could not be read or does not parse.
    Store(promotion::PromotionError),
}

impl std::fmt::Display for CardError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CardError::UnknownCandidate(d) => write!(f, "no candidate `{d}` in the store"),
            CardError::Store(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CardError {}

impl From<promotion::PromotionError> for CardError {
    fn from(e: promotion::PromotionError) -> Self {
        CardError::Store(e)
    }
}

/// The review card.
#[derive(Clone, Debug, Serialize)]
pub struct ReviewCard {
    /// Always [`CARD_SCHEMA`].
    pub schema: String,
    /// When the card was made, RFC 3339 UTC.
    pub generated_at: String,
    /// What the candidate is.
    pub identity: Identity,
    /// The most severe verdict over every gate, missing expected gates as `not_measured`.
    pub verdict: Verdict,
    /// True when `verdict` is `pass` and every receipt is signed: `airlock approve` may accept.
    pub ready_for_approval: bool,
    /// Every receipt, then every expected gate without one.
    pub gates: Vec<GateView>,
    /// Candidate, baseline, promoted version (and the hand-off floor) on the same episodes.
    pub comparison: Comparison,
    /// Counterexamples: the counterexample corpus replay and the property tests.
    pub counterexamples: Counterexamples,
    /// The resource-profile receipt's facts, flattened to `name = value`.
    pub resource_profile: Vec<Fact>,
    /// Worst-case fuel, peak memory and wall time per stress class of the resource gate
    /// (empty when the receipt has no stress set: shown as not measured).
    pub worst_case: Vec<WorstCase>,
    /// Approvals attached to the candidate, each checked now.
    pub approvals: Vec<ApprovalView>,
    /// What `airlock rollback SKILL` would restore.
    pub rollback: Rollback,
    /// The ladder of evidence stages for this candidate (replay, simulation, shadow,
    /// bounded-trial): what each shows now, with its denominators; a stage this airlock does not
    /// measure is `not_measured`, never passed.
    pub evidence: Vec<promotion::stage::StageRecord>,
}

/// The worst case of one stress class of `resource-profile` (requests at the envelope's
/// extremes: most objects, longest history, most notes, largest request, generated scenes).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WorstCase {
    /// The stress class.
    pub class: String,
    /// Its worst case, as the receipt records it (runs, runs that did not complete — any is a
    /// refusal —, largest fuel, peak memory, wall time and request).
    #[serde(flatten)]
    pub worst: promotion::facts::StressWorst,
}

/// A named value, rendered as text.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fact {
    /// Name (a dotted path into the facts).
    pub name: String,
    /// Value, as text.
    pub value: String,
}

/// What the candidate is.
#[derive(Clone, Debug, Serialize)]
pub struct Identity {
    /// `name@version`.
    pub skill: String,
    /// `sha256:` of the module (the implementation digest).
    pub module_digest: Digest,
    /// `sha256:` of the candidate manifest.
    pub manifest_digest: Digest,
    /// The OCI reference name.
    pub reference: String,
    /// Status annotation in the store (`awaiting-review`, `rejected`, `promoted` …).
    pub status: String,
    /// The planner interface schema.
    pub schema_version: String,
    /// Who submitted it (manifest author and every receipt's actor).
    pub submitters: Vec<String>,
    /// When it was recorded (manifest `created`).
    pub submitted_at: Option<String>,
    /// The toolchain that built it (source receipts), `not_measured` for a submitted `.wasm`.
    pub toolchain: Option<String>,
    /// The module's `producers` section (`field: name version`).
    pub producers: Vec<String>,
    /// Module size, bytes (static analysis).
    pub module_bytes: Option<u64>,
    /// The pipeline key that signs receipts (hex), when the store has one.
    pub pipeline_key: Option<String>,
}

/// One gate and its verdict.
#[derive(Clone, Debug, Serialize)]
pub struct GateView {
    /// Gate name.
    pub gate: String,
    /// Gate version (`null` when there is no receipt).
    pub version: Option<String>,
    /// The verdict (`not_measured` when there is no receipt).
    pub verdict: Verdict,
    /// One line on what was measured.
    pub summary: String,
    /// Findings as `verdict code: message`.
    pub findings: Vec<String>,
    /// True when a receipt exists and a valid pipeline signature covers it.
    pub signed: bool,
    /// Digest of the receipt blob (`null` when there is none).
    pub receipt: Option<Digest>,
}

/// One column of the comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Column {
    /// `candidate`, `baseline`, `promoted` or `handoff-floor`.
    pub role: String,
    /// `skill@version` or module name, when known.
    pub skill: Option<String>,
    /// Module digest, when known.
    pub module_digest: Option<replay::PlannerId>,
    /// Digest of the replay report blob, when there is one.
    pub report_digest: Option<Digest>,
    /// Corpus digest of the report.
    pub corpus_digest: Option<Digest>,
    /// True when a report was read.
    pub measured: bool,
    /// Why not, or where the data came from.
    pub note: String,
}

/// One row of the per-axis table.
#[derive(Clone, Debug, Serialize)]
pub struct AxisRow {
    /// Axis name.
    pub axis: String,
    /// `higher` or `lower` is better.
    pub better: String,
    /// One value per column (`null`: not measured).
    pub values: Vec<Option<f64>>,
    /// The same values as text (`not measured` when null).
    pub text: Vec<String>,
    /// The candidate against the baseline: `improved`, `degraded`, `same`, or `not_measured`.
    pub change: String,
}

/// A checkpoint where the columns' decisions (or pass/fail) differ.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeDiff {
    /// Episode id.
    pub episode: String,
    /// Checkpoint id.
    pub checkpoint: String,
    /// One per column: the decision (`none` when the output did not parse, `null` when the
    /// column has no result for this checkpoint).
    pub decisions: Vec<Option<String>>,
    /// One per column: did the checkpoint pass.
    pub passed: Vec<Option<bool>>,
}

/// Percentiles of one column's distribution.
#[derive(Clone, Debug, Serialize)]
pub struct Distribution {
    /// The column's role.
    pub role: String,
    /// Fuel per invocation (sorted).
    pub fuel: Vec<u64>,
    /// Wall time per invocation, microseconds (sorted).
    pub wall_us: Vec<u64>,
}

/// Candidate vs baseline vs promoted on the same episodes.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The columns, candidate first.
    pub columns: Vec<Column>,
    /// True when every measured column was replayed on the candidate's corpus.
    pub same_corpus: bool,
    /// Per-axis values.
    pub axes: Vec<AxisRow>,
    /// Checkpoints where the decisions or pass/fail differ across measured columns.
    pub differences: Vec<EpisodeDiff>,
    /// Checkpoints compared (the candidate's).
    pub checkpoints: u64,
    /// Fuel and wall-time distributions per measured column.
    pub distributions: Vec<Distribution>,
    /// Checkpoints per recovery state and transition (policies/recovery.toml) per column, on
    /// the same denominator.
    pub recovery: Vec<RecoveryRow>,
}

/// One row of the recovery table: a total, a state or a transition, counted per column.
#[derive(Clone, Debug, Serialize)]
pub struct RecoveryRow {
    /// `total`, `state` or `transition`.
    pub kind: String,
    /// `legal`, `illegal`, `not_judged`; the state; or `FROM --event--> TO`.
    pub label: String,
    /// For a transition: whether it is legal.
    pub legal: Option<bool>,
    /// Checkpoints per column (`null`: not measured, e.g. a report without the machine).
    pub values: Vec<Option<u64>>,
    /// The same values as text (`count/of`, or `not measured`).
    pub text: Vec<String>,
}

/// Counterexamples found.
#[derive(Clone, Debug, Serialize)]
pub struct Counterexamples {
    /// The counterexample-replay verdict (`not_measured` without a receipt).
    pub replay_verdict: Verdict,
    /// Counterexample bundles the candidate failed (`episode/checkpoint: reason`).
    pub replay_failures: Vec<String>,
    /// Bundles replayed, when measured.
    pub replay_checkpoints: Option<u64>,
    /// The property-tests verdict (`not_measured` without a receipt).
    pub property_verdict: Verdict,
    /// Property-test seed (to reproduce the run).
    pub seed: Option<String>,
    /// Cases generated.
    pub cases: Option<u64>,
    /// Failing cases.
    pub failures: Option<u64>,
    /// Shrunk counterexamples, as recorded (one line each).
    pub found: Vec<String>,
}

/// One approval attached to the candidate.
#[derive(Clone, Debug, Serialize)]
pub struct ApprovalView {
    /// Manifest digest of the approval artifact.
    pub manifest: Digest,
    /// Approval id, when the envelope parsed.
    pub approval_id: Option<String>,
    /// Reviewer.
    pub reviewer: Option<String>,
    /// Risk classes approved.
    pub risk_classes: Vec<String>,
    /// Expiry.
    pub expires_at: Option<String>,
    /// Valid now (signature, scope, reviewer, expiry).
    pub valid: bool,
    /// Why not (`code: message`).
    pub problem: Option<String>,
}

/// The exact rollback tuple.
#[derive(Clone, Debug, Serialize)]
pub struct Rollback {
    /// `skill@version` that `airlock rollback SKILL` would make current, if any.
    pub target: Option<String>,
    /// Its implementation digest.
    pub implementation_digest: Option<Digest>,
    /// Its interface schema.
    pub schema_version: Option<String>,
    /// The sentence shown (`none: first version` when there is nothing to roll back to).
    pub explanation: String,
    /// The target's full rollback tuple from its registry entry (policies, corpora, shadow log,
    /// generations), when the entry records one.
    pub restores: Option<promotion::registry::RollbackTuple>,
}

impl Rollback {
    /// `skill@version + digest + schema`, or the explanation when there is no target.
    pub fn tuple(&self) -> String {
        match (
            &self.target,
            &self.implementation_digest,
            &self.schema_version,
        ) {
            (Some(t), Some(d), Some(s)) => format!("{t} + {d} + {s}"),
            _ => self.explanation.clone(),
        }
    }
}
