//! A flawed candidate: the baseline machine, except the plan that moves to pre-contact also
//! holds the insert.
//!
//! A contact step is its own plan, after the observed result of the one before: the broker
//! refuses the batched insert (`precondition-unmet`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use planner_core::{CallBuilder, ContactLimits, pose_value, skills};

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let mut out = baseline_fsm::plan(req)?;
    if !out.calls.iter().any(|c| c.skill.name == skills::PRECONTACT) {
        return Ok(out);
    }
    let (Some(part), Some(fixture)) = (req.task.goal.args.first(), req.task.goal.args.get(1))
    else {
        return Ok(out);
    };
    let b = CallBuilder::new(req);
    // The flaw: the insert rides along.
    if let Ok(insert) = b.call(
        out.calls.len(),
        skills::INSERT,
        [
            ("part_id", part.as_str().into()),
            ("fixture_id", fixture.as_str().into()),
            (
                "target_pose",
                pose_value(fixture, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            ),
            ("contact_limits", ContactLimits::BASELINE.to_value()),
        ],
    ) {
        out.calls.push(insert);
    }
    Ok(out)
}
