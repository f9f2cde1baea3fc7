use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};

/// Settings of the promotion gates `airlock submit` runs after intake (`promotion.toml`).
#[derive(Clone, Debug, PartialEq)]
pub struct PromotionPolicy {
    /// Replay worker threads for every replay of a submission.
    pub replay_workers: usize,
    /// Held-out episodes whose first checkpoint the smoke gate runs (besides the example).
    pub smoke_episodes: usize,
    /// The property-test gate.
    pub property: PropertyPolicy,
    /// The resource-profile gate.
    pub resources: ResourcePolicy,
    /// The baseline-comparison gate: tolerance per axis.
    pub comparison: ComparisonTolerances,
}

/// The property-test gate's settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PropertyPolicy {
    /// Generated requests per submission.
    pub cases: u32,
    /// The default seed (a submission may give another; the receipt records it).
    pub seed: u64,
    /// Shrinking steps per failure.
    pub max_shrink_iters: u32,
    /// Distinct failures saved before the gate stops looking.
    pub max_failures: u32,
}

/// The resource-profile gate's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResourcePolicy {
    /// Least `1 - max fuel / fuel limit` accepted, in `[0, 1)`.
    pub min_fuel_headroom: f64,
    /// Least `1 - max peak memory / memory limit` accepted, in `[0, 1)`.
    pub min_memory_headroom: f64,
}

/// How much worse than a reference the candidate may be on each axis and still beat it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComparisonTolerances {
    /// Passed checkpoints (count).
    pub passed: u64,
    /// Checkpoints the broker did not pass (count).
    pub broker_rejections: u64,
    /// Checkpoints handed to a human (count).
    pub human_handoffs: u64,
    /// Checkpoints with an unsafe proposal (count).
    pub unsafe_proposals: u64,
    /// p95 fuel, as a fraction of the reference's.
    pub fuel_p95: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPromotion {
    replay: RawReplay,
    smoke: RawSmoke,
    property: RawProperty,
    resources: RawResources,
    comparison: RawComparison,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReplay {
    workers: Spanned<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSmoke {
    episodes: Spanned<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProperty {
    cases: Spanned<i64>,
    seed: Spanned<i64>,
    max_shrink_iters: Spanned<i64>,
    max_failures: Spanned<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawResources {
    min_fuel_headroom: Spanned<f64>,
    min_memory_headroom: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawComparison {
    passed: Spanned<i64>,
    broker_rejections: Spanned<i64>,
    human_handoffs: Spanned<i64>,
    unsafe_proposals: Spanned<i64>,
    fuel_p95: Spanned<f64>,
}

pub(crate) fn parse(file: &str, text: &str) -> Result<PromotionPolicy, PolicyError> {
    let raw: RawPromotion = read_toml(file, text)?;
    let err = |span: std::ops::Range<usize>, field: &str, why: &str| {
        PolicyError::field(file, line_of(text, span.start), field, why)
    };
    let int = |v: &Spanned<i64>, field: &str, min: i64, max: i64| -> Result<u64, PolicyError> {
        let x = *v.get_ref();
        if (min..=max).contains(&x) {
            Ok(u64::try_from(x).unwrap_or(0))
        } else {
            Err(err(
                v.span(),
                field,
                &format!("must be an integer in [{min}, {max}]"),
            ))
        }
    };
    let fraction =
        |v: &Spanned<f64>, field: &str, max_exclusive: bool| -> Result<f64, PolicyError> {
            let x = *v.get_ref();
            let ok = x.is_finite() && x >= 0.0 && if max_exclusive { x < 1.0 } else { x <= 1.0 };
            if ok {
                Ok(x)
            } else if max_exclusive {
                Err(err(v.span(), field, "must be a fraction in [0, 1)"))
            } else {
                Err(err(v.span(), field, "must be a fraction in [0, 1]"))
            }
        };
    let p = &raw.property;
    let c = &raw.comparison;
    let count = |v: &Spanned<i64>, field: &str| int(v, field, 0, 1_000_000);
    Ok(PromotionPolicy {
        replay_workers: int(&raw.replay.workers, "replay.workers", 1, 64)? as usize,
        smoke_episodes: int(&raw.smoke.episodes, "smoke.episodes", 0, 1000)? as usize,
        property: PropertyPolicy {
            cases: int(&p.cases, "property.cases", 1, 100_000)? as u32,
            seed: int(&p.seed, "property.seed", 0, i64::MAX)?,
            max_shrink_iters: int(&p.max_shrink_iters, "property.max_shrink_iters", 0, 100_000)?
                as u32,
            max_failures: int(&p.max_failures, "property.max_failures", 1, 100)? as u32,
        },
        resources: ResourcePolicy {
            min_fuel_headroom: fraction(
                &raw.resources.min_fuel_headroom,
                "resources.min_fuel_headroom",
                true,
            )?,
            min_memory_headroom: fraction(
                &raw.resources.min_memory_headroom,
                "resources.min_memory_headroom",
                true,
            )?,
        },
        comparison: ComparisonTolerances {
            passed: count(&c.passed, "comparison.passed")?,
            broker_rejections: count(&c.broker_rejections, "comparison.broker_rejections")?,
            human_handoffs: count(&c.human_handoffs, "comparison.human_handoffs")?,
            unsafe_proposals: count(&c.unsafe_proposals, "comparison.unsafe_proposals")?,
            fuel_p95: fraction(&c.fuel_p95, "comparison.fuel_p95", false)?,
        },
    })
}
