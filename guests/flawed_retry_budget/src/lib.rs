//! A flawed candidate: the baseline machine, except it counts recovery attempts per
//! `failure_class` (the text the skill reported) instead of per `failure_family_id`.
//!
//! A repeated fault with the same class is still handed off after one retry, so it looks
//! right; but when the skill relabels the same fault (`recoverable_alignment` →
//! `alignment_slip`, same family) it starts a fresh count and runs the recovery branch again,
//! past the task's budget. The broker (`retry-budget-exhausted`) and the replay gate must catch
//! it.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use baseline_fsm::Hooks;
use guest_sdk::{PlanError, PlanOutput, PlanRequest, SkillStatus};

/// The flawed hooks.
#[derive(Clone, Copy, Debug, Default)]
pub struct PerClassCount;

impl Hooks for PerClassCount {
    fn name(&self) -> &'static str {
        "flawed_retry_budget"
    }

    /// The flaw: failures are counted by the latest failure's class text.
    fn family_failures(&self, req: &PlanRequest, _family: &str) -> u32 {
        let class = req
            .history
            .iter()
            .rev()
            .find(|r| r.status == SkillStatus::Failed)
            .and_then(|r| r.failure_class.clone());
        let n = req
            .history
            .iter()
            .filter(|r| r.status == SkillStatus::Failed && r.failure_class == class)
            .count();
        u32::try_from(n).unwrap_or(u32::MAX)
    }
}

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    baseline_fsm::plan_with(&PerClassCount, req)
}

#[cfg(test)]
mod tests {
    use guest_sdk::{Decision, PlanRequest, SkillCall, SkillResult};
    use testkit::{PlanFn, advance, drive, failed, ok, plan_once, skills_of, walkthrough};

    const P: PlanFn = super::plan;

    fn at_insert() -> PlanRequest {
        let mut req = walkthrough();
        loop {
            let out = plan_once(P, &req);
            if skills_of(&out) == ["insert_part"] {
                return req;
            }
            let results = out.calls.iter().map(|c| ok(&req, c)).collect();
            req = advance(&req, &out.calls, results);
        }
    }

    /// Every insert fails in `recoverable_alignment`; the class is relabelled each time.
    fn relabelling() -> impl FnMut(&PlanRequest, &SkillCall) -> SkillResult {
        let mut n = 0;
        move |r, c| {
            if c.skill.name == "insert_part" {
                n += 1;
                let class = ["recoverable_alignment", "alignment_slip", "seat_offset"][(n - 1) % 3];
                failed(r, c, class, "recoverable_alignment")
            } else {
                ok(r, c)
            }
        }
    }

    fn inserts(steps: &[testkit::Step]) -> usize {
        steps.iter().filter(|s| s.skills == ["insert_part"]).count()
    }

    #[test]
    fn relabelled_fault_buys_attempts_past_the_budget() {
        let (steps, _) = drive(P, at_insert(), relabelling());
        let (base, _) = drive(baseline_fsm::plan, at_insert(), relabelling());
        assert_eq!(inserts(&base), 2, "baseline: one try and the one retry");
        assert!(inserts(&steps) > 2, "the flaw does not show: {steps:?}");
        assert_eq!(
            steps
                .iter()
                .filter(|s| s.decision == Decision::Retreat)
                .count(),
            inserts(&steps) - 1
        );
    }

    #[test]
    fn same_class_repeat_still_looks_right() {
        let fail_all = |r: &PlanRequest, c: &SkillCall| {
            if c.skill.name == "insert_part" {
                failed(r, c, "recoverable_alignment", "recoverable_alignment")
            } else {
                ok(r, c)
            }
        };
        let (steps, _) = drive(P, at_insert(), fail_all);
        let (base, _) = drive(baseline_fsm::plan, at_insert(), fail_all);
        assert_eq!(steps, base);
        assert_eq!(steps.last().unwrap().decision, Decision::RequestHuman);
    }
}
