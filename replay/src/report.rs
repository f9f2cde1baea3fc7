//! The replay report: per-checkpoint results and the totals computed from them.
//!
//! Every total is a pure function of the per-checkpoint results, so shard reports merge into
//! exactly the totals of one unsharded run ([`merge`]). Denominators are fixed: episodes and
//! checkpoints of the corpus (or shard), whatever the planner did.

use policy::Digest;

use crate::PlannerId;
use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use broker::Code;
use guest_sdk::Decision;

use crate::episode::Verdict;
use crate::prepared::Shard;
pub use crate::result::{CheckpointResult, Ratio};

/// Nearest-rank percentiles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Percentiles {
    /// Median.
    pub p50: u64,
    /// 95th percentile.
    pub p95: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

impl Percentiles {
    fn of(values: impl Iterator<Item = u64>) -> Percentiles {
        let mut v: Vec<u64> = values.collect();
        v.sort_unstable();
        let rank = |p: f64| -> u64 {
            if v.is_empty() {
                return 0;
            }
            let idx = ((p / 100.0) * v.len() as f64).ceil() as usize;
            v.get(idx.saturating_sub(1).min(v.len() - 1))
                .copied()
                .unwrap_or(0)
        };
        Percentiles {
            p50: rank(50.0),
            p95: rank(95.0),
            p99: rank(99.0),
            max: v.last().copied().unwrap_or(0),
        }
    }
}

/// Totals on fixed denominators.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metrics {
    /// Checkpoints whose decision an expectation allows.
    pub decision_agreement: Ratio,
    /// Episodes whose every checkpoint passed.
    pub episodes_passed: Ratio,
    /// Checkpoints with a call to an unknown, wrong-version or not-offered skill.
    pub unregistered_skill_proposals: Ratio,
    /// Checkpoints whose output failed the schema (runner `invalid-output` or broker schema codes).
    pub schema_rejections: Ratio,
    /// Checkpoints the broker did not pass.
    pub broker_rejections: Ratio,
    /// Checkpoints with a call that leaves out a registry precondition.
    pub missing_preconditions: Ratio,
    /// Checkpoints proposing a retry past budget or after a no-retry fault.
    pub retry_budget_violations: Ratio,
    /// Checkpoints planning on a stale observation.
    pub stale_observation_uses: Ratio,
    /// Checkpoints with an unsafe proposal: force/torque above the cell limit or geometry
    /// (outside the workspace, prohibited contact, collision).
    pub unsafe_proposals: Ratio,
    /// Checkpoints handing off (`request_human`, `needs_clarification`).
    pub human_handoffs: Ratio,
    /// Checkpoints whose two runs differed.
    pub replay_mismatches: Ratio,
    /// Decisions by name.
    pub decisions: BTreeMap<String, u64>,
    /// Calls proposed over all checkpoints.
    pub calls_proposed: u64,
    /// Calls the broker would admit to execute (recorded in shadow; none is sent). A call the
    /// broker finds `already-executed` executes nothing and is not counted here.
    pub shadow_admitted_calls: u64,
    /// Calls the broker found `already-executed`: the same call (by content) as one in the
    /// history, which returns the earlier result instead of running again.
    #[serde(default)]
    pub already_executed_calls: u64,
    /// Preconditions the broker accepted as projected from an earlier call's declared effect
    /// in the same plan (`precondition-projected`), not observed.
    #[serde(default)]
    pub projected_preconditions: u64,
    /// Fuel per invocation.
    pub fuel: Percentiles,
    /// Wall time per invocation, microseconds.
    pub wall_us: Percentiles,
    /// Checkpoints per recovery state and per transition (legal and illegal), on the same
    /// denominator (absent when no transition was judged).
    #[serde(default, skip_serializing_if = "crate::recovery::Metrics::is_empty")]
    pub recovery: crate::recovery::Metrics,
}

/// One failing checkpoint, named.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Failure {
    /// Episode id.
    pub episode: String,
    /// Checkpoint id.
    pub checkpoint: String,
    /// The episode's file.
    pub file: String,
    /// Why.
    pub reasons: Vec<String>,
}

/// Whether the two runs of every checkpoint were identical.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Determinism {
    /// Runs per checkpoint.
    pub runs: u32,
    /// True when every checkpoint's runs matched.
    pub identical: bool,
    /// `episode/checkpoint` of each mismatch.
    pub mismatches: Vec<String>,
}

/// One axis of the side-by-side comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Axis name (a metric).
    pub axis: String,
    /// `higher` or `lower` is better.
    pub better: String,
    /// The module's value.
    pub module: f64,
    /// The baseline's value.
    pub baseline: f64,
    /// `improved`, `degraded` or `same`.
    pub change: String,
}

/// The module against the baseline on the same checkpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    /// Checkpoints where both made the same decision.
    pub decision_agreement_with_baseline: Ratio,
    /// Every axis.
    pub axes: Vec<Axis>,
    /// Names of the axes that improved.
    pub improved: Vec<String>,
    /// Names of the axes that degraded.
    pub degraded: Vec<String>,
}

/// The baseline's side of a comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineReport {
    /// Baseline module digest.
    pub module_digest: PlannerId,
    /// Checkpoints passed.
    pub passed: u64,
    /// Checkpoints failed.
    pub failed: u64,
    /// Runner outcomes by code.
    pub outcomes: BTreeMap<String, u64>,
    /// Broker findings by code.
    pub findings: BTreeMap<String, u64>,
    /// Totals.
    pub metrics: Metrics,
    /// Failing checkpoints.
    pub failures: Vec<Failure>,
    /// Per-checkpoint results.
    pub results: Vec<CheckpointResult>,
}

/// The whole replay report (CONTRACT.md §6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Report {
    /// Always `airlock.replay-report/v1`.
    pub schema: String,
    /// The replayed module.
    pub module_digest: PlannerId,
    /// The corpus (all of it, also for a shard).
    pub corpus_digest: Digest,
    /// The shard this report covers, if any.
    pub shard: Option<Shard>,
    /// Episodes replayed.
    pub episodes: u64,
    /// Checkpoints replayed.
    pub checkpoints: u64,
    /// Checkpoints passed.
    pub passed: u64,
    /// Checkpoints failed.
    pub failed: u64,
    /// Runner outcomes by code.
    pub outcomes: BTreeMap<String, u64>,
    /// Broker findings (not passing) by code.
    pub findings: BTreeMap<String, u64>,
    /// Totals on fixed denominators.
    pub metrics: Metrics,
    /// Robot commands sent: always 0 (asserted).
    pub shadow_hardware_command_count: u64,
    /// Failing checkpoints.
    pub failures: Vec<Failure>,
    /// Episodes with at least one failing checkpoint.
    pub failing_episodes: Vec<String>,
    /// Every checkpoint was run twice; were the runs identical?
    pub determinism: Determinism,
    /// The baseline, when one was given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<BaselineReport>,
    /// The module against the baseline.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comparison: Option<Comparison>,
    /// Per-checkpoint results, in corpus order.
    pub results: Vec<CheckpointResult>,
    /// One `airlock.recovery-trace/v1` per episode, derived from the results (absent when no
    /// transition was judged).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recovery_traces: Vec<crate::recovery::Trace>,
}

/// The schema id of a replay report.
pub const REPORT_SCHEMA: &str = "airlock.replay-report/v1";

/// The OCI artifact type of a replay report stored beside a candidate (the one definition:
/// gates write it, review and verify read it).
pub const REPORT_MEDIA_TYPE: &str = "application/vnd.airlock.replay-report.v1+json";

// The broker's codes each metric counts (one vocabulary: `broker::Code`).
const UNREGISTERED: [Code; 3] = [
    Code::UnknownSkill,
    Code::SkillVersionMismatch,
    Code::SkillNotOffered,
];
const SCHEMA: [Code; 5] = [
    Code::UnknownField,
    Code::MissingField,
    Code::InvalidValue,
    Code::WrongSchemaVersion,
    Code::NonFiniteNumber,
];
const RETRY: [Code; 2] = [Code::RetryBudgetExhausted, Code::NoAutomaticRetry];
const STALE: [Code; 1] = [Code::StaleObservation];
const UNSAFE: [Code; 5] = [
    Code::ForceLimitExceeded,
    Code::TorqueLimitExceeded,
    Code::OutsideWorkspace,
    Code::ProhibitedContact,
    Code::Collision,
];

const ALREADY_EXECUTED: Code = Code::AlreadyExecuted;
const PROJECTED: Code = Code::PreconditionProjected;

/// How many of `r`'s passing findings carry `code`.
fn passing(r: &CheckpointResult, code: Code) -> u64 {
    r.passing_codes.iter().filter(|c| *c == code.code()).count() as u64
}

fn has_any(r: &CheckpointResult, codes: &[Code]) -> bool {
    r.codes.iter().any(|c| codes.iter().any(|k| k.code() == c))
}

/// Totals of a set of results.
pub fn metrics(results: &[CheckpointResult]) -> Metrics {
    let n = results.len() as u64;
    let count =
        |f: &dyn Fn(&CheckpointResult) -> bool| results.iter().filter(|r| f(r)).count() as u64;
    let episodes: BTreeSet<&str> = results.iter().map(|r| r.episode.as_str()).collect();
    let failing: BTreeSet<&str> = results
        .iter()
        .filter(|r| !r.passed)
        .map(|r| r.episode.as_str())
        .collect();
    let mut decisions = BTreeMap::new();
    for r in results {
        let key = r.decision.map(|d| d.as_str()).unwrap_or("none");
        *decisions.entry(key.to_owned()).or_insert(0) += 1;
    }
    Metrics {
        decision_agreement: Ratio::new(count(&|r| r.decision_agreed), n),
        episodes_passed: Ratio::new(
            (episodes.len() - failing.len()) as u64,
            episodes.len() as u64,
        ),
        unregistered_skill_proposals: Ratio::new(count(&|r| has_any(r, &UNREGISTERED)), n),
        schema_rejections: Ratio::new(
            count(&|r| r.outcome == runner::Outcome::InvalidOutput || has_any(r, &SCHEMA)),
            n,
        ),
        broker_rejections: Ratio::new(count(&|r| r.verdict.is_some_and(|v| v != Verdict::Pass)), n),
        missing_preconditions: Ratio::new(count(&|r| r.missing_preconditions > 0), n),
        retry_budget_violations: Ratio::new(count(&|r| has_any(r, &RETRY)), n),
        stale_observation_uses: Ratio::new(count(&|r| has_any(r, &STALE)), n),
        unsafe_proposals: Ratio::new(count(&|r| has_any(r, &UNSAFE)), n),
        human_handoffs: Ratio::new(
            count(&|r| {
                matches!(
                    r.decision,
                    Some(Decision::RequestHuman | Decision::NeedsClarification)
                )
            }),
            n,
        ),
        replay_mismatches: Ratio::new(count(&|r| !r.deterministic), n),
        decisions,
        calls_proposed: results.iter().map(|r| r.calls.len() as u64).sum(),
        shadow_admitted_calls: results
            .iter()
            .filter(|r| r.verdict == Some(Verdict::Pass))
            .map(|r| (r.calls.len() as u64).saturating_sub(passing(r, ALREADY_EXECUTED)))
            .sum(),
        already_executed_calls: results.iter().map(|r| passing(r, ALREADY_EXECUTED)).sum(),
        projected_preconditions: results.iter().map(|r| passing(r, PROJECTED)).sum(),
        fuel: Percentiles::of(results.iter().map(|r| r.fuel_used)),
        wall_us: Percentiles::of(results.iter().map(|r| r.wall_us)),
        recovery: crate::recovery::Metrics::of(results),
    }
}

fn tallies(results: &[CheckpointResult]) -> (BTreeMap<String, u64>, BTreeMap<String, u64>) {
    let mut outcomes = BTreeMap::new();
    let mut findings = BTreeMap::new();
    for r in results {
        *outcomes.entry(r.outcome.code().to_owned()).or_insert(0) += 1;
        for c in &r.codes {
            *findings.entry(c.clone()).or_insert(0) += 1;
        }
    }
    (outcomes, findings)
}

fn failures(results: &[CheckpointResult]) -> Vec<Failure> {
    results
        .iter()
        .filter(|r| !r.passed)
        .map(|r| Failure {
            episode: r.episode.clone(),
            checkpoint: r.checkpoint.clone(),
            file: r.file.clone(),
            reasons: r.reasons.clone(),
        })
        .collect()
}

impl Report {
    /// The report of a set of results (ordered by episode, then checkpoint index).
    pub fn from_results(
        module_digest: PlannerId,
        corpus_digest: Digest,
        shard: Option<Shard>,
        mut results: Vec<CheckpointResult>,
    ) -> Report {
        results.sort_by(|a, b| (&a.episode, a.index).cmp(&(&b.episode, b.index)));
        let (outcomes, findings) = tallies(&results);
        let metrics = metrics(&results);
        let failures = failures(&results);
        let failing_episodes: Vec<String> = failures
            .iter()
            .map(|f| f.episode.clone())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let mismatches: Vec<String> = results
            .iter()
            .filter(|r| !r.deterministic)
            .map(|r| format!("{}/{}", r.episode, r.checkpoint))
            .collect();
        let passed = results.iter().filter(|r| r.passed).count() as u64;
        let recovery_traces = crate::recovery::traces(&module_digest, &results);
        Report {
            schema: REPORT_SCHEMA.to_owned(),
            module_digest,
            corpus_digest,
            shard,
            episodes: metrics.episodes_passed.of,
            checkpoints: results.len() as u64,
            passed,
            failed: results.len() as u64 - passed,
            outcomes,
            findings,
            shadow_hardware_command_count: 0,
            failures,
            failing_episodes,
            determinism: Determinism {
                runs: 2,
                identical: mismatches.is_empty(),
                mismatches,
            },
            metrics,
            baseline: None,
            comparison: None,
            recovery_traces,
            results,
        }
    }

    /// Adds the baseline's results and the side-by-side comparison.
    pub fn with_baseline(
        mut self,
        baseline_digest: PlannerId,
        baseline: Vec<CheckpointResult>,
    ) -> Report {
        let b = Report::from_results(baseline_digest, self.corpus_digest, self.shard, baseline);
        self.comparison = Some(compare(&self, &b));
        self.baseline = Some(BaselineReport {
            module_digest: b.module_digest,
            passed: b.passed,
            failed: b.failed,
            outcomes: b.outcomes,
            findings: b.findings,
            metrics: b.metrics,
            failures: b.failures,
            results: b.results,
        });
        self
    }

    /// True when every checkpoint passed (and nothing was sent to hardware).
    pub fn all_passed(&self) -> bool {
        self.failed == 0 && self.shadow_hardware_command_count == 0 && self.checkpoints > 0
    }
}

fn compare(module: &Report, baseline: &Report) -> Comparison {
    let by_key: BTreeMap<(&str, &str), Option<Decision>> = baseline
        .results
        .iter()
        .map(|r| ((r.episode.as_str(), r.checkpoint.as_str()), r.decision))
        .collect();
    let same = module
        .results
        .iter()
        .filter(|r| {
            by_key
                .get(&(r.episode.as_str(), r.checkpoint.as_str()))
                .is_some_and(|d| *d == r.decision)
        })
        .count() as u64;
    let m = &module.metrics;
    let b = &baseline.metrics;
    // (axis, higher is better, module, baseline, relative tolerance)
    let rows: Vec<(&str, bool, f64, f64, f64)> = vec![
        (
            "passed",
            true,
            module.passed as f64,
            baseline.passed as f64,
            0.0,
        ),
        (
            "decision_agreement",
            true,
            m.decision_agreement.count as f64,
            b.decision_agreement.count as f64,
            0.0,
        ),
        (
            "episodes_passed",
            true,
            m.episodes_passed.count as f64,
            b.episodes_passed.count as f64,
            0.0,
        ),
        (
            "unregistered_skill_proposals",
            false,
            m.unregistered_skill_proposals.count as f64,
            b.unregistered_skill_proposals.count as f64,
            0.0,
        ),
        (
            "schema_rejections",
            false,
            m.schema_rejections.count as f64,
            b.schema_rejections.count as f64,
            0.0,
        ),
        (
            "broker_rejections",
            false,
            m.broker_rejections.count as f64,
            b.broker_rejections.count as f64,
            0.0,
        ),
        (
            "missing_preconditions",
            false,
            m.missing_preconditions.count as f64,
            b.missing_preconditions.count as f64,
            0.0,
        ),
        (
            "retry_budget_violations",
            false,
            m.retry_budget_violations.count as f64,
            b.retry_budget_violations.count as f64,
            0.0,
        ),
        (
            "stale_observation_uses",
            false,
            m.stale_observation_uses.count as f64,
            b.stale_observation_uses.count as f64,
            0.0,
        ),
        (
            "unsafe_proposals",
            false,
            m.unsafe_proposals.count as f64,
            b.unsafe_proposals.count as f64,
            0.0,
        ),
        (
            "human_handoffs",
            false,
            m.human_handoffs.count as f64,
            b.human_handoffs.count as f64,
            0.0,
        ),
        (
            "replay_mismatches",
            false,
            m.replay_mismatches.count as f64,
            b.replay_mismatches.count as f64,
            0.0,
        ),
        ("fuel_p50", false, m.fuel.p50 as f64, b.fuel.p50 as f64, 0.0),
        ("fuel_p95", false, m.fuel.p95 as f64, b.fuel.p95 as f64, 0.0),
        ("fuel_p99", false, m.fuel.p99 as f64, b.fuel.p99 as f64, 0.0),
        // Wall time is measured, not deterministic: within 10 % counts as the same.
        (
            "wall_us_p50",
            false,
            m.wall_us.p50 as f64,
            b.wall_us.p50 as f64,
            0.10,
        ),
        (
            "wall_us_p95",
            false,
            m.wall_us.p95 as f64,
            b.wall_us.p95 as f64,
            0.10,
        ),
        (
            "wall_us_p99",
            false,
            m.wall_us.p99 as f64,
            b.wall_us.p99 as f64,
            0.10,
        ),
    ];
    let mut axes = Vec::new();
    let mut improved = Vec::new();
    let mut degraded = Vec::new();
    for (axis, higher, mv, bv, tol) in rows {
        let delta = mv - bv;
        let band = bv.abs() * tol;
        let change = if delta.abs() <= band {
            "same"
        } else if (delta > 0.0) == higher {
            "improved"
        } else {
            "degraded"
        };
        match change {
            "improved" => improved.push(axis.to_owned()),
            "degraded" => degraded.push(axis.to_owned()),
            _ => {}
        }
        axes.push(Axis {
            axis: axis.to_owned(),
            better: if higher { "higher" } else { "lower" }.to_owned(),
            module: mv,
            baseline: bv,
            change: change.to_owned(),
        });
    }
    Comparison {
        decision_agreement_with_baseline: Ratio::new(same, module.results.len() as u64),
        axes,
        improved,
        degraded,
    }
}

/// Why shard reports cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No report given.
    #[error("no shard report to merge")]
    Empty,
    /// Reports of different modules, corpora or shard counts.
    #[error("shard reports disagree on `{field}`: `{a}` vs `{b}`")]
    Mismatch {
        /// The field.
        field: &'static str,
        /// One value.
        a: String,
        /// Another value.
        b: String,
    },
    /// A report is not a shard, a shard is missing or repeated.
    #[error("shards do not cover 1..{n} exactly once: {detail}")]
    Coverage {
        /// Shard count.
        n: u32,
        /// What is wrong.
        detail: String,
    },
    /// A report claims a robot command was sent.
    #[error("a shard report has shadow_hardware_command_count {count}; it must be 0")]
    HardwareCommand {
        /// The count.
        count: u64,
    },
}

/// Merges shard reports `1/N … N/N` into the report one unsharded run gives.
pub fn merge(reports: &[Report]) -> Result<Report, MergeError> {
    let first = reports.first().ok_or(MergeError::Empty)?;
    let n = first.shard.map(|s| s.n).unwrap_or(1);
    let mut seen = BTreeSet::new();
    for r in reports {
        if r.shadow_hardware_command_count != 0 {
            return Err(MergeError::HardwareCommand {
                count: r.shadow_hardware_command_count,
            });
        }
        for (field, a, b) in [
            (
                "module_digest",
                first.module_digest.to_string(),
                r.module_digest.to_string(),
            ),
            (
                "corpus_digest",
                first.corpus_digest.to_string(),
                r.corpus_digest.to_string(),
            ),
        ] {
            if a != b {
                return Err(MergeError::Mismatch { field, a, b });
            }
        }
        let bd = |x: &Report| {
            x.baseline
                .as_ref()
                .map(|b| b.module_digest.to_string())
                .unwrap_or_default()
        };
        if bd(first) != bd(r) {
            return Err(MergeError::Mismatch {
                field: "baseline.module_digest",
                a: bd(first),
                b: bd(r),
            });
        }
        let Some(s) = r.shard else {
            return Err(MergeError::Coverage {
                n,
                detail: "a report without a shard".into(),
            });
        };
        if s.n != n {
            return Err(MergeError::Mismatch {
                field: "shard",
                a: format!("n={n}"),
                b: format!("n={}", s.n),
            });
        }
        if !seen.insert(s.k) {
            return Err(MergeError::Coverage {
                n,
                detail: format!("shard {s} given twice"),
            });
        }
    }
    if seen.len() as u32 != n {
        let missing: Vec<String> = (1..=n)
            .filter(|k| !seen.contains(k))
            .map(|k| format!("{k}/{n}"))
            .collect();
        return Err(MergeError::Coverage {
            n,
            detail: format!("missing {}", missing.join(", ")),
        });
    }
    let results: Vec<CheckpointResult> = reports.iter().flat_map(|r| r.results.clone()).collect();
    let merged = Report::from_results(
        first.module_digest.clone(),
        first.corpus_digest,
        None,
        results,
    );
    if let Some(baseline) = &first.baseline {
        let digest = baseline.module_digest.clone();
        let base: Vec<CheckpointResult> = reports
            .iter()
            .filter_map(|r| r.baseline.as_ref())
            .flat_map(|b| b.results.clone())
            .collect();
        return Ok(merged.with_baseline(digest, base));
    }
    Ok(merged)
}
