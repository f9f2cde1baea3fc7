//! Arguments: declared types, units and ranges, contact limits under the cell's, objects and
//! frames that exist, and the task binding: parts and fixtures are the goal's, poses lie near
//! what the call names, orientations are normalized and within the cell's limits.

use nalgebra::{Isometry3, Point3, Vector3};
use serde_json::Value;

use guest_sdk::{Pose, SkillCall};
use policy::{ArgType, ArgumentSpec, Binding, SkillSpec};

use super::{Ctx, object_box};
use crate::fmt::fmt_m;
use crate::{Code, Finding, Verdict};

impl Ctx<'_> {
    pub(crate) fn arguments(
        &self,
        call: &SkillCall,
        spec: &SkillSpec,
        targets: &mut Vec<(String, Isometry3<f64>)>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        for name in call.arguments.keys() {
            if !spec.arguments.contains_key(name)
                && !crate::raw::FORGED_KEYS.contains(&name.as_str())
            {
                let mut f = Finding::new(
                    id,
                    Code::UnknownField,
                    format!("argument `{name}` is not declared for `{}`", spec.id()),
                );
                f.path = Some(format!("arguments.{name}"));
                fs.push(f);
            }
        }
        for (name, aspec) in &spec.arguments {
            match call.arguments.get(name) {
                None if aspec.required => {
                    let mut f = Finding::new(
                        id,
                        Code::MissingField,
                        format!("argument `{name}` is required by `{}`", spec.id()),
                    );
                    f.path = Some(format!("arguments.{name}"));
                    fs.push(f);
                }
                None => {}
                Some(v) => self.argument(call, name, aspec, v, targets, fs),
            }
        }
        self.near(call, spec, targets, fs);
    }

    fn argument(
        &self,
        call: &SkillCall,
        name: &str,
        aspec: &ArgumentSpec,
        v: &Value,
        targets: &mut Vec<(String, Isometry3<f64>)>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        let invalid = |fs: &mut Vec<Finding>, why: String| {
            let mut f = Finding::new(id, Code::InvalidValue, format!("argument `{name}`: {why}"));
            f.path = Some(format!("arguments.{name}"));
            fs.push(f);
        };
        match aspec.ty {
            ArgType::String => match v.as_str() {
                None => invalid(fs, "expected a string".to_owned()),
                Some(s) => {
                    if let Some(values) = &aspec.values
                        && !values.iter().any(|x| x == s)
                    {
                        invalid(
                            fs,
                            format!("`{s}` is not one of {}", crate::fmt::quoted_list(values)),
                        );
                    }
                }
            },
            ArgType::Number => {
                let (x, unit) = match v {
                    Value::Number(n) => (n.as_f64(), None),
                    Value::Object(m) => (
                        m.get("value").and_then(Value::as_f64),
                        m.get("unit").and_then(Value::as_str),
                    ),
                    _ => (None, None),
                };
                let Some(x) = x else {
                    invalid(fs, "expected a number or `{value, unit}`".to_owned());
                    return;
                };
                if let (Some(u), Some(declared)) = (unit, aspec.unit.as_deref())
                    && u != declared
                {
                    fs.push(Finding::new(
                        id,
                        Code::UnitMismatch,
                        format!("argument `{name}` is in `{u}`, the skill declares `{declared}`"),
                    ));
                    return;
                }
                let lo = aspec.min.unwrap_or(f64::NEG_INFINITY);
                let hi = aspec.max.unwrap_or(f64::INFINITY);
                if !(lo..=hi).contains(&x) {
                    fs.push(Finding::new(
                        id,
                        Code::ArgumentOutOfRange,
                        format!(
                            "argument `{name}` = {x} is outside [{lo}, {hi}]{}",
                            aspec
                                .unit
                                .as_deref()
                                .map(|u| format!(" {u}"))
                                .unwrap_or_default()
                        ),
                    ));
                }
            }
            ArgType::ObjectId => match v.as_str() {
                None => invalid(fs, "expected an object id".to_owned()),
                Some(obj) => {
                    self.object_argument(id, name, obj, self.is_physical(call), fs);
                    self.binding(id, name, aspec, obj, fs);
                }
            },
            ArgType::FrameId => match v.as_str() {
                None => invalid(fs, "expected a frame name".to_owned()),
                Some(fr) => {
                    if let Err(e) = self.frames.frame(fr) {
                        fs.push(Finding::new(
                            id,
                            Code::UnknownFrame,
                            format!("argument `{name}`: {}", e.message()),
                        ));
                    }
                    self.binding(id, name, aspec, fr, fs);
                }
            },
            ArgType::Pose => {
                let pose = match <Pose as serde::Deserialize>::deserialize(v) {
                    Ok(p) => p,
                    Err(e) => {
                        invalid(fs, format!("not a pose {{frame, unit, value[6]}}: {e}"));
                        return;
                    }
                };
                let declared = aspec.unit.as_deref().unwrap_or(Pose::UNIT_M_RAD);
                if pose.unit != declared {
                    fs.push(Finding::new(
                        id,
                        Code::UnitMismatch,
                        format!(
                            "argument `{name}` is in `{}`, the skill declares `{declared}`",
                            pose.unit
                        ),
                    ));
                    return;
                }
                match self.frames.pose(&pose) {
                    Ok(iso) => {
                        if self.orientation(id, name, &pose, &iso, fs) {
                            targets.push((name.to_owned(), iso));
                        }
                    }
                    Err(e) => fs.push(Finding::new(
                        id,
                        Code::UnknownFrame,
                        format!("argument `{name}`: {}", e.message()),
                    )),
                }
            }
            ArgType::ContactLimits => self.contact_limits(id, name, v, fs),
        }
    }

    fn object_argument(
        &self,
        id: Option<&str>,
        name: &str,
        obj: &str,
        physical: bool,
        fs: &mut Vec<Finding>,
    ) {
        let Some(o) = self.req.object(obj) else {
            fs.push(Finding::new(
                id,
                Code::UnknownObject,
                format!("argument `{name}`: object `{obj}` is not in the scene"),
            ));
            return;
        };
        let min = self.p.cell.min_identity_confidence;
        // Finite by the strict parser; at the threshold passes. A pure read (reobserve,
        // localize) of an uncertain object is how its identity gets settled, so only calls
        // that act on it are held to the threshold.
        if physical && o.identity_confidence < min {
            fs.push(Finding::new(
                id,
                Code::LowIdentityConfidence,
                format!(
                    "argument `{name}`: identity confidence of `{obj}` is {}, under the cell's {min}",
                    o.identity_confidence
                ),
            ));
        }
        if self.prohibited_ids.contains(&obj) {
            fs.push(Finding::new(
                id,
                Code::ProhibitedContact,
                format!("argument `{name}` names `{obj}`, which is under `no_contact`"),
            ));
        }
    }

    fn contact_limits(&self, id: Option<&str>, name: &str, v: &Value, fs: &mut Vec<Finding>) {
        let path = format!("arguments.{name}");
        let with_path = |mut f: Finding, field: &str| {
            f.path = Some(format!("{path}.{field}"));
            f
        };
        let Some(m) = v.as_object() else {
            let mut f = Finding::new(
                id,
                Code::InvalidValue,
                format!("argument `{name}`: expected `{{force_N, torque_Nm}}`"),
            );
            f.path = Some(path);
            fs.push(f);
            return;
        };
        for key in m.keys() {
            if key == "force_N" || key == "torque_Nm" {
                continue;
            }
            let f = if key.starts_with("force") || key.starts_with("torque") {
                Finding::new(
                    id,
                    Code::UnitMismatch,
                    format!(
                        "argument `{name}`: `{key}` is not in the cell's units (`force_N`, `torque_Nm`)"
                    ),
                )
            } else {
                Finding::new(
                    id,
                    Code::UnknownField,
                    format!("argument `{name}`: unknown field `{key}`"),
                )
            };
            fs.push(with_path(f, key));
        }
        let limits = self.p.cell.limits;
        for (key, limit, unit, code) in [
            ("force_N", limits.force_n, "N", Code::ForceLimitExceeded),
            (
                "torque_Nm",
                limits.torque_nm,
                "N·m",
                Code::TorqueLimitExceeded,
            ),
        ] {
            match m.get(key) {
                None => fs.push(with_path(
                    Finding::new(
                        id,
                        Code::MissingField,
                        format!("argument `{name}`: missing `{key}`"),
                    ),
                    key,
                )),
                Some(x) => match x.as_f64() {
                    Some(x) if x > 0.0 => {
                        if x > limit {
                            fs.push(Finding::new(
                                id,
                                code,
                                format!(
                                    "argument `{name}`: `{key}` = {x} {unit} exceeds the cell's limit {limit} {unit}"
                                ),
                            ));
                        }
                    }
                    _ => fs.push(with_path(
                        Finding::new(
                            id,
                            Code::InvalidValue,
                            format!("argument `{name}`: `{key}` must be a positive number"),
                        ),
                        key,
                    )),
                },
            }
        }
    }

    /// A goal-bound object or frame argument names the goal's part or fixture.
    fn binding(
        &self,
        id: Option<&str>,
        name: &str,
        aspec: &ArgumentSpec,
        value: &str,
        fs: &mut Vec<Finding>,
    ) {
        let Some(binds) = aspec.binds else {
            return;
        };
        let goal = match &self.goal {
            Ok(g) => g,
            Err(why) => {
                fs.push(Finding::with_verdict(
                    id,
                    Code::GoalMismatch,
                    Verdict::Unknown,
                    format!("argument `{name}`: {why}"),
                ));
                return;
            }
        };
        let (allowed, role): (Vec<&str>, &str) = match binds {
            Binding::GoalPart => (goal.part.into_iter().collect(), "part"),
            Binding::GoalFixture => (goal.fixture.into_iter().collect(), "fixture"),
            Binding::Goal => (
                goal.part.into_iter().chain(goal.fixture).collect(),
                "part or fixture",
            ),
        };
        if allowed.contains(&value) {
            return;
        }
        let named = if allowed.is_empty() {
            format!(
                "the goal `{}` names no {role}",
                self.req.task.goal.predicate
            )
        } else {
            format!(
                "the goal's {role} is {}",
                allowed
                    .iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(" or ")
            )
        };
        fs.push(Finding::new(
            id,
            Code::GoalMismatch,
            format!("argument `{name}` names `{value}`, but {named}"),
        ));
    }

    /// A whole pose: each rotation angle normalized to [-pi, pi], the tool's tilt within the
    /// cell's limit. Returns whether the pose is a usable motion target.
    fn orientation(
        &self,
        id: Option<&str>,
        name: &str,
        pose: &Pose,
        world: &Isometry3<f64>,
        fs: &mut Vec<Finding>,
    ) -> bool {
        let pi = std::f64::consts::PI;
        let angles = pose.value.get(3..6).unwrap_or(&[]);
        if let Some(a) = angles.iter().find(|a| !(-pi..=pi).contains(*a)) {
            let mut f = Finding::new(
                id,
                Code::InvalidValue,
                format!(
                    "argument `{name}`: rotation angle {a} rad is not normalized to [-pi, pi] (roll, pitch, yaw in radians)"
                ),
            );
            f.path = Some(format!("arguments.{name}.value"));
            fs.push(f);
            return false;
        }
        let z = world.rotation * Vector3::z();
        let tilt = z.z.clamp(-1.0, 1.0).acos();
        let max = self.p.cell.orientation.max_tilt_rad;
        if tilt > max + 1e-9 {
            fs.push(Finding::new(
                id,
                Code::ArgumentOutOfRange,
                format!(
                    "argument `{name}` tilts the tool {} rad from vertical, over the cell's {max} rad",
                    fmt_m(tilt)
                ),
            ));
        }
        true
    }

    /// Poses declared `near` an object or frame argument lie within the cell's reach of it and,
    /// for a fixture frame, are aligned with it: an insert written in another slot's frame, or
    /// turned 53 degrees off the fixture, does not bind to the fixture the call names.
    fn near(
        &self,
        call: &SkillCall,
        spec: &SkillSpec,
        targets: &[(String, Isometry3<f64>)],
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        let b = &self.p.cell.binding;
        for (name, target) in targets {
            let Some(near) = spec.arguments.get(name).and_then(|a| a.near.as_deref()) else {
                continue;
            };
            let Some(aspec) = spec.arguments.get(near) else {
                continue;
            };
            let Some(what) = call.arguments.get(near).and_then(Value::as_str) else {
                continue;
            };
            let at = Point3::from(target.translation.vector);
            match aspec.ty {
                ArgType::FrameId => {
                    // A frame that does not resolve is `unknown-frame` on the argument itself.
                    let Ok(frame) = self.frames.frame(what) else {
                        continue;
                    };
                    let d = (target.translation.vector - frame.translation.vector).norm();
                    if d > b.reach_m {
                        fs.push(Finding::new(
                            id,
                            Code::GoalMismatch,
                            format!(
                                "argument `{name}` lies {} m from fixture `{what}`, beyond the cell's {} m reach: it does not bind to the fixture the call names",
                                fmt_m(d),
                                b.reach_m
                            ),
                        ));
                    }
                    let turn = frame.rotation.angle_to(&target.rotation);
                    if turn > b.fixture_alignment_rad + 1e-9 {
                        fs.push(Finding::new(
                            id,
                            Code::GoalMismatch,
                            format!(
                                "argument `{name}` is turned {} rad from fixture `{what}`'s frame, over the cell's {} rad alignment",
                                fmt_m(turn),
                                b.fixture_alignment_rad
                            ),
                        ));
                    }
                }
                ArgType::ObjectId => {
                    let Some(o) = self.req.object(what) else {
                        continue;
                    };
                    let Ok(bx) = object_box(&self.frames, what, &o.pose, o.half_extents_m) else {
                        fs.push(Finding::with_verdict(
                            id,
                            Code::UnknownFrame,
                            Verdict::Unknown,
                            format!(
                                "argument `{name}`: object `{what}` cannot be placed, so the pose cannot be bound to it"
                            ),
                        ));
                        continue;
                    };
                    let d = bx.point_distance(&at);
                    if d > b.reach_m {
                        fs.push(Finding::new(
                            id,
                            Code::GoalMismatch,
                            format!(
                                "argument `{name}` lies {} m from object `{what}`, beyond the cell's {} m reach",
                                fmt_m(d),
                                b.reach_m
                            ),
                        ));
                    }
                    let turn = crate::geometry::turn_from_symmetric(
                        &bx.pose.rotation,
                        bx.half_extents,
                        &target.rotation,
                    );
                    if turn > b.object_alignment_rad + 1e-9 {
                        fs.push(Finding::new(
                            id,
                            Code::GoalMismatch,
                            format!(
                                "argument `{name}` is turned {} rad from every orientation in which object `{what}`'s box looks the same, over the cell's {} rad alignment: the part's shape does not admit it",
                                fmt_m(turn),
                                b.object_alignment_rad
                            ),
                        ));
                    }
                }
                _ => {}
            }
        }
    }
}
