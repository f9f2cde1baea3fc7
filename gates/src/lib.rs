//! The automated promotion gates that run after intake, each producing one signed receipt.
//!
//! [`submit`] is `airlock submit`: intake ([`promotion::submit`]), then — only when intake
//! passed — every gate of [`GATES`] on the candidate; the receipts are attached to the
//! candidate and signed by [`promotion::attest`] like the intake ones, and the candidate's
//! status becomes `awaiting-review` only when every receipt is `pass`. A gate that cannot run
//! (corpus missing, reference unreadable, host error) is `not_measured`, never `pass`.
//!
//! - [`smoke`]: a few sandbox runs must complete with a valid output.
//! - [`resources`]: fuel and peak-memory headroom over the held-out runs.
//! - [`replays`]: held-out and counterexample replays, determinism.
//! - [`property`]: proptest-generated requests ([`scenes`]) through sandbox and broker,
//!   checked against [`invariants`]; shrunk failures become counterexample bundles.
//! - [`compare`]: the candidate against the promoted version, a `--baseline` module or the
//!   [`handoff::HandoffFloor`].
//!
//! Replay reports and counterexample bundles are stored as blobs attached to the candidate
//! manifest (artifact types [`REPLAY_REPORT_MEDIA_TYPE`], [`COUNTEREXAMPLE_MEDIA_TYPE`]), so the
//! receipts' `report_digest` facts resolve inside the OCI layout.
//!
//! ```
//! assert_eq!(gates::GATES.len(), 7);
//! assert!(gates::GATES.contains(&"baseline-comparison"));
//! let floor = gates::handoff::HandoffFloor;
//! assert_eq!(
//!     replay::Planner::module_digest(&floor).to_string(),
//!     "host:handoff-floor@1"
//! );
//! ```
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

pub mod codes;
pub mod compare;
pub mod handoff;
pub mod invariants;
pub mod property;
pub mod replays;
pub mod resources;
pub mod sandbox;
pub mod scenes;
pub mod seeded;
pub mod shadow;
pub mod smoke;
mod submit;

use std::path::PathBuf;

pub use codes::Code;
pub use sandbox::SandboxPlanner;
pub use submit::{GateRunError, NOT_RUN_INTAKE_REJECTED, Submission, run_gates, submit};

use policy::Digest;
use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt, ReceiptSubject};

/// The post-intake gates, in the order they run (stable kebab-case names). Defined beside the
/// approval check, which refuses a candidate missing any of them.
pub use promotion::approval::POST_INTAKE_GATES as GATES;

/// Version of the gate implementations (recorded in every receipt).
pub const GATES_VERSION: &str = "1";

/// Artifact type of a replay report attached to a candidate.
pub use replay::report::REPORT_MEDIA_TYPE as REPLAY_REPORT_MEDIA_TYPE;
/// Artifact type of a counterexample bundle attached to a candidate.
pub const COUNTEREXAMPLE_MEDIA_TYPE: &str = "application/vnd.airlock.counterexample.v1+json";
/// `dev.airlock.kind` of an attached replay report.
pub const KIND_REPLAY_REPORT: &str = "replay-report";
/// `dev.airlock.kind` of an attached counterexample bundle.
pub const KIND_COUNTEREXAMPLE: &str = "counterexample";

/// The description of a gate code.
pub fn description(code: &str) -> Option<&'static str> {
    code.parse::<Code>().ok().map(Code::description)
}

/// What the gates need besides the candidate.
#[derive(Clone, Debug)]
pub struct Inputs {
    /// The held-out corpus directory.
    pub corpus: PathBuf,
    /// The counterexample corpus directory.
    pub counterexamples: PathBuf,
    /// A baseline module to compare against (`--baseline`).
    pub baseline: Option<PathBuf>,
    /// The property-test seed (`--seed`); `None`: the policy's default.
    pub seed: Option<u64>,
    /// Also write shrunk property failures here as bundle files (`--save-counterexamples`).
    pub save_counterexamples: Option<PathBuf>,
}

/// The candidate under test.
#[derive(Debug)]
pub struct Candidate<'a> {
    /// The module bytes.
    pub module: &'a [u8],
    /// The skill name.
    pub skill_name: &'a str,
    /// The receipt subject (skill id and module digest).
    pub subject: ReceiptSubject,
    /// Who submits.
    pub actor: &'a str,
}

/// The receipts of every post-intake gate as `not_measured` with `reason` (intake rejected).
pub fn not_run(subject: &ReceiptSubject, actor: &str, reason: &str) -> Vec<Receipt> {
    GATES
        .iter()
        .map(|name| {
            let mut g = GateRun::start(name, GATES_VERSION);
            g.finding(GateFinding::not_measured(Code::NotRun.code(), reason));
            g.finish(subject, actor)
        })
        .collect()
}

/// A gate that could not run: one `not_measured` finding with `code` and `reason`.
pub(crate) fn unmeasured(mut g: GateRun, c: &Candidate<'_>, code: Code, reason: &str) -> Receipt {
    g.finding(GateFinding::not_measured(code.code(), reason));
    g.finish(&c.subject, c.actor)
}

/// Records `facts` (a gate's struct of [`promotion::facts`]) as the receipt's facts, one fact
/// per field the struct writes.
pub(crate) fn record_facts(g: &mut GateRun, facts: &impl serde::Serialize) {
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(facts) {
        for (k, v) in m {
            g.fact(&k, v);
        }
    }
}

/// Adds the fields of `facts` (a part of a gate's struct of [`promotion::facts`], such as
/// [`promotion::facts::WallTime`]) to a finished receipt's facts.
pub(crate) fn add_facts(r: &mut Receipt, facts: &impl serde::Serialize) {
    if let (Some(to), Ok(serde_json::Value::Object(m))) =
        (r.facts.as_object_mut(), serde_json::to_value(facts))
    {
        to.extend(m);
    }
}

impl Candidate<'_> {
    /// The module digest: the subject's, or that of the module's bytes.
    pub fn subject_digest(&self) -> Digest {
        self.subject
            .digest
            .unwrap_or_else(|| Digest::of(self.module))
    }
}

/// Where gate artifacts go: blobs attached to the candidate manifest in the store.
#[derive(Debug)]
pub struct Sink<'a> {
    store: &'a promotion::Store,
    manifest: Digest,
}

/// An artifact stored by a [`Sink`].
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Stored {
    /// `sha256:` of the blob (the artifact's layer).
    pub digest: Digest,
    /// `sha256:` of the artifact manifest listed in `index.json`.
    pub manifest: Digest,
}

impl<'a> Sink<'a> {
    /// Artifacts of the candidate manifest `manifest` in `store`.
    pub fn new(store: &'a promotion::Store, manifest: Digest) -> Self {
        Sink { store, manifest }
    }

    fn put(&self, kind: &str, media_type: &str, bytes: &[u8]) -> Result<Stored, String> {
        let manifest = self
            .store
            .attach(&self.manifest, kind, media_type, bytes)
            .map_err(|e| e.to_string())?;
        Ok(Stored {
            digest: Digest::of(bytes),
            manifest,
        })
    }

    /// Stores a replay report (canonical JSON).
    pub fn report(&self, report: &replay::Report) -> Result<Stored, String> {
        let bytes = promotion::store::canonical_json(report).map_err(|e| e.to_string())?;
        self.put(KIND_REPLAY_REPORT, REPLAY_REPORT_MEDIA_TYPE, &bytes)
    }

    /// Stores a counterexample bundle (the bytes of its bundle file).
    pub fn bundle(&self, bytes: &[u8]) -> Result<Stored, String> {
        self.put(KIND_COUNTEREXAMPLE, COUNTEREXAMPLE_MEDIA_TYPE, bytes)
    }
}
