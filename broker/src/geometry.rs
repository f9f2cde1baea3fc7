//! Frames, poses and distance queries (nalgebra 0.34 + parry3d 0.25).
//!
//! Poses are `[x, y, z, roll, pitch, yaw]` in metres and radians, fixed-axis roll-pitch-yaw
//! (`R = Rz(yaw)·Ry(pitch)·Rx(roll)`). A frame resolves to `world` by chaining its `parent`;
//! its pose must be expressed in that parent. Frame composition is done in `f64`.
//!
//! Distances: a target is a point (the tool centre), an approach is the straight segment
//! from the previous pose to the target. Both are moved into the box's own frame in `f64`
//! first (so the `f32` values parry sees are small and precise), then
//! - point vs box: parry's exact [`PointQuery`] on a solid [`Cuboid`];
//! - segment vs box: parry's [`query::distance`] on a [`Segment`] and a [`Cuboid`], which
//!   runs GJK on the two polytopes and converges to the exact distance (up to `f32`
//!   rounding); it is not a sampled sweep, so no thin slice of the box can be stepped over.
//!
//! Comparisons allow [`DISTANCE_TOLERANCE_M`] for `f32` rounding: a distance exactly at the
//! margin passes, one 10 µm or more inside it fails.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::query::{self, PointQuery};
use parry3d::shape::{Cuboid, Segment};

use guest_sdk::{Frame, Pose};

/// Largest coordinate magnitude the geometry checks compute with, metres. Far beyond any cell;
/// small enough that `f32` keeps it finite and parry's GJK converges.
pub const GEOMETRY_LIMIT_M: f64 = 1.0e4;

/// True when a coordinate of `p` is not finite or beyond [`GEOMETRY_LIMIT_M`].
pub fn far(p: &Point3<f64>) -> bool {
    p.iter().any(|c| c.is_nan() || c.abs() > GEOMETRY_LIMIT_M)
}

/// Rounding allowance for parry's `f32` distances, metres (10 µm).
///
/// A clearance `d` passes when `d ≥ margin − DISTANCE_TOLERANCE_M`; an obstacle is entered
/// when `d < DISTANCE_TOLERANCE_M`. The boundary tests step by 1 mm, a hundred times more.
pub const DISTANCE_TOLERANCE_M: f64 = 1e-5;

/// Allowance for `f64` rounding when comparing a world position with the workspace box,
/// metres (1 nm).
pub const WORKSPACE_TOLERANCE_M: f64 = 1e-9;

/// Why a frame or pose does not resolve to `world`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FrameProblem {
    /// No frame of that name in the request.
    Unknown(String),
    /// The name is defined more than once.
    Duplicate(String),
    /// The parent chain returns to itself.
    Cycle(String),
    /// The frame's pose is expressed in a frame other than its parent.
    NotInParent {
        /// The frame.
        frame: String,
        /// Its declared parent.
        parent: String,
        /// The frame its pose is expressed in.
        expressed_in: String,
    },
    /// A frame's pose uses a unit other than `m-rad`.
    Unit {
        /// The frame.
        frame: String,
        /// The unit found.
        unit: String,
    },
}

impl FrameProblem {
    /// One-line reason.
    pub fn message(&self) -> String {
        match self {
            FrameProblem::Unknown(n) => format!("frame `{n}` is not in the request's frames"),
            FrameProblem::Duplicate(n) => format!("frame `{n}` is defined more than once"),
            FrameProblem::Cycle(n) => format!("frame `{n}` has a parent cycle"),
            FrameProblem::NotInParent {
                frame,
                parent,
                expressed_in,
            } => format!(
                "frame `{frame}` has parent `{parent}` but its pose is expressed in `{expressed_in}`"
            ),
            FrameProblem::Unit { frame, unit } => {
                format!("frame `{frame}` pose is in `{unit}`, not `m-rad`")
            }
        }
    }
}

/// A pose value as an isometry.
pub fn isometry(v: &[f64; 6]) -> Isometry3<f64> {
    let [x, y, z, roll, pitch, yaw] = *v;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// Every frame of a request resolved to `world` (or the reason it does not resolve).
#[derive(Debug)]
pub struct FrameTable {
    resolved: BTreeMap<String, Result<Isometry3<f64>, FrameProblem>>,
}

/// The root frame's name.
pub const WORLD: &str = "world";

impl FrameTable {
    /// Resolves every frame of the list.
    pub fn new(frames: &[Frame]) -> Self {
        let mut resolved = BTreeMap::new();
        for f in frames {
            if resolved.contains_key(&f.name) {
                continue;
            }
            let r = resolve(frames, &f.name);
            resolved.insert(f.name.clone(), r);
        }
        Self { resolved }
    }

    /// The world transform of a frame.
    pub fn frame(&self, name: &str) -> Result<Isometry3<f64>, FrameProblem> {
        if name == WORLD {
            return Ok(Isometry3::identity());
        }
        match self.resolved.get(name) {
            Some(r) => r.clone(),
            None => Err(FrameProblem::Unknown(name.to_owned())),
        }
    }

    /// A pose in world coordinates (the unit must already have been checked).
    pub fn pose(&self, pose: &Pose) -> Result<Isometry3<f64>, FrameProblem> {
        Ok(self.frame(&pose.frame)? * isometry(&pose.value))
    }
}

fn resolve(frames: &[Frame], name: &str) -> Result<Isometry3<f64>, FrameProblem> {
    let mut chain: Vec<&str> = Vec::new();
    let mut acc = Isometry3::identity();
    let mut current = name;
    while current != WORLD {
        if chain.contains(&current) {
            return Err(FrameProblem::Cycle(name.to_owned()));
        }
        chain.push(current);
        let mut found = frames.iter().filter(|f| f.name == current);
        let Some(f) = found.next() else {
            return Err(FrameProblem::Unknown(current.to_owned()));
        };
        if found.next().is_some() {
            return Err(FrameProblem::Duplicate(current.to_owned()));
        }
        if f.pose.unit != Pose::UNIT_M_RAD {
            return Err(FrameProblem::Unit {
                frame: f.name.clone(),
                unit: f.pose.unit.clone(),
            });
        }
        if f.pose.frame != f.parent {
            return Err(FrameProblem::NotInParent {
                frame: f.name.clone(),
                parent: f.parent.clone(),
                expressed_in: f.pose.frame.clone(),
            });
        }
        acc = isometry(&f.pose.value) * acc;
        current = f.parent.as_str();
    }
    Ok(acc)
}

/// An oriented box in the world frame.
#[derive(Clone, Debug)]
pub struct WorldBox {
    /// What it is (object id or obstacle name).
    pub name: String,
    /// World pose of its centre.
    pub pose: Isometry3<f64>,
    /// Half extents, metres.
    pub half_extents: [f64; 3],
    cuboid: Cuboid,
}

impl WorldBox {
    /// A box at `pose` with `half_extents` (negative extents count as zero).
    pub fn new(name: &str, pose: Isometry3<f64>, half_extents: [f64; 3]) -> Self {
        let h = half_extents.map(|x| x.max(0.0) as f32);
        Self {
            name: name.to_owned(),
            pose,
            half_extents,
            cuboid: Cuboid::new(Vector3::new(h[0], h[1], h[2])),
        }
    }

    fn local(&self, p: &Point3<f64>) -> Point3<f32> {
        let l = self.pose.inverse_transform_point(p);
        Point3::new(l.x as f32, l.y as f32, l.z as f32)
    }

    /// Distance from a point to the solid box (0 inside), metres.
    pub fn point_distance(&self, p: &Point3<f64>) -> f64 {
        f64::from(self.cuboid.distance_to_local_point(&self.local(p), true))
    }

    /// Distance from the segment `a`–`b` to the solid box (0 when they meet), metres.
    pub fn segment_distance(&self, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
        let (la, lb) = (self.local(a), self.local(b));
        if (la - lb).norm() <= f32::EPSILON {
            return f64::from(self.cuboid.distance_to_local_point(&la, true));
        }
        let seg = Segment::new(la, lb);
        let id = Isometry3::<f32>::identity();
        match query::distance(&id, &seg, &id, &self.cuboid) {
            Ok(d) => f64::from(d),
            // Unsupported pair: nothing measured, treat as touching (conservative).
            Err(_) => 0.0,
        }
    }
}

/// True when `p` lies in the axis-aligned box `[min, max]` (inclusive, within
/// [`WORKSPACE_TOLERANCE_M`]).
pub fn inside_box(p: &Point3<f64>, min: &[f64; 3], max: &[f64; 3]) -> bool {
    (0..3).all(|i| {
        let (c, lo, hi) = (p[i], min.get(i), max.get(i));
        match (lo, hi) {
            (Some(lo), Some(hi)) => {
                c >= lo - WORKSPACE_TOLERANCE_M && c <= hi + WORKSPACE_TOLERANCE_M
            }
            _ => false,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(name: &str, parent: &str, v: [f64; 6]) -> Frame {
        Frame {
            name: name.into(),
            parent: parent.into(),
            pose: Pose::m_rad(parent, v),
        }
    }

    #[test]
    fn chains_frames_to_world() {
        let frames = vec![
            frame(
                "a",
                "world",
                [1.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2],
            ),
            frame("b", "a", [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        ];
        let t = FrameTable::new(&frames);
        let p = t.pose(&Pose::m_rad("b", [0.0; 6])).unwrap();
        let v = p.translation.vector;
        assert!(
            (v.x - 1.0).abs() < 1e-12 && (v.y - 1.0).abs() < 1e-12,
            "{v}"
        );
    }

    #[test]
    fn detects_cycles_and_unknown_parents() {
        let frames = vec![
            frame("a", "b", [0.0; 6]),
            frame("b", "a", [0.0; 6]),
            frame("c", "nowhere", [0.0; 6]),
        ];
        let t = FrameTable::new(&frames);
        assert!(matches!(t.frame("a"), Err(FrameProblem::Cycle(_))));
        assert!(matches!(t.frame("c"), Err(FrameProblem::Unknown(n)) if n == "nowhere"));
        assert!(matches!(t.frame("zz"), Err(FrameProblem::Unknown(_))));
    }

    #[test]
    fn segment_distance_is_exact_at_the_margin() {
        let b = WorldBox::new(
            "c",
            isometry(&[0.5, 0.0, 0.1, 0.0, 0.0, 0.0]),
            [0.1, 0.01, 0.01],
        );
        // A segment passing 0.02 above the top face.
        let a = Point3::new(0.3, 0.0, 0.13);
        let c = Point3::new(0.7, 0.0, 0.13);
        let d = b.segment_distance(&a, &c);
        assert!((d - 0.02).abs() < DISTANCE_TOLERANCE_M, "{d}");
        let d_in = b.segment_distance(&Point3::new(0.3, 0.0, 0.129), &Point3::new(0.7, 0.0, 0.129));
        assert!((d_in - 0.019).abs() < DISTANCE_TOLERANCE_M, "{d_in}");
        assert_eq!(b.point_distance(&Point3::new(0.5, 0.0, 0.1)), 0.0);
    }
}
