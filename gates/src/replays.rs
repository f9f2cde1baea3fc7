//! `held-out-replay`, `counterexample-replay` and `determinism`: the replay engine on the
//! candidate, with the full report stored as a blob in the candidate's store.
//!
//! `determinism` also checks *same state, same plan* ([`same_state`]): every held-out
//! checkpoint's request is restated in its [`NON_SEMANTIC`] fields (another `request_id`,
//! history and approval times written in another RFC 3339 offset, another JSON layout) and
//! must get the same decision and calls (`plan_id`, `rationale` and `assumptions` may differ;
//! call ids and idempotency keys are compared with the request id put back), or the
//! candidate is refused with `state-nondeterminism`.

use policy::Digest;
use std::path::Path;

use promotion::facts::{DeterminismFacts, ReplayFacts};
use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt};
use replay::report::CheckpointResult;
use replay::{BrokerChecker, Corpus, Options, Planner, Report, Silent};

use crate::Code;
use crate::{Candidate, GATES_VERSION, Sink};

/// Failing checkpoints named one finding each, at most this many (the report has them all).
pub const MAX_FINDINGS: usize = 20;

/// Loads and lints a corpus; the error is one line.
pub fn load_corpus(dir: &Path, policies: &policy::Policies) -> Result<Corpus, String> {
    if !dir.is_dir() {
        return Err(format!("corpus `{}` is not a directory", dir.display()));
    }
    Corpus::load(dir, policies).map_err(|e| format!("corpus `{}`: {e}", dir.display()))
}

/// Replays `corpus` through `planner` and the broker.
pub fn run(
    corpus: &Corpus,
    planner: &dyn Planner,
    policies: &policy::Policies,
) -> Result<Report, String> {
    let checker = BrokerChecker::new(policies);
    replay::replay(
        corpus,
        planner,
        &checker,
        &policies.registry,
        Options {
            workers: policies.promotion.replay_workers,
            shard: None,
        },
        &Silent,
    )
    .map_err(|e| e.to_string())
}

/// The code a failing checkpoint is reported under: its first non-passing broker code, else
/// its runner outcome, else a replay mismatch or an unmet expectation.
pub fn failure_code(r: &CheckpointResult) -> String {
    if let Some(c) = r.codes.first() {
        return c.clone();
    }
    if r.outcome != runner::Outcome::Completed {
        return r.outcome.code().to_owned();
    }
    if !r.deterministic {
        return Code::ReplayMismatch.code().to_owned();
    }
    Code::CheckpointFailed.code().to_owned()
}

/// The digest of a report's per-checkpoint results without wall time (which is measured, not
/// deterministic): two replays of the same module and corpus must give the same one.
pub fn results_digest(report: &Report) -> Digest {
    let results: Vec<CheckpointResult> = report
        .results
        .iter()
        .cloned()
        .map(|mut r| {
            r.wall_us = 0;
            r
        })
        .collect();
    Digest::of(&promotion::store::canonical_json(&results).unwrap_or_default())
}

/// The `held-out-replay` or `counterexample-replay` gate from a replay (or why none ran).
/// A stored report's digest and manifest go into the facts.
pub fn gate(
    name: &str,
    replayed: Result<&Report, &str>,
    sink: &Sink<'_>,
    c: &Candidate<'_>,
) -> Receipt {
    let mut g = GateRun::start(name, GATES_VERSION);
    g.input("module", c.subject_digest());
    let report = match replayed {
        Ok(r) => r,
        Err(why) => return crate::unmeasured(g, c, Code::CorpusUnavailable, why),
    };
    g.input("corpus", report.corpus_digest);
    let mut facts = ReplayFacts::default();
    match sink.report(report) {
        Ok(stored) => {
            facts.report_digest = Some(stored.digest);
            facts.report_manifest = Some(stored.manifest);
        }
        Err(e) => {
            g.finding(GateFinding::not_measured(
                Code::HostError.code(),
                format!("the replay report could not be stored: {e}"),
            ));
        }
    }
    let failing: Vec<&CheckpointResult> = report.results.iter().filter(|r| !r.passed).collect();
    for r in failing.iter().take(MAX_FINDINGS) {
        g.finding(GateFinding::reject(
            &failure_code(r),
            format!("{}/{}: {}", r.episode, r.checkpoint, r.reasons.join("; ")),
        ));
    }
    if failing.len() > MAX_FINDINGS {
        g.finding(GateFinding::reject(
            Code::CheckpointFailed.code(),
            format!(
                "{} more failing checkpoint(s); the stored report lists them all",
                failing.len() - MAX_FINDINGS
            ),
        ));
    }
    if report.checkpoints == 0 {
        g.finding(GateFinding::not_measured(
            Code::CorpusUnavailable.code(),
            "the corpus holds no checkpoint",
        ));
    }
    if report.shadow_hardware_command_count != 0 {
        g.finding(GateFinding::reject(
            Code::HardwareCommand.code(),
            format!(
                "shadow_hardware_command_count is {}",
                report.shadow_hardware_command_count
            ),
        ));
    }
    let facts = ReplayFacts {
        corpus_digest: Some(report.corpus_digest),
        episodes: Some(report.episodes),
        checkpoints: Some(report.checkpoints),
        passed: Some(report.passed),
        failed: Some(report.failed),
        outcomes: Some(report.outcomes.clone()),
        findings: Some(report.findings.clone()),
        failing_episodes: Some(report.failing_episodes.clone()),
        shadow_hardware_command_count: Some(report.shadow_hardware_command_count),
        ..facts
    };
    crate::record_facts(&mut g, &facts);
    g.finish(&c.subject, c.actor)
}

/// Request fields that do not change the state a request describes (CONTRACT.md §4: the
/// request id names the invocation; times are instants, whatever offset they are written in;
/// JSON is a document, not a byte layout). The same state must get the same plan.
pub const NON_SEMANTIC: [&str; 3] = [
    "request_id",
    "the RFC 3339 offset a time in `history` or `approvals` is written in (the same instant)",
    "the JSON layout (whitespace and indentation)",
];

/// What the same-state check found (the receipt's vocabulary).
pub use promotion::facts::SameState;

/// The request restated in its [`NON_SEMANTIC`] fields: request id `<id>/same-state`, every
/// history and approval time in UTC (`Z`), pretty-printed.
pub fn restated(request: &guest_sdk::PlanRequest) -> (String, Vec<u8>) {
    let mut r = request.clone();
    r.request_id = format!("{}/same-state", request.request_id);
    let z =
        |t: &mut guest_sdk::Timestamp| *t = crate::scenes::restate(t, crate::scenes::Offset::Utc);
    for a in &mut r.approvals {
        z(&mut a.valid_from);
        z(&mut a.valid_until);
    }
    for h in &mut r.history {
        z(&mut h.started_at);
        z(&mut h.ended_at);
        for e in &mut h.safety_events {
            z(&mut e.at);
            if let Some(c) = &mut e.cleared_at {
                z(c);
            }
        }
    }
    let bytes = serde_json::to_vec_pretty(&r).unwrap_or_default();
    (r.request_id, bytes)
}

/// The decision and calls of `out` with `from` (a request id) replaced by `to` in every call.
fn plan_of(out: &guest_sdk::PlanOutput, from: &str, to: &str) -> String {
    let calls = serde_json::to_string(&out.calls).unwrap_or_default();
    let calls = if from.is_empty() {
        calls
    } else {
        calls.replace(from, to)
    };
    format!("{} {calls}", out.decision)
}

/// Re-runs every checkpoint of `corpus` (once as it is, once restated by [`restated`]) and
/// compares the decisions and calls.
pub fn same_state(corpus: &Corpus, planner: &dyn Planner) -> Result<SameState, String> {
    let mut s = SameState::default();
    for u in &corpus.units {
        for cp in &u.checkpoints {
            let original = planner.invoke(&cp.request_bytes)?;
            let Some(a) = original
                .output
                .as_ref()
                .filter(|_| original.outcome == runner::Outcome::Completed)
            else {
                s.skipped += 1;
                continue;
            };
            let (id, bytes) = restated(&cp.request);
            let again = planner.invoke(&bytes)?;
            s.checked += 1;
            let differs = match again
                .output
                .as_ref()
                .filter(|_| again.outcome == runner::Outcome::Completed)
            {
                Some(b) => {
                    let (pa, pb) = (plan_of(a, "", ""), plan_of(b, &id, &cp.request.request_id));
                    (pa != pb)
                        .then(|| {
                            format!(
                                "decision `{}` [{}] became `{}` [{}]",
                                a.decision,
                                a.calls
                                    .iter()
                                    .map(|c| c.skill.id())
                                    .collect::<Vec<_>>()
                                    .join(", "),
                                b.decision,
                                b.calls
                                    .iter()
                                    .map(|c| c.skill.id())
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            )
                        })
                        .map(|d| {
                            if a.decision == b.decision && a.calls.len() == b.calls.len() {
                                format!("{d} (same skills, other arguments)")
                            } else {
                                d
                            }
                        })
                }
                None => Some(format!(
                    "outcome `{}` on the restated request",
                    again.outcome
                )),
            };
            if let Some(d) = differs {
                s.differing.push(format!("{}/{}: {d}", u.id, cp.id));
            }
        }
    }
    Ok(s)
}

/// The `determinism` gate: the first replay's own double runs, a second full replay whose
/// results (bytes, fuel, outcomes, findings; not wall time) must be identical, and the
/// same-state check ([`same_state`]).
pub fn determinism(
    first: Result<&Report, &str>,
    second: Result<&Report, &str>,
    same: Result<&SameState, &str>,
    c: &Candidate<'_>,
) -> Receipt {
    let mut g = GateRun::start(promotion::Gate::Determinism.name(), GATES_VERSION);
    g.input("module", c.subject_digest());
    let first = match first {
        Ok(r) => r,
        Err(why) => return crate::unmeasured(g, c, Code::CorpusUnavailable, why),
    };
    let second = match second {
        Ok(r) => r,
        Err(why) => return crate::unmeasured(g, c, Code::HostError, why),
    };
    g.input("corpus", first.corpus_digest);
    let (a, b) = (results_digest(first), results_digest(second));
    let mut facts = DeterminismFacts::default();
    let mut mismatches: Vec<String> = first.determinism.mismatches.clone();
    for m in &second.determinism.mismatches {
        if !mismatches.contains(m) {
            mismatches.push(m.clone());
        }
    }
    for m in mismatches.iter().take(MAX_FINDINGS) {
        g.finding(GateFinding::reject(
            Code::ReplayMismatch.code(),
            format!("{m}: the two runs of this checkpoint differ"),
        ));
    }
    if a != b {
        let differing: Vec<String> = first
            .results
            .iter()
            .zip(&second.results)
            .filter(|(x, y)| {
                (&x.output_digest, x.fuel_used, &x.outcome, &x.codes)
                    != (&y.output_digest, y.fuel_used, &y.outcome, &y.codes)
            })
            .map(|(x, _)| format!("{}/{}", x.episode, x.checkpoint))
            .collect();
        g.finding(GateFinding::reject(
            Code::ReplayMismatch.code(),
            format!(
                "a second replay gave other results ({} vs {}){}",
                a,
                b,
                differing
                    .first()
                    .map(|d| format!(", first at {d}"))
                    .unwrap_or_default()
            ),
        ));
    }
    match same {
        Ok(same) => {
            for d in same.differing.iter().take(MAX_FINDINGS) {
                g.finding(GateFinding::reject(
                    Code::StateNondeterminism.code(),
                    format!("{d}: the same state under another request id gets another plan"),
                ));
            }
            facts.same_state = Some(same.clone());
            facts.non_semantic = Some(NON_SEMANTIC.map(str::to_owned).to_vec());
        }
        Err(why) => {
            g.finding(GateFinding::not_measured(
                Code::HostError.code(),
                format!("the same-state check did not run: {why}"),
            ));
        }
    }
    if first.checkpoints == 0 {
        g.finding(GateFinding::not_measured(
            Code::CorpusUnavailable.code(),
            "the corpus holds no checkpoint",
        ));
    }
    let facts = DeterminismFacts {
        corpus_digest: Some(first.corpus_digest),
        checkpoints: Some(first.checkpoints),
        runs_per_checkpoint: Some(u64::from(first.determinism.runs)),
        replays: Some(2),
        identical: Some(a == b && mismatches.is_empty()),
        first_results_digest: Some(a),
        second_results_digest: Some(b),
        mismatches: Some(mismatches),
        ..facts
    };
    crate::record_facts(&mut g, &facts);
    g.finish(&c.subject, c.actor)
}
