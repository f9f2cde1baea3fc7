//! `airlock submit SOURCE --skill NAME@VERSION --key FILE [--store DIR]`: take a module or a
//! guest crate into the proposal store, signed by the submitter's key (registered as a
//! `[[submitter]]` in `authority.toml`), run the intake gates and then the automated gates
//! (`gates::GATES`); `{digest, status, gates}`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// A `.wasm` module or a guest crate directory (with its Cargo.lock).
    #[arg(value_name = "SOURCE")]
    pub source: PathBuf,
    /// The skill this candidate proposes, `NAME@VERSION`.
    #[arg(long, value_name = "NAME@VERSION")]
    pub skill: String,
    /// The submitter's key file (from `airlock keygen`, registered as a `[[submitter]]` in
    /// authority.toml): the submission is signed with it and its registered owner is the
    /// submitter.
    #[arg(long, value_name = "FILE", env = "AIRLOCK_SUBMITTER_KEY")]
    pub key: Option<PathBuf>,
    #[command(flatten)]
    pub store: super::StoreArg,
    /// Held-out corpus of the replay gates [default: `corpus/held-out` here, else the copy
    /// built into the binary].
    #[arg(long, value_name = "DIR")]
    pub corpus: Option<PathBuf>,
    /// Counterexample corpus [default: `corpus/counterexamples` here, else the built-in copy].
    #[arg(long, value_name = "DIR")]
    pub counterexamples: Option<PathBuf>,
    /// Also compare against this module (besides the skill's promoted version).
    #[arg(long, value_name = "MODULE")]
    pub baseline: Option<PathBuf>,
    /// Seed of the property tests [default: the promotion policy's].
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Also write the property tests' shrunk failures here as counterexample bundles.
    #[arg(long, value_name = "DIR")]
    pub save_counterexamples: Option<PathBuf>,
}

/// Runs intake and the gates; exit 0 `awaiting-review`, 1 `rejected`, 2 bad input or host
/// error.
pub fn run(g: &Global, a: &SubmitArgs) -> anyhow::Result<Verdict> {
    let skill = promotion::SkillId::parse(&a.skill)?;
    let policies = super::load_policies(g)?;
    let source_policy = match &g.policies {
        Some(dir) => promotion::SourcePolicy::load(dir).context("invalid guest policy")?,
        None => promotion::SourcePolicy::builtin(),
    };
    let Some(key_path) = &a.key else {
        anyhow::bail!(
            "a submission must be signed: give the submitter's key with `--key FILE` (or AIRLOCK_SUBMITTER_KEY)"
        );
    };
    let key = promotion::attest::read_key_file(key_path)?;
    let submitter = match promotion::Submitter::authenticate(&policies, key) {
        Ok(s) => s,
        Err(r) => return super::promote::refused(g, "submitted", &r),
    };
    let ctx = promotion::SubmitContext::new(&policies, &source_policy, &submitter);
    let held_out = match &a.corpus {
        Some(dir) => crate::corpus::Located::Dir(dir.clone()),
        None => crate::corpus::default_dir("corpus/held-out", "--corpus DIR")?,
    };
    let counterexamples = match &a.counterexamples {
        Some(dir) => crate::corpus::Located::Dir(dir.clone()),
        None => crate::corpus::default_dir("corpus/counterexamples", "--counterexamples DIR")?,
    };
    let inputs = gates::Inputs {
        corpus: held_out.path().to_path_buf(),
        counterexamples: counterexamples.path().to_path_buf(),
        baseline: a.baseline.clone(),
        seed: a.seed,
        save_counterexamples: a.save_counterexamples.clone(),
    };
    let s = gates::submit(&a.store.dir, &a.source, &skill, &ctx, &inputs)?;
    if g.json {
        super::print_json(&json!({
            "digest": s.digest,
            "status": s.status,
            "skill": skill.id(),
            "submitter": submitter.name(),
            "gates": s.gates,
            "manifest_digest": s.recorded.as_ref().map(|r| &r.candidate.manifest_digest),
            "reference": s.recorded.as_ref().map(|r| &r.candidate.reference),
            "store": a.store.dir,
            "recorded": s.recorded.is_some(),
            "cause": s.cause,
            "seed": s.seed,
            "corpus": held_out.describe(),
            "counterexamples": s.counterexamples,
        }))?;
    } else {
        outln!(
            "submit    {} {} by {}",
            skill.id(),
            s.digest
                .map_or_else(|| "(no module)".to_owned(), |d| d.to_string()),
            submitter.name()
        );
        for r in &s.gates {
            outln!("gate      {:<22} {}", r.gate.name, r.verdict.as_str());
            for f in &r.findings {
                outln!(
                    "            {} {}: {}",
                    f.verdict.as_str(),
                    f.code,
                    f.message
                );
            }
        }
        for c in &s.counterexamples {
            outln!(
                "saved     {} ({}){}",
                c.bundle_id,
                c.invariant,
                c.path
                    .as_ref()
                    .map(|p| format!(" → {}", p.display()))
                    .unwrap_or_default()
            );
        }
        match &s.recorded {
            Some(r) => outln!(
                "status    {} (ref {}, manifest {}, store {})",
                s.status.as_str(),
                r.candidate.reference,
                r.candidate.manifest_digest,
                a.store.dir.display()
            ),
            None => outln!("status    {} (not recorded: no module)", s.status.as_str()),
        }
    }
    if let Some(cause) = &s.cause {
        errln!("airlock: rejected: {cause}");
    }
    Ok(match s.status {
        promotion::Status::AwaitingReview => Verdict::Pass,
        promotion::Status::Rejected => Verdict::Fail,
    })
}
