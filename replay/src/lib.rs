//! Held-out episodes replayed event by event through the runner and the broker.
//!
//! A corpus directory holds episodes (`airlock.episode/v1`) and counterexample bundles
//! (`airlock.counterexample/v1`). [`Corpus::load`] lints every file (errors name the file and
//! the field) and builds each checkpoint's request from the events known at its time only.
//! [`replay`] runs every checkpoint twice through a [`Planner`] then a [`Checker`], judges it
//! against its expectations and totals the results on fixed denominators; shard reports
//! [`merge`] into the totals of one run. Nothing here sends a robot command.
//!
//! ```
//! use replay::{Shard, episode::Verdict};
//!
//! let s = Shard::parse("1/2").unwrap();
//! assert_eq!((s.k, s.n), (1, 2));
//! assert!(Shard::parse("3/2").is_none());
//! assert_eq!(Verdict::NotMeasured.as_str(), "not_measured");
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

pub mod corpus;
pub mod counterexample;
pub mod engine;
pub mod episode;
pub mod junit;
pub mod live;
pub mod planner_id;
mod prepared;
pub mod progress;
pub mod recovery;
pub mod report;
pub mod request;
mod result;
pub mod shadow;
mod transition;

pub use corpus::{Corpus, CorpusError, LintError, Shard, Unit};
pub use counterexample::Bundle;
pub use engine::{
    Check, Checker, Finding, Invocation, Options, Planner, Progress, ReplayError, Silent, replay,
    replay_with_baseline,
};
pub use episode::{Checkpoint, Episode, Event, Expectation, Verdict};
pub use live::{BrokerChecker, WasmPlanner};
pub use planner_id::PlannerId;
pub use report::{MergeError, Report, merge};
pub use request::build_request;
