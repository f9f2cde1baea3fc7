//! The airlock contract, shared by planner guests and the host.
//!
//! A planner is a pure transform `airlock.plan-request/v1 → airlock.plan-output/v1`. This crate
//! holds the document types (strictly parsed: unknown fields, missing fields, times without an
//! offset, non-finite numbers and wrong schema ids are refused with the JSON path named) and,
//! with the `glue` feature (on by default), the guest side of the ABI.
//!
//! ```
//! use guest_sdk::{from_json_str, PlanRequest, DocErrorKind};
//!
//! let err = from_json_str::<PlanRequest>(r#"{"schema":"airlock.plan-request/v2"}"#).unwrap_err();
//! assert_eq!(err.kind(), DocErrorKind::WrongSchema);
//! assert_eq!(err.path(), "schema");
//! ```
//!
//! A guest crate writes only its planning function (see [`airlock_main!`] and `ABI.md`):
//!
//! ```ignore
//! fn plan(req: &guest_sdk::PlanRequest) -> Result<guest_sdk::PlanOutput, guest_sdk::PlanError> { … }
//! guest_sdk::airlock_main!(plan);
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

pub mod doc;
#[cfg(feature = "glue")]
mod glue;
pub mod output;
pub mod request;
pub mod result;
#[cfg(feature = "schema")]
pub mod schema;
mod schema_id;
pub mod time;
mod verdict;

use serde::{Deserialize, Serialize};

pub use doc::{DocError, DocErrorKind, from_json, from_json_str};
#[cfg(feature = "glue")]
pub use glue::{REQUEST_READ_CAPACITY, read_request, run_planner};
pub use output::{Completion, Decision, FailurePolicy, PlanOutput, SceneReceipt, SkillCall};
pub use request::{
    Approval, Frame, Note, PlanRequest, Predicate, RetryBudget, Scene, SceneObject, Task,
};
pub use result::{EvaluatorVerdict, SafetyEvent, SafetyEventKind, SkillResult, SkillStatus};
pub use schema_id::{PlanOutputSchema, PlanRequestSchema};
pub use time::{Timestamp, TimestampError};
pub use verdict::Verdict;

/// A skill by exact name and version, e.g. `insert_part` / `2.3.1`.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SkillRef {
    /// Skill name.
    pub name: String,
    /// Exact semantic version.
    pub version: String,
}

impl SkillRef {
    /// `name@version`.
    pub fn id(&self) -> String {
        format!("{}@{}", self.name, self.version)
    }
}

/// A 6-DoF pose `[x, y, z, roll, pitch, yaw]` in a named frame.
///
/// `unit` names the units of `value`; the cell speaks `m-rad` (metres, radians, fixed-axis
/// roll-pitch-yaw). Anything else is a unit mismatch for the broker to report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// The frame the values are expressed in.
    pub frame: String,
    /// Units of `value`, e.g. `m-rad`.
    pub unit: String,
    /// `[x, y, z, roll, pitch, yaw]`.
    pub value: [f64; 6],
}

impl Pose {
    /// The only unit the cell speaks: metres and radians.
    pub const UNIT_M_RAD: &'static str = "m-rad";

    /// A pose in metres and radians.
    pub fn m_rad(frame: &str, value: [f64; 6]) -> Self {
        Self {
            frame: frame.to_owned(),
            unit: Self::UNIT_M_RAD.to_owned(),
            value,
        }
    }
}

/// A planner's refusal to plan: reported on stderr with a non-zero exit (`guest-exit`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlanError {
    /// Stable kebab-case code, e.g. `unsupported-task`.
    pub code: String,
    /// One-line cause.
    pub message: String,
}

impl PlanError {
    /// A planner error with a code and a one-line cause.
    pub fn new(code: &str, message: impl Into<String>) -> Self {
        Self {
            code: code.to_owned(),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.code, self.message)
    }
}

impl std::error::Error for PlanError {}
