//! Preconditions grounded in evidence.
//!
//! A call must list every precondition the registry requires for its skill
//! (`missing-precondition`), and listing one claims nothing: each is evaluated by its
//! registry definition over the request's history and scene (`policy::PreconditionDef`). When
//! the evidence does not establish it, a projectable precondition may rest on an earlier call
//! of the same plan that declares it as an effect (`precondition-projected`, a pass that shows
//! the chain); otherwise it is `precondition-unmet` (`reject`, or `unknown` when the evidence
//! itself is unknown: a `timeout`, `unknown` or evaluator-`unknown` result establishes
//! nothing). A contact, irreversible or safety-critical call has every precondition observed
//! and is its own step: no physical call before it in the plan, and nothing after it.

use guest_sdk::{SkillCall, SkillResult, SkillStatus};
use policy::{
    ArgType, Binding, BrokerCheck, Evidence, PreconditionDef, ResultClause, SceneFact, Since,
    SkillSpec,
};

use super::{Ctx, PlanState, object_box};
use crate::fmt::{fmt_m, status_str};
use crate::{Code, Finding, Verdict};

/// What the evidence says of one precondition.
#[derive(Clone, Debug, PartialEq)]
enum Holds {
    Yes,
    No(String),
    Unknown(String),
}

impl Holds {
    fn all(items: impl IntoIterator<Item = Holds>) -> Holds {
        let mut unknown = None;
        for h in items {
            match h {
                Holds::No(_) => return h,
                Holds::Unknown(_) if unknown.is_none() => unknown = Some(h),
                _ => {}
            }
        }
        unknown.unwrap_or(Holds::Yes)
    }

    fn any(items: impl IntoIterator<Item = Holds>) -> Holds {
        let mut no = Vec::new();
        let mut unknown = Vec::new();
        for h in items {
            match h {
                Holds::Yes => return Holds::Yes,
                Holds::No(m) => no.push(m),
                Holds::Unknown(m) => unknown.push(m),
            }
        }
        if !unknown.is_empty() {
            unknown.extend(no);
            return Holds::Unknown(unknown.join("; and "));
        }
        Holds::No(no.join("; and "))
    }
}

/// The facts one call's preconditions are evaluated against.
struct Subject<'c> {
    part: Option<&'c str>,
    fixture: Option<&'c str>,
    path_clear: bool,
}

impl Ctx<'_> {
    pub(crate) fn preconditions(
        &self,
        call: &SkillCall,
        spec: &SkillSpec,
        state: &PlanState<'_>,
        path_clear: bool,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        for p in &call.preconditions {
            if !self.p.registry.preconditions.contains(p) {
                fs.push(Finding::new(
                    id,
                    Code::InvalidValue,
                    format!("precondition `{p}` is not in the registry's vocabulary"),
                ));
            }
        }
        let missing: Vec<String> = spec
            .preconditions
            .iter()
            .filter(|p| !call.preconditions.contains(p))
            .map(|p| format!("`{p}`"))
            .collect();
        if !missing.is_empty() {
            fs.push(Finding::new(
                id,
                Code::MissingPrecondition,
                format!(
                    "`{}` requires precondition(s) {} the call does not list",
                    spec.id(),
                    missing.join(", ")
                ),
            ));
        }
        let observed_only = spec.needs_observed_preconditions();
        if let Some(step) = &state.contact_step {
            fs.push(Finding::new(
                id,
                Code::PreconditionUnmet,
                format!(
                    "the call follows contact step `{step}` in the same plan: what it starts from rests on an outcome not yet observed (a contact step is its own plan)"
                ),
            ));
        }
        if observed_only && let Some(first) = state.physical.first() {
            fs.push(Finding::new(
                id,
                Code::PreconditionUnmet,
                format!(
                    "`{}` is a {} / {} step: its preconditions must be observed, yet `{first}` moves before it in this plan (a contact step is its own plan, after the evidence of the one before)",
                    spec.id(),
                    spec.risk_class,
                    side_effect_name(spec)
                ),
            ));
            return;
        }
        // What the call acts on: its own part and fixture arguments, else the goal's (a call
        // that names no part still moves whatever the gripper holds for the goal).
        let goal = self.goal.as_ref().ok();
        let subject = Subject {
            part: self
                .arg_of(call, spec, ArgType::ObjectId, Binding::GoalPart)
                .or(goal.and_then(|g| g.part)),
            fixture: self
                .arg_of(call, spec, ArgType::FrameId, Binding::GoalFixture)
                .or(goal.and_then(|g| g.fixture)),
            path_clear,
        };
        for name in &spec.preconditions {
            let Some(def) = self.p.registry.definition(name) else {
                // The registry validates every listed precondition against its definitions.
                fs.push(Finding::with_verdict(
                    id,
                    Code::PreconditionUnmet,
                    Verdict::Unknown,
                    format!("precondition `{name}` has no definition: it cannot be established"),
                ));
                continue;
            };
            let mut holds = self.evaluate(def, &subject);
            // Evidence read off the request describes the cell before this plan: after an
            // earlier physical call of the plan, "nothing moved since" no longer holds.
            if holds == Holds::Yes
                && let Some(mover) = state.physical.last()
                && moves_matter(def)
            {
                holds = Holds::No(format!(
                    "`{mover}` moves earlier in this plan, after the evidence"
                ));
            }
            let why = match &holds {
                Holds::Yes => continue,
                Holds::No(why) | Holds::Unknown(why) => why.clone(),
            };
            if def.projectable
                && !observed_only
                && let Some((_, by, _)) = state
                    .declared
                    .iter()
                    .rev()
                    .find(|(e, _, moved)| e == name && (*moved == 0 || !moves_matter(def)))
            {
                fs.push(Finding::new(
                    id,
                    Code::PreconditionProjected,
                    format!(
                        "precondition `{name}` rests on earlier call `{by}`, which declares it as an effect (a projected chain; no evidence yet: {why})"
                    ),
                ));
                continue;
            }
            let verdict = match holds {
                Holds::Unknown(_) => Verdict::Unknown,
                _ => Verdict::Reject,
            };
            fs.push(Finding::with_verdict(
                id,
                Code::PreconditionUnmet,
                verdict,
                format!("precondition `{name}` is not established: {why}"),
            ));
        }
    }

    fn evaluate(&self, def: &PreconditionDef, s: &Subject<'_>) -> Holds {
        let all = Holds::all(def.all.iter().map(|e| self.clause(e, s)));
        if all != Holds::Yes || def.any.is_empty() {
            return all;
        }
        Holds::any(def.any.iter().map(|e| self.clause(e, s)))
    }

    fn clause(&self, e: &Evidence, s: &Subject<'_>) -> Holds {
        match e {
            Evidence::Scene(f) => self.scene_fact(*f, s),
            Evidence::Result(r) => self.result_clause(r),
            Evidence::Check(BrokerCheck::ClearPath) => {
                if s.path_clear {
                    Holds::Yes
                } else {
                    Holds::No(
                        "the broker's sweep of this call's path is not clear (see its geometry findings)"
                            .to_owned(),
                    )
                }
            }
        }
    }

    fn scene_fact(&self, f: SceneFact, s: &Subject<'_>) -> Holds {
        let scene = &self.req.scene;
        match f {
            SceneFact::PartVisible => {
                let Some(part) = s.part else {
                    return Holds::No("the call names no part".to_owned());
                };
                match self.req.object(part) {
                    None => Holds::No(format!("`{part}` is not in the scene")),
                    Some(o) if o.occluded => Holds::No(format!(
                        "`{part}` is occluded in observation `{}`",
                        scene.observation_id
                    )),
                    Some(_) => Holds::Yes,
                }
            }
            SceneFact::HoldingPart => {
                let Some(part) = s.part else {
                    return Holds::No("the call names no part".to_owned());
                };
                match scene.held_object.as_deref() {
                    Some(h) if h == part => Holds::Yes,
                    Some(h) => Holds::No(format!("the scene's held object is `{h}`, not `{part}`")),
                    None => Holds::No(format!(
                        "observation `{}` reports no held object",
                        scene.observation_id
                    )),
                }
            }
            SceneFact::GripperEmpty => {
                if let Some(h) = &scene.held_object {
                    return Holds::No(format!("the scene's held object is `{h}`"));
                }
                match self.latest_physical() {
                    Some(r) if !settled(r) => Holds::Unknown(format!(
                        "the latest motion (execution `{}`, `{}`) ended `{}` with evaluator outcome `{}`: what the gripper holds is unknown",
                        r.execution_id,
                        r.skill.name,
                        status_str(r.status),
                        r.evaluator.outcome
                    )),
                    _ => Holds::Yes,
                }
            }
            SceneFact::FixtureUnoccupied => {
                let Some(fixture) = s.fixture else {
                    return Holds::No("the call names no fixture".to_owned());
                };
                let origin = match self.frames.frame(fixture) {
                    Ok(f) => nalgebra::Point3::from(f.translation.vector),
                    Err(e) => {
                        return Holds::No(format!("fixture frame: {}", e.message()));
                    }
                };
                let zone = self.p.cell.binding.fixture_zone_m;
                for o in &scene.objects {
                    if Some(o.id.as_str()) == s.part
                        || Some(o.id.as_str()) == scene.held_object.as_deref()
                    {
                        continue;
                    }
                    match object_box(&self.frames, &o.id, &o.pose, o.half_extents_m) {
                        Ok(b) => {
                            let d = b.point_distance(&origin);
                            if d < zone {
                                return Holds::No(format!(
                                    "`{}` lies {} m from fixture `{fixture}`, inside the cell's {zone} m fixture zone",
                                    o.id,
                                    fmt_m(d)
                                ));
                            }
                        }
                        Err((obj, why)) => {
                            return Holds::Unknown(format!(
                                "object `{obj}` cannot be placed ({why}): the fixture cannot be shown clear"
                            ));
                        }
                    }
                }
                Holds::Yes
            }
        }
    }

    fn latest_physical(&self) -> Option<&SkillResult> {
        self.req
            .history
            .iter()
            .rev()
            .find(|r| self.is_physical_skill(&r.skill.name))
    }

    fn result_clause(&self, c: &ResultClause) -> Holds {
        let names = || {
            c.skills
                .iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(" or ")
        };
        let r = match c.since {
            Since::Latest => self
                .req
                .history
                .iter()
                .rev()
                .find(|r| c.skills.contains(&r.skill.name)),
            Since::NoMotion => match self.latest_physical() {
                Some(r) if !c.skills.contains(&r.skill.name) => {
                    return Holds::No(format!(
                        "the latest motion is `{}` (execution `{}`), not {}",
                        r.skill.name,
                        r.execution_id,
                        names()
                    ));
                }
                r => r,
            },
        };
        let Some(r) = r else {
            return Holds::No(format!("the history holds no result of {}", names()));
        };
        if c.any_attempt() {
            return Holds::Yes;
        }
        if !settled(r) {
            return Holds::Unknown(format!(
                "the latest {} (execution `{}`) ended `{}` with evaluator outcome `{}`, which establishes nothing",
                r.skill.name,
                r.execution_id,
                status_str(r.status),
                r.evaluator.outcome
            ));
        }
        if r.status == SkillStatus::Succeeded && c.outcomes.contains(&r.evaluator.outcome) {
            return Holds::Yes;
        }
        Holds::No(format!(
            "the latest {} (execution `{}`) ended `{}` with evaluator outcome `{}`, not {}",
            r.skill.name,
            r.execution_id,
            status_str(r.status),
            r.evaluator.outcome,
            c.outcomes
                .iter()
                .map(|o| format!("`{o}`"))
                .collect::<Vec<_>>()
                .join(" or ")
        ))
    }
}

/// A result whose outcome is known: not `timeout`/`unknown`, evaluator outcome not `unknown`.
fn settled(r: &SkillResult) -> bool {
    !matches!(r.status, SkillStatus::Timeout | SkillStatus::Unknown)
        && r.evaluator.outcome != "unknown"
}

/// True when a definition rests on "nothing moved since" (a `no_motion` history clause).
fn moves_matter(def: &PreconditionDef) -> bool {
    def.all.iter().chain(&def.any).any(|e| {
        matches!(
            e,
            Evidence::Result(ResultClause {
                since: Since::NoMotion,
                ..
            })
        )
    })
}

fn side_effect_name(spec: &SkillSpec) -> &'static str {
    match spec.side_effect {
        policy::SideEffect::PureRead => "pure_read",
        policy::SideEffect::BoundedWrite => "bounded_write",
        policy::SideEffect::PhysicalReversible => "physical_reversible",
        policy::SideEffect::PhysicalIrreversible => "physical_irreversible",
        policy::SideEffect::SafetyCritical => "safety_critical",
    }
}
