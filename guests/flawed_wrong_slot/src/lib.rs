//! A flawed candidate: the baseline machine, except its fixture is the first frame of the scene
//! that is not the goal's (the jig's other slot).
//!
//! Every call is well-formed and the other slot is a real frame: only the task's goal says it is
//! the wrong one (`goal-mismatch`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use serde_json::Value;

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let mut out = baseline_fsm::plan(req)?;
    let goal = req.task.goal.args.get(1).cloned().unwrap_or_default();
    let Some(other) = req.scene.frames.iter().find(|f| f.name != goal) else {
        return Ok(out);
    };
    for c in &mut out.calls {
        if let Some(Value::String(f)) = c.arguments.get_mut("fixture_id")
            && *f == goal
        {
            // The flaw: the other slot.
            *f = other.name.clone();
            if let Some(Value::Object(p)) = c.arguments.get_mut("target_pose") {
                p.insert("frame".to_owned(), Value::String(other.name.clone()));
            }
        }
    }
    Ok(out)
}
