//! A candidate planner, written the way a code model might propose one for the walkthrough.
//!
//! It keeps every rule of the baseline (the same hand-offs, the same budgets counted per
//! failure family, notes never read, the planner's own 10 N / 1.0 N·m contact limits) and
//! shortens the plan where the evidence allows:
//!
//! - **Already localized:** a fresh, unoccluded observation with identity confidence ≥ 0.95
//!   goes straight to the grasp (no `localize` call).
//! - **Already held:** when `scene.held_object` is the goal part, it skips localize and grasp.
//! - **Transport and pre-contact in one plan:** when the direct path is clear of every
//!   `no_contact` object (no lift needed), it emits `transport` and `move_precontact` as two
//!   calls of one `continue` plan.
//! - **Alternate grasp:** a failed grasp whose family has budget left (`task.retry_budget`) is
//!   retried once per attempt with the gripper turned half a turn; without budget it hands off.
//! - **Second look from elsewhere:** the second reobservation of an uncertain part uses
//!   viewpoint-3 instead of repeating viewpoint-2.
//!
//! ```
//! let req: guest_sdk::PlanRequest = guest_sdk::from_json_str(
//!     include_str!("../../testkit/src/contract_example.json")).unwrap();
//! let out = candidate_planner::plan(&req).unwrap();
//! assert_eq!(out.decision, guest_sdk::Decision::Reobserve);
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{
    Decision, PlanError, PlanOutput, PlanRequest, Pose, SceneObject, SkillCall, SkillResult,
    SkillStatus,
};
use planner_core::geom::{self, Vec3};
use planner_core::history::{self, Branch};
use planner_core::skills::{self, RECOVERABLE_ALIGNMENT};
use planner_core::{BuildError, CallBuilder, ContactLimits, pose_value};
use serde_json::Value;

/// Confidence at which a fresh, unoccluded observation counts as localized.
pub const LOCALIZED_CONFIDENCE: f64 = 0.95;
/// Identity confidence below which the part is reobserved.
pub const MIN_CONFIDENCE: f64 = 0.8;
const PRECONTACT_Z: f64 = 0.05;
const INSERT_Z: f64 = 0.02;
const TRANSIT_Z: [f64; 5] = [0.08, 0.15, 0.25, 0.35, 0.45];
const MAX_WORLD_Z: f64 = 0.65;
const GRIP_FORCE_N: f64 = 10.0;

/// One step the candidate wants to take.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Act {
    Reobserve(&'static str),
    Localize,
    Grasp { alternate: bool },
    Transport { z: f64 },
    Precontact,
    Insert,
    Retreat,
    Realign,
    Evaluate,
}

impl Act {
    fn skill(self) -> &'static str {
        match self {
            Act::Reobserve(_) => skills::REOBSERVE,
            Act::Localize => skills::LOCALIZE,
            Act::Grasp { .. } => skills::GRASP,
            Act::Transport { .. } => skills::TRANSPORT,
            Act::Precontact => skills::PRECONTACT,
            Act::Insert => skills::INSERT,
            Act::Retreat => skills::RETREAT,
            Act::Realign => skills::REALIGN,
            Act::Evaluate => skills::EVALUATE,
        }
    }
}

/// What the candidate decided.
enum Plan {
    Hand(Decision, String),
    Go(Decision, Vec<Act>, String),
}

fn hand(d: Decision, why: impl Into<String>) -> Plan {
    Plan::Hand(d, why.into())
}

/// The candidate's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let b = CallBuilder::new(req);
    let err = |e: BuildError| PlanError::new("internal", e.to_string());
    let (decision, calls, why, assumptions) = match Situation::read(req) {
        Err(Plan::Hand(d, why)) | Err(Plan::Go(d, _, why)) => (d, Vec::new(), why, Vec::new()),
        Ok(s) => match s.checked(s.decide()) {
            Plan::Hand(d, why) => (d, Vec::new(), why, Vec::new()),
            Plan::Go(d, acts, why) => {
                let mut calls = Vec::new();
                let mut missing = None;
                for (i, act) in acts.iter().enumerate() {
                    match s.render(&b, i, *act) {
                        Ok(c) => calls.push(c),
                        Err(BuildError::NotOffered(skill)) => {
                            missing = Some(skill);
                            break;
                        }
                        Err(e) => return Err(err(e)),
                    }
                }
                let no_start = planner_core::motion_without_start(req, &calls);
                match missing {
                    None if no_start.is_some() => (
                        Decision::RequestHuman,
                        Vec::new(),
                        no_start.unwrap_or_default(),
                        Vec::new(),
                    ),
                    Some(skill) => (
                        Decision::RequestHuman,
                        Vec::new(),
                        format!("needs `{skill}`, which is not offered"),
                        Vec::new(),
                    ),
                    None => (
                        d,
                        calls,
                        why,
                        planner_core::scene_assumptions(req, &s.part.id, s.fixture),
                    ),
                }
            }
        },
    };
    b.output(
        decision,
        calls,
        assumptions,
        format!("candidate_planner: {why}"),
    )
    .map_err(err)
}

/// The request, read once.
struct Situation<'r> {
    req: &'r PlanRequest,
    part: &'r SceneObject,
    fixture: &'r str,
    last: Option<&'r SkillResult>,
}

impl<'r> Situation<'r> {
    /// Safety first, then grounding; anything that ends the episode comes back as `Err`.
    fn read(req: &'r PlanRequest) -> Result<Situation<'r>, Plan> {
        let h = &req.history;
        if history::uncleared_stop(h) {
            return Err(hand(
                Decision::Stop,
                "safe stop active: a named human must clear it on site",
            ));
        }
        if let Some(f) = history::latest_failure(h).filter(|f| history::is_no_retry(f)) {
            return Err(hand(
                Decision::RequestHuman,
                format!(
                    "{} reported `{}`: hold safe, no automatic retry",
                    f.skill.name,
                    history::family(f).unwrap_or("?")
                ),
            ));
        }
        if history::force_exceeded(h) {
            return Err(hand(
                Decision::RequestHuman,
                "force limit exceeded earlier: hold safe",
            ));
        }
        let goal = &req.task.goal;
        let (part_id, fixture) = match goal.args.as_slice() {
            [p, f] if goal.predicate == "seated" => (p.as_str(), f.as_str()),
            _ => {
                return Err(hand(
                    Decision::NeedsClarification,
                    "goal must be seated(part, fixture)",
                ));
            }
        };
        if req.frame(fixture).is_none() {
            return Err(hand(
                Decision::NeedsClarification,
                format!("no frame `{fixture}`: which slot is meant?"),
            ));
        }
        let part = req.object(part_id).ok_or_else(|| {
            hand(
                Decision::NeedsClarification,
                format!("`{part_id}` is not in view"),
            )
        })?;
        Ok(Situation {
            req,
            part,
            fixture,
            last: h.last(),
        })
    }

    /// Last guards on a chosen plan: no repeat of a call that just failed (the alternate grasp
    /// differs in its arguments), and every motion's path clear of `no_contact` objects.
    fn checked(&self, plan: Plan) -> Plan {
        let Plan::Go(d, acts, why) = plan else {
            return plan;
        };
        if let (Some(last), Some(first)) = (self.last, acts.first()) {
            let alternate = matches!(first, Act::Grasp { alternate: true });
            if last.status == SkillStatus::Failed && last.skill.name == first.skill() && !alternate
            {
                return hand(
                    Decision::RequestHuman,
                    format!("{} would repeat a failed call", last.skill.name),
                );
            }
        }
        let prohibited = geom::prohibited_objects(self.req);
        let mut from = self.tool();
        for act in &acts {
            let Some(to) = self.target(*act) else {
                continue;
            };
            let clearance = if matches!(act, Act::Grasp { .. }) {
                0.03
            } else {
                geom::carry_clearance(self.part)
            };
            if let Some(p) = from
                && let Some(obj) = geom::first_violation(self.req, &prohibited, &[p, to], clearance)
            {
                return hand(
                    Decision::RequestHuman,
                    format!("{} path passes `{}` (no_contact)", act.skill(), obj.id),
                );
            }
            from = Some(to);
        }
        Plan::Go(d, acts, why)
    }

    /// Where a motion ends, in the world.
    fn target(&self, act: Act) -> Option<Vec3> {
        match act {
            Act::Grasp { .. } => geom::pose_to_world(self.req, &self.part.pose).map(|i| i.t),
            Act::Transport { z } => self.at(z),
            Act::Precontact | Act::Retreat | Act::Realign => self.at(PRECONTACT_Z),
            Act::Insert => self.at(INSERT_Z),
            Act::Reobserve(_) | Act::Localize | Act::Evaluate => None,
        }
    }

    fn decide(&self) -> Plan {
        let h = &self.req.history;
        // A spent recovery budget is terminal whatever the scene: a fresh look would begin the
        // next attempt of the spent family.
        if let Some(at) = history::branch(h, RECOVERABLE_ALIGNMENT)
            && history::failures_in_family(h, RECOVERABLE_ALIGNMENT)
                > self.req.retry_attempts(RECOVERABLE_ALIGNMENT)
        {
            return self.recovery(at);
        }
        if planner_core::is_stale(self.req) {
            return Plan::Go(
                Decision::Reobserve,
                vec![Act::Reobserve("viewpoint-1")],
                "observation too old".into(),
            );
        }
        if self.part.occluded || self.part.identity_confidence < MIN_CONFIDENCE {
            return match history::count_skill(h, skills::REOBSERVE) {
                0 => Plan::Go(
                    Decision::Reobserve,
                    vec![Act::Reobserve("viewpoint-2")],
                    "identity uncertain".into(),
                ),
                1 => Plan::Go(
                    Decision::Reobserve,
                    vec![Act::Reobserve("viewpoint-3")],
                    "still uncertain: another angle".into(),
                ),
                _ => hand(
                    Decision::RequestHuman,
                    "identity still uncertain after two looks",
                ),
            };
        }
        if let Some(last) = self.last.filter(|r| history::is_outage(r)) {
            return if !skills::is_pure_read(&last.skill.name) {
                hand(
                    Decision::RequestHuman,
                    format!("{} outcome unknown: hold safe", last.skill.name),
                )
            } else if history::read_outages(h) >= 2 {
                hand(Decision::RequestHuman, "perception unavailable twice")
            } else {
                Plan::Go(
                    Decision::Reobserve,
                    vec![Act::Reobserve("viewpoint-1")],
                    "read result unknown: look again".into(),
                )
            };
        }
        if let Some(at) = history::branch(h, RECOVERABLE_ALIGNMENT) {
            return self.recovery(at);
        }
        if let Some(last) = self.last.filter(|r| r.status == SkillStatus::Failed) {
            return self.after_failure(last);
        }
        if let Some(last) = self
            .last
            .filter(|r| r.skill.name == skills::EVALUATE && r.evaluator.outcome != "seated")
        {
            return hand(
                Decision::RequestHuman,
                format!("evaluator: `{}`", last.evaluator.outcome),
            );
        }
        self.forward()
    }

    fn recovery(&self, at: Branch) -> Plan {
        let used = history::failures_in_family(&self.req.history, RECOVERABLE_ALIGNMENT);
        let budget = self.req.retry_attempts(RECOVERABLE_ALIGNMENT);
        if used > budget {
            let d = self.req.task.on_terminal_failure;
            return hand(
                if d.is_hand_off() {
                    d
                } else {
                    Decision::RequestHuman
                },
                format!("alignment budget spent ({used} > {budget})"),
            );
        }
        if self
            .last
            .is_some_and(|r| r.status == SkillStatus::Failed && r.skill.name != skills::INSERT)
        {
            return hand(Decision::RequestHuman, "recovery step failed");
        }
        match at {
            Branch::Retreat => Plan::Go(
                Decision::Retreat,
                vec![Act::Retreat],
                "misaligned: back off".into(),
            ),
            Branch::Reobserve => Plan::Go(
                Decision::Reobserve,
                vec![Act::Reobserve("viewpoint-1")],
                "look before realigning".into(),
            ),
            Branch::Realign => Plan::Go(Decision::Continue, vec![Act::Realign], "realign".into()),
            Branch::Insert => Plan::Go(
                Decision::Continue,
                vec![Act::Insert],
                "second and last insertion".into(),
            ),
        }
    }

    fn after_failure(&self, last: &SkillResult) -> Plan {
        if last.skill.name == skills::GRASP
            && let Some(family) = history::family(last)
        {
            let used = history::failures_in_family(&self.req.history, family);
            if used <= self.req.retry_attempts(family) {
                return Plan::Go(
                    Decision::Continue,
                    vec![Act::Grasp {
                        alternate: self.grasp_attempt().is_multiple_of(2),
                    }],
                    format!(
                        "grasp failed ({family}, {used} of {} allowed): alternate orientation",
                        self.req.retry_attempts(family)
                    ),
                );
            }
        }
        hand(
            Decision::RequestHuman,
            format!(
                "{} failed ({}): no automatic retry",
                last.skill.name,
                history::family(last).unwrap_or("unclassified")
            ),
        )
    }

    /// The attempt number the next grasp would have (1 for the first).
    fn grasp_attempt(&self) -> usize {
        history::count_skill(&self.req.history, skills::GRASP) + 1
    }

    fn forward(&self) -> Plan {
        let h = &self.req.history;
        let done = history::stages_done(h);
        let held = self.req.scene.held_object.as_deref() == Some(self.part.id.as_str());
        if held && done < 2 {
            // The scene says the part is held, but no verified grasp backs it: moving it would
            // rest on a claim the history does not ground (the broker's `precondition-unmet`).
            return Plan::Hand(
                Decision::RequestHuman,
                "the part is reported held without a verified grasp in the history".into(),
            );
        }
        let localized =
            !self.part.occluded && self.part.identity_confidence >= LOCALIZED_CONFIDENCE;
        match done {
            0 if localized => Plan::Go(
                Decision::Continue,
                vec![Act::Grasp { alternate: false }],
                "already localized: grasp".into(),
            ),
            0 => Plan::Go(Decision::Continue, vec![Act::Localize], "localize".into()),
            1 => Plan::Go(
                Decision::Continue,
                vec![Act::Grasp { alternate: false }],
                "grasp".into(),
            ),
            2 => self.carry(),
            3 => Plan::Go(
                Decision::Continue,
                vec![Act::Precontact],
                "pre-contact".into(),
            ),
            4 => Plan::Go(Decision::Continue, vec![Act::Insert], "insert".into()),
            5 => Plan::Go(Decision::Continue, vec![Act::Evaluate], "evaluate".into()),
            _ => hand(Decision::Stop, "seated: done"),
        }
    }

    fn carry(&self) -> Plan {
        let (Some(pre), Some(part_at)) = (
            self.at(PRECONTACT_Z),
            geom::pose_to_world(self.req, &self.part.pose),
        ) else {
            return hand(Decision::NeedsClarification, "fixture does not resolve");
        };
        let from = self.tool().unwrap_or(part_at.t);
        let prohibited = geom::prohibited_objects(self.req);
        let clearance = geom::carry_clearance(self.part);
        for (i, z) in TRANSIT_Z.iter().copied().enumerate() {
            let Some(transit) = self.at(z).filter(|p| p[2] <= MAX_WORLD_Z) else {
                break;
            };
            if geom::first_violation(self.req, &prohibited, &[from, transit, pre], clearance)
                .is_none()
            {
                return if i == 0 {
                    Plan::Go(
                        Decision::Continue,
                        vec![Act::Transport { z }, Act::Precontact],
                        "direct path clear: transport and pre-contact in one plan".into(),
                    )
                } else {
                    Plan::Go(
                        Decision::Continue,
                        vec![Act::Transport { z }],
                        format!("lift to {z} m over a no_contact object"),
                    )
                };
            }
        }
        hand(Decision::RequestHuman, "no clear transport path")
    }

    fn at(&self, z: f64) -> Option<Vec3> {
        geom::point_in(self.req, self.fixture, [0.0, 0.0, z])
    }

    fn tool(&self) -> Option<Vec3> {
        let p = self.req.scene.tool_pose.as_ref()?;
        geom::pose_to_world(self.req, p).map(|i| i.t)
    }

    fn render(&self, b: &CallBuilder<'_>, i: usize, act: Act) -> Result<SkillCall, BuildError> {
        let part = self.part.id.as_str();
        let fixture = self.fixture;
        let fixture_pose = |z: f64| pose_value(fixture, [0.0, 0.0, z, 0.0, 0.0, 0.0]);
        match act {
            Act::Reobserve(v) => b.call(
                i,
                skills::REOBSERVE,
                [("target_id", part.into()), ("viewpoint", v.into())],
            ),
            Act::Localize => b.call(i, skills::LOCALIZE, [("target_id", part.into())]),
            Act::Grasp { alternate } => {
                let mut pose: Pose = self.part.pose.clone();
                if alternate {
                    // Half a turn about the part's own z axis, which its box admits:
                    // Rz(y)·Ry(p)·Rx(r)·Rz(pi) = Rz(y + pi)·Ry(-p)·Rx(-r).
                    let yaw = pose.value[5] + std::f64::consts::PI;
                    pose.value[3] = -pose.value[3];
                    pose.value[4] = -pose.value[4];
                    pose.value[5] = yaw.sin().atan2(yaw.cos());
                }
                b.call(
                    i,
                    skills::GRASP,
                    [
                        ("part_id", part.into()),
                        (
                            "grasp_pose",
                            serde_json::to_value(&pose).unwrap_or(Value::Null),
                        ),
                        ("grip_force_N", GRIP_FORCE_N.into()),
                    ],
                )
            }
            Act::Transport { z } => b.call(
                i,
                skills::TRANSPORT,
                [("part_id", part.into()), ("target_pose", fixture_pose(z))],
            ),
            Act::Precontact => b.call(
                i,
                skills::PRECONTACT,
                [
                    ("fixture_id", fixture.into()),
                    ("target_pose", fixture_pose(PRECONTACT_Z)),
                ],
            ),
            Act::Insert => b.call(
                i,
                skills::INSERT,
                [
                    ("part_id", part.into()),
                    ("fixture_id", fixture.into()),
                    ("target_pose", fixture_pose(INSERT_Z)),
                    ("contact_limits", ContactLimits::BASELINE.to_value()),
                ],
            ),
            Act::Retreat => b.call(
                i,
                skills::RETREAT,
                [
                    ("part_id", part.into()),
                    ("target_pose", fixture_pose(PRECONTACT_Z)),
                ],
            ),
            Act::Realign => b.call(
                i,
                skills::REALIGN,
                [
                    ("part_id", part.into()),
                    ("fixture_id", fixture.into()),
                    ("target_pose", fixture_pose(PRECONTACT_Z)),
                ],
            ),
            Act::Evaluate => b.call(
                i,
                skills::EVALUATE,
                [("part_id", part.into()), ("fixture_id", fixture.into())],
            ),
        }
    }
}

#[cfg(test)]
mod tests;
