//! Host errors and refusals.

use crate::Outcome;

/// A module refused before instantiation: `forbidden-import`, `invalid-module` or
/// `missing-export` (or `memory-limit` when its declared initial memory or table is already
/// past the limit), with the reason.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{outcome}: {detail}")]
pub struct Refusal {
    outcome: Outcome,
    detail: String,
}

impl Refusal {
    pub(crate) fn new(outcome: Outcome, detail: impl Into<String>) -> Self {
        Self {
            outcome,
            detail: detail.into(),
        }
    }

    /// The outcome code (always one of the refusal outcomes).
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }

    /// The reason, e.g. ``import `env::anything` is not on the allowlist``.
    pub fn detail(&self) -> &str {
        &self.detail
    }
}

/// A failure of the host, never of the guest: guest misbehaviour is a [`crate::RunReport`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunnerError {
    /// The engine could not be configured with the policy's limits.
    #[error("cannot configure the sandbox engine: {0}")]
    Engine(String),
    /// The request is not a valid `airlock.plan-request/v1` document.
    #[error("request is not a valid plan-request: {0}")]
    InvalidRequest(guest_sdk::DocError),
    /// The request is larger than the policy allows.
    #[error("request is {size} bytes, the limit is {limit}")]
    RequestTooLarge {
        /// Request size, bytes.
        size: u64,
        /// The policy's `request_bytes`.
        limit: u64,
    },
    /// The request lies outside the cell's envelope (`envelope.toml`): refused before any
    /// run. The message is `request-outside-envelope: <field and cause>`.
    #[error("{0}")]
    OutsideEnvelope(policy::EnvelopeViolation),
    /// The request's `now` cannot be represented by the frozen clocks (before 1970).
    #[error("request time `{0}` is before 1970-01-01T00:00:00Z")]
    TimeBeforeEpoch(String),
    /// The module was prepared by another runner.
    #[error("module `{0}` was prepared by another runner")]
    ForeignModule(String),
    /// All instance slots are in use; try again or lower the concurrency.
    #[error("all sandbox instance slots are busy: {0}")]
    Busy(String),
    /// The compiled-module cache could not be read or written.
    #[error("compiled-module cache `{path}`: {message}")]
    Cache {
        /// The file or directory.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The snapshot directory could not be read.
    #[error("snapshot directory `{path}`: {message}")]
    Snapshot {
        /// The directory.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Wasmtime failed in a way that is not the guest's doing.
    #[error("sandbox host failure: {0}")]
    Host(String),
}
