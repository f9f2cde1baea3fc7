//! `airlock counterexample add`: save a failing checkpoint as a bundle every later candidate
//! must handle (`corpus/counterexamples/`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde_json::json;

use replay::{BrokerChecker, Bundle, Corpus, WasmPlanner};

use crate::verb::{Global, Verdict};

/// Arguments of `airlock counterexample`.
#[derive(Debug, Args)]
pub struct CounterexampleArgs {
    #[command(subcommand)]
    command: CounterexampleCommand,
}

#[derive(Debug, Subcommand)]
enum CounterexampleCommand {
    /// Replay one episode with MODULE and save each failing checkpoint as a bundle.
    Add(AddArgs),
}

#[derive(Debug, Args)]
struct AddArgs {
    /// The module that fails the checkpoint.
    module: PathBuf,
    /// The corpus holding the episode.
    #[arg(long, value_name = "DIR")]
    corpus: PathBuf,
    /// The episode id.
    #[arg(long, value_name = "ID")]
    episode: String,
    /// Only this checkpoint (default: every failing checkpoint of the episode).
    #[arg(long, value_name = "ID")]
    checkpoint: Option<String>,
    /// Where to write bundles.
    #[arg(long, value_name = "DIR", default_value = "corpus/counterexamples")]
    out: PathBuf,
}

/// Runs `airlock counterexample add`.
pub fn run(g: &Global, a: &CounterexampleArgs) -> anyhow::Result<Verdict> {
    let CounterexampleCommand::Add(a) = &a.command;
    let policies = super::load_policies(g)?;
    let corpus = Corpus::load(&a.corpus, &policies)
        .with_context(|| format!("invalid corpus `{}`", a.corpus.display()))?;
    let Some(unit) = corpus.unit(&a.episode) else {
        bail!("no episode `{}` in `{}`", a.episode, a.corpus.display());
    };
    if let Some(cp) = &a.checkpoint
        && !unit.checkpoints.iter().any(|c| &c.id == cp)
    {
        bail!("episode `{}` has no checkpoint `{cp}`", a.episode);
    }
    let wasm = match super::module_bytes_or_refuse(g, &a.module, &policies)? {
        Ok(w) => w,
        Err(refused) => return Ok(refused),
    };
    let runner = runner::Runner::new(&policies.runner)
        .context("cannot start the sandbox")?
        .with_envelope(&policies.envelope);
    let digest = policy::Digest::of(&wasm);
    let planner = WasmPlanner::new(&runner, wasm);
    let checker = BrokerChecker::new(&policies);
    let mut saved = Vec::new();
    let mut passing = Vec::new();
    for (index, cp) in unit.checkpoints.iter().enumerate() {
        if a.checkpoint.as_ref().is_some_and(|id| id != &cp.id) {
            continue;
        }
        let result = replay::engine::run_checkpoint(
            unit,
            index,
            cp,
            &planner,
            &checker,
            &policies.registry,
        )?;
        if result.passed {
            passing.push(cp.id.clone());
            continue;
        }
        let bundle = Bundle::from_failure(corpus.digest, unit, cp, &result, digest);
        std::fs::create_dir_all(&a.out)
            .with_context(|| format!("cannot create `{}`", a.out.display()))?;
        let path = a.out.join(format!("{}.json", bundle.bundle_id));
        let text = serde_json::to_string_pretty(&bundle).context("cannot encode bundle")?;
        std::fs::write(&path, text + "\n")
            .with_context(|| format!("cannot write `{}`", path.display()))?;
        saved.push(json!({
            "bundle_id": bundle.bundle_id,
            "path": path.display().to_string(),
            "checkpoint": cp.id,
            "reasons": result.reasons,
        }));
    }
    if g.json {
        super::print_json(&json!({ "module_digest": digest, "saved": saved, "passing": passing }))?;
    } else {
        for s in &saved {
            outln!("saved  {}", s["path"].as_str().unwrap_or(""));
        }
        for p in &passing {
            outln!("passes {}/{p} (not a counterexample)", a.episode);
        }
    }
    if saved.is_empty() {
        errln!(
            "airlock: module passes the selected checkpoint(s) of `{}`: nothing saved",
            a.episode
        );
        return Ok(Verdict::Fail);
    }
    Ok(Verdict::Pass)
}
