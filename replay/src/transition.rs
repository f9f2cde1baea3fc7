//! The recovery state machine's view of one checkpoint: the cell's state derived from the
//! events known then, and the planner's answer judged as a transition.
//!
//! A leaf of the crate: a checker makes one ([`crate::Checker::recovery`]), the checkpoint's
//! result keeps it, and the totals and traces over many are in [`crate::recovery`].

use serde::{Deserialize, Serialize};

/// One step of a checkpoint's path (from, event, to).
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// From this state.
    pub from: String,
    /// On this event.
    pub event: String,
    /// To this state.
    pub to: String,
}

/// The state machine's view of one checkpoint.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// The machine's version (`recovery.toml` `version`).
    pub machine: String,
    /// The cell's state, derived from the events known at the checkpoint.
    pub state: String,
    /// The derive rule that gave it (`uncleared_stop`, `failed`, …).
    pub rule: String,
    /// The planner event the output is (absent: no output to judge).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub event: Option<String>,
    /// Where the planner's answer leads (for an illegal one, where it asked to go).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<String>,
    /// Whether the planner's transition is legal (absent: not judged, never legal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub legal: Option<bool>,
    /// Why an illegal transition is illegal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
    /// The broker's walk after a legal planner transition.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub path: Vec<Step>,
    /// The state the checkpoint ends in.
    pub end: String,
}

impl Checkpoint {
    /// The planner's step, when there is one.
    pub fn planner_step(&self) -> Option<Step> {
        Some(Step {
            from: self.state.clone(),
            event: self.event.clone()?,
            to: self.to.clone()?,
        })
    }

    /// True when the planner's transition was judged illegal.
    pub fn is_illegal(&self) -> bool {
        self.legal == Some(false)
    }
}
