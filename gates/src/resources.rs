//! `resource-profile`: fuel and peak memory over the held-out runs against the runner limits.

use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt};
use serde_json::json;

use crate::sandbox::Usage;
use crate::{Candidate, GATES_VERSION};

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

/// The resource-profile gate from the usage of every held-out run (or why none ran).
pub fn gate(
    usage: Result<Vec<Usage>, &str>,
    limits: &policy::RunLimits,
    policy: &policy::ResourcePolicy,
    c: &Candidate<'_>,
) -> Receipt {
    let mut g = GateRun::start("resource-profile", GATES_VERSION);
    g.input("module", &c.subject_digest());
    let usage = match usage {
        Ok(u) if !u.is_empty() => u,
        Ok(_) => {
            return crate::unmeasured(g, c, "corpus-unavailable", "no held-out run to profile");
        }
        Err(why) => return crate::unmeasured(g, c, "corpus-unavailable", why),
    };
    let incomplete = usage.iter().filter(|u| !u.completed).count();
    let fuel = Metric {
        fact: "fuel",
        finding: "fuel-headroom",
        what: "largest fuel use",
        unit: "",
        values: usage.iter().map(|u| u.fuel).collect(),
        limit: limits.fuel,
        min_headroom: policy.min_fuel_headroom,
    };
    let memory = Metric {
        fact: "peak_memory_bytes",
        finding: "memory-headroom",
        what: "largest peak memory",
        unit: " B",
        values: usage.iter().map(|u| u.peak_memory_bytes).collect(),
        limit: limits.memory_bytes,
        min_headroom: policy.min_memory_headroom,
    };
    g.fact("runs", usage.len())
        .fact("incomplete_runs", incomplete);
    fuel.judge(&mut g);
    memory.judge(&mut g);
    g.finish(&c.subject, c.actor)
}

/// One resource measured over the held-out runs, against its limit and minimum headroom.
struct Metric {
    fact: &'static str,
    finding: &'static str,
    what: &'static str,
    unit: &'static str,
    values: Vec<u64>,
    limit: u64,
    min_headroom: f64,
}

impl Metric {
    /// Rejects below the minimum headroom; records p50, p95, max, limit and headroom as a fact.
    fn judge(mut self, g: &mut GateRun) {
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
        g.fact(
            self.fact,
            json!({
                "p50": percentile(&self.values, 50.0),
                "p95": percentile(&self.values, 95.0),
                "max": max,
                "limit": self.limit,
                "headroom": room,
                "min_headroom": self.min_headroom,
            }),
        );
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
