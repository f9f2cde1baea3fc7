//! `airlock submit SOURCE --skill NAME@VERSION [--store DIR]`: take a module or a guest crate
//! into the proposal store; `{digest, status, gates}`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde_json::json;

use crate::{Global, Verdict};

/// Arguments of `airlock submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// A `.wasm` module or a guest crate directory (with its Cargo.lock).
    #[arg(value_name = "SOURCE")]
    pub source: PathBuf,
    /// The skill this candidate proposes, `NAME@VERSION`.
    #[arg(long, value_name = "NAME@VERSION")]
    pub skill: String,
    /// The proposal store (an OCI image layout).
    #[arg(
        long,
        value_name = "DIR",
        env = "AIRLOCK_STORE",
        default_value = ".airlock"
    )]
    pub store: PathBuf,
}

/// Runs the intake gates; exit 0 `awaiting-review`, 1 `rejected`, 2 bad input or host error.
pub fn run(g: &Global, a: &SubmitArgs) -> anyhow::Result<Verdict> {
    let skill = promotion::SkillId::parse(&a.skill)?;
    let policies = super::load_policies(g)?;
    let source_policy = match &g.policies {
        Some(dir) => promotion::SourcePolicy::load(dir).context("invalid guest policy")?,
        None => promotion::SourcePolicy::builtin(),
    };
    let ctx = promotion::SubmitContext {
        policies: &policies,
        source_policy: &source_policy,
        actor: promotion::default_actor(),
    };
    let s = promotion::submit(&a.store, &a.source, &skill, &ctx)?;
    if g.json {
        super::print_json(&json!({
            "digest": s.digest,
            "status": s.status,
            "skill": skill.id(),
            "gates": s.gates,
            "manifest_digest": s.recorded.as_ref().map(|r| &r.candidate.manifest_digest),
            "reference": s.recorded.as_ref().map(|r| &r.candidate.reference),
            "store": a.store,
            "recorded": s.recorded.is_some(),
            "cause": s.cause,
        }))?;
    } else {
        println!(
            "submit    {} {}",
            skill.id(),
            s.digest.as_deref().unwrap_or("(no module)")
        );
        for r in &s.gates {
            println!("gate      {:<20} {}", r.gate.name, r.verdict.as_str());
            for f in &r.findings {
                println!(
                    "            {} {}: {}",
                    f.verdict.as_str(),
                    f.code,
                    f.message
                );
            }
        }
        match &s.recorded {
            Some(r) => println!(
                "status    {} (ref {}, manifest {}, store {})",
                s.status.as_str(),
                r.candidate.reference,
                r.candidate.manifest_digest,
                a.store.display()
            ),
            None => println!("status    {} (not recorded: no module)", s.status.as_str()),
        }
    }
    if let Some(cause) = &s.cause {
        eprintln!("airlock: rejected: {cause}");
    }
    Ok(match s.status {
        promotion::Status::AwaitingReview => Verdict::Pass,
        promotion::Status::Rejected => Verdict::Fail,
    })
}
