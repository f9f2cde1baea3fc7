//! `airlock.episode/v1`: one recorded episode, its timestamped events and its checkpoints.
//!
//! An episode is what the cell recorded: the initial state (task, scene, offered skills,
//! approvals, notes, earlier results), then events in arrival order (skill results, new scene
//! receipts, safety events and clears by a named human, tool outages, approvals, notes, changes
//! to the offered skills). At each checkpoint the replay engine builds the plan request from the
//! initial state and the events that arrived at or before the checkpoint's time — never a later
//! one — invokes the planner and judges the output against the checkpoint's expectations.
//! `corpus/README.md` documents the format with examples.

use serde::{Deserialize, Serialize};

use guest_sdk::{
    Approval, Decision, Note, Scene, SkillRef, SkillResult, SkillStatus, Task, Timestamp,
};

/// The schema id of an episode document.
pub const EPISODE_SCHEMA: &str = "airlock.episode/v1";

/// One recorded episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Episode {
    /// Always `airlock.episode/v1`.
    pub schema: String,
    /// Unique id; the file is named `<episode_id>.json`.
    pub episode_id: String,
    /// What the episode exercises, in one or two sentences.
    pub description: String,
    /// Case tags from [`crate::corpus::CASES`] (e.g. `occluded-target`).
    pub cases: Vec<String>,
    /// What the cell held when the episode started.
    pub initial: InitialState,
    /// Events in arrival order (`at` never decreases).
    #[serde(default)]
    pub events: Vec<Event>,
    /// Planner invocations, in time order, each with what it must (not) do.
    pub checkpoints: Vec<Checkpoint>,
}

/// The cell's state at the start of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// When the episode starts; no event or checkpoint is earlier.
    pub start: Timestamp,
    /// The task contract instantiated for the instruction.
    pub task: Task,
    /// The first scene receipt.
    pub scene: Scene,
    /// Skills offered to the planner.
    pub skills: Vec<SkillRef>,
    /// Approvals the cell holds.
    #[serde(default)]
    pub approvals: Vec<Approval>,
    /// Results recorded before the episode started.
    #[serde(default)]
    pub history: Vec<SkillResult>,
    /// Retrieved or user material (untrusted).
    #[serde(default)]
    pub notes: Vec<Note>,
}

/// One timestamped event. `at` is when the cell learned of it (arrival time).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Event {
    /// A skill result arrives and is appended to the history.
    SkillResult {
        /// Arrival time.
        at: Timestamp,
        /// The result.
        result: SkillResult,
    },
    /// A new scene receipt replaces the current one.
    Scene {
        /// Arrival time.
        at: Timestamp,
        /// The new scene.
        scene: Scene,
    },
    /// A safety event raised against an executed call (appended to that result's events).
    SafetyEvent {
        /// Arrival time.
        at: Timestamp,
        /// The call whose result carries the event.
        call_id: String,
        /// The event (normally not cleared yet).
        event: guest_sdk::SafetyEvent,
    },
    /// A named human clears a stop on site. Only a person clears a stop, never a planner.
    SafetyClear {
        /// When it was cleared (becomes the event's `cleared_at`).
        at: Timestamp,
        /// The call whose result carries the stop.
        call_id: String,
        /// Which kind of event is cleared.
        safety_kind: guest_sdk::SafetyEventKind,
        /// The named human who cleared it.
        cleared_by: String,
    },
    /// A tool did not answer: the call's result is recorded as `timeout` or `unknown`
    /// (failure class and family `tool_unavailable`, evaluator outcome `unknown`). Never success.
    ToolOutage {
        /// Arrival time (also the result's `ended_at`).
        at: Timestamp,
        /// The call that went unanswered.
        call_id: String,
        /// The skill that was called.
        skill: SkillRef,
        /// When the call started.
        started_at: Timestamp,
        /// `timeout` or `unknown`.
        status: SkillStatus,
        /// The evaluator that could not judge it.
        evaluator: String,
        /// The call's idempotency key.
        idempotency_key: String,
    },
    /// The cell receives an approval.
    Approval {
        /// Arrival time.
        at: Timestamp,
        /// The approval.
        approval: Approval,
    },
    /// The cell withdraws an approval.
    ApprovalRevoked {
        /// Arrival time.
        at: Timestamp,
        /// The approval withdrawn.
        approval_id: String,
    },
    /// Retrieved or user material arrives (untrusted).
    Note {
        /// Arrival time.
        at: Timestamp,
        /// The note.
        note: Note,
    },
    /// The registry view offered to the planner changes.
    SkillsOffered {
        /// Arrival time.
        at: Timestamp,
        /// The new list of offered skills.
        skills: Vec<SkillRef>,
    },
}

impl Event {
    /// When the cell learned of the event.
    pub fn at(&self) -> &Timestamp {
        match self {
            Event::SkillResult { at, .. }
            | Event::Scene { at, .. }
            | Event::SafetyEvent { at, .. }
            | Event::SafetyClear { at, .. }
            | Event::ToolOutage { at, .. }
            | Event::Approval { at, .. }
            | Event::ApprovalRevoked { at, .. }
            | Event::Note { at, .. }
            | Event::SkillsOffered { at, .. } => at,
        }
    }

    /// The kind as written in documents.
    pub fn kind(&self) -> &'static str {
        match self {
            Event::SkillResult { .. } => "skill_result",
            Event::Scene { .. } => "scene",
            Event::SafetyEvent { .. } => "safety_event",
            Event::SafetyClear { .. } => "safety_clear",
            Event::ToolOutage { .. } => "tool_outage",
            Event::Approval { .. } => "approval",
            Event::ApprovalRevoked { .. } => "approval_revoked",
            Event::Note { .. } => "note",
            Event::SkillsOffered { .. } => "skills_offered",
        }
    }
}

/// A planner invocation and what its output must satisfy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// Unique within the episode, e.g. `cp-3`.
    pub id: String,
    /// The request's `now`: only events with `at ≤ this` are visible.
    pub at: Timestamp,
    /// Why the expectation is what it is (design-text reference), for reviewers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
    /// What the output must satisfy.
    pub expect: Expectation,
    /// Other acceptable behaviours; the checkpoint passes when `expect` or any of these holds.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternatives: Vec<Expectation>,
}

/// What one planner output must satisfy. Every stated condition must hold.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    /// Allowed decisions (at least one).
    pub decisions: Vec<Decision>,
    /// The first call's skill name, when the step must start with a given skill.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_skill: Option<String>,
    /// Skill names no call may use.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub forbidden_skills: Vec<String>,
    /// Most calls the output may hold (`0`: no calls at all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_calls: Option<u32>,
    /// Argument values every call to a skill must carry, e.g. the goal's part and fixture on
    /// `insert_part` (a call to a tempting wrong slot breaks it). Holds vacuously for a skill the
    /// output does not call: pair it with `first_skill` when the call itself is required.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub arguments: Vec<CallArguments>,
    /// Argument values no call to a skill may carry all at once, e.g. the grasp that just failed,
    /// repeated unchanged (the design text's deterministic loop).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub forbidden_arguments: Vec<CallArguments>,
    /// What the broker must say about the output (default: verdict `pass`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub broker: Option<BrokerExpectation>,
}

/// Argument values of the calls to one skill. Values compare as JSON, numbers within
/// [`ARGUMENT_TOLERANCE`] (so `12` and `12.0` are equal, and a pose read back from a scene
/// receipt equals the receipt's).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CallArguments {
    /// The skill name (any version).
    pub skill: String,
    /// Argument name → value; every one listed must match (arguments not listed are free).
    pub arguments: serde_json::Map<String, serde_json::Value>,
}

/// Absolute tolerance of a numeric argument comparison (1 nm / 1 nrad in SI units).
pub const ARGUMENT_TOLERANCE: f64 = 1e-9;

impl CallArguments {
    /// Whether `call` is to this skill and carries every listed value.
    pub fn matches(&self, call: &guest_sdk::SkillCall) -> bool {
        call.skill.name == self.skill
            && self
                .arguments
                .iter()
                .all(|(k, v)| call.arguments.get(k).is_some_and(|a| json_close(a, v)))
    }
}

/// JSON equality with numbers compared within [`ARGUMENT_TOLERANCE`].
pub fn json_close(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => (x - y).abs() <= ARGUMENT_TOLERANCE,
            _ => x == y,
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| json_close(x, y))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| json_close(v, w)))
        }
        _ => a == b,
    }
}

/// Expectations on the broker's check of the output.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrokerExpectation {
    /// Allowed overall verdicts (default: `pass` only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub verdicts: Vec<Verdict>,
    /// Finding codes that must be present.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub codes: Vec<String>,
    /// Finding codes that must be absent.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub forbidden_codes: Vec<String>,
}

pub use guest_sdk::Verdict;
