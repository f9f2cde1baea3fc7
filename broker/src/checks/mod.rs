//! The checks, one module per family, all methods of [`Ctx`] (what the request and policies
//! say) driven call by call with a [`PlanState`] (what the plan's earlier calls did).

mod approvals;
mod arguments;
mod execution;
mod freshness;
mod geometry;
mod plan;
mod preconditions;
mod registry;

use std::collections::BTreeSet;

use nalgebra::Isometry3;

use guest_sdk::{PlanRequest, Pose, SkillCall};
use policy::{ArgType, Binding, GoalRole, Policies, SkillSpec};

use crate::geometry::{self as geo, FrameTable, WorldBox};
use crate::{Code, Finding, Verdict};

/// The prohibition predicate whose objects the broker keeps clear of.
pub const NO_CONTACT: &str = "no_contact";

pub(crate) struct Ctx<'a> {
    pub(crate) p: &'a Policies,
    pub(crate) req: &'a PlanRequest,
    pub(crate) frames: FrameTable,
    /// `no_contact` objects present in the scene, as world boxes (or why the pose fails).
    pub(crate) prohibited: Vec<Result<WorldBox, (String, String)>>,
    /// `no_contact` object ids that are not in the scene.
    pub(crate) prohibited_missing: Vec<&'a str>,
    pub(crate) prohibited_ids: Vec<&'a str>,
    pub(crate) obstacles: Vec<WorldBox>,
    /// The goal's part and fixture, by the registry's roles for its predicate (`Err`: why the
    /// goal cannot bind calls).
    pub(crate) goal: Result<Goal<'a>, String>,
}

/// The task goal's arguments by role.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Goal<'a> {
    pub(crate) part: Option<&'a str>,
    pub(crate) fixture: Option<&'a str>,
}

/// What the plan's earlier calls did, as the broker walks it.
/// Borrows from the policies, the request and the plan (`'s`, which they all outlive): the
/// walk allocates nothing per call for what it remembers.
pub(crate) struct PlanState<'s> {
    pub(crate) seen_keys: BTreeSet<&'s str>,
    /// Where the tool is before the next motion (`None`: unknown).
    pub(crate) pose: Option<Isometry3<f64>>,
    /// The part the tool carries before the next call.
    pub(crate) carried: Option<&'s str>,
    /// Earlier physical calls of this plan (call ids).
    pub(crate) physical: Vec<&'s str>,
    /// An earlier contact, irreversible or safety-critical call of this plan.
    pub(crate) contact_step: Option<&'s str>,
    /// Effects declared by earlier calls: (precondition, call id, calls since that moved).
    pub(crate) declared: Vec<(&'s str, &'s str, usize)>,
}

impl<'s> PlanState<'s> {
    pub(crate) fn new(ctx: &Ctx<'s>) -> Self {
        Self {
            seen_keys: BTreeSet::new(),
            pose: ctx.tool_pose(),
            carried: ctx.req.scene.held_object.as_deref(),
            physical: Vec::new(),
            contact_step: None,
            declared: Vec::new(),
        }
    }
}

impl<'a> Ctx<'a> {
    pub(crate) fn new(p: &'a Policies, req: &'a PlanRequest) -> Self {
        let frames = FrameTable::new(&req.scene.frames);
        let mut prohibited = Vec::new();
        let mut prohibited_missing = Vec::new();
        let mut prohibited_ids: Vec<&str> = Vec::new();
        for pr in req
            .task
            .prohibitions
            .iter()
            .filter(|p| p.predicate == NO_CONTACT)
        {
            for id in &pr.args {
                if prohibited_ids.contains(&id.as_str()) {
                    continue;
                }
                prohibited_ids.push(id);
                match req.object(id) {
                    None => prohibited_missing.push(id.as_str()),
                    Some(o) => prohibited.push(object_box(&frames, id, &o.pose, o.half_extents_m)),
                }
            }
        }
        let obstacles = p
            .cell
            .obstacles
            .iter()
            .map(|o| {
                let [x, y, z] = o.center_m;
                WorldBox::new(
                    &o.name,
                    geo::isometry(&[x, y, z, 0.0, 0.0, 0.0]),
                    o.half_extents_m,
                )
            })
            .collect();
        let goal = match p.registry.goal(&req.task.goal.predicate) {
            None => Err(format!(
                "goal predicate `{}` is not in the registry: what it binds cannot be shown",
                req.task.goal.predicate
            )),
            Some(spec) => {
                let mut g = Goal::default();
                for (role, arg) in spec.args.iter().zip(&req.task.goal.args) {
                    match role {
                        GoalRole::Part => g.part = Some(arg.as_str()),
                        GoalRole::Fixture => g.fixture = Some(arg.as_str()),
                    }
                }
                Ok(g)
            }
        };
        Self {
            p,
            req,
            frames,
            prohibited,
            prohibited_missing,
            prohibited_ids,
            obstacles,
            goal,
        }
    }

    /// The tool pose the scene reports, when it is usable (m-rad, resolvable frame).
    pub(crate) fn tool_pose(&self) -> Option<Isometry3<f64>> {
        let pose = self.req.scene.tool_pose.as_ref()?;
        if pose.unit != Pose::UNIT_M_RAD {
            return None;
        }
        let iso = self.frames.pose(pose).ok()?;
        (!geo::far(&nalgebra::Point3::from(iso.translation.vector))).then_some(iso)
    }

    pub(crate) fn spec(&self, call: &SkillCall) -> Option<&'a SkillSpec> {
        self.p.registry.skill(&call.skill.name, &call.skill.version)
    }

    /// Physical per the registry; a call of an unregistered skill counts as physical (it
    /// cannot be shown to be a pure read).
    pub(crate) fn is_physical(&self, call: &SkillCall) -> bool {
        self.spec(call).is_none_or(|s| s.side_effect.is_physical())
    }

    /// Physical per the registry, by skill name (an unregistered name counts as physical).
    pub(crate) fn is_physical_skill(&self, name: &str) -> bool {
        let mut versions = self.p.registry.versions(name).peekable();
        versions.peek().is_none() || versions.any(|s| s.side_effect.is_physical())
    }

    /// The call's argument of type `ty` that binds `binding` (or, without a binding, the first
    /// of that type), as a string.
    pub(crate) fn arg_of<'c>(
        &self,
        call: &'c SkillCall,
        spec: &SkillSpec,
        ty: ArgType,
        binding: Binding,
    ) -> Option<&'c str> {
        let mut named = spec
            .arguments
            .iter()
            .filter(|(_, a)| a.ty == ty)
            .collect::<Vec<_>>();
        named.sort_by_key(|(_, a)| a.binds != Some(binding));
        named
            .first()
            .and_then(|(n, _)| call.arguments.get(*n))
            .and_then(|v| v.as_str())
    }

    pub(crate) fn call_checks<'s>(
        &self,
        call: &'s SkillCall,
        state: &mut PlanState<'s>,
        fs: &mut Vec<Finding>,
    ) where
        'a: 's,
    {
        // Idempotency first: a key that already ran is judged by content before anything else
        // can pass the call.
        if !self.idempotency(call, state, fs) {
            return;
        }
        let id = Some(call.call_id.as_str());
        let spec = self.spec(call);
        self.registry(call, spec, fs);

        let mut args = Vec::new();
        let mut targets: Vec<(String, Isometry3<f64>)> = Vec::new();
        if let Some(spec) = spec {
            self.arguments(call, spec, &mut targets, &mut args);
        }
        let mut fresh = Vec::new();
        self.freshness(call, &mut fresh);

        let mut geom = Vec::new();
        let moves = spec.is_some_and(|s| s.arguments.values().any(|a| a.ty == ArgType::Pose));
        if moves {
            self.unplaceable_prohibitions(id, &mut geom);
        }
        for (arg, target) in &targets {
            self.motion(call, arg, target, state, &mut geom);
            state.pose = Some(*target);
        }
        let path_clear = geom.iter().all(|f| f.verdict == Verdict::Pass);

        // Reported after the geometry: a `clear_path` precondition unmet because the sweep
        // found a contact is the consequence; the contact is the cause.
        let mut pre = Vec::new();
        if let Some(spec) = spec {
            self.preconditions(call, spec, state, path_clear, &mut pre);
        }
        fs.append(&mut args);
        fs.append(&mut fresh);
        fs.append(&mut geom);
        fs.append(&mut pre);
        if let Some(spec) = spec {
            self.approvals(call, spec, fs);
        }
        self.execution(call, fs);

        // What this call leaves for the next one.
        let physical = self.is_physical(call);
        if physical {
            for d in &mut state.declared {
                d.2 += 1;
            }
            state.physical.push(&call.call_id);
        }
        if let Some(spec) = spec {
            for e in &spec.effects {
                state.declared.push((e, &call.call_id, 0));
            }
            if spec.needs_observed_preconditions() && state.contact_step.is_none() {
                state.contact_step = Some(&call.call_id);
            }
            if spec.effects.iter().any(|e| e == "part_grasp_verified")
                && let Some(part) = self.arg_of(call, spec, ArgType::ObjectId, Binding::GoalPart)
            {
                state.carried = Some(part);
            }
        }
        if moves && targets.is_empty() {
            // The motion's end could not be resolved: where the tool is next is unknown.
            state.pose = None;
        }
    }

    fn unplaceable_prohibitions(&self, id: Option<&str>, fs: &mut Vec<Finding>) {
        for missing in &self.prohibited_missing {
            fs.push(Finding::with_verdict(
                id,
                Code::UnknownObject,
                Verdict::Unknown,
                format!(
                    "prohibited object `{missing}` is not in the scene: clearance cannot be checked"
                ),
            ));
        }
        for p in &self.prohibited {
            if let Err((obj, why)) = p {
                fs.push(Finding::with_verdict(
                    id,
                    Code::UnknownFrame,
                    Verdict::Unknown,
                    format!("prohibited object `{obj}` cannot be placed: {why}"),
                ));
            }
        }
    }
}

/// An object's world box, or why its pose does not resolve.
pub(crate) fn object_box(
    frames: &FrameTable,
    id: &str,
    pose: &Pose,
    half_extents: [f64; 3],
) -> Result<WorldBox, (String, String)> {
    if pose.unit != Pose::UNIT_M_RAD {
        return Err((
            id.to_owned(),
            format!("its pose is in `{}`, not `m-rad`", pose.unit),
        ));
    }
    frames
        .pose(pose)
        .map(|iso| WorldBox::new(id, iso, half_extents))
        .map_err(|e| (id.to_owned(), e.message()))
}
