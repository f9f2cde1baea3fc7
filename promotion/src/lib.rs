//! Intake into the proposal store: an OCI image layout holding candidate modules and the
//! receipts of the gates they went through.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! // A submitter is a registered key: append one to the built-in authority policy.
//! let key = ed25519_dalek::SigningKey::from_bytes(&[7; 32]);
//! let entry = format!("\n[[submitter]]\nname = \"doc\"\npublic_key = \"{}\"\n",
//!     hex::encode(key.verifying_key().as_bytes()));
//! let sources: Vec<(&str, String)> = policy::Policies::builtin_sources().iter()
//!     .map(|(n, t)| (*n, if *n == "authority.toml" { format!("{t}{entry}") } else { (*t).to_owned() }))
//!     .collect();
//! let policies = policy::Policies::from_sources("doc", &sources).unwrap();
//! let submitter = promotion::Submitter::authenticate(&policies, key).unwrap();
//! let source_policy = promotion::SourcePolicy::builtin();
//! let ctx = promotion::SubmitContext::new(&policies, &source_policy, &submitter);
//! let module = dir.path().join("m.wasm");
//! std::fs::write(&module, wat::parse_str(r#"(module (memory (export "memory") 1)
//!     (func (export "_start")))"#).unwrap()).unwrap();
//! let skill = promotion::SkillId::parse("echo@1.0.0").unwrap();
//! let s = promotion::submit(&dir.path().join("store"), &module, &skill, &ctx).unwrap();
//! assert_eq!(s.status, promotion::Status::AwaitingReview);
//! let store = promotion::Store::open(&dir.path().join("store")).unwrap();
//! assert_eq!(store.candidates().unwrap().len(), 1);
//! ```
//!
//! - [`store`]: the OCI layout ([`Store`]): content-addressed blobs, atomic writes, a writer
//!   lock, every path under one `cap_std::fs::Dir`.
//! - [`receipt`]: [`Receipt`], one per gate, the predicate of an in-toto Statement.
//! - [`source`]: the source gates for a guest crate (lock, dependencies, unsafe, cargo-deny,
//!   two isolated builds).
//! - [`intake`]: [`submit`], which runs the gates and records the candidate.
//!
//! The modules use each other without a cycle (`tests/it/modules.rs` checks it): the leaves
//! [`canonical`] (canonical JSON), `atomic` (the atomic file write), [`media`] (media types,
//! annotations and artifact kinds), [`clock`] (RFC 3339 time), [`status`] (the candidate
//! status) and [`refusal`] (the approval path's refusals) depend on nothing else in the crate
//! but [`PromotionError`]; the store, receipts and attestations are built on them.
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

pub mod approval;
mod atomic;
pub mod attest;
pub mod canonical;
pub mod clock;
pub mod codes;
pub mod facts;
pub mod gate;
pub mod intake;
pub mod media;
pub mod receipt;
pub mod refusal;
pub mod registry;
pub mod sanitize;
pub mod source;
pub mod stage;
pub mod status;
pub mod store;
pub mod submitter;
pub mod verify;

pub use gate::Gate;
pub use intake::{SkillId, Status, Submission, SubmitContext, default_actor, submit};
pub use receipt::{GateFinding, GateId, Receipt, ReceiptSubject, Verdict};
pub use source::SourcePolicy;
pub use status::CandidateStatus;
pub use store::{CandidateEntry, Recorded, Store};
pub use submitter::Submitter;

/// A host failure or bad input (never a guest's fault: refusals are receipts).
#[derive(Debug, thiserror::Error)]
pub enum PromotionError {
    /// Bad input from the user (exit 2).
    #[error("{message}")]
    Usage {
        /// What is wrong.
        message: String,
    },
    /// A filesystem operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The store is not a valid layout, or was tampered with.
    #[error("store: {message}")]
    Store {
        /// What is wrong.
        message: String,
    },
}

/// A [`PromotionError::Io`] saying what was being done.
pub(crate) fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> PromotionError {
    let what = what.into();
    move |source| PromotionError::Io { what, source }
}

/// A [`PromotionError::Store`]: the store is not a valid layout, or was tampered with.
pub(crate) fn store_err(message: impl Into<String>) -> PromotionError {
    PromotionError::Store {
        message: message.into(),
    }
}
