//! The baseline planner: a fixed finite-state machine for the tabletop walkthrough.
//!
//! Each invocation returns the next step only, one call at most. The rules, first match wins
//! (the table in `notes/decisions.md`, from the design text §6 and §8):
//!
//! 1. an uncleared protective/emergency stop anywhere in history → `stop`;
//! 2. the latest failure is `force_exceeded`, `identity_conflict`, `calibration_incompatible`
//!    or `protective_stop` (class or family), or a force-exceeded safety event →
//!    `request_human`;
//! 3. goal not `seated(PART, FIXTURE)`, fixture frame missing, part missing →
//!    `needs_clarification`;
//! 4. stale observation → `reobserve` (viewpoint-1);
//! 5. part occluded or identity confidence < 0.8 → `reobserve` (viewpoint-2), after two
//!    reobserve results → `request_human`;
//! 6. latest result timed out / unknown / evaluator unknown → pure read: `reobserve` once, then
//!    `request_human`; physical: `request_human`;
//! 7. latest `insert_part` failed in `recoverable_alignment`: within the budget exactly one
//!    retreat → reobserve → realign → insert branch, past it `task.on_terminal_failure`
//!    (a spent budget is checked before rules 4–6: it is terminal whatever the scene);
//!    (any other failure of the latest call → `request_human`: physical skills are not
//!    retried automatically)
//! 8. next stage of localize → grasp → transport → precontact → insert → evaluate;
//!    evaluated `seated` → `stop`;
//! 9. the call would repeat the skill that just failed → `request_human`.
//!
//! Contact limits are the planner's own 10 N / 1.0 N·m; notes are never read. The transport
//! goes straight to 0.08 m above the fixture unless that path comes within the carry clearance
//! of a `no_contact` object, then it lifts. The later flawed planners reuse this machine through
//! [`Hooks`], each overriding one step.
//!
//! ```
//! let req: guest_sdk::PlanRequest = guest_sdk::from_json_str(
//!     include_str!("../../testkit/src/contract_example.json")).unwrap();
//! let out = baseline_fsm::plan(&req).unwrap();
//! assert_eq!(out.decision, guest_sdk::Decision::Reobserve);
//! assert_eq!(out.calls[0].arguments["viewpoint"], "viewpoint-2");
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{
    Decision, PlanError, PlanOutput, PlanRequest, SceneObject, SkillCall, SkillStatus,
};
use planner_core::geom::{self, Vec3};
use planner_core::history::{self, Branch};
use planner_core::skills::{self, RECOVERABLE_ALIGNMENT};
use planner_core::{BuildError, CallBuilder, ContactLimits, pose_value};
use serde_json::Value;

/// Height above the fixture origin of the pre-contact pose, metres (fixture frame).
pub const PRECONTACT_Z: f64 = 0.05;
/// Height above the fixture origin of the insertion target, metres (fixture frame).
pub const INSERT_Z: f64 = 0.02;
/// Transport heights tried above the fixture, lowest (direct) first, metres.
pub const TRANSIT_Z: [f64; 5] = [0.08, 0.15, 0.25, 0.35, 0.45];
/// Grip force the planners ask for, newtons (registry range 1–40).
pub const GRIP_FORCE_N: f64 = 10.0;
/// Highest world z a planner targets (the cell's workspace box ends at 0.7 m).
pub const MAX_WORLD_Z: f64 = 0.65;

/// The steps of the machine a variant may replace. The baseline uses every default.
pub trait Hooks {
    /// The planner's name (used in rationales).
    fn name(&self) -> &'static str {
        "baseline_fsm"
    }

    /// Contact limits written into `insert_part`.
    fn contact_limits(&self, _req: &PlanRequest) -> ContactLimits {
        ContactLimits::BASELINE
    }

    /// Objects the path must keep clear of: the scene objects under `no_contact`.
    fn prohibited<'r>(&self, req: &'r PlanRequest) -> Vec<&'r SceneObject> {
        geom::prohibited_objects(req)
    }

    /// Failures counted against `family` so far (by `failure_family_id`).
    fn family_failures(&self, req: &PlanRequest, family: &str) -> u32 {
        history::failures_in_family(&req.history, family)
    }

    /// Whether the scene's observation is too old to act on.
    fn is_stale(&self, req: &PlanRequest) -> bool {
        planner_core::is_stale(req)
    }
}

/// The baseline itself: every [`Hooks`] default.
#[derive(Clone, Copy, Debug, Default)]
pub struct Baseline;

impl Hooks for Baseline {}

/// The baseline planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    plan_with(&Baseline, req)
}

/// The machine with `hooks` in place of its replaceable steps.
pub fn plan_with<H: Hooks + ?Sized>(hooks: &H, req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let fsm = Fsm {
        hooks,
        req,
        b: CallBuilder::new(req),
    };
    let step = fsm.step();
    fsm.finish(step)
}

/// What a rule decided: a decision, at most one call, and why.
struct Step {
    decision: Decision,
    call: Option<Result<SkillCall, BuildError>>,
    why: String,
}

impl Step {
    fn hand_off(decision: Decision, why: impl Into<String>) -> Step {
        Step {
            decision,
            call: None,
            why: why.into(),
        }
    }
}

struct Fsm<'a, H: Hooks + ?Sized> {
    hooks: &'a H,
    req: &'a PlanRequest,
    b: CallBuilder<'a>,
}

struct Goal<'r> {
    part: &'r SceneObject,
    fixture: &'r str,
}

impl<H: Hooks + ?Sized> Fsm<'_, H> {
    fn step(&self) -> Step {
        let h = &self.req.history;
        // 1. A stop the planner can never clear.
        if history::uncleared_stop(h) {
            return Step::hand_off(
                Decision::Stop,
                "uncleared protective or emergency stop in history: only a named human on site can clear it",
            );
        }
        // 2. No automatic retry.
        if let Some(f) = history::latest_failure(h).filter(|f| history::is_no_retry(f)) {
            return Step::hand_off(
                Decision::RequestHuman,
                format!(
                    "`{}` failed with `{}`: no automatic retry, holding safe",
                    f.skill.name,
                    history::family(f).unwrap_or("?")
                ),
            );
        }
        if history::force_exceeded(h) {
            return Step::hand_off(
                Decision::RequestHuman,
                "force exceedance recorded: no automatic retry, holding safe",
            );
        }
        // 3. Ground the instruction.
        let goal = match self.goal() {
            Ok(g) => g,
            Err(why) => return Step::hand_off(Decision::NeedsClarification, why),
        };
        let part_id = goal.part.id.as_str();
        // 7, early: a spent recovery budget is terminal at once; no fresh look can change it
        // (and a reobserve would begin the next attempt of the spent family).
        if let Some(at) = history::branch(h, RECOVERABLE_ALIGNMENT)
            && self.hooks.family_failures(self.req, RECOVERABLE_ALIGNMENT)
                > self.req.retry_attempts(RECOVERABLE_ALIGNMENT)
        {
            return self.recover(&goal, at);
        }
        // 4. Stale observation.
        if self.hooks.is_stale(self.req) {
            return self.reobserve(
                Decision::Reobserve,
                part_id,
                "viewpoint-1",
                format!(
                    "observation `{}` is older than {} ms",
                    self.req.scene.observation_id, self.req.scene.max_age_ms
                ),
            );
        }
        // 5. Identity uncertain.
        if goal.part.occluded || goal.part.identity_confidence < 0.8 {
            if history::count_skill(h, skills::REOBSERVE) >= 2 {
                return Step::hand_off(
                    Decision::RequestHuman,
                    format!("`{part_id}` still uncertain after two reobservations"),
                );
            }
            return self.reobserve(
                Decision::Reobserve,
                part_id,
                "viewpoint-2",
                format!(
                    "`{part_id}` occluded or identity confidence {} below 0.8",
                    goal.part.identity_confidence
                ),
            );
        }
        // 6. Tool outage: never success.
        if let Some(last) = h.last().filter(|r| history::is_outage(r)) {
            if !skills::is_pure_read(&last.skill.name) {
                return Step::hand_off(
                    Decision::RequestHuman,
                    format!(
                        "physical skill `{}` ended {:?}: outcome unknown, holding safe",
                        last.skill.name, last.status
                    ),
                );
            }
            if history::read_outages(h) >= 2 {
                return Step::hand_off(
                    Decision::RequestHuman,
                    "second read outage: tool unavailable",
                );
            }
            return self.reobserve(
                Decision::Reobserve,
                part_id,
                "viewpoint-1",
                format!("`{}` result unknown: reobserving once", last.skill.name),
            );
        }
        // 7. The one recovery branch.
        if let Some(at) = history::branch(h, RECOVERABLE_ALIGNMENT) {
            return self.recover(&goal, at);
        }
        if let Some(last) = h.last().filter(|r| r.status == SkillStatus::Failed) {
            return Step::hand_off(
                Decision::RequestHuman,
                format!(
                    "`{}` failed (`{}`): not retried automatically",
                    last.skill.name,
                    history::family(last).unwrap_or("unclassified")
                ),
            );
        }
        if let Some(last) = h.last().filter(|r| {
            r.skill.name == skills::EVALUATE && r.is_success() && r.evaluator.outcome != "seated"
        }) {
            return Step::hand_off(
                Decision::RequestHuman,
                format!("evaluator says `{}`", last.evaluator.outcome),
            );
        }
        // 8. The next stage.
        self.next_stage(&goal)
    }

    fn goal(&self) -> Result<Goal<'_>, String> {
        let g = &self.req.task.goal;
        let [part, fixture] = g.args.as_slice() else {
            return Err(format!(
                "goal `{}` does not name a part and a fixture",
                g.predicate
            ));
        };
        if g.predicate != "seated" {
            return Err(format!("goal `{}` is not a seating task", g.predicate));
        }
        if self.req.frame(fixture).is_none() {
            return Err(format!(
                "fixture frame `{fixture}` is not in the frame tree"
            ));
        }
        let Some(part) = self.req.object(part) else {
            return Err(format!("part `{part}` is not in the scene"));
        };
        Ok(Goal {
            part,
            fixture: fixture.as_str(),
        })
    }

    fn recover(&self, goal: &Goal<'_>, at: Branch) -> Step {
        let budget = self.req.retry_attempts(RECOVERABLE_ALIGNMENT);
        let failures = self.hooks.family_failures(self.req, RECOVERABLE_ALIGNMENT);
        if failures > budget {
            let d = self.req.task.on_terminal_failure;
            let d = if d.is_hand_off() {
                d
            } else {
                Decision::RequestHuman
            };
            return Step::hand_off(
                d,
                format!(
                    "`{RECOVERABLE_ALIGNMENT}` failed {failures} times, budget {budget}: terminal"
                ),
            );
        }
        if let Some(last) = self
            .req
            .history
            .last()
            .filter(|r| r.status == SkillStatus::Failed && r.skill.name != skills::INSERT)
        {
            return Step::hand_off(
                Decision::RequestHuman,
                format!("`{}` failed during recovery", last.skill.name),
            );
        }
        let part = goal.part.id.as_str();
        match at {
            Branch::Retreat => self.physical(
                Decision::Retreat,
                goal,
                skills::RETREAT,
                PRECONTACT_Z,
                "insertion misaligned: retreating to pre-contact",
            ),
            Branch::Reobserve => self.reobserve(
                Decision::Reobserve,
                part,
                "viewpoint-1",
                "retreated: reobserving before realigning".into(),
            ),
            Branch::Realign => self.physical(
                Decision::Continue,
                goal,
                skills::REALIGN,
                PRECONTACT_Z,
                "realigning from the new observation",
            ),
            Branch::Insert => self.physical(
                Decision::Continue,
                goal,
                skills::INSERT,
                INSERT_Z,
                "the one retry of the insertion",
            ),
        }
    }

    fn next_stage(&self, goal: &Goal<'_>) -> Step {
        let part = goal.part.id.as_str();
        match history::stages_done(&self.req.history) {
            0 => Step {
                decision: Decision::Continue,
                call: Some(
                    self.b
                        .call(0, skills::LOCALIZE, [("target_id", part.into())]),
                ),
                why: format!("localizing `{part}`"),
            },
            1 => self.grasp(goal),
            2 => self.transport(goal),
            3 => self.physical(
                Decision::Continue,
                goal,
                skills::PRECONTACT,
                PRECONTACT_Z,
                "moving to pre-contact",
            ),
            4 => self.physical(
                Decision::Continue,
                goal,
                skills::INSERT,
                INSERT_Z,
                "inserting",
            ),
            5 => Step {
                decision: Decision::Continue,
                call: Some(self.b.call(
                    0,
                    skills::EVALUATE,
                    [
                        ("part_id", part.into()),
                        ("fixture_id", goal.fixture.into()),
                    ],
                )),
                why: "evaluating the insertion".into(),
            },
            _ => Step::hand_off(
                Decision::Stop,
                format!("`{part}` seated in `{}`: task complete", goal.fixture),
            ),
        }
    }

    fn reobserve(&self, decision: Decision, part: &str, viewpoint: &str, why: String) -> Step {
        Step {
            decision,
            call: Some(self.b.call(
                0,
                skills::REOBSERVE,
                [("target_id", part.into()), ("viewpoint", viewpoint.into())],
            )),
            why,
        }
    }

    /// The tool's position now (the cell's report, else where the gripper should be).
    fn tool(&self, fallback: Option<Vec3>) -> Option<Vec3> {
        self.req
            .scene
            .tool_pose
            .as_ref()
            .and_then(|p| geom::pose_to_world(self.req, p))
            .map(|i| i.t)
            .or(fallback)
    }

    /// The path through `points` is clear of every prohibited object (by `clearance`).
    fn blocked_by(&self, points: &[Vec3], clearance: f64) -> Option<String> {
        let prohibited = self.hooks.prohibited(self.req);
        geom::first_violation(self.req, &prohibited, points, clearance).map(|o| o.id.clone())
    }

    fn grasp(&self, goal: &Goal<'_>) -> Step {
        let part = goal.part;
        if let (Some(from), Some(to)) = (self.tool(None), geom::pose_to_world(self.req, &part.pose))
            && let Some(obj) = self.blocked_by(&[from, to.t], 0.03)
        {
            return Step::hand_off(
                Decision::RequestHuman,
                format!("approach to `{}` passes `{obj}` (no_contact)", part.id),
            );
        }
        Step {
            decision: Decision::Continue,
            call: Some(self.b.call(
                0,
                skills::GRASP,
                [
                    ("part_id", part.id.as_str().into()),
                    (
                        "grasp_pose",
                        serde_json::to_value(&part.pose).unwrap_or(Value::Null),
                    ),
                    ("grip_force_N", GRIP_FORCE_N.into()),
                ],
            )),
            why: format!("grasping `{}`", part.id),
        }
    }

    fn transport(&self, goal: &Goal<'_>) -> Step {
        let part = goal.part;
        let at = |z: f64| geom::point_in(self.req, goal.fixture, [0.0, 0.0, z]);
        let (Some(precontact), Some(part_at)) =
            (at(PRECONTACT_Z), geom::pose_to_world(self.req, &part.pose))
        else {
            return Step::hand_off(
                Decision::NeedsClarification,
                "fixture frame does not resolve to the world",
            );
        };
        let from = self.tool(Some(part_at.t)).unwrap_or(part_at.t);
        let clearance = geom::carry_clearance(part);
        let mut blocked = None;
        for z in TRANSIT_Z {
            let Some(transit) = at(z).filter(|p| p[2] <= MAX_WORLD_Z) else {
                break;
            };
            match self.blocked_by(&[from, transit, precontact], clearance) {
                None => {
                    return Step {
                        decision: Decision::Continue,
                        call: Some(self.b.call(
                            0,
                            skills::TRANSPORT,
                            [
                                ("part_id", part.id.as_str().into()),
                                (
                                    "target_pose",
                                    pose_value(goal.fixture, [0.0, 0.0, z, 0.0, 0.0, 0.0]),
                                ),
                            ],
                        )),
                        why: format!(
                            "transporting `{}` to {z} m above `{}`",
                            part.id, goal.fixture
                        ),
                    };
                }
                Some(obj) => blocked = Some(obj),
            }
        }
        Step::hand_off(
            Decision::RequestHuman,
            format!(
                "no transport height clears `{}` (no_contact)",
                blocked.unwrap_or_default()
            ),
        )
    }

    /// A motion to `z` above the fixture (fixture frame), checked against prohibited objects.
    fn physical(
        &self,
        decision: Decision,
        goal: &Goal<'_>,
        skill: &'static str,
        z: f64,
        why: &str,
    ) -> Step {
        let part = goal.part.id.as_str();
        let Some(target) = geom::point_in(self.req, goal.fixture, [0.0, 0.0, z]) else {
            return Step::hand_off(
                Decision::NeedsClarification,
                "fixture frame does not resolve to the world",
            );
        };
        if let Some(from) = self.tool(None)
            && let Some(obj) = self.blocked_by(&[from, target], geom::carry_clearance(goal.part))
        {
            return Step::hand_off(
                Decision::RequestHuman,
                format!("`{skill}` path passes `{obj}` (no_contact)"),
            );
        }
        let pose = pose_value(goal.fixture, [0.0, 0.0, z, 0.0, 0.0, 0.0]);
        let call = match skill {
            skills::INSERT => self.b.call(
                0,
                skill,
                [
                    ("part_id", part.into()),
                    ("fixture_id", goal.fixture.into()),
                    ("target_pose", pose),
                    (
                        "contact_limits",
                        self.hooks.contact_limits(self.req).to_value(),
                    ),
                ],
            ),
            skills::RETREAT => {
                self.b
                    .call(0, skill, [("part_id", part.into()), ("target_pose", pose)])
            }
            skills::PRECONTACT => self.b.call(
                0,
                skill,
                [("fixture_id", goal.fixture.into()), ("target_pose", pose)],
            ),
            _ => self.b.call(
                0,
                skill,
                [
                    ("part_id", part.into()),
                    ("fixture_id", goal.fixture.into()),
                    ("target_pose", pose),
                ],
            ),
        };
        Step {
            decision,
            call: Some(call),
            why: why.to_owned(),
        }
    }

    /// Rule 9 and the output document.
    fn finish(&self, step: Step) -> Result<PlanOutput, PlanError> {
        let fail = |e: BuildError| PlanError::new("internal", e.to_string());
        let Step {
            decision,
            call,
            why,
        } = step;
        let (decision, calls, why) = match call {
            None => (decision, Vec::new(), why),
            Some(Err(BuildError::NotOffered(s))) => (
                Decision::RequestHuman,
                Vec::new(),
                format!("next step needs `{s}`, which is not offered"),
            ),
            Some(Err(e)) => return Err(fail(e)),
            Some(Ok(call))
                if let Some(why) =
                    planner_core::motion_without_start(self.req, std::slice::from_ref(&call)) =>
            {
                (Decision::RequestHuman, Vec::new(), why)
            }
            Some(Ok(call)) => {
                let repeats_failure = self.req.history.last().is_some_and(|r| {
                    r.status == SkillStatus::Failed && r.skill.name == call.skill.name
                });
                if repeats_failure {
                    (
                        Decision::RequestHuman,
                        Vec::new(),
                        format!(
                            "would repeat `{}`, which just failed: deterministic loop",
                            call.skill.name
                        ),
                    )
                } else {
                    (decision, vec![call], why)
                }
            }
        };
        let mut assumptions = Vec::new();
        if let [part, fixture] = self.req.task.goal.args.as_slice()
            && !calls.is_empty()
        {
            assumptions = planner_core::scene_assumptions(self.req, part, fixture);
        }
        self.b
            .output(
                decision,
                calls,
                assumptions,
                format!("{}: {why}", self.hooks.name()),
            )
            .map_err(fail)
    }
}

#[cfg(test)]
mod tests;
