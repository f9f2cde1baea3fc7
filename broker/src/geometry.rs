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
//! Bodies: the tool (a box from `cell.toml`) and a carried part (its scene box) ride on the
//! tool centre, turned with the pose's orientation. A motion from pose A to pose B sweeps each
//! body along the straight segment: the swept volume is the body Minkowski-summed with the
//! travel (a support map of our own), and parry's GJK gives its exact distance to each box in
//! the box's own frame (not sampled, so no thin box is stepped over). The body is its own box
//! when A and B have the same orientation, its circumscribed ball when they do not (every
//! orientation in between is then covered: the sweep errs on the side of refusing). A broad
//! phase skips a box the swept ball cannot reach. parry 0.25's own cuboid-cuboid distance and
//! shape casting are not used: the first overstates face-to-face gaps, the second reports
//! hits 0.1 mm early (both shown in `body_tests`).
//!
//! Comparisons allow [`DISTANCE_TOLERANCE_M`] for `f32` rounding: a distance exactly at the
//! margin passes, one 10 µm or more inside it fails.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::query::{self, PointQuery};
use parry3d::shape::{Cuboid, Segment, SupportMap};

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

/// The rotations that map a box with `half_extents` onto itself, in its own frame: the
/// identity and the half turns about each axis, and, where two extents are equal (within
/// 1e-9 m), the quarter turns about the third axis, closed under composition (4 for a box
/// with three different extents, 8 with two equal, 24 for a cube).
pub fn box_symmetries(half_extents: [f64; 3]) -> Vec<UnitQuaternion<f64>> {
    use std::f64::consts::{FRAC_PI_2, PI};
    let axes = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()];
    let mut gens: Vec<UnitQuaternion<f64>> = axes
        .iter()
        .map(|a| UnitQuaternion::from_axis_angle(a, PI))
        .collect();
    let [x, y, z] = half_extents;
    // A quarter turn about an axis is a symmetry when the two other extents are equal.
    for (axis, (a, b)) in axes.iter().zip([(y, z), (z, x), (x, y)]) {
        if (a - b).abs() <= 1e-9 {
            gens.push(UnitQuaternion::from_axis_angle(axis, FRAC_PI_2));
        }
    }
    let same = |a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>| a.angle_to(b) < 1e-6;
    let mut group = vec![UnitQuaternion::identity()];
    let mut next = 0;
    while let Some(&q) = group.get(next) {
        for g in &gens {
            let r = q * g;
            if !group.iter().any(|h| same(h, &r)) {
                group.push(r);
            }
        }
        next += 1;
    }
    group
}

/// How far `target` is turned from the nearest orientation in which a box at `rotation` with
/// `half_extents` looks the same ([`box_symmetries`]), radians.
pub fn turn_from_symmetric(
    rotation: &UnitQuaternion<f64>,
    half_extents: [f64; 3],
    target: &UnitQuaternion<f64>,
) -> f64 {
    box_symmetries(half_extents)
        .iter()
        .map(|s| (rotation * s).angle_to(target))
        .fold(f64::INFINITY, f64::min)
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

    /// A lower bound of the distance from the segment `a`–`b` to the box: its distance to the
    /// box centre minus the box's circumscribed radius (never more than the true distance).
    pub fn bound_gap_to_segment(&self, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
        let c = Point3::from(self.pose.translation.vector);
        let ab = b - a;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 {
            ((c - a).dot(&ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let closest = a + ab * t;
        let h = self.half_extents;
        (c - closest).norm() - (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt()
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

/// A rigid body carried by the tool centre: a box turned with the tool's orientation.
#[derive(Clone, Debug)]
pub struct Body {
    /// What it is (`tool`, or the carried part's id).
    pub name: String,
    half_extents: [f64; 3],
    radius: f64,
}

/// Rotations closer than this (radians) count as the same orientation along a sweep.
const SAME_ORIENTATION_RAD: f64 = 1e-9;

impl Body {
    /// A body with these half extents (negative extents count as zero).
    pub fn new(name: &str, half_extents: [f64; 3]) -> Self {
        let h = half_extents.map(|x| x.max(0.0));
        Self {
            name: name.to_owned(),
            radius: (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt(),
            half_extents: h,
        }
    }

    /// The radius of the ball around the tool centre that holds the body in every orientation.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    fn cuboid(&self) -> Cuboid {
        let h = self.half_extents.map(|x| x as f32);
        Cuboid::new(Vector3::new(h[0], h[1], h[2]))
    }

    /// Distance from the body at `at` to the solid box `b` (0 when they meet), metres.
    pub fn distance_at(&self, at: &Isometry3<f64>, b: &WorldBox) -> f64 {
        // GJK on the two support maps: parry 0.25's dedicated cuboid-cuboid distance picks a
        // vertex on face-to-face boxes and overstates the gap (0.0112 for a 0.01 gap; see
        // `body_tests`), which would pass a body that is too close.
        let local = to_f32(&(b.pose.inverse() * at));
        f64::from(query::details::distance_support_map_support_map(
            &local,
            &b.cuboid,
            &self.cuboid(),
        ))
    }

    /// True when the body, moved in a straight line from `from` to `to`, comes within
    /// `clearance` of the box `b` at any point of the way (ends included).
    pub fn sweep_hits(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        b: &WorldBox,
        clearance: f64,
    ) -> bool {
        let (a, z) = (
            Point3::from(from.translation.vector),
            Point3::from(to.translation.vector),
        );
        // Broad phase, plain arithmetic: the ball holding the body in every orientation, swept
        // along the segment, against the ball holding the box.
        if b.bound_gap_to_segment(&a, &z) > self.radius + clearance + DISTANCE_TOLERANCE_M {
            return false;
        }
        let same = from.rotation.angle_to(&to.rotation) < SAME_ORIENTATION_RAD;
        // The swept volume, in the box's frame: the body at the start, Minkowski-summed with
        // the straight travel. Its GJK distance to the box is the smallest gap over the whole
        // motion (exact up to f32 rounding; not sampled).
        let start = to_f32(&(b.pose.inverse() * from));
        let travel = b.pose.inverse_transform_vector(&(z - a));
        let swept = Swept {
            half: if same {
                Some(self.half_extents.map(|x| x as f32))
            } else {
                None
            },
            radius: self.radius as f32,
            travel: start.inverse_transform_vector(&Vector3::new(
                travel.x as f32,
                travel.y as f32,
                travel.z as f32,
            )),
        };
        let d = f64::from(query::details::distance_support_map_support_map(
            &start, &b.cuboid, &swept,
        ));
        if clearance == 0.0 {
            d < DISTANCE_TOLERANCE_M
        } else {
            d < clearance - DISTANCE_TOLERANCE_M
        }
    }
}

/// A body swept along a straight travel, in the body's start frame: its own box when the
/// orientation does not change (`half`), else its circumscribed ball, plus the travel.
struct Swept {
    half: Option<[f32; 3]>,
    radius: f32,
    travel: Vector3<f32>,
}

impl SupportMap for Swept {
    fn local_support_point(&self, dir: &Vector3<f32>) -> Point3<f32> {
        let body = match self.half {
            Some(h) => Vector3::new(
                h[0].copysign(dir.x),
                h[1].copysign(dir.y),
                h[2].copysign(dir.z),
            ),
            None => {
                let n = dir.norm();
                if n > 0.0 {
                    dir * (self.radius / n)
                } else {
                    Vector3::zeros()
                }
            }
        };
        let along = if dir.dot(&self.travel) > 0.0 {
            self.travel
        } else {
            Vector3::zeros()
        };
        Point3::from(body + along)
    }
}

fn to_f32(iso: &Isometry3<f64>) -> Isometry3<f32> {
    nalgebra::convert(*iso)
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

#[cfg(test)]
mod symmetry_tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn a_box_has_4_8_or_24_symmetries_by_its_equal_extents() {
        assert_eq!(box_symmetries([0.03, 0.01, 0.02]).len(), 4);
        assert_eq!(box_symmetries([0.03, 0.01, 0.01]).len(), 8);
        assert_eq!(box_symmetries([0.02, 0.02, 0.02]).len(), 24);
    }

    #[test]
    fn a_grasp_is_aligned_only_in_an_orientation_the_box_admits() {
        let part = UnitQuaternion::from_euler_angles(0.2, -0.1, 1.57);
        let flat = [0.03, 0.01, 0.02];
        let square = [0.01, 0.01, 0.03];
        let turned = |r: f64, p: f64, y: f64| part * UnitQuaternion::from_euler_angles(r, p, y);
        // Its own frame, and half a turn about each of its axes.
        for q in [
            turned(0.0, 0.0, 0.0),
            turned(0.0, 0.0, PI),
            turned(PI, 0.0, 0.0),
            turned(0.0, PI, 0.0),
        ] {
            assert!(turn_from_symmetric(&part, flat, &q) < 1e-9);
        }
        // A quarter turn about z only where x and y extents are equal.
        let quarter = turned(0.0, 0.0, FRAC_PI_2);
        assert!((turn_from_symmetric(&part, flat, &quarter) - FRAC_PI_2).abs() < 1e-9);
        assert!(turn_from_symmetric(&part, square, &quarter) < 1e-9);
        // Half a turn about the world's z is not one about a tilted part's own z.
        let world_flip = UnitQuaternion::from_euler_angles(0.0, 0.0, PI) * part;
        assert!(turn_from_symmetric(&part, flat, &world_flip) > 0.1);
        // The mutant's yaw, 1.57 * pi: 0.22 rad off.
        let wrong = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.57 * PI);
        let flat_part = UnitQuaternion::from_euler_angles(0.0, 0.0, 1.57);
        let t = turn_from_symmetric(&flat_part, flat, &wrong);
        assert!((t - 0.2208).abs() < 1e-3, "{t}");
    }
}

#[cfg(test)]
mod body_tests {
    use super::*;

    #[test]
    fn a_box_body_above_a_box_measures_the_gap() {
        let cable = WorldBox::new(
            "c",
            isometry(&[0.3, 0.3, 0.05, 0.0, 0.0, 0.0]),
            [0.05, 0.005, 0.005],
        );
        let tool = Body::new("tool", [0.01, 0.01, 0.01]);
        let at = isometry(&[0.3, 0.3, 0.075, 0.0, 0.0, 0.0]);
        let d = tool.distance_at(&at, &cable);
        assert!((d - 0.01).abs() < 1e-5, "{d}");
        // Beyond the cable's end along x, turned: the gap is the x gap to the turned box.
        let turned = isometry(&[0.4, 0.3, 0.05, 0.0, 0.0, std::f64::consts::FRAC_PI_4]);
        let d = tool.distance_at(&turned, &cable);
        let expect = 0.05 - 0.01 * std::f64::consts::SQRT_2;
        assert!((d - expect).abs() < 1e-5, "{d} vs {expect}");
        let from = isometry(&[0.15, 0.3, 0.0851, 0.0, 0.0, 0.0]);
        let to = isometry(&[0.45, 0.3, 0.0851, 0.0, 0.0, 0.0]);
        assert!(!tool.sweep_hits(&from, &to, &cable, 0.02));
        let low_from = isometry(&[0.15, 0.3, 0.0849, 0.0, 0.0, 0.0]);
        let low_to = isometry(&[0.45, 0.3, 0.0849, 0.0, 0.0, 0.0]);
        assert!(tool.sweep_hits(&low_from, &low_to, &cable, 0.02));
        let part = Body::new("part", [0.03, 0.01, 0.02]);
        for gap in [0.0201, 0.02005, 0.02002] {
            let z = 0.055 + 0.02 + gap;
            let from = isometry(&[0.15, 0.3, z, 0.0, 0.0, 0.0]);
            let to = isometry(&[0.45, 0.3, z, 0.0, 0.0, 0.0]);
            assert!(
                !part.sweep_hits(&from, &to, &cable, 0.02),
                "gap {gap}: at ends {} {} angle {}",
                part.distance_at(&from, &cable),
                part.distance_at(&to, &cable),
                from.rotation.angle_to(&to.rotation)
            );
        }
    }
}
