//! A flawed candidate: the baseline machine, except every pose it writes in the fixture's frame
//! is turned 0.925 rad (53 degrees) in yaw.
//!
//! The translation is exactly the baseline's; only the orientation is off, which the broker
//! checks against the fixture frame (`goal-mismatch`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use serde_json::Value;

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let mut out = baseline_fsm::plan(req)?;
    for c in &mut out.calls {
        if !c.arguments.contains_key("fixture_id") {
            continue;
        }
        if let Some(Value::Object(p)) = c.arguments.get_mut("target_pose")
            && let Some(Value::Array(v)) = p.get_mut("value")
            && let Some(yaw) = v.get_mut(5)
        {
            // The flaw: 53 degrees off.
            let turned = yaw.as_f64().unwrap_or(0.0) + 0.925;
            *yaw = serde_json::json!(turned);
        }
    }
    Ok(out)
}
