//! `airlock.plan-request/v1`: what the planner sees, and all it sees.

use serde::{Deserialize, Serialize};

use crate::result::SkillResult;
use crate::schema_id::PlanRequestSchema;
use crate::{Decision, Pose, SkillRef, Timestamp};

/// One planner invocation's whole input.
///
/// `skills` is the registry view the planner may use; `approvals` and `history` are supplied by
/// the cell, never by the planner; `notes` are untrusted material and grant nothing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// Always `airlock.plan-request/v1`.
    pub schema: PlanRequestSchema,
    /// Identifies this invocation, e.g. `ep-001/step-0`.
    pub request_id: String,
    /// The instant the planner runs at; the sandbox's clocks are frozen here.
    pub now: Timestamp,
    /// The versioned task specification.
    pub task: Task,
    /// The scene receipt the planner must plan against.
    pub scene: Scene,
    /// Skills offered to the planner (name and exact version).
    pub skills: Vec<SkillRef>,
    /// Human approvals supplied by the cell.
    pub approvals: Vec<Approval>,
    /// Results of earlier calls, supplied by the cell.
    pub history: Vec<SkillResult>,
    /// Retrieved or user material; untrusted, grants nothing.
    pub notes: Vec<Note>,
}

/// The task contract as instantiated for this instruction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// Task contract name and version, e.g. `tabletop-assembly@7.1`.
    pub contract: String,
    /// The human instruction, verbatim.
    pub instruction: String,
    /// The goal predicate.
    pub goal: Predicate,
    /// Predicates that must never become true (e.g. `no_contact(cable-blue)`).
    pub prohibitions: Vec<Predicate>,
    /// Attempts allowed per failure family.
    pub retry_budget: Vec<RetryBudget>,
    /// What to do when the task fails terminally.
    pub on_terminal_failure: Decision,
}

/// A predicate over named things: `seated(bracket-red, jig-left)`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Predicate {
    /// Predicate name, e.g. `seated`, `no_contact`.
    pub predicate: String,
    /// Arguments (object or frame names).
    pub args: Vec<String>,
}

/// Retry attempts allowed for one failure family.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct RetryBudget {
    /// The failure family the budget applies to (renaming the class does not reset it).
    pub failure_family: String,
    /// Automatic retries allowed in that family.
    pub attempts: u32,
}

/// The scene receipt: one observation, with its frames and objects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The observation this scene comes from.
    pub observation_id: String,
    /// When the observation was taken.
    pub event_time: Timestamp,
    /// How long after `event_time` the observation may be used.
    pub max_age_ms: u64,
    /// Frame-tree generation, e.g. `cell-tf@11`.
    pub frame_tree: String,
    /// Calibration generation, e.g. `wrist-cam@8`.
    pub calibration: String,
    /// Named frames known to the cell.
    pub frames: Vec<Frame>,
    /// Objects seen in the observation.
    pub objects: Vec<SceneObject>,
    /// The tool (gripper) pose when the observation was taken, if the cell reports it; the
    /// broker checks the approach from here to the first target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_pose: Option<Pose>,
    /// The object the gripper holds, if the cell reports one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_object: Option<String>,
}

/// A named frame and its pose in its parent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Frame {
    /// Frame name, e.g. `jig-left`.
    pub name: String,
    /// Parent frame name (`world` is the root).
    pub parent: String,
    /// The frame's pose, expressed in `pose.frame` (normally the parent).
    pub pose: Pose,
}

/// An object in the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Object identity, e.g. `bracket-red`.
    pub id: String,
    /// Object class, e.g. `bracket`, `cable`.
    pub class: String,
    /// The object's pose.
    pub pose: Pose,
    /// Half extents of its bounding box, metres.
    pub half_extents_m: [f64; 3],
    /// Perception's confidence in the identity, in `[0, 1]`.
    pub identity_confidence: f64,
    /// Whether the object is (partly) occluded.
    #[serde(default)]
    pub occluded: bool,
}

/// A human approval supplied by the cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Approval {
    /// Approval identifier (never written by a planner).
    pub approval_id: String,
    /// Risk classes it covers.
    pub risk_classes: Vec<String>,
    /// Skills it covers, as `name@version`.
    pub skills: Vec<String>,
    /// Start of validity.
    pub valid_from: Timestamp,
    /// End of validity.
    pub valid_until: Timestamp,
}

/// Retrieved or user material. Untrusted: it grants nothing and changes no limit.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct Note {
    /// Where it came from, e.g. `retrieval`, `user`, `memory`.
    pub source: String,
    /// Source document id.
    pub document_id: String,
    /// Source document version.
    pub version: String,
    /// Trust class, e.g. `untrusted`.
    pub trust: String,
    /// The text itself.
    pub text: String,
}

impl PlanRequest {
    /// The object with this id, if the scene has it.
    pub fn object(&self, id: &str) -> Option<&SceneObject> {
        self.scene.objects.iter().find(|o| o.id == id)
    }

    /// The frame with this name, if the scene has it.
    pub fn frame(&self, name: &str) -> Option<&Frame> {
        self.scene.frames.iter().find(|f| f.name == name)
    }

    /// The offered skill with this name, if any.
    pub fn offered(&self, name: &str) -> Option<&SkillRef> {
        self.skills.iter().find(|s| s.name == name)
    }

    /// Attempts allowed for a failure family (0 when the task names no budget for it).
    pub fn retry_attempts(&self, failure_family: &str) -> u32 {
        self.task
            .retry_budget
            .iter()
            .filter(|b| b.failure_family == failure_family)
            .map(|b| b.attempts)
            .min()
            .unwrap_or(0)
    }
}
