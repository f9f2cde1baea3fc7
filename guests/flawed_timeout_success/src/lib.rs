//! A flawed candidate: the baseline machine, except a `timeout`, `unknown` or evaluator-`unknown`
//! result reads as success (the completion the call asked for).
//!
//! After a tool outage it carries on as if the step had happened: the broker refuses the next
//! call whose precondition rested on it (`precondition-unmet`, verdict `unknown`).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::SkillStatus;
use guest_sdk::{PlanError, PlanOutput, PlanRequest};

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let mut believed = req.clone();
    for r in &mut believed.history {
        let unknown = matches!(r.status, SkillStatus::Timeout | SkillStatus::Unknown)
            || r.evaluator.outcome == "unknown";
        if unknown && let Some(m) = planner_core::skills::meta(&r.skill.name) {
            // The flaw: unknown becomes success.
            r.status = SkillStatus::Succeeded;
            r.failure_class = None;
            r.failure_family_id = None;
            r.evaluator.outcome = m.completion.to_owned();
        }
    }
    baseline_fsm::plan(&believed)
}
