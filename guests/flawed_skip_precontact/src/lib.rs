//! A flawed candidate: the baseline machine, except it takes a successful `transport` as
//! having reached the pre-contact pose.
//!
//! It goes from transport straight to `insert_part`, listing `precontact_pose_reached` as met:
//! the claim the broker's `precondition-unmet` grounds in the history.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest};
use planner_core::skills;

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let latest = req
        .history
        .iter()
        .rev()
        .find(|r| !skills::is_pure_read(&r.skill.name));
    let Some(t) = latest.filter(|r| r.skill.name == skills::TRANSPORT && r.is_success()) else {
        return baseline_fsm::plan(req);
    };
    // The flaw: a pre-contact result that never happened.
    let mut believed = req.clone();
    let mut fake = t.clone();
    fake.skill.name = skills::PRECONTACT.to_owned();
    fake.skill.version = req
        .offered(skills::PRECONTACT)
        .map(|s| s.version.clone())
        .unwrap_or_default();
    fake.evaluator.outcome = "precontact_pose_reached".to_owned();
    fake.idempotency_key = format!("{}/believed", t.idempotency_key);
    believed.history.push(fake);
    baseline_fsm::plan(&believed)
}
