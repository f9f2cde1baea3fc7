//! The cell's policies: skill registry, cell limits, sandbox limits and authority table.
//!
//! Policies are TOML files in one directory (`policies/` in the repository, embedded in the
//! binary as the default). They are read first and validated second: a file is deserialized
//! into a raw form that keeps source spans, then [`Policies::from_sources`] checks every value
//! and refuses an invalid policy naming the file, the line and the field.
//!
//! ```
//! let p = policy::Policies::builtin().unwrap();
//! assert!(p.registry.skill("insert_part", "2.3.1").is_some());
//! assert!(p.cell.limits.force_n > 0.0);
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

mod authority;
mod cell;
pub mod digest;
mod envelope;
mod error;
mod policies;
mod promotion;
mod recovery;
mod registry;
mod runner;
pub mod skill_id;
mod toml_util;
mod vocabulary;

pub use authority::{Actor, Authority, Reviewer, public_key_hex};
pub use cell::{
    BindingLimits, Cell, ContactLimits, Obstacle, OrientationLimits, PlanLimits, Workspace,
};
pub use digest::{Digest, DigestError};
pub use envelope::{Envelope, EnvelopeViolation, OUTSIDE_ENVELOPE, RequestShape};
pub use error::PolicyError;
pub use policies::{FILES, Policies};
pub use promotion::{ComparisonTolerances, PromotionPolicy, PropertyPolicy, ResourcePolicy};
pub use recovery::{
    BrokerOutcome, CallsClass, Condition, DeriveRule, EventSource, EventSpec, FamilySpec, Guard,
    REQUIRED_NO_RETRY, RecoveryPolicy, StateSpec, TransitionSpec, safety_kind_name,
};
pub use registry::{ArgType, ArgumentSpec, Registry, SideEffect, SkillSpec};
pub use runner::{Imports, RunLimits, RunnerPolicy};
pub use skill_id::{SkillId, SkillIdError, SkillIdProblem, VersionError};
pub use vocabulary::{
    Binding, BrokerCheck, Evidence, GoalRole, GoalSpec, PreconditionDef, Recovery, ResultClause,
    SceneFact, Since,
};
