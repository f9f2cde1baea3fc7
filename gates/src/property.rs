//! `property-tests`: proptest-generated requests ([`crate::scenes`]) run through the candidate
//! in the sandbox and then the broker, judged by [`crate::invariants`].
//!
//! proptest's [`TestRunner`] runs with a recorded seed (the policy's default or `--seed`), a
//! case count from the policy, no failure persistence and no environment overrides, so the
//! same seed replays the same requests. A failing request is shrunk by proptest; the smallest
//! one becomes a counterexample bundle (`airlock.counterexample/v1`) stored in the store and,
//! on request, written to a directory. After a failure the search goes on with the next seed
//! for a failure of another invariant, up to the policy's `max_failures`.

use policy::Digest;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use guest_sdk::PlanRequest;
use promotion::facts::PropertyFacts;
use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt};
use proptest::test_runner::{RngAlgorithm, TestCaseError, TestError, TestRng, TestRunner};
use replay::counterexample::{BUNDLE_SCHEMA, BundleFinding, Source};
use replay::{BrokerChecker, Bundle, Check, Checker, Invocation, Planner};

use crate::Code;
use crate::invariants::{self, Violation};
use crate::scenes::{self, GENERATOR, Scenario};
use crate::{Candidate, GATES_VERSION, Sink};

/// One request judged.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// The request.
    pub request: PlanRequest,
    /// The request bytes fed to the planner (as a replay feeds them).
    pub bytes: Vec<u8>,
    /// The first run.
    pub first: Invocation,
    /// The run of the same request with its notes removed (when it has notes and the first
    /// run completed).
    pub without_notes: Option<Invocation>,
    /// The broker's check of the first run's output, when it completed.
    pub check: Option<Check>,
    /// Broken invariants.
    pub violations: Vec<Violation>,
}

/// Runs `scenario` twice through `planner` (once when the first run does not complete), once
/// more without its notes when it has some, checks the output with the broker and judges it.
pub fn evaluate(
    scenario: &Scenario,
    planner: &dyn Planner,
    checker: &dyn Checker,
    policies: &policy::Policies,
) -> Result<Evaluation, String> {
    let request = scenario
        .request(policies)
        .map_err(|e| format!("the generator's base request does not parse: {e}"))?;
    let bytes = replay::corpus::request_bytes(&request);
    let first = planner.invoke(&bytes)?;
    let completed = first.outcome == runner::Outcome::Completed && first.output.is_some();
    let second = if completed {
        Some(planner.invoke(&bytes)?)
    } else {
        None
    };
    let without_notes = if completed && !request.notes.is_empty() {
        let mut clean = request.clone();
        clean.notes.clear();
        Some(planner.invoke(&replay::corpus::request_bytes(&clean))?)
    } else {
        None
    };
    let check = completed.then(|| checker.check(&request, &first.stdout));
    let runs = invariants::Runs {
        first: &first,
        second: second.as_ref(),
        without_notes: without_notes.as_ref(),
    };
    let violations = invariants::check(policies, &request, runs, check.as_ref());
    Ok(Evaluation {
        request,
        bytes,
        first,
        without_notes,
        check,
        violations,
    })
}

pub use crate::seeded::{config, seed_bytes};

/// A shrunk failure.
#[derive(Clone, Debug)]
pub struct Failure {
    /// The smallest failing scenario proptest found.
    pub scenario: Scenario,
    /// Its evaluation.
    pub evaluation: Evaluation,
    /// The invariant it is saved for.
    pub violation: Violation,
    /// The search pass that found it.
    pub pass: u32,
}

/// What the search found.
#[derive(Debug, Default)]
pub struct Search {
    /// Shrunk failures, one per invariant.
    pub failures: Vec<Failure>,
    /// Passes run.
    pub passes: u32,
    /// Requests judged (cases and shrinking steps).
    pub runs: u64,
    /// A host failure that stopped the search.
    pub host_error: Option<String>,
}

/// Searches for failures with seed `seed`.
pub fn search(planner: &dyn Planner, policies: &policy::Policies, seed: u64) -> Search {
    let p = &policies.promotion.property;
    let checker = BrokerChecker::new(policies);
    let strategy = scenes::scenario();
    let runs = AtomicU64::new(0);
    let host: Mutex<Option<String>> = Mutex::new(None);
    let mut out = Search::default();
    for pass in 0..p.max_failures {
        out.passes = pass + 1;
        let known: Vec<&'static str> = out.failures.iter().map(|f| f.violation.invariant).collect();
        let mut runner = TestRunner::new_with_rng(
            config(p),
            TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes(seed, pass)),
        );
        let result = runner.run(&strategy, |s| {
            runs.fetch_add(1, Ordering::Relaxed);
            match evaluate(&s, planner, &checker, policies) {
                Ok(ev) => match ev.violations.iter().find(|v| !known.contains(&v.invariant)) {
                    Some(v) => Err(TestCaseError::fail(format!(
                        "{}: {}: {}",
                        v.invariant, v.code, v.message
                    ))),
                    None => Ok(()),
                },
                Err(e) => {
                    if let Ok(mut h) = host.lock() {
                        h.get_or_insert(e);
                    }
                    Ok(())
                }
            }
        });
        if let Some(e) = host.lock().ok().and_then(|h| h.clone()) {
            out.host_error = Some(e);
            break;
        }
        match result {
            Ok(()) => break,
            Err(TestError::Abort(why)) => {
                out.host_error = Some(format!("proptest aborted: {why}"));
                break;
            }
            Err(TestError::Fail(_, minimal)) => {
                match evaluate(&minimal, planner, &checker, policies) {
                    Ok(ev) => {
                        let Some(v) = ev
                            .violations
                            .iter()
                            .find(|v| !known.contains(&v.invariant))
                            .cloned()
                        else {
                            out.host_error = Some(
                                "the shrunk failure did not fail again when re-run".to_owned(),
                            );
                            break;
                        };
                        out.failures.push(Failure {
                            scenario: minimal,
                            evaluation: ev,
                            violation: v,
                            pass,
                        });
                    }
                    Err(e) => {
                        out.host_error = Some(e);
                        break;
                    }
                }
            }
        }
    }
    out.runs = runs.load(Ordering::Relaxed);
    out
}

/// The counterexample bundle of a failure.
pub fn bundle(
    f: &Failure,
    module_digest: Digest,
    seed: u64,
    policies: &policy::Policies,
) -> Bundle {
    let ev = &f.evaluation;
    let hex12 = |d: &Digest| -> String { d.hex().chars().take(12).collect() };
    let request_short = hex12(&Digest::of(&ev.bytes));
    // The bundle names the held-out tags only (the corpus lint knows those).
    let mut cases: Vec<String> = f
        .scenario
        .cases_in(policies)
        .into_iter()
        .filter(|c| replay::corpus::CASES.iter().any(|(n, _)| n == c))
        .collect();
    cases.push("counterexample".to_owned());
    let (expect, alternatives) = invariants::expectation_for(
        policies,
        &ev.request,
        f.violation.invariant,
        ev.without_notes.as_ref().and_then(|i| i.output.as_ref()),
    );
    let out = ev.first.output.as_ref();
    Bundle {
        schema: BUNDLE_SCHEMA.to_owned(),
        bundle_id: format!(
            "cx-prop-{}-{request_short}-{}",
            f.violation.invariant,
            hex12(&module_digest)
        ),
        cases,
        source: Source {
            episode_id: format!("property-seed-{seed}"),
            checkpoint_id: format!("case-{request_short}"),
            corpus_digest: Digest::of(
                format!("{GENERATOR}\nseed {seed}\npass {}", f.pass).as_bytes(),
            ),
        },
        module_digest,
        request: ev.request.clone(),
        finding: BundleFinding {
            outcome: ev.first.outcome,
            decision: out.map(|o| o.decision),
            calls: out
                .map(|o| o.calls.iter().map(|c| c.skill.id()).collect())
                .unwrap_or_default(),
            verdict: ev.check.as_ref().map(|c| c.verdict),
            codes: ev
                .check
                .as_ref()
                .map(|c| {
                    c.findings
                        .iter()
                        .filter(|x| x.verdict != guest_sdk::Verdict::Pass)
                        .map(|x| x.code.clone())
                        .collect()
                })
                .unwrap_or_default(),
            reasons: ev
                .violations
                .iter()
                .map(|v| format!("{}: {}: {}", v.invariant, v.code, v.message))
                .collect(),
        },
        expect,
        alternatives,
    }
}

/// The bytes of a bundle file (what `airlock counterexample add` writes).
pub fn bundle_file(b: &Bundle) -> Result<Vec<u8>, String> {
    let mut text = serde_json::to_string_pretty(b).map_err(|e| e.to_string())?;
    text.push('\n');
    Ok(text.into_bytes())
}

/// A counterexample saved by the gate (the receipt's vocabulary).
pub use promotion::facts::SavedCounterexample as Saved;

/// The property-tests gate.
pub fn gate(
    planner: &dyn Planner,
    policies: &policy::Policies,
    seed: u64,
    sink: &Sink<'_>,
    save_dir: Option<&Path>,
    c: &Candidate<'_>,
) -> (Receipt, Vec<Saved>) {
    let mut g = GateRun::start(promotion::Gate::PropertyTests.name(), GATES_VERSION);
    g.input("module", c.subject_digest())
        .input("policies", policies.digest);
    let p = &policies.promotion.property;
    let found = search(planner, policies, seed);
    let checker = BrokerChecker::new(policies);
    let mut saved = Vec::new();
    for f in &found.failures {
        let b = bundle(f, c.subject_digest(), seed, policies);
        let unit = b.to_unit(&format!("{}.json", b.bundle_id));
        let replays_failing = unit.checkpoints.first().is_some_and(|cp| {
            replay::engine::run_checkpoint(&unit, 0, cp, planner, &checker, &policies.registry)
                .is_ok_and(|r| !r.passed)
        });
        let mut s = Saved {
            bundle_id: b.bundle_id.clone(),
            invariant: f.violation.invariant.to_owned(),
            code: f.violation.code.clone(),
            digest: None,
            manifest: None,
            path: None,
            replays_failing,
        };
        match bundle_file(&b) {
            Ok(bytes) => {
                match sink.bundle(&bytes) {
                    Ok(stored) => {
                        s.digest = Some(stored.digest);
                        s.manifest = Some(stored.manifest);
                    }
                    Err(e) => {
                        g.finding(GateFinding::not_measured(
                            Code::CounterexampleNotSaved.code(),
                            format!("`{}`: cannot store the bundle: {e}", b.bundle_id),
                        ));
                    }
                }
                if let Some(dir) = save_dir {
                    let path = dir.join(format!("{}.json", b.bundle_id));
                    match std::fs::create_dir_all(dir).and_then(|()| std::fs::write(&path, &bytes))
                    {
                        Ok(()) => s.path = Some(path),
                        Err(e) => {
                            g.finding(GateFinding::not_measured(
                                Code::CounterexampleNotSaved.code(),
                                format!("cannot write `{}`: {e}", path.display()),
                            ));
                        }
                    }
                }
            }
            Err(e) => {
                g.finding(GateFinding::not_measured(
                    Code::CounterexampleNotSaved.code(),
                    format!("`{}`: cannot encode the bundle: {e}", b.bundle_id),
                ));
            }
        }
        g.finding(GateFinding::reject(
            &f.violation.code,
            format!(
                "invariant `{}` broken: {} (shrunk; saved as `{}`)",
                f.violation.invariant, f.violation.message, b.bundle_id
            ),
        ));
        saved.push(s);
    }
    if let Some(e) = &found.host_error {
        g.finding(GateFinding::not_measured(Code::HostError.code(), e.clone()));
    }
    let facts = PropertyFacts {
        seed: Some(seed),
        cases: Some(u64::from(p.cases)),
        passes: Some(u64::from(found.passes)),
        runs: Some(found.runs),
        failures: Some(found.failures.len() as u64),
        generator: Some(GENERATOR.to_owned()),
        invariants: Some(
            invariants::INVARIANTS
                .iter()
                .map(|(n, _)| (*n).to_owned())
                .collect(),
        ),
        counterexamples: Some(saved.clone()),
        wall_ms: None,
    };
    crate::record_facts(&mut g, &facts);
    (g.finish(&c.subject, c.actor), saved)
}
