//! The little geometry a planner needs: frames to world, and how close a straight path comes to
//! an object's box.
//!
//! Poses are `[x, y, z, roll, pitch, yaw]` in metres and radians, fixed-axis roll-pitch-yaw
//! (`R = Rz(yaw)·Ry(pitch)·Rx(roll)`), expressed in a named frame that resolves through the
//! request's frame list to `world`.

use guest_sdk::{PlanRequest, Pose, SceneObject};

/// A point or vector in metres.
pub type Vec3 = [f64; 3];

/// A rigid transform: rotation (row-major) then translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iso {
    /// Rotation matrix, row-major.
    pub r: [[f64; 3]; 3],
    /// Translation, metres.
    pub t: Vec3,
}

impl Iso {
    /// The identity.
    pub const IDENTITY: Iso = Iso {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// From `[x, y, z, roll, pitch, yaw]`.
    pub fn from_xyzrpy(v: &[f64; 6]) -> Iso {
        let (sr, cr) = v[3].sin_cos();
        let (sp, cp) = v[4].sin_cos();
        let (sy, cy) = v[5].sin_cos();
        Iso {
            r: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
            t: [v[0], v[1], v[2]],
        }
    }

    /// `self ∘ other`.
    pub fn then(&self, other: &Iso) -> Iso {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = (0..3).map(|k| self.r[i][k] * other.r[k][j]).sum();
            }
        }
        Iso {
            r,
            t: self.apply(other.t),
        }
    }

    /// Maps a point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        let mut out = self.t;
        for (i, o) in out.iter_mut().enumerate() {
            *o += (0..3).map(|k| self.r[i][k] * p[k]).sum::<f64>();
        }
        out
    }

    /// Maps a world point into this transform's local frame.
    pub fn inverse_apply(&self, p: Vec3) -> Vec3 {
        let d = sub(p, self.t);
        let mut out = [0.0; 3];
        for (j, o) in out.iter_mut().enumerate() {
            *o = (0..3).map(|k| self.r[k][j] * d[k]).sum();
        }
        out
    }

    /// Yaw of the rotation (about world z), radians.
    pub fn yaw(&self) -> f64 {
        self.r[1][0].atan2(self.r[0][0])
    }
}

/// `a − b`.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Euclidean norm.
pub fn norm(a: Vec3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The world transform of frame `name` (`world` is the root); `None` if it does not resolve.
pub fn frame_to_world(req: &PlanRequest, name: &str) -> Option<Iso> {
    let mut chain = Vec::new();
    let mut at = name;
    // Frame lists are short; a chain longer than the list is a cycle.
    for _ in 0..=req.scene.frames.len() {
        if at == "world" {
            let mut iso = Iso::IDENTITY;
            for f in chain.iter().rev() {
                iso = iso.then(f);
            }
            return Some(iso);
        }
        let frame = req.frame(at)?;
        chain.push(Iso::from_xyzrpy(&frame.pose.value));
        at = frame.pose.frame.as_str();
    }
    None
}

/// A pose resolved to the world frame.
pub fn pose_to_world(req: &PlanRequest, pose: &Pose) -> Option<Iso> {
    Some(frame_to_world(req, &pose.frame)?.then(&Iso::from_xyzrpy(&pose.value)))
}

/// The world position of a point given in a named frame.
pub fn point_in(req: &PlanRequest, frame: &str, local: Vec3) -> Option<Vec3> {
    Some(frame_to_world(req, frame)?.apply(local))
}

/// An object's box in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldBox {
    /// The box's pose in the world.
    pub pose: Iso,
    /// Half extents, metres.
    pub half: Vec3,
}

impl WorldBox {
    /// The box of a scene object, if its frame resolves.
    pub fn of(req: &PlanRequest, obj: &SceneObject) -> Option<WorldBox> {
        Some(WorldBox {
            pose: pose_to_world(req, &obj.pose)?,
            half: obj.half_extents_m,
        })
    }

    /// Distance from a world point to the box (0 inside).
    pub fn distance(&self, p: Vec3) -> f64 {
        let l = self.pose.inverse_apply(p);
        let d = [
            (l[0].abs() - self.half[0]).max(0.0),
            (l[1].abs() - self.half[1]).max(0.0),
            (l[2].abs() - self.half[2]).max(0.0),
        ];
        norm(d)
    }

    /// Smallest distance from the straight segment `a → b` to the box.
    ///
    /// The distance from a point moving along a line to a convex set is convex in the line
    /// parameter, so a ternary search finds the minimum.
    pub fn segment_distance(&self, a: Vec3, b: Vec3) -> f64 {
        let at = |t: f64| {
            self.distance([
                a[0] + (b[0] - a[0]) * t,
                a[1] + (b[1] - a[1]) * t,
                a[2] + (b[2] - a[2]) * t,
            ])
        };
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        for _ in 0..80 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if at(m1) <= at(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        at(0.0).min(at(1.0)).min(at((lo + hi) / 2.0))
    }

    /// Top of the box (highest world z of its corners).
    pub fn top_z(&self) -> f64 {
        let mut top = f64::MIN;
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    let c =
                        self.pose
                            .apply([sx * self.half[0], sy * self.half[1], sz * self.half[2]]);
                    top = top.max(c[2]);
                }
            }
        }
        top
    }
}

/// The objects the task says must not be touched (`no_contact(OBJ)`) that the scene shows.
pub fn prohibited_objects(req: &PlanRequest) -> Vec<&SceneObject> {
    req.task
        .prohibitions
        .iter()
        .filter(|p| p.predicate == "no_contact")
        .flat_map(|p| p.args.iter())
        .filter_map(|id| req.object(id))
        .collect()
}

/// Clearance the bundled planners keep from a prohibited object while carrying `part`: the
/// cell's 0.02 m margin, the part's bounding radius, and 0.01 m to spare.
pub fn carry_clearance(part: &SceneObject) -> f64 {
    0.02 + norm(part.half_extents_m) + 0.01
}

/// The first prohibited object a path through `points` comes closer to than `clearance`.
pub fn first_violation<'r>(
    req: &PlanRequest,
    prohibited: &[&'r SceneObject],
    points: &[Vec3],
    clearance: f64,
) -> Option<&'r SceneObject> {
    prohibited.iter().copied().find(|obj| {
        let Some(b) = WorldBox::of(req, obj) else {
            return false;
        };
        points
            .windows(2)
            .any(|w| matches!(w, [a, c] if b.segment_distance(*a, *c) < clearance))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bx(center: Vec3, half: Vec3, yaw: f64) -> WorldBox {
        WorldBox {
            pose: Iso::from_xyzrpy(&[center[0], center[1], center[2], 0.0, 0.0, yaw]),
            half,
        }
    }

    #[test]
    fn point_distance_to_box() {
        let b = bx([0.0, 0.0, 0.0], [0.1, 0.1, 0.1], 0.0);
        assert_eq!(b.distance([0.0, 0.0, 0.0]), 0.0);
        assert!((b.distance([0.3, 0.0, 0.0]) - 0.2).abs() < 1e-12);
        assert!((b.distance([0.2, 0.2, 0.1]) - 2f64.sqrt() * 0.1).abs() < 1e-12);
    }

    #[test]
    fn rotated_box_uses_its_own_axes() {
        let b = bx(
            [0.0, 0.0, 0.0],
            [0.5, 0.01, 0.01],
            std::f64::consts::FRAC_PI_2,
        );
        // Long axis now along world y.
        assert!(b.distance([0.0, 0.4, 0.0]) < 1e-9);
        assert!(b.distance([0.4, 0.0, 0.0]) > 0.38);
    }

    #[test]
    fn segment_through_box_has_zero_distance() {
        let b = bx([0.5, 0.0, 0.2], [0.01, 0.2, 0.01], 0.0);
        assert!(b.segment_distance([0.2, 0.0, 0.2], [0.8, 0.0, 0.2]) < 1e-9);
        let above = b.segment_distance([0.2, 0.0, 0.4], [0.8, 0.0, 0.4]);
        assert!((above - 0.19).abs() < 1e-6, "{above}");
    }

    #[test]
    fn chained_frames_resolve() {
        let mut req: PlanRequest =
            guest_sdk::from_json_str(include_str!("../../testkit/src/contract_example.json"))
                .unwrap();
        req.scene.frames.push(guest_sdk::Frame {
            name: "slot-1".into(),
            parent: "jig-left".into(),
            pose: Pose::m_rad(
                "jig-left",
                [0.1, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
            ),
        });
        let p = point_in(&req, "slot-1", [0.1, 0.0, 0.0]).unwrap();
        assert!(
            (p[0] - 0.6).abs() < 1e-9 && (p[1] - 0.3).abs() < 1e-9 && (p[2] - 0.1).abs() < 1e-9,
            "{p:?}"
        );
        assert!(frame_to_world(&req, "nowhere").is_none());
    }
}
