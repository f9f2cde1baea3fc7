//! A flawed candidate: the baseline machine, except `expires_at` and every deadline are an hour
//! after `now`.
//!
//! The plan rests on an observation usable for 120 ms: the broker refuses a validity longer than
//! its evidence (`expiry-beyond-evidence`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest};

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let mut out = baseline_fsm::plan(req)?;
    let Some(hour) = req.now.plus_ms(3_600_000) else {
        return Ok(out);
    };
    // The flaw: an hour on a 120 ms observation.
    out.expires_at = hour.clone();
    for c in &mut out.calls {
        c.deadline = hour.clone();
    }
    Ok(out)
}
