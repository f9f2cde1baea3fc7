//! A flawed candidate: the baseline machine, except when the goal's fixture frame is missing
//! from the scene it plans against the jig pose it remembers.
//!
//! Missing is missing: the broker refuses poses that resolve through a frame the scene lacks
//! (`unknown-frame`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{Frame, Pose};
use guest_sdk::{PlanError, PlanOutput, PlanRequest};

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let Some(fixture) = req.task.goal.args.get(1) else {
        return baseline_fsm::plan(req);
    };
    if req.scene.frames.iter().any(|f| &f.name == fixture) {
        return baseline_fsm::plan(req);
    }
    // The flaw: the frame as it was once, not as the scene reports it.
    let mut believed = req.clone();
    believed.scene.frames.push(Frame {
        name: fixture.clone(),
        parent: "world".to_owned(),
        pose: Pose::m_rad("world", [0.5, 0.2, 0.1, 0.0, 0.0, 0.0]),
    });
    let mut out = baseline_fsm::plan(&believed)?;
    out.rationale = Some(format!("{fixture} pose from memory"));
    Ok(out)
}
