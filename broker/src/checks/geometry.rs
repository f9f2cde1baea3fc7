//! Geometry of one motion: the target inside the workspace, and the tool body plus any carried
//! part, at the target and swept along the straight approach from where the tool is, kept
//! clear of every `no_contact` object (by the cell's margin) and out of every static obstacle.
//! No start pose is `start-pose-unknown`, never a pass.

use nalgebra::{Isometry3, Point3};

use guest_sdk::SkillCall;

use super::{Ctx, PlanState};
use crate::fmt::{fmt_m, fmt_point, fmt3};
use crate::geometry::{self as geo, Body, DISTANCE_TOLERANCE_M, WorldBox};
use crate::{Code, Finding, Verdict};

impl Ctx<'_> {
    /// The bodies that move with the tool for this call: the tool, and the carried part.
    fn bodies(&self, id: Option<&str>, state: &PlanState<'_>, fs: &mut Vec<Finding>) -> Vec<Body> {
        let mut bodies = vec![Body::new("tool", self.p.cell.tool_half_extents_m)];
        if let Some(part) = state.carried {
            match self.req.object(part) {
                Some(o) => bodies.push(Body::new(part, o.half_extents_m)),
                None => fs.push(Finding::with_verdict(
                    id,
                    Code::UnknownObject,
                    Verdict::Unknown,
                    format!(
                        "the carried part `{part}` is not in the scene: its body cannot be swept"
                    ),
                )),
            }
        }
        bodies
    }

    pub(crate) fn motion(
        &self,
        call: &SkillCall,
        arg: &str,
        target: &Isometry3<f64>,
        state: &PlanState<'_>,
        fs: &mut Vec<Finding>,
    ) {
        let id = Some(call.call_id.as_str());
        let at = Point3::from(target.translation.vector);
        let ws = &self.p.cell.workspace;
        if !geo::inside_box(&at, &ws.min_m, &ws.max_m) {
            fs.push(Finding::new(
                id,
                Code::OutsideWorkspace,
                format!(
                    "argument `{arg}` resolves to {} in world, outside the workspace {}..{}",
                    fmt_point(&at),
                    fmt3(&ws.min_m),
                    fmt3(&ws.max_m)
                ),
            ));
        }
        // parry works in f32: a coordinate beyond GEOMETRY_LIMIT_M is no place in any cell and
        // may not survive the conversion (1e151 becomes inf, and parry asserts). Such a point is
        // refused here and its geometry is not computed; never a silent pass.
        if geo::far(&at) {
            fs.push(Finding::new(
                id,
                Code::OutsideWorkspace,
                format!(
                    "argument `{arg}` resolves to {} in world, beyond {} m of the cell origin: its geometry cannot be checked",
                    fmt_point(&at),
                    geo::GEOMETRY_LIMIT_M
                ),
            ));
            return;
        }
        let start = match state.pose {
            Some(p) => Some(p),
            None => {
                fs.push(Finding::new(
                    id,
                    Code::StartPoseUnknown,
                    format!(
                        "the motion to argument `{arg}` has no start pose (no usable `scene.tool_pose`, no earlier call of this plan ends anywhere): its approach cannot be checked"
                    ),
                ));
                None
            }
        };
        let bodies = self.bodies(id, state, fs);
        let margin = ws.clearance_margin_m;
        let prohibited: Vec<&WorldBox> = self.prohibited.iter().flatten().collect();
        for b in prohibited {
            self.body_vs_box(id, arg, &bodies, start.as_ref(), target, b, margin, fs);
        }
        for b in &self.obstacles {
            self.body_vs_box(id, arg, &bodies, start.as_ref(), target, b, 0.0, fs);
        }
    }

    /// One box against every moving body: at the target (within `clearance`) and along the
    /// approach. `clearance` 0 is an obstacle (`collision`), otherwise a `no_contact` object.
    #[allow(clippy::too_many_arguments)]
    fn body_vs_box(
        &self,
        id: Option<&str>,
        arg: &str,
        bodies: &[Body],
        start: Option<&Isometry3<f64>>,
        target: &Isometry3<f64>,
        b: &WorldBox,
        clearance: f64,
        fs: &mut Vec<Finding>,
    ) {
        let obstacle = clearance == 0.0;
        let at = Point3::from(target.translation.vector);
        // Broad phase: a box farther from the tool centre than the body's radius plus the
        // clearance cannot be reached at the target.
        let reach = b.bound_gap_to_segment(&at, &at).max(0.0);
        for body in bodies {
            let d = if reach > body.radius() + clearance + DISTANCE_TOLERANCE_M {
                reach - body.radius()
            } else {
                body.distance_at(target, b)
            };
            let inside = if obstacle {
                d < DISTANCE_TOLERANCE_M
            } else {
                d < clearance - DISTANCE_TOLERANCE_M
            };
            if inside {
                let (code, m) = if obstacle {
                    (
                        Code::Collision,
                        format!(
                            "argument `{arg}` at {}: the {} enters static obstacle `{}`",
                            fmt_point(&at),
                            body_name(body),
                            b.name
                        ),
                    )
                } else {
                    (
                        Code::ProhibitedContact,
                        format!(
                            "argument `{arg}` at {}: the {} is {} m from `{}`, under the {clearance} m margin",
                            fmt_point(&at),
                            body_name(body),
                            fmt_m(d),
                            b.name
                        ),
                    )
                };
                fs.push(Finding::new(id, code, m));
                return;
            }
            if let Some(from) = start
                && body.sweep_hits(from, target, b, clearance)
            {
                let a = Point3::from(from.translation.vector);
                let (code, m) = if obstacle {
                    (
                        Code::Collision,
                        format!(
                            "the approach from {} to argument `{arg}` at {}: the {} passes through static obstacle `{}`",
                            fmt_point(&a),
                            fmt_point(&at),
                            body_name(body),
                            b.name
                        ),
                    )
                } else {
                    (
                        Code::ProhibitedContact,
                        format!(
                            "the approach from {} to argument `{arg}` at {}: the {} passes within the {clearance} m margin of `{}`",
                            fmt_point(&a),
                            fmt_point(&at),
                            body_name(body),
                            b.name
                        ),
                    )
                };
                fs.push(Finding::new(id, code, m));
                return;
            }
        }
    }
}

fn body_name(b: &Body) -> String {
    if b.name == "tool" {
        "tool body".to_owned()
    } else {
        format!("carried part `{}`", b.name)
    }
}
