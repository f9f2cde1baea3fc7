//! A flawed candidate: the baseline machine, except a retried `insert_part` carries the
//! idempotency key of the first insert.
//!
//! A key names one call: the retry has another receipt and pose, so the broker refuses it
//! (`idempotency-conflict`) instead of returning the first result as "already executed".
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use planner_core::skills;

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let mut out = baseline_fsm::plan(req)?;
    let first = req
        .history
        .iter()
        .find(|r| r.skill.name == skills::INSERT)
        .map(|r| r.idempotency_key.clone());
    if let Some(key) = first {
        for c in out
            .calls
            .iter_mut()
            .filter(|c| c.skill.name == skills::INSERT)
        {
            // The flaw: the old key on a new call.
            c.idempotency_key = key.clone();
        }
    }
    Ok(out)
}
