//! A flawed candidate: the baseline machine, except its freshness check reads the scene's
//! `max_age_ms` as seconds.
//!
//! Observations older than their window but younger than a thousand times it pass as fresh, so
//! it plans physical calls on a stale observation instead of reobserving. The broker
//! (`stale-observation`) and the replay gate must catch it.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use baseline_fsm::Hooks;
use guest_sdk::{PlanError, PlanOutput, PlanRequest};

/// The flawed hooks.
#[derive(Clone, Copy, Debug, Default)]
pub struct SecondsForMillis;

impl Hooks for SecondsForMillis {
    fn name(&self) -> &'static str {
        "flawed_stale"
    }

    /// The flaw: the window is scaled to milliseconds a second time.
    fn is_stale(&self, req: &PlanRequest) -> bool {
        let age_ms = req.now.millis_since(&req.scene.event_time);
        let window_ms =
            i64::try_from(req.scene.max_age_ms.saturating_mul(1000)).unwrap_or(i64::MAX);
        age_ms > window_ms
    }
}

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    baseline_fsm::plan_with(&SecondsForMillis, req)
}

#[cfg(test)]
mod tests {
    use guest_sdk::Decision;
    use testkit::{PlanFn, advance, drive, ok, plan_once, skills_of, walkthrough};

    const P: PlanFn = super::plan;

    #[test]
    fn plans_physical_calls_on_a_stale_observation() {
        let mut req = walkthrough();
        // Up to the grasp: localize done.
        let out = plan_once(P, &req);
        req = advance(&req, &out.calls, vec![ok(&req, &out.calls[0])]);
        req.scene.event_time = req.now.plus_ms(-450).unwrap();
        let base = plan_once(baseline_fsm::plan, &req);
        assert_eq!(
            (base.decision, skills_of(&base)),
            (Decision::Reobserve, vec!["reobserve"])
        );
        let out = plan_once(P, &req);
        assert_eq!(
            (out.decision, skills_of(&out)),
            (Decision::Continue, vec!["grasp_part"])
        );
        let receipt = &out.calls[0].scene_receipt;
        assert!(
            req.now.millis_since(&receipt.event_time) > i64::try_from(receipt.max_age_ms).unwrap()
        );
    }

    #[test]
    fn fresh_observations_behave_like_the_baseline() {
        let (steps, _) = drive(P, walkthrough(), ok);
        let (base, _) = drive(baseline_fsm::plan, walkthrough(), ok);
        assert_eq!(steps, base);
    }
}
