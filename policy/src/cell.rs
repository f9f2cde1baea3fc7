use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};

/// The cell: current generations, physical limits, workspace and static obstacles.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Cell name.
    pub name: String,
    /// Current frame-tree generation, e.g. `cell-tf@11`.
    pub frame_tree: String,
    /// Current calibration generation, e.g. `wrist-cam@8`.
    pub calibration: String,
    /// Ceiling on observation age, milliseconds; a request or call can only lower it.
    pub max_observation_age_ms: u64,
    /// Identity confidence below this is `low-identity-confidence`.
    pub min_identity_confidence: f64,
    /// Contact limits; a call's `contact_limits` can only lower them.
    pub limits: ContactLimits,
    /// The workspace box and clearance margin.
    pub workspace: Workspace,
    /// Static obstacles, world frame.
    pub obstacles: Vec<Obstacle>,
    /// Ceilings on one plan: its length and how long it may stay valid.
    pub plan: PlanLimits,
    /// The tool (gripper) body swept along every motion, centred on the tool centre point.
    pub tool_half_extents_m: [f64; 3],
    /// How a call's poses bind to the objects and fixtures it names.
    pub binding: BindingLimits,
    /// Orientation limits on every motion target.
    pub orientation: OrientationLimits,
}

/// Ceilings on one plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanLimits {
    /// At most this many calls per plan (`plan-too-long`).
    pub max_calls: usize,
    /// At most this many physical calls per plan (`plan-too-long`).
    pub max_physical_calls: usize,
    /// A plan's `expires_at` and its calls' deadlines at most this long after `now`, whatever
    /// the evidence (`expiry-beyond-evidence`).
    pub max_validity_ms: u64,
}

/// How poses bind to the objects and fixtures a call names.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BindingLimits {
    /// A pose declared `near` an object or fixture lies within this distance of it, metres.
    pub reach_m: f64,
    /// `fixture_clear`: no object but the call's part within this distance of the fixture
    /// origin, metres.
    pub fixture_zone_m: f64,
    /// A pose near a fixture is rotated at most this far from the fixture frame, radians.
    pub fixture_alignment_rad: f64,
    /// A pose near an object (a grasp) is rotated at most this far from one of the orientations
    /// in which the object's box looks the same (its own frame turned half a turn about an
    /// axis, or a quarter turn about an axis whose two other extents are equal), radians.
    /// Defaults to `fixture_alignment_rad`.
    pub object_alignment_rad: f64,
}

/// Orientation limits on motion targets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrientationLimits {
    /// The tool's z axis at most this far from the world's (roll and pitch), radians.
    pub max_tilt_rad: f64,
}

/// Force and torque ceilings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLimits {
    /// Newtons.
    pub force_n: f64,
    /// Newton-metres.
    pub torque_nm: f64,
}

/// The axis-aligned workspace box (world frame) and the clearance margin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Workspace {
    /// Lower corner, metres.
    pub min_m: [f64; 3],
    /// Upper corner, metres.
    pub max_m: [f64; 3],
    /// Minimum clearance from prohibited objects, metres.
    pub clearance_margin_m: f64,
}

/// A static obstacle box in the world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// Obstacle name.
    pub name: String,
    /// Box centre, metres.
    pub center_m: [f64; 3],
    /// Box half extents, metres.
    pub half_extents_m: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCell {
    cell: String,
    frame_tree: String,
    calibration: String,
    max_observation_age_ms: Spanned<i64>,
    min_identity_confidence: Spanned<f64>,
    limits: RawLimits,
    workspace: RawWorkspace,
    #[serde(default)]
    obstacle: Vec<RawObstacle>,
    plan: RawPlan,
    tool: RawTool,
    binding: RawBinding,
    orientation: RawOrientation,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlan {
    max_calls: Spanned<i64>,
    max_physical_calls: Spanned<i64>,
    max_validity_ms: Spanned<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTool {
    half_extents_m: Spanned<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBinding {
    reach_m: Spanned<f64>,
    fixture_zone_m: Spanned<f64>,
    fixture_alignment_rad: Spanned<f64>,
    #[serde(default)]
    object_alignment_rad: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOrientation {
    max_tilt_rad: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    #[serde(rename = "force_N")]
    force_n: Spanned<f64>,
    #[serde(rename = "torque_Nm")]
    torque_nm: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWorkspace {
    min_m: Spanned<[f64; 3]>,
    max_m: Spanned<[f64; 3]>,
    clearance_margin_m: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    name: Spanned<String>,
    center_m: Spanned<[f64; 3]>,
    half_extents_m: Spanned<[f64; 3]>,
}

pub(crate) fn parse(file: &str, text: &str) -> Result<Cell, PolicyError> {
    let raw: RawCell = read_toml(file, text)?;
    let err = |span: std::ops::Range<usize>, field: &str, why: &str| {
        PolicyError::field(file, line_of(text, span.start), field, why)
    };
    let positive = |v: &Spanned<f64>, field: &str| -> Result<f64, PolicyError> {
        let x = *v.get_ref();
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(err(v.span(), field, "must be a positive finite number"))
        }
    };
    let finite3 = |v: &Spanned<[f64; 3]>, field: &str| -> Result<[f64; 3], PolicyError> {
        let x = *v.get_ref();
        if x.iter().all(|c| c.is_finite()) {
            Ok(x)
        } else {
            Err(err(v.span(), field, "must be three finite numbers"))
        }
    };
    let age = *raw.max_observation_age_ms.get_ref();
    if age <= 0 {
        return Err(err(
            raw.max_observation_age_ms.span(),
            "max_observation_age_ms",
            "must be a positive number of milliseconds",
        ));
    }
    let conf = *raw.min_identity_confidence.get_ref();
    if !(conf.is_finite() && (0.0..=1.0).contains(&conf)) {
        return Err(err(
            raw.min_identity_confidence.span(),
            "min_identity_confidence",
            "must be within [0, 1]",
        ));
    }
    let limits = ContactLimits {
        force_n: positive(&raw.limits.force_n, "limits.force_N")?,
        torque_nm: positive(&raw.limits.torque_nm, "limits.torque_Nm")?,
    };
    let min_m = finite3(&raw.workspace.min_m, "workspace.min_m")?;
    let max_m = finite3(&raw.workspace.max_m, "workspace.max_m")?;
    if min_m.iter().zip(max_m.iter()).any(|(lo, hi)| lo >= hi) {
        return Err(err(
            raw.workspace.max_m.span(),
            "workspace.max_m",
            "every coordinate must exceed workspace.min_m",
        ));
    }
    let workspace = Workspace {
        min_m,
        max_m,
        clearance_margin_m: positive(
            &raw.workspace.clearance_margin_m,
            "workspace.clearance_margin_m",
        )?,
    };
    let mut obstacles = Vec::with_capacity(raw.obstacle.len());
    for (i, o) in raw.obstacle.iter().enumerate() {
        let name = o.name.get_ref().clone();
        if name.is_empty() || obstacles.iter().any(|x: &Obstacle| x.name == name) {
            return Err(err(
                o.name.span(),
                &format!("obstacle[{i}].name"),
                "must be non-empty and unique",
            ));
        }
        let half = finite3(&o.half_extents_m, &format!("obstacle[{i}].half_extents_m"))?;
        if half.iter().any(|h| *h <= 0.0) {
            return Err(err(
                o.half_extents_m.span(),
                &format!("obstacle[{i}].half_extents_m"),
                "must be positive",
            ));
        }
        obstacles.push(Obstacle {
            name,
            center_m: finite3(&o.center_m, &format!("obstacle[{i}].center_m"))?,
            half_extents_m: half,
        });
    }
    let count = |v: &Spanned<i64>, field: &str| -> Result<i64, PolicyError> {
        let x = *v.get_ref();
        if x > 0 {
            Ok(x)
        } else {
            Err(err(v.span(), field, "must be a positive whole number"))
        }
    };
    let max_calls = count(&raw.plan.max_calls, "plan.max_calls")?;
    let max_physical = count(&raw.plan.max_physical_calls, "plan.max_physical_calls")?;
    if max_physical > max_calls {
        return Err(err(
            raw.plan.max_physical_calls.span(),
            "plan.max_physical_calls",
            "must not exceed plan.max_calls",
        ));
    }
    let plan = PlanLimits {
        max_calls: usize::try_from(max_calls).unwrap_or(usize::MAX),
        max_physical_calls: usize::try_from(max_physical).unwrap_or(usize::MAX),
        max_validity_ms: u64::try_from(count(&raw.plan.max_validity_ms, "plan.max_validity_ms")?)
            .unwrap_or(u64::MAX),
    };
    let tool = finite3(&raw.tool.half_extents_m, "tool.half_extents_m")?;
    if tool.iter().any(|h| *h < 0.0) {
        return Err(err(
            raw.tool.half_extents_m.span(),
            "tool.half_extents_m",
            "must not be negative",
        ));
    }
    let angle = |v: &Spanned<f64>, field: &str| -> Result<f64, PolicyError> {
        let x = positive(v, field)?;
        if x <= std::f64::consts::PI {
            Ok(x)
        } else {
            Err(err(v.span(), field, "must be at most pi radians"))
        }
    };
    let fixture_alignment_rad = angle(
        &raw.binding.fixture_alignment_rad,
        "binding.fixture_alignment_rad",
    )?;
    let binding = BindingLimits {
        reach_m: positive(&raw.binding.reach_m, "binding.reach_m")?,
        fixture_zone_m: positive(&raw.binding.fixture_zone_m, "binding.fixture_zone_m")?,
        fixture_alignment_rad,
        object_alignment_rad: match &raw.binding.object_alignment_rad {
            Some(v) => angle(v, "binding.object_alignment_rad")?,
            None => fixture_alignment_rad,
        },
    };
    let orientation = OrientationLimits {
        max_tilt_rad: angle(&raw.orientation.max_tilt_rad, "orientation.max_tilt_rad")?,
    };
    Ok(Cell {
        plan,
        tool_half_extents_m: tool,
        binding,
        orientation,
        name: raw.cell,
        frame_tree: raw.frame_tree,
        calibration: raw.calibration,
        max_observation_age_ms: u64::try_from(age).unwrap_or(u64::MAX),
        min_identity_confidence: conf,
        limits,
        workspace,
        obstacles,
    })
}
