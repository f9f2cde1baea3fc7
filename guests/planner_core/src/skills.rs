//! The registry's skills as the planners know them (mirrors `policies/registry.toml`).
//!
//! A planner cannot read the policy; these are the facts it was written against. A test in
//! `guests/testkit` checks the table against the real registry so a drift shows up.

/// `reobserve@1.2.0` (pure read).
pub const REOBSERVE: &str = "reobserve";
/// `localize@1.0.0` (pure read).
pub const LOCALIZE: &str = "localize";
/// `grasp_part@3.0.1` (physical, reversible).
pub const GRASP: &str = "grasp_part";
/// `transport@2.0.0` (physical, reversible).
pub const TRANSPORT: &str = "transport";
/// `move_precontact@1.1.0` (physical, reversible).
pub const PRECONTACT: &str = "move_precontact";
/// `insert_part@2.3.1` (physical, irreversible, contact-bounded, needs approval).
pub const INSERT: &str = "insert_part";
/// `realign@1.0.0` (physical, reversible).
pub const REALIGN: &str = "realign";
/// `retreat_to_precontact@1.0.0` (physical, reversible).
pub const RETREAT: &str = "retreat_to_precontact";
/// `evaluate_insertion@4.0.0` (pure read).
pub const EVALUATE: &str = "evaluate_insertion";

/// The walkthrough's main sequence (design text §6).
pub const STAGES: [&str; 6] = [LOCALIZE, GRASP, TRANSPORT, PRECONTACT, INSERT, EVALUATE];

/// The failure family an `insert_part` misalignment counts against.
pub const RECOVERABLE_ALIGNMENT: &str = "recoverable_alignment";

/// Failure classes/families that never get an automatic retry (decisions.md rule 2).
pub const NO_RETRY: [&str; 4] = [
    "force_exceeded",
    "identity_conflict",
    "calibration_incompatible",
    "protective_stop",
];

/// What a planner knows about one skill.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SkillMeta {
    /// Skill name.
    pub name: &'static str,
    /// Registry preconditions, in registry order.
    pub preconditions: &'static [&'static str],
    /// Registry risk class.
    pub risk_class: &'static str,
    /// Pure read (no physical side effect).
    pub pure_read: bool,
    /// Evaluator the planner names in `completion`.
    pub evaluator: &'static str,
    /// Completion predicate.
    pub completion: &'static str,
    /// The failure family a failure of this call counts against.
    pub failure_family: &'static str,
    /// The point after which the call is not reversible, if any.
    pub reversible_until: Option<&'static str>,
    /// The recovery the planner names in `failure_policy.on_failure`.
    pub on_failure: &'static str,
}

const fn motion(name: &'static str, pre: &'static [&'static str], done: &'static str) -> SkillMeta {
    SkillMeta {
        name,
        preconditions: pre,
        risk_class: "free_motion",
        pure_read: false,
        evaluator: "motion-eval@1",
        completion: done,
        failure_family: "motion_failure",
        reversible_until: None,
        on_failure: "request_human",
    }
}

const fn read(
    name: &'static str,
    pre: &'static [&'static str],
    eval: &'static str,
    done: &'static str,
) -> SkillMeta {
    SkillMeta {
        name,
        preconditions: pre,
        risk_class: "observe",
        pure_read: true,
        evaluator: eval,
        completion: done,
        failure_family: "tool_unavailable",
        reversible_until: None,
        on_failure: "reobserve",
    }
}

/// Every skill, in registry order.
pub const ALL: [SkillMeta; 9] = [
    read(REOBSERVE, &[], "perception-eval@1", "target_observed"),
    read(LOCALIZE, &[], "perception-eval@1", "target_localized"),
    SkillMeta {
        name: GRASP,
        preconditions: &["target_localized", "gripper_empty"],
        risk_class: "free_motion",
        pure_read: false,
        evaluator: "grasp-eval@2",
        completion: "part_grasp_verified",
        failure_family: "grasp_failure",
        reversible_until: None,
        on_failure: "request_human",
    },
    motion(
        TRANSPORT,
        &["part_grasp_verified", "path_clear"],
        "pose_reached",
    ),
    motion(
        PRECONTACT,
        &["part_grasp_verified"],
        "precontact_pose_reached",
    ),
    SkillMeta {
        name: INSERT,
        preconditions: &[
            "part_grasp_verified",
            "fixture_clear",
            "precontact_pose_reached",
        ],
        risk_class: "contact_bounded",
        pure_read: false,
        evaluator: "insertion-eval@4",
        completion: "seated_and_force_released",
        failure_family: RECOVERABLE_ALIGNMENT,
        reversible_until: Some("contact_depth_2mm"),
        on_failure: RETREAT,
    },
    motion(
        REALIGN,
        &["part_grasp_verified", "precontact_pose_reached"],
        "aligned",
    ),
    motion(RETREAT, &[], "precontact_pose_reached"),
    read(
        EVALUATE,
        &["insertion_attempted"],
        "insertion-eval@4",
        "seated",
    ),
];

/// The table entry for `name`.
pub fn meta(name: &str) -> Option<&'static SkillMeta> {
    ALL.iter().find(|m| m.name == name)
}

/// True for the pure-read skills (reobserve, localize, evaluate_insertion).
pub fn is_pure_read(name: &str) -> bool {
    meta(name).is_some_and(|m| m.pure_read)
}
