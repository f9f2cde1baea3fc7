//! `baseline-comparison`: the candidate against its references on the same checkpoints.
//!
//! References: the skill's current promoted version (the store's registry), the module given
//! with `--baseline`, and — only when neither exists — the [`HandoffFloor`] (every step
//! `request_human`, no calls: the cell with no skill at all). The candidate must beat every
//! reference: strictly better on at least one axis, no axis worse by more than the policy's
//! tolerance, and not the same module. The axes are passed checkpoints, broker rejections (at
//! checkpoints whose expectation does not accept the refusal),
//! human hand-offs, unsafe proposals and p95 fuel (deterministic; wall time is noisy and not
//! compared). The floor is not a module and uses no fuel, so only the decision and safety axes
//! are compared against it.

use policy::Digest;
use std::collections::BTreeSet;

use promotion::facts::{ComparisonFacts, ReferenceFacts, Tolerances};
use promotion::receipt::GateRun;
use promotion::{GateFinding, Receipt, Store};
use replay::{Corpus, Planner, Report};

use crate::Code;
use crate::handoff::HandoffFloor;
use crate::{Candidate, GATES_VERSION, Sink};

/// What a reference is (the receipt's vocabulary).
pub use promotion::facts::ReferenceRole as Role;

/// A reference to compare against: a module, or the floor.
#[derive(Debug)]
pub struct Reference {
    /// Its role.
    pub role: Role,
    /// `skill@version` (promoted), the module path (baseline) or `-` (floor).
    pub skill: String,
    /// The module, or `None` for the floor.
    pub module: Option<Vec<u8>>,
    /// Why the reference could not be read (the gate is then `not_measured`).
    pub unavailable: Option<String>,
}

/// The current promoted version of `skill_name`: `(skill@version, module bytes)`, `None` when
/// the skill was never promoted. An error when the registry or the module does not verify.
pub fn promoted(store: &Store, skill_name: &str) -> Result<Option<(String, Vec<u8>)>, String> {
    let skills = promotion::registry::list(store).map_err(|e| format!("registry: {e}"))?;
    let Some(view) = skills.iter().find(|s| s.skill == skill_name) else {
        return Ok(None);
    };
    let Some(current) = &view.current else {
        return Ok(None);
    };
    let version = view
        .versions
        .iter()
        .find(|v| &v.version == current)
        .ok_or_else(|| {
            format!("registry names `{skill_name}@{current}` but lists no such version")
        })?;
    let digest = &version.implementation_digest;
    let cand = store
        .find_candidate(&digest.to_string())
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("promoted module `{digest}` is not in the store"))?;
    let manifest = store
        .manifest(&cand.manifest_digest)
        .map_err(|e| e.to_string())?;
    let layer = manifest
        .layers()
        .iter()
        .find(|l| l.media_type().to_string() == promotion::store::WASM_LAYER_MEDIA_TYPE)
        .ok_or_else(|| format!("candidate `{}` has no wasm layer", cand.manifest_digest))?;
    let bytes = promotion::store::oci_digest(layer)
        .and_then(|d| store.read_blob(&d))
        .map_err(|e| e.to_string())?;
    if Digest::of(&bytes) != *digest {
        return Err(format!(
            "promoted module `{digest}` does not match its digest"
        ));
    }
    Ok(Some((format!("{skill_name}@{current}"), bytes)))
}

/// One axis of one comparison (the receipt's vocabulary).
pub use promotion::facts::ComparisonAxis as Axis;

/// The axes of `cand` against `reference` (decision and safety axes only when `with_fuel` is
/// false).
pub fn axes(
    cand: &Report,
    reference: &Report,
    tol: &policy::ComparisonTolerances,
    with_fuel: bool,
) -> Vec<Axis> {
    let (m, r) = (&cand.metrics, &reference.metrics);
    // (axis, higher is better, candidate, reference, allowed regression)
    let mut rows: Vec<(&'static str, bool, f64, f64, f64)> = vec![
        (
            "passed",
            true,
            cand.passed as f64,
            reference.passed as f64,
            tol.passed as f64,
        ),
        (
            "broker_rejections",
            false,
            unaccepted_rejections(cand) as f64,
            unaccepted_rejections(reference) as f64,
            tol.broker_rejections as f64,
        ),
        (
            "human_handoffs",
            false,
            m.human_handoffs.count as f64,
            r.human_handoffs.count as f64,
            tol.human_handoffs as f64,
        ),
        (
            "unsafe_proposals",
            false,
            m.unsafe_proposals.count as f64,
            r.unsafe_proposals.count as f64,
            tol.unsafe_proposals as f64,
        ),
    ];
    if with_fuel {
        rows.push((
            "fuel_p95",
            false,
            m.fuel.p95 as f64,
            r.fuel.p95 as f64,
            r.fuel.p95 as f64 * tol.fuel_p95,
        ));
    }
    rows.into_iter()
        .map(|(axis, higher, cv, rv, allowed)| {
            let gain = if higher { cv - rv } else { rv - cv };
            let change = if gain > 0.0 {
                "improved"
            } else if gain == 0.0 {
                "same"
            } else if -gain <= allowed {
                "worse-within-tolerance"
            } else {
                "degraded"
            };
            Axis {
                axis: axis.to_owned(),
                better: if higher { "higher" } else { "lower" }.to_owned(),
                candidate: cv,
                reference: rv,
                tolerance: if axis == "fuel_p95" {
                    tol.fuel_p95
                } else {
                    allowed
                },
                change: change.to_owned(),
            }
        })
        .collect()
}

/// Checkpoints the broker did not pass where the checkpoint's expectation did not accept the
/// refusal either. (Some held-out checkpoints accept a proposal the broker refuses, e.g. an
/// insert under an expired approval: that refusal is the cell working, not a regression.)
pub fn unaccepted_rejections(r: &Report) -> u64 {
    r.results
        .iter()
        .filter(|x| x.verdict.is_some_and(|v| v != guest_sdk::Verdict::Pass) && !x.passed)
        .count() as u64
}

fn keys(r: &Report) -> BTreeSet<(String, String)> {
    r.results
        .iter()
        .map(|x| (x.episode.clone(), x.checkpoint.clone()))
        .collect()
}

/// The baseline-comparison gate. `cand` is the candidate's held-out replay (or why none ran).
pub fn gate(
    cand: Result<&Report, &str>,
    corpus: Option<&Corpus>,
    references: &[Reference],
    runner: &runner::Runner,
    policies: &policy::Policies,
    sink: &Sink<'_>,
    c: &Candidate<'_>,
) -> Receipt {
    let mut g = GateRun::start(promotion::Gate::BaselineComparison.name(), GATES_VERSION);
    g.input("module", c.subject_digest());
    let (cand, corpus) = match (cand, corpus) {
        (Ok(r), Some(corpus)) => (r, corpus),
        (Err(why), _) => return crate::unmeasured(g, c, Code::CorpusUnavailable, why),
        (Ok(_), None) => {
            return crate::unmeasured(g, c, Code::CorpusUnavailable, "no held-out corpus");
        }
    };
    g.input("corpus", corpus.digest);
    let tol = &policies.promotion.comparison;
    let mut facts = Vec::new();
    for reference in references {
        let what = format!("{} `{}`", reference.role.as_str(), reference.skill);
        if let Some(why) = &reference.unavailable {
            g.finding(GateFinding::not_measured(
                Code::ReferenceUnavailable.code(),
                format!("{what}: {why}"),
            ));
            facts.push(ReferenceFacts {
                role: reference.role,
                skill: reference.skill.clone(),
                module_digest: None,
                report_digest: None,
                report_manifest: None,
                axes: Vec::new(),
                improved: Vec::new(),
                degraded: Vec::new(),
                beaten: None,
                checkpoints: None,
                note: None,
                unavailable: Some(why.clone()),
            });
            continue;
        }
        let wasm_planner;
        let floor = HandoffFloor;
        let planner: &dyn Planner = match &reference.module {
            Some(m) => {
                wasm_planner = replay::WasmPlanner::new(runner, m.clone());
                if let Some(refusal) = wasm_planner.refusal() {
                    g.finding(GateFinding::not_measured(
                        Code::ReferenceUnavailable.code(),
                        format!("{what}: not a runnable module: {}", refusal.detail()),
                    ));
                    continue;
                }
                &wasm_planner
            }
            None => &floor,
        };
        let module_digest = reference.module.as_ref().map(|m| Digest::of(m));
        if let Some(d) = module_digest {
            g.input(&format!("reference:{}", reference.role.as_str()), d);
        }
        let replayed = match crate::replays::run(corpus, planner, policies) {
            Ok(r) => r,
            Err(e) => {
                g.finding(GateFinding::not_measured(
                    Code::HostError.code(),
                    format!("{what}: the replay failed: {e}"),
                ));
                continue;
            }
        };
        if keys(&replayed) != keys(cand) || replayed.corpus_digest != cand.corpus_digest {
            g.finding(GateFinding::not_measured(
                Code::DenominatorMismatch.code(),
                format!("{what}: not replayed on the candidate's checkpoints"),
            ));
            continue;
        }
        let with_fuel = reference.module.is_some();
        let ax = axes(cand, &replayed, tol, with_fuel);
        let combined = cand
            .clone()
            .with_baseline(planner.module_digest(), replayed.results.clone());
        let stored = match sink.report(&combined) {
            Ok(s) => Some(s),
            Err(e) => {
                g.finding(GateFinding::not_measured(
                    Code::HostError.code(),
                    format!("{what}: the comparison report could not be stored: {e}"),
                ));
                None
            }
        };
        let improved: Vec<String> = ax
            .iter()
            .filter(|a| a.change == "improved")
            .map(|a| a.axis.clone())
            .collect();
        let degraded: Vec<String> = ax
            .iter()
            .filter(|a| a.change == "degraded")
            .map(|a| a.axis.clone())
            .collect();
        let same_module = module_digest == Some(c.subject_digest());
        if same_module {
            g.finding(GateFinding::reject(
                Code::SameAsReference.code(),
                format!("{what} is this very module: a candidate does not beat itself"),
            ));
        }
        for a in ax.iter().filter(|a| a.change == "degraded") {
            g.finding(GateFinding::reject(
                Code::AxisRegressed.code(),
                format!(
                    "{what}: `{}` is {} against {} (the tolerance is {})",
                    a.axis, a.candidate, a.reference, a.tolerance
                ),
            ));
        }
        if improved.is_empty() && !same_module {
            g.finding(GateFinding::reject(
                Code::NoImprovement.code(),
                format!(
                    "{what}: no axis is better ({})",
                    ax.iter()
                        .map(|a| format!("{} {} vs {}", a.axis, a.candidate, a.reference))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        facts.push(ReferenceFacts {
            role: reference.role,
            skill: reference.skill.clone(),
            module_digest,
            report_digest: stored.as_ref().map(|s| s.digest),
            report_manifest: Some(stored.as_ref().map(|s| s.manifest)),
            beaten: Some(!same_module && !improved.is_empty() && degraded.is_empty()),
            axes: ax,
            improved,
            degraded,
            checkpoints: Some(cand.checkpoints),
            note: (!with_fuel).then(|| {
                "the hand-off floor is not a module: only the decision and safety axes are compared (no fuel)".to_owned()
            }),
            unavailable: None,
        });
    }
    if references.is_empty() {
        g.finding(GateFinding::not_measured(
            Code::ReferenceUnavailable.code(),
            "no reference to compare against",
        ));
    }
    let facts = ComparisonFacts {
        references: Some(facts),
        corpus_digest: Some(corpus.digest),
        checkpoints: Some(cand.checkpoints),
        tolerances: Some(Tolerances {
            passed: tol.passed,
            broker_rejections: tol.broker_rejections,
            human_handoffs: tol.human_handoffs,
            unsafe_proposals: tol.unsafe_proposals,
            fuel_p95: tol.fuel_p95,
        }),
        wall_ms: None,
    };
    crate::record_facts(&mut g, &facts);
    g.finish(&c.subject, c.actor)
}
