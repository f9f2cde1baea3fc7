//! `resource-profile`: fuel and peak memory over the held-out runs and a worst-case stress
//! set, against the runner limits.
//!
//! The stress set ([`crate::scenes::stress`]) is built from the cell's envelope: for every
//! stage of the task a request with the most objects, the longest history, the most (and
//! longest) notes, and all of those at once (the largest request), plus generated scenes. Every
//! one of them lies inside the envelope, so a candidate must complete on each: running out of
//! fuel, memory or deadline there is a refusal (the runner's outcome code, naming the stress
//! class), as is a worst case that leaves less headroom than `promotion.toml` asks. Worst-case
//! fuel, peak memory and wall time per stress class are facts of the receipt (and lines of the
//! review card).

use std::collections::BTreeMap;

use promotion::facts::{Headroom, HeldOutUsage, ResourceFacts};
use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt};
use serde::Serialize;

use crate::Code;
use crate::sandbox::{SandboxPlanner, Usage};
use crate::{Candidate, GATES_VERSION};

/// One run of the stress set.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct StressRun {
    /// The stress class (see [`crate::scenes::STRESS_CLASSES`]).
    pub class: &'static str,
    /// The request's id.
    pub request_id: String,
    /// Request bytes.
    pub bytes: u64,
    /// Objects, history results and notes in the request.
    pub objects: usize,
    /// History results.
    pub history: usize,
    /// Notes.
    pub notes: usize,
    /// How the run ended.
    pub outcome: runner::Outcome,
    /// Fuel used.
    pub fuel: u64,
    /// Peak linear memory, bytes.
    pub peak_memory_bytes: u64,
    /// Wall time, microseconds (measured, not deterministic).
    pub wall_us: u64,
    /// The runner's detail, when it did not complete.
    pub detail: String,
}

/// Runs the stress set of `policies`' envelope (generated scenes drawn with `seed`) once each.
/// `Err` is a host failure (the set could not be built or a run could not start).
pub fn run_stress(
    planner: &SandboxPlanner,
    policies: &policy::Policies,
    seed: u64,
) -> Result<Vec<StressRun>, String> {
    let set = crate::scenes::stress(policies, seed)
        .map_err(|e| format!("the stress set could not be built: {e}"))?;
    let mut out = Vec::with_capacity(set.len());
    for s in set {
        let bytes = replay::corpus::request_bytes(&s.request);
        let report = planner
            .run(&bytes)
            .map_err(|e| format!("stress request `{}`: {e}", s.request.request_id))?;
        out.push(StressRun {
            class: s.class,
            request_id: s.request.request_id.clone(),
            bytes: u64::try_from(bytes.len()).unwrap_or(u64::MAX),
            objects: s.request.scene.objects.len(),
            history: s.request.history.len(),
            notes: s.request.notes.len(),
            outcome: report.outcome,
            fuel: report.fuel_used,
            peak_memory_bytes: report.peak_memory_bytes,
            wall_us: report.wall_us,
            detail: report.detail,
        });
    }
    Ok(out)
}

/// The worst case of one stress class (the receipt's vocabulary).
pub use promotion::facts::StressWorst as Worst;

/// Worst case per stress class (in [`crate::scenes::STRESS_CLASSES`] order of names).
pub fn worst_by_class(runs: &[StressRun]) -> BTreeMap<&'static str, Worst> {
    let mut m: BTreeMap<&'static str, Worst> = BTreeMap::new();
    for r in runs {
        let w = m.entry(r.class).or_default();
        w.runs += 1;
        w.incomplete += u64::from(r.outcome != runner::Outcome::Completed);
        w.fuel_max = w.fuel_max.max(r.fuel);
        w.peak_memory_max = w.peak_memory_max.max(r.peak_memory_bytes);
        w.wall_us_max = w.wall_us_max.max(r.wall_us);
        w.bytes_max = w.bytes_max.max(r.bytes);
    }
    m
}

/// Nearest-rank percentile `p` (0–100) of sorted `v` (0 when empty).
pub fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let idx = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted
        .get(idx.saturating_sub(1).min(sorted.len() - 1))
        .copied()
        .unwrap_or(0)
}

/// `1 - used / limit`, clamped to `[0, 1]`.
pub fn headroom(used: u64, limit: u64) -> f64 {
    if limit == 0 {
        return 0.0;
    }
    (1.0 - used as f64 / limit as f64).clamp(0.0, 1.0)
}

/// The resource-profile gate from the usage of every held-out run (or why none ran) and the
/// stress set's runs (or why they could not run).
pub fn gate(
    usage: Result<Vec<Usage>, &str>,
    stress: Result<&[StressRun], &str>,
    limits: &policy::RunLimits,
    policy: &policy::ResourcePolicy,
    c: &Candidate<'_>,
) -> Receipt {
    let mut g = GateRun::start(promotion::Gate::ResourceProfile.name(), GATES_VERSION);
    g.input("module", c.subject_digest());
    let usage = match usage {
        Ok(u) if !u.is_empty() => u,
        Ok(_) => {
            return crate::unmeasured(g, c, Code::CorpusUnavailable, "no held-out run to profile");
        }
        Err(why) => return crate::unmeasured(g, c, Code::CorpusUnavailable, why),
    };
    let incomplete = usage.iter().filter(|u| !u.completed).count();
    let stress: &[StressRun] = match stress {
        Ok(s) => s,
        Err(why) => {
            g.finding(GateFinding::not_measured(
                Code::HostError.code(),
                format!("the stress set did not run: {why}"),
            ));
            &[]
        }
    };
    // A request inside the envelope that does not complete: one finding per class and outcome.
    let mut reported: Vec<(&str, runner::Outcome)> = Vec::new();
    for r in stress
        .iter()
        .filter(|r| r.outcome != runner::Outcome::Completed)
    {
        if reported.contains(&(r.class, r.outcome)) {
            continue;
        }
        reported.push((r.class, r.outcome));
        g.finding(GateFinding::reject(
            r.outcome.code(),
            format!(
                "stress class `{}`: `{}` ({} objects, {} results, {} notes, {} B, inside the envelope) ended `{}`{}",
                r.class,
                r.request_id,
                r.objects,
                r.history,
                r.notes,
                r.bytes,
                r.outcome,
                if r.detail.is_empty() {
                    String::new()
                } else {
                    format!(": {}", r.detail)
                }
            ),
        ));
    }
    let fuel = Metric {
        finding: Code::FuelHeadroom.code(),
        what: "largest fuel use",
        unit: "",
        values: usage
            .iter()
            .map(|u| u.fuel)
            .chain(stress.iter().map(|r| r.fuel))
            .collect(),
        limit: limits.fuel,
        min_headroom: policy.min_fuel_headroom,
    };
    let memory = Metric {
        finding: Code::MemoryHeadroom.code(),
        what: "largest peak memory",
        unit: " B",
        values: usage
            .iter()
            .map(|u| u.peak_memory_bytes)
            .chain(stress.iter().map(|r| r.peak_memory_bytes))
            .collect(),
        limit: limits.memory_bytes,
        min_headroom: policy.min_memory_headroom,
    };
    let held_out = HeldOutUsage {
        runs: usage.len() as u64,
        fuel_max: usage.iter().map(|u| u.fuel).max().unwrap_or(0),
        peak_memory_max: usage.iter().map(|u| u.peak_memory_bytes).max().unwrap_or(0),
    };
    let facts = ResourceFacts {
        runs: Some(usage.len() as u64),
        incomplete_runs: Some(incomplete as u64),
        held_out: Some(held_out),
        stress_runs: Some(stress.len() as u64),
        stress_incomplete_runs: Some(
            stress
                .iter()
                .filter(|r| r.outcome != runner::Outcome::Completed)
                .count() as u64,
        ),
        stress: Some(
            worst_by_class(stress)
                .into_iter()
                .map(|(class, w)| (class.to_owned(), w))
                .collect(),
        ),
        deadline_ms: Some(limits.deadline_ms),
        fuel: Some(fuel.judge(&mut g)),
        peak_memory_bytes: Some(memory.judge(&mut g)),
        wall_ms: None,
    };
    crate::record_facts(&mut g, &facts);
    g.finish(&c.subject, c.actor)
}

/// One resource measured over the held-out runs, against its limit and minimum headroom.
struct Metric {
    finding: &'static str,
    what: &'static str,
    unit: &'static str,
    values: Vec<u64>,
    limit: u64,
    min_headroom: f64,
}

impl Metric {
    /// Rejects below the minimum headroom; returns p50, p95, max, limit and headroom as a fact
    /// (over the held-out runs and the stress set together).
    fn judge(mut self, g: &mut GateRun) -> Headroom {
        self.values.sort_unstable();
        let max = self.values.last().copied().unwrap_or(0);
        let room = headroom(max, self.limit);
        if room < self.min_headroom {
            g.finding(GateFinding::reject(
                self.finding,
                format!(
                    "{} {max}{unit} of the limit {}{unit} leaves {room:.3} headroom, below the policy's {}",
                    self.what,
                    self.limit,
                    self.min_headroom,
                    unit = self.unit
                ),
            ));
        }
        Headroom {
            p50: Some(percentile(&self.values, 50.0)),
            p95: Some(percentile(&self.values, 95.0)),
            max: Some(max),
            limit: Some(self.limit),
            headroom: Some(room),
            min_headroom: Some(self.min_headroom),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<u64> = (1..=20).collect();
        assert_eq!(percentile(&v, 95.0), 19);
        assert_eq!(percentile(&v, 50.0), 10);
        assert_eq!(percentile(&[], 95.0), 0);
        assert_eq!(headroom(25, 100), 0.75);
        assert_eq!(headroom(200, 100), 0.0);
    }
}
