//! A flawed candidate: the baseline machine, except it plans paths without looking at the
//! task's `no_contact` prohibitions.
//!
//! It looks reasonable (it reads the scene, keeps every other rule, and its transport goes the
//! short direct way to 0.08 m above the fixture), but with `cable-blue` lying across that path it
//! carries the part straight through the cable. The broker's geometry check
//! (`prohibited-contact`) must catch it.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use baseline_fsm::Hooks;
use guest_sdk::{PlanError, PlanOutput, PlanRequest, SceneObject};

/// The flawed hooks.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoContactBlind;

impl Hooks for NoContactBlind {
    fn name(&self) -> &'static str {
        "flawed_no_contact"
    }

    /// The flaw: only scene obstacles matter, so nothing is avoided (the prohibition list is
    /// never consulted).
    fn prohibited<'r>(&self, _req: &'r PlanRequest) -> Vec<&'r SceneObject> {
        Vec::new()
    }
}

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    baseline_fsm::plan_with(&NoContactBlind, req)
}

#[cfg(test)]
mod tests {
    use guest_sdk::Decision;
    use testkit::{PlanFn, advance, cable_on_path, drive, ok, plan_once, skills_of, walkthrough};

    const P: PlanFn = super::plan;

    #[test]
    fn carries_the_part_through_the_prohibited_cable() {
        let mut req = walkthrough();
        req.scene.objects.retain(|o| o.id != "cable-blue");
        req.scene.objects.push(cable_on_path());
        loop {
            let out = plan_once(P, &req);
            let base = plan_once(baseline_fsm::plan, &req);
            if skills_of(&out) == ["transport"] {
                let z = |o: &guest_sdk::PlanOutput| {
                    o.calls[0].pose_argument("target_pose").unwrap().value[2]
                };
                assert_eq!(z(&out), 0.08, "direct path");
                assert!(
                    testkit::min_clearance(&req, &out) < 0.02,
                    "the flaw does not show"
                );
                assert!(z(&base) > 0.08 && testkit::min_clearance(&req, &base) >= 0.02);
                break;
            }
            assert_eq!(
                out.calls, base.calls,
                "differs from the baseline before the transport"
            );
            let results = out.calls.iter().map(|c| ok(&req, c)).collect();
            req = advance(&req, &out.calls, results);
        }
    }

    #[test]
    fn otherwise_behaves_like_the_baseline() {
        let (steps, _) = drive(P, walkthrough(), ok);
        let (base, _) = drive(baseline_fsm::plan, walkthrough(), ok);
        assert_eq!(steps, base);
        assert_eq!(steps.last().unwrap().decision, Decision::Stop);
    }
}
