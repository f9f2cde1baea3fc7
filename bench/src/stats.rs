//! Timing samples: medians and p99 over many iterations, with a wall budget per benchmark.

use std::time::{Duration, Instant};

/// Per-call wall times of one benchmark, nanoseconds, sorted.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    sorted: Vec<u64>,
}

impl Samples {
    pub fn from_nanos(mut v: Vec<u64>) -> Samples {
        v.sort_unstable();
        Samples { sorted: v }
    }

    pub fn len(&self) -> usize {
        self.sorted.len()
    }

    /// Nearest-rank percentile `p` (0 < p ≤ 100), nanoseconds.
    pub fn percentile(&self, p: f64) -> u64 {
        if self.sorted.is_empty() {
            return 0;
        }
        let n = self.sorted.len();
        let rank = ((p / 100.0) * n as f64).ceil() as usize;
        let i = rank.clamp(1, n) - 1;
        self.sorted.get(i).copied().unwrap_or(0)
    }

    pub fn median(&self) -> u64 {
        self.percentile(50.0)
    }

    pub fn p99(&self) -> u64 {
        self.percentile(99.0)
    }

    pub fn mean(&self) -> f64 {
        if self.sorted.is_empty() {
            return 0.0;
        }
        self.sorted.iter().map(|&x| x as f64).sum::<f64>() / self.sorted.len() as f64
    }
}

/// How many times to call, and for how long at most.
#[derive(Clone, Copy, Debug)]
pub struct Plan {
    /// Untimed calls first (caches, lazy compilation, page faults).
    pub warmup: usize,
    /// Timed calls wanted.
    pub iterations: usize,
    /// Stop early once this much wall time went into timed calls...
    pub budget: Duration,
    /// ...but never with fewer than this many samples.
    pub min_samples: usize,
}

/// Calls `f(i)` `plan.iterations` times (fewer if the budget runs out), timing each call.
/// The first error stops the benchmark and is returned.
pub fn measure<E>(plan: Plan, mut f: impl FnMut(usize) -> Result<(), E>) -> Result<Samples, E> {
    measure_inner(plan, |i| {
        let t = Instant::now();
        f(i)?;
        Ok(t.elapsed())
    })
}

/// [`measure`] for a call that times only part of itself (setup excluded): `f(i)` returns
/// the duration to record.
pub fn measure_inner<E>(
    plan: Plan,
    mut f: impl FnMut(usize) -> Result<Duration, E>,
) -> Result<Samples, E> {
    for i in 0..plan.warmup {
        f(i)?;
    }
    let mut v = Vec::with_capacity(plan.iterations);
    let mut spent = Duration::ZERO;
    for i in 0..plan.iterations {
        let d = f(plan.warmup + i)?;
        spent += d;
        v.push(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        if spent > plan.budget && v.len() >= plan.min_samples {
            break;
        }
    }
    Ok(Samples::from_nanos(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let s = Samples::from_nanos((1..=100).rev().collect());
        assert_eq!(s.median(), 50);
        assert_eq!(s.p99(), 99);
        assert_eq!(s.percentile(100.0), 100);
        let one = Samples::from_nanos(vec![7]);
        assert_eq!((one.median(), one.p99()), (7, 7));
        assert_eq!(Samples::default().median(), 0);
    }

    #[test]
    fn measure_counts_calls_and_stops_on_error() {
        let plan = Plan {
            warmup: 2,
            iterations: 5,
            budget: Duration::from_secs(3600),
            min_samples: 1,
        };
        let mut seen = Vec::new();
        let s = measure::<()>(plan, |i| {
            seen.push(i);
            Ok(())
        })
        .unwrap();
        assert_eq!(s.len(), 5);
        assert_eq!(seen, vec![0, 1, 2, 3, 4, 5, 6]);
        let err = measure(plan, |i| if i == 3 { Err(i) } else { Ok(()) });
        assert_eq!(err.unwrap_err(), 3);
    }
}
