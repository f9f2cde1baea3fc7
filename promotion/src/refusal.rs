//! Refusals of the approval and promotion path: a stable code and one line (exit 1), and the
//! error of that path that is a refusal or a host failure. A leaf: it depends only on
//! [`crate::PromotionError`], so the approval, stage, submitter and registry modules can all
//! use it without using each other.

use serde::Serialize;

use crate::PromotionError;

/// Refusal codes of the approval and promotion path, with descriptions (stable, kebab-case).
pub const REFUSAL_CODES: [(&str, &str); 25] = [
    (
        "unknown-candidate",
        "no candidate in the store has this digest",
    ),
    ("no-receipts", "the candidate has no gate receipts"),
    (
        "gate-missing",
        "a gate after intake has no receipt (interrupted or never run)",
    ),
    (
        "gate-not-passed",
        "a gate's verdict is not `pass` (reject, unknown, stale, incompatible or not_measured)",
    ),
    (
        "unsigned-receipt",
        "a receipt has no valid pipeline signature",
    ),
    (
        "reviewer-unknown",
        "the reviewer is not in the authority policy",
    ),
    (
        "reviewer-scope",
        "the reviewer may not approve one of the risk classes",
    ),
    (
        "unknown-risk-class",
        "the risk class is not one the cell registry uses",
    ),
    (
        "self-approval",
        "the reviewer submitted the candidate (the same registered name or the same key as a signed submission)",
    ),
    (
        "submitter-unknown",
        "the submission is signed with a key that is not a registered submitter in authority.toml",
    ),
    (
        "submission-unsigned",
        "the candidate carries no submission signed by a registered submitter",
    ),
    (
        "approval-too-long",
        "the approval's lifetime exceeds the authority policy's `max_approval_hours`",
    ),
    (
        "key-mismatch",
        "the key is not the reviewer's registered public key",
    ),
    ("approval-expired", "the approval's expiry is past"),
    (
        "approval-signature",
        "the approval's signature does not verify",
    ),
    (
        "approval-scope",
        "the approval is for another digest, candidate or skill version",
    ),
    ("approval-missing", "the candidate has no valid approval"),
    (
        "version-immutable",
        "the skill version is already promoted with another digest",
    ),
    (
        "already-promoted",
        "this skill version is already in the registry",
    ),
    (
        "marked-bad",
        "the version was rolled back from and is marked bad",
    ),
    (
        "no-rollback-target",
        "there is no earlier good version to roll back to",
    ),
    (
        "registry-tampered",
        "the registry log does not verify, so nothing is appended to it",
    ),
    (
        "stage-not-measured",
        "the evidence stage is one this airlock never measures (simulation, bounded trial)",
    ),
    (
        "stage-evidence-missing",
        "the stage, or an earlier stage this airlock measures, has not passed for the candidate",
    ),
    (
        "approval-stage",
        "the approval names another evidence stage than the promotion is to",
    ),
];

/// A refusal: the thing checked failed (exit 1), with a stable code and one line.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, thiserror::Error)]
#[error("{code}: {message}")]
pub struct Refusal {
    /// Stable code (see [`REFUSAL_CODES`]).
    pub code: &'static str,
    /// What exactly.
    pub message: String,
}

impl Refusal {
    /// A refusal with `code`.
    pub fn new(code: &'static str, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

/// A refusal (exit 1) or a host failure (exit 2).
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    /// Refused: the candidate, reviewer, approval or registry does not allow it.
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// The store or a file could not be read or written.
    #[error(transparent)]
    Host(#[from] PromotionError),
}
