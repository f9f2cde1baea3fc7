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
    let mut fuel: Vec<u64> = usage.iter().map(|u| u.fuel).collect();
    let mut mem: Vec<u64> = usage.iter().map(|u| u.peak_memory_bytes).collect();
    fuel.sort_unstable();
    mem.sort_unstable();
    let incomplete = usage.iter().filter(|u| !u.completed).count();
    let fuel_max = fuel.last().copied().unwrap_or(0);
    let mem_max = mem.last().copied().unwrap_or(0);
    let fuel_headroom = headroom(fuel_max, limits.fuel);
    let mem_headroom = headroom(mem_max, limits.memory_bytes);
    if fuel_headroom < policy.min_fuel_headroom {
        g.finding(GateFinding::reject(
            "fuel-headroom",
            format!(
                "largest fuel use {fuel_max} of the limit {} leaves {:.3} headroom, below the policy's {}",
                limits.fuel, fuel_headroom, policy.min_fuel_headroom
            ),
        ));
    }
    if mem_headroom < policy.min_memory_headroom {
        g.finding(GateFinding::reject(
            "memory-headroom",
            format!(
                "largest peak memory {mem_max} B of the limit {} B leaves {:.3} headroom, below the policy's {}",
                limits.memory_bytes, mem_headroom, policy.min_memory_headroom
            ),
        ));
    }
    g.fact("runs", usage.len())
        .fact("incomplete_runs", incomplete)
        .fact(
            "fuel",
            json!({
                "p50": percentile(&fuel, 50.0),
                "p95": percentile(&fuel, 95.0),
                "max": fuel_max,
                "limit": limits.fuel,
                "headroom": fuel_headroom,
                "min_headroom": policy.min_fuel_headroom,
            }),
        )
        .fact(
            "peak_memory_bytes",
            json!({
                "p50": percentile(&mem, 50.0),
                "p95": percentile(&mem, 95.0),
                "max": mem_max,
                "limit": limits.memory_bytes,
                "headroom": mem_headroom,
                "min_headroom": policy.min_memory_headroom,
            }),
        );
    g.finish(&c.subject, c.actor)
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
