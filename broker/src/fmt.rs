//! One-line message helpers shared by the checks.

use guest_sdk::{SkillResult, SkillStatus};
use nalgebra::Point3;

/// The family a non-successful result counts against (`failure_family_id`, else its class).
pub(crate) fn failure_family(r: &SkillResult) -> Option<&str> {
    if r.is_success() {
        return None;
    }
    r.failure_family_id
        .as_deref()
        .or(r.failure_class.as_deref())
}

pub(crate) fn status_str(s: SkillStatus) -> &'static str {
    match s {
        SkillStatus::Succeeded => "succeeded",
        SkillStatus::Failed => "failed",
        SkillStatus::Unknown => "unknown",
        SkillStatus::Timeout => "timeout",
    }
}

pub(crate) fn quoted_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| format!("`{s}`")).collect();
    format!("[{}]", items.join(", "))
}

pub(crate) fn fmt_m(x: f64) -> String {
    format!("{x:.4}")
}

pub(crate) fn fmt_ms(ns: i128) -> String {
    let whole = ns.div_euclid(1_000_000);
    let frac = ns.rem_euclid(1_000_000);
    if frac == 0 {
        format!("{whole}")
    } else {
        format!("{whole}.{:06}", frac)
            .trim_end_matches('0')
            .to_owned()
    }
}

pub(crate) fn fmt3(v: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

pub(crate) fn fmt_point(p: &Point3<f64>) -> String {
    // Metres to 0.1 mm; a coordinate no cell has (a planner's 1e151) in scientific notation.
    let c = |x: f64| {
        if x.abs() < 1.0e6 {
            format!("{x:.4}")
        } else {
            format!("{x:.4e}")
        }
    };
    format!("[{}, {}, {}]", c(p.x), c(p.y), c(p.z))
}
