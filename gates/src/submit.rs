//! `airlock submit`: intake, then the post-intake gates, then one status.

use policy::Digest;
use std::path::{Path, PathBuf};

use promotion::facts::{Generations, WallTime};
use promotion::{
    PromotionError, Receipt, ReceiptSubject, SkillId, Status, Store, SubmitContext, Verdict,
};

use crate::Code;
use crate::compare::{self, Reference, Role};
use crate::property::{self, Saved};
use crate::sandbox::SandboxPlanner;
use crate::{Candidate, GATES, Inputs, Sink, not_run, replays, resources, smoke};

/// A host failure that stopped a submission (the store is left as intake wrote it).
pub type GateRunError = PromotionError;

/// The reason recorded on every post-intake gate when intake rejected the candidate.
pub const NOT_RUN_INTAKE_REJECTED: &str = "not run: intake rejected";

/// What [`submit`] did: the one submission result, intake's fields filled in by every
/// post-intake gate (receipts in [`GATES`] order after intake's, the seed, the counterexamples).
pub use promotion::Submission;

/// Submits `source` as `skill`: intake ([`promotion::submit`]); when it passed, every gate of
/// [`GATES`]; their receipts are attached to the candidate and signed; the status is
/// `awaiting-review` only when every receipt (intake's and the gates') is `pass`.
pub fn submit(
    store_path: &Path,
    source: &Path,
    skill: &SkillId,
    ctx: &SubmitContext<'_>,
    inputs: &Inputs,
) -> Result<Submission, GateRunError> {
    let intake = promotion::submit(store_path, source, skill, ctx)?;
    let subject = ReceiptSubject {
        skill: skill.id(),
        digest: intake.digest,
    };
    let Some(rec) = &intake.recorded else {
        // Nothing recorded (no module): nothing to attach receipts to.
        let mut gates = intake.gates.clone();
        gates.extend(not_run(&subject, &ctx.actor, NOT_RUN_INTAKE_REJECTED));
        return Ok(Submission {
            digest: intake.digest,
            status: Status::Rejected,
            gates,
            recorded: None,
            cause: intake.cause,
            seed: None,
            counterexamples: Vec::new(),
        });
    };
    let store = Store::open(store_path)?;
    let module = module_of(&store, &rec.candidate.manifest_digest)?;
    let (post, seed, counterexamples) = if intake.status == Status::AwaitingReview {
        let c = Candidate {
            module: &module,
            skill_name: &skill.name,
            subject: subject.clone(),
            actor: &ctx.actor,
        };
        let sink = Sink::new(&store, rec.candidate.manifest_digest);
        let (receipts, seed, saved) = run_gates(&store, &sink, &c, ctx.policies, inputs);
        (receipts, Some(seed), saved)
    } else {
        (
            not_run(&subject, &ctx.actor, NOT_RUN_INTAKE_REJECTED),
            None,
            Vec::new(),
        )
    };
    let mut gates = intake.gates.clone();
    gates.extend(post.iter().cloned());
    let status = if gates.iter().all(|g| g.verdict == Verdict::Pass) {
        Status::AwaitingReview
    } else {
        Status::Rejected
    };
    // Signed in the same index write as they are recorded: a kill never leaves a gate receipt
    // without its attestation (which `verify` would rightly call tampering).
    let key = promotion::attest::pipeline_key(&store)?;
    let signer = promotion::attest::receipt_signer(&key);
    let mut recorded = store.record_candidate_signed(
        &module,
        &skill.name,
        &skill.version,
        status.into(),
        &ctx.actor,
        &post,
        Some(&signer),
    )?;
    promotion::attest::attest_candidate(&store, &recorded.candidate.manifest_digest)?;
    let mut receipts = rec.receipts.clone();
    receipts.append(&mut recorded.receipts);
    recorded.receipts = receipts;
    recorded.existed = rec.existed;
    let cause = gates.iter().find_map(|g| {
        g.findings
            .iter()
            .find(|f| f.verdict != Verdict::Pass)
            .map(|f| format!("{}: {}: {}", g.gate.name, f.code, f.message))
    });
    Ok(Submission {
        digest: intake.digest,
        status,
        gates,
        recorded: Some(recorded),
        cause: if status == Status::AwaitingReview {
            None
        } else {
            cause
        },
        seed,
        counterexamples,
    })
}

/// The module bytes of a recorded candidate.
fn module_of(store: &Store, manifest_digest: &Digest) -> Result<Vec<u8>, PromotionError> {
    let manifest = store.manifest(manifest_digest)?;
    let layer = manifest
        .layers()
        .iter()
        .find(|l| l.media_type().to_string() == promotion::store::WASM_LAYER_MEDIA_TYPE)
        .ok_or_else(|| PromotionError::Store {
            message: format!("candidate `{manifest_digest}` has no wasm layer"),
        })?;
    store.read_blob(&promotion::store::oci_digest(layer)?)
}

/// The references of the comparison: promoted version, `--baseline`, else the floor.
fn references(
    store: &Store,
    skill_name: &str,
    baseline: Option<&PathBuf>,
    policies: &policy::Policies,
) -> Vec<Reference> {
    let mut refs = Vec::new();
    match compare::promoted(store, skill_name) {
        Ok(Some((id, bytes))) => refs.push(Reference {
            role: Role::Promoted,
            skill: id,
            module: Some(bytes),
            unavailable: None,
        }),
        Ok(None) => {}
        Err(e) => refs.push(Reference {
            role: Role::Promoted,
            skill: skill_name.to_owned(),
            module: None,
            unavailable: Some(e),
        }),
    }
    if let Some(path) = baseline {
        let skill = path.display().to_string();
        // Bounded like every module door: an oversized baseline is never held in memory.
        match analysis::read_module(path, &policies.runner) {
            Ok(analysis::ModuleFile::Bytes(bytes)) => refs.push(Reference {
                role: Role::Baseline,
                skill,
                module: Some(bytes),
                unavailable: None,
            }),
            Ok(analysis::ModuleFile::TooLarge(a)) => refs.push(Reference {
                role: Role::Baseline,
                skill,
                module: None,
                unavailable: Some(format!(
                    "`{}` ({} bytes) is over the module-size limit",
                    path.display(),
                    a.facts.module_bytes
                )),
            }),
            Err(e) => refs.push(Reference {
                role: Role::Baseline,
                skill,
                module: None,
                unavailable: Some(format!("cannot read `{}`: {e}", path.display())),
            }),
        }
    }
    if refs.is_empty() {
        refs.push(Reference {
            role: Role::HandoffFloor,
            skill: "-".to_owned(),
            module: None,
            unavailable: None,
        });
    }
    refs
}

/// Runs every post-intake gate; returns the receipts in [`GATES`] order, the seed used and the
/// counterexamples saved.
pub fn run_gates(
    store: &Store,
    sink: &Sink<'_>,
    c: &Candidate<'_>,
    policies: &policy::Policies,
    inputs: &Inputs,
) -> (Vec<Receipt>, u64, Vec<Saved>) {
    let seed = inputs.seed.unwrap_or(policies.promotion.property.seed);
    let runner = match runner::Runner::new(&policies.runner) {
        Ok(r) => r.with_envelope(&policies.envelope),
        Err(e) => {
            let why = format!("the sandbox could not start: {e}");
            let receipts = GATES
                .iter()
                .map(|name| {
                    crate::unmeasured(
                        promotion::receipt::GateRun::start(name, crate::GATES_VERSION),
                        c,
                        Code::HostError,
                        &why,
                    )
                })
                .collect();
            return (receipts, seed, Vec::new());
        }
    };
    let planner = SandboxPlanner::new(&runner, c.module.to_vec());
    let held = replays::load_corpus(&inputs.corpus, policies);
    let counter = replays::load_corpus(&inputs.counterexamples, policies);
    let err = |e: &String| e.clone();
    // Wall time of each gate's own work, milliseconds (the shared held-out replay counts for
    // `held-out-replay`; `resource-profile` and `baseline-comparison` reuse it).
    let mut ms: [u64; 7] = [0; 7];
    let clock = std::time::Instant::now;
    let since = |t: std::time::Instant| u64::try_from(t.elapsed().as_millis()).unwrap_or(u64::MAX);

    let t = clock();
    let smoke = smoke::gate(
        &planner,
        held.as_ref().map_err(String::as_str),
        policies.promotion.smoke_episodes,
        c,
    );
    ms[0] = since(t);

    let t = clock();
    planner.reset_usage();
    let first = held
        .as_ref()
        .map_err(err)
        .and_then(|corpus| replays::run(corpus, &planner, policies));
    let usage = first
        .as_ref()
        .map(|_| planner.usage().into_values().collect::<Vec<_>>())
        .map_err(String::as_str);
    ms[2] = since(t);
    let t = clock();
    let stress = resources::run_stress(&planner, policies, seed);
    let resources = resources::gate(
        usage,
        stress.as_deref().map_err(String::as_str),
        planner.limits(),
        &policies.promotion.resources,
        c,
    );
    ms[1] = since(t);
    let t = clock();
    let held_out = replays::gate(
        promotion::Gate::HeldOutReplay.name(),
        first.as_ref().map_err(String::as_str),
        sink,
        c,
    );
    ms[2] += since(t);

    let t = clock();
    let counter_report = counter
        .as_ref()
        .map_err(err)
        .and_then(|corpus| replays::run(corpus, &planner, policies));
    let counterexample = replays::gate(
        promotion::Gate::CounterexampleReplay.name(),
        counter_report.as_ref().map_err(String::as_str),
        sink,
        c,
    );
    ms[3] = since(t);

    let t = clock();
    let second = match (&held, &first) {
        (Ok(corpus), Ok(_)) => replays::run(corpus, &planner, policies),
        (Err(e), _) | (_, Err(e)) => Err(e.clone()),
    };
    let same = held
        .as_ref()
        .map_err(err)
        .and_then(|corpus| replays::same_state(corpus, &planner));
    let determinism = replays::determinism(
        first.as_ref().map_err(String::as_str),
        second.as_ref().map_err(String::as_str),
        same.as_ref().map_err(String::as_str),
        c,
    );
    ms[4] = since(t);

    let t = clock();
    let (property, saved) = property::gate(
        &planner,
        policies,
        seed,
        sink,
        inputs.save_counterexamples.as_deref(),
        c,
    );
    ms[5] = since(t);

    let t = clock();
    let refs = references(store, c.skill_name, inputs.baseline.as_ref(), policies);
    let comparison = compare::gate(
        first.as_ref().map_err(String::as_str),
        held.as_ref().ok(),
        &refs,
        &runner,
        policies,
        sink,
        c,
    );
    ms[6] = since(t);
    let mut receipts = vec![
        smoke,
        resources,
        held_out,
        counterexample,
        determinism,
        property,
        comparison,
    ];
    for (r, wall_ms) in receipts.iter_mut().zip(ms) {
        crate::add_facts(r, &WallTime { wall_ms });
    }
    // The generations the held-out evidence was gathered under (the rollback tuple reads them).
    if let (Ok(corpus), Some(r)) = (
        &held,
        receipts
            .iter_mut()
            .find(|r| r.gate.name == promotion::Gate::HeldOutReplay.name()),
    ) {
        crate::add_facts(r, &generations(corpus));
    }
    (receipts, seed, saved)
}

/// The frame-tree and calibration generations of every checkpoint's scene, and the evaluator
/// ids of every result in its history, each sorted and without repeats.
fn generations(corpus: &replay::Corpus) -> Generations {
    let mut frames = std::collections::BTreeSet::new();
    let mut calibrations = std::collections::BTreeSet::new();
    let mut evaluators = std::collections::BTreeSet::new();
    for cp in corpus.units.iter().flat_map(|u| &u.checkpoints) {
        frames.insert(cp.request.scene.frame_tree.clone());
        calibrations.insert(cp.request.scene.calibration.clone());
        for r in &cp.request.history {
            evaluators.insert(r.evaluator.id.clone());
        }
    }
    Generations {
        frame_trees: frames.into_iter().collect(),
        calibrations: calibrations.into_iter().collect(),
        evaluators: evaluators.into_iter().collect(),
    }
}
