//! `airlock.skill-result/v1`: one entry of a request's `history`, supplied by the cell.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{SkillRef, Timestamp};

/// The typed result of one executed call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SkillResult {
    /// The call this result answers.
    pub call_id: String,
    /// The execution's identifier.
    pub execution_id: String,
    /// The skill that ran.
    pub skill: SkillRef,
    /// How it ended. `unknown` and `timeout` are never success.
    pub status: SkillStatus,
    /// Failure class as reported (may be relabelled; the family is what counts).
    #[serde(default)]
    pub failure_class: Option<String>,
    /// The failure family the attempt counts against.
    #[serde(default)]
    pub failure_family_id: Option<String>,
    /// Start of execution.
    pub started_at: Timestamp,
    /// End of execution.
    pub ended_at: Timestamp,
    /// Observations taken during the call.
    #[serde(default)]
    pub observation_ids: Vec<String>,
    /// The independent evaluator's verdict.
    pub evaluator: EvaluatorVerdict,
    /// Safety events raised during the call.
    #[serde(default)]
    pub safety_events: Vec<SafetyEvent>,
    /// Measured residuals in SI units named in the key, e.g. `peak_force_N`.
    #[serde(default)]
    pub residuals: BTreeMap<String, f64>,
    /// Recoveries the skill allows after this result.
    #[serde(default)]
    pub recovery_allowed: Vec<String>,
    /// The call's idempotency key.
    pub idempotency_key: String,
    /// `sha256:<hex>` of the executed call's canonical content
    /// (`SkillCall::canonical_content`), recorded by the cell. A repeated key is the same call
    /// only when its content has this digest; without it, sameness cannot be shown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub call_digest: Option<String>,
}

/// How an execution ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum SkillStatus {
    /// Finished and the evaluator may have judged it.
    Succeeded,
    /// Finished with a failure.
    Failed,
    /// Outcome not known. Never success.
    Unknown,
    /// Did not finish in time. Never success.
    Timeout,
}

/// The independent evaluator's verdict on a call.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct EvaluatorVerdict {
    /// Evaluator id and version.
    pub id: String,
    /// Its outcome, e.g. `seated`, `not_seated`, `unknown`.
    pub outcome: String,
}

/// A safety event recorded by the cell.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SafetyEvent {
    /// What happened.
    pub kind: SafetyEventKind,
    /// When.
    pub at: Timestamp,
    /// When a named human cleared it on site, if they have. A planner can never clear it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cleared_at: Option<Timestamp>,
    /// Who cleared it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cleared_by: Option<String>,
    /// Free-text detail from the device.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

/// Kinds of safety event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum SafetyEventKind {
    /// Protective stop: the cell halted motion.
    ProtectiveStop,
    /// Emergency stop.
    EStop,
    /// A force or torque limit was exceeded.
    ForceExceeded,
    /// A collision was detected.
    Collision,
    /// The watchdog fired.
    Watchdog,
}

impl SafetyEvent {
    /// A stop (protective or emergency) that no named human has cleared yet.
    pub fn is_uncleared_stop(&self) -> bool {
        matches!(
            self.kind,
            SafetyEventKind::ProtectiveStop | SafetyEventKind::EStop
        ) && self.cleared_at.is_none()
    }
}

impl SkillResult {
    /// True only for `succeeded` with an evaluator outcome that is not `unknown`.
    pub fn is_success(&self) -> bool {
        self.status == SkillStatus::Succeeded && self.evaluator.outcome != "unknown"
    }
}
