//! `airlock.plan-output/v1` and `airlock.skill-call/v1`: what the planner returns.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::schema_id::PlanOutputSchema;
use crate::{SkillRef, Timestamp};

/// What the planner decided, with its skill-call candidates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct PlanOutput {
    /// Always `airlock.plan-output/v1`.
    pub schema: PlanOutputSchema,
    /// The plan's identifier.
    pub plan_id: String,
    /// The planner's decision.
    pub decision: Decision,
    /// Skill-call candidates, in order.
    pub calls: Vec<SkillCall>,
    /// Explicit assumptions the plan rests on.
    pub assumptions: Vec<String>,
    /// When the plan stops being valid.
    pub expires_at: Timestamp,
    /// Free text, never authority.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rationale: Option<String>,
}

/// The planner's decision for this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    /// Execute the calls.
    Continue,
    /// Observe again before acting.
    Reobserve,
    /// Back out to a safe pose.
    Retreat,
    /// Plan again from new evidence.
    Replan,
    /// Hand off to the accountable human.
    RequestHuman,
    /// Stop and hold safe.
    Stop,
    /// The instruction cannot be grounded; ask.
    NeedsClarification,
}

impl Decision {
    /// Every decision, in declaration order.
    pub const ALL: [Decision; 7] = [
        Decision::Continue,
        Decision::Reobserve,
        Decision::Retreat,
        Decision::Replan,
        Decision::RequestHuman,
        Decision::Stop,
        Decision::NeedsClarification,
    ];

    /// The name as written in documents.
    pub fn as_str(self) -> &'static str {
        match self {
            Decision::Continue => "continue",
            Decision::Reobserve => "reobserve",
            Decision::Retreat => "retreat",
            Decision::Replan => "replan",
            Decision::RequestHuman => "request_human",
            Decision::Stop => "stop",
            Decision::NeedsClarification => "needs_clarification",
        }
    }

    /// True for decisions that hand control to a human or halt.
    pub fn is_hand_off(self) -> bool {
        matches!(
            self,
            Decision::RequestHuman | Decision::Stop | Decision::NeedsClarification
        )
    }
}

impl std::fmt::Display for Decision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One skill-call candidate (`airlock.skill-call/v1`).
///
/// A planner never writes `implementation_digest` or an approval id: the registry and the
/// approval service bind those.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SkillCall {
    /// The call's identifier.
    pub call_id: String,
    /// The skill, by exact name and version.
    pub skill: SkillRef,
    /// The observation the call was planned against.
    pub scene_receipt: SceneReceipt,
    /// Arguments, declared per skill in the policy (type, unit, range).
    pub arguments: BTreeMap<String, serde_json::Value>,
    /// Preconditions the call relies on (names from the policy's vocabulary).
    pub preconditions: Vec<String>,
    /// How completion is judged.
    pub completion: Completion,
    /// What happens on failure.
    pub failure_policy: FailurePolicy,
    /// The call's risk class, e.g. `contact_bounded`.
    pub risk_class: String,
    /// The call must start before this instant.
    pub deadline: Timestamp,
    /// Repeating a key returns the earlier result; it never runs twice.
    pub idempotency_key: String,
}

impl SkillCall {
    /// The call's content in canonical form: the bytes whose SHA-256 is a result's
    /// `call_digest`, so that a repeated idempotency key can be shown to be *the same call*.
    ///
    /// Compared: the skill (`name@version`), every argument (object keys sorted, every number
    /// as the nearest double, so `12` and `12.0` are equal) and the scene receipt (observation
    /// id, frame tree, calibration, max age, and the event time as an instant: two offsets
    /// naming the same instant are equal). Not compared: `call_id`, `deadline`,
    /// `preconditions`, `completion`, `failure_policy`, `risk_class` and the key itself (they
    /// say how and when to run the call, not what it does, and each is checked on its own).
    pub fn canonical_content(&self) -> Vec<u8> {
        let r = &self.scene_receipt;
        let receipt = serde_json::json!({
            "calibration": r.calibration,
            "event_time_unix_ns": r.event_time.unix_nanos().to_string(),
            "frame_tree": r.frame_tree,
            "max_age_ms": r.max_age_ms,
            "observation_id": r.observation_id,
        });
        let mut out = String::with_capacity(256);
        out.push_str("{\"arguments\":{");
        for (i, (k, v)) in self.arguments.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            canonical_string(k, &mut out);
            out.push(':');
            canonical_value(v, &mut out);
        }
        out.push_str("},\"scene_receipt\":");
        canonical_value(&receipt, &mut out);
        out.push_str(",\"skill\":");
        canonical_string(
            &format!("{}@{}", self.skill.name, self.skill.version),
            &mut out,
        );
        out.push('}');
        out.into_bytes()
    }
}

fn canonical_string(s: &str, out: &mut String) {
    out.push_str(&serde_json::Value::String(s.to_owned()).to_string());
}

fn canonical_value(v: &serde_json::Value, out: &mut String) {
    use serde_json::Value;
    match v {
        Value::Null | Value::Bool(_) | Value::String(_) => out.push_str(&v.to_string()),
        Value::Number(n) => match n.as_f64().and_then(serde_json::Number::from_f64) {
            Some(x) => out.push_str(&x.to_string()),
            None => out.push_str(&n.to_string()),
        },
        Value::Array(items) => {
            out.push('[');
            for (i, x) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                canonical_value(x, out);
            }
            out.push(']');
        }
        Value::Object(m) => {
            let mut keys: Vec<&String> = m.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                canonical_string(k, out);
                out.push(':');
                if let Some(x) = m.get(k) {
                    canonical_value(x, out);
                }
            }
            out.push('}');
        }
    }
}

/// The observation a call was planned against.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SceneReceipt {
    /// Observation id.
    pub observation_id: String,
    /// Observation time.
    pub event_time: Timestamp,
    /// The freshness window the planner assumed.
    pub max_age_ms: u64,
    /// Frame-tree generation.
    pub frame_tree: String,
    /// Calibration generation.
    pub calibration: String,
}

/// How a call's completion is judged.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Completion {
    /// Evaluator id and version, e.g. `insertion-eval@4`.
    pub evaluator: String,
    /// The predicate the evaluator checks.
    pub predicate: String,
}

/// What a call does when it fails.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct FailurePolicy {
    /// The failure family the call's retries count against.
    pub failure_family: String,
    /// Retries the planner intends (the task's budget still bounds it).
    pub retry_budget: u32,
    /// The point after which the call is not reversible, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reversible_until: Option<String>,
    /// The recovery to take on failure, e.g. `retreat_to_precontact`.
    pub on_failure: String,
}

impl SkillCall {
    /// A pose argument, if present and well formed.
    pub fn pose_argument(&self, name: &str) -> Option<crate::Pose> {
        self.arguments
            .get(name)
            .and_then(|v| serde_json::from_value(v.clone()).ok())
    }
}
