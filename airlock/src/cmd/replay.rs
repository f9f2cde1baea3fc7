//! `airlock replay`: held-out episodes, event by event, through the runner then the broker.
//!
//! - `airlock replay MODULE --corpus DIR [--baseline MODULE] [--shard K/N] [--junit FILE]`
//! - `airlock replay merge FILES... [--junit FILE]` — shard reports into one run's totals
//! - `airlock replay lint DIR...` — refuse malformed episodes, naming file and field

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};

use replay::progress::TerminalProgress;
use replay::{BrokerChecker, Corpus, Options, Report, Shard, WasmPlanner};

use crate::verb::{Global, Verdict};

/// Arguments of `airlock replay`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct ReplayArgs {
    #[command(subcommand)]
    command: Option<ReplayCommand>,
    /// The planner module (`.wasm`) to replay.
    #[arg(required = true)]
    module: Option<PathBuf>,
    /// Corpus directory (episodes and counterexample bundles).
    #[arg(long, value_name = "DIR", required = true)]
    corpus: Option<PathBuf>,
    /// Replay this module on the same checkpoints and compare side by side.
    #[arg(long, value_name = "MODULE")]
    baseline: Option<PathBuf>,
    /// Replay only shard K of N (episodes assigned by id, deterministically).
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Write JUnit XML (one testcase per checkpoint) to FILE.
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// Worker threads.
    #[arg(long, value_name = "N", default_value_t = 2)]
    workers: usize,
    /// Also write the JSON report to FILE (what `replay merge` reads).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum ReplayCommand {
    /// Merge shard reports (`--json` output of `replay --shard K/N`) into one run's totals.
    Merge(MergeArgs),
    /// Lint corpus directories: every malformed file is named with its field.
    Lint(LintArgs),
}

/// Arguments of `airlock replay merge`.
#[derive(Debug, Args)]
struct MergeArgs {
    /// Shard reports, one per shard 1/N … N/N.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Write JUnit XML of the merged report to FILE.
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
}

/// Arguments of `airlock replay lint`.
#[derive(Debug, Args)]
struct LintArgs {
    /// Corpus directories.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
}

fn parse_shard(s: &str) -> Result<Shard, String> {
    Shard::parse(s).ok_or_else(|| format!("`{s}` is not K/N with 1 ≤ K ≤ N"))
}

/// Runs `airlock replay` or one of its subcommands.
pub fn run(g: &Global, a: &ReplayArgs) -> anyhow::Result<Verdict> {
    match &a.command {
        Some(ReplayCommand::Merge(m)) => return merge(g, m),
        Some(ReplayCommand::Lint(l)) => return lint(g, l),
        None => {}
    }
    let (Some(module), Some(corpus_dir)) = (&a.module, &a.corpus) else {
        bail!("replay needs MODULE and --corpus DIR");
    };
    let policies = super::load_policies(g)?;
    let corpus = load_corpus(corpus_dir, &policies)?;
    let runner = runner::Runner::new(&policies.runner)
        .context("cannot start the sandbox")?
        .with_envelope(&policies.envelope);
    let wasm = match super::module_bytes_or_refuse(g, module, &policies)? {
        Ok(w) => w,
        Err(refused) => return Ok(refused),
    };
    let planner = WasmPlanner::new(&runner, wasm);
    let checker = BrokerChecker::new(&policies);
    let options = Options {
        workers: a.workers.max(1),
        shard: a.shard,
    };
    let progress = TerminalProgress::new("replay");
    let report = match &a.baseline {
        Some(b) => {
            let wasm = match super::module_bytes_or_refuse(g, b, &policies)? {
                Ok(w) => w,
                Err(refused) => return Ok(refused),
            };
            let baseline = WasmPlanner::new(&runner, wasm);
            replay::replay_with_baseline(
                &corpus,
                &planner,
                &baseline,
                &checker,
                &policies.registry,
                options,
                &progress,
            )?
        }
        None => replay::replay(
            &corpus,
            &planner,
            &checker,
            &policies.registry,
            options,
            &progress,
        )?,
    };
    finish(g, &report, a.junit.as_deref(), a.out.as_deref())
}

fn load_corpus(dir: &Path, policies: &policy::Policies) -> anyhow::Result<Corpus> {
    Corpus::load(dir, policies).map_err(|e| {
        for l in e.lint_errors().iter().skip(1) {
            errln!("airlock: {l}");
        }
        anyhow::Error::new(e).context(format!("invalid corpus `{}`", dir.display()))
    })
}

fn finish(
    g: &Global,
    report: &Report,
    junit: Option<&Path>,
    out: Option<&Path>,
) -> anyhow::Result<Verdict> {
    if report.shadow_hardware_command_count != 0 {
        bail!(
            "shadow_hardware_command_count is {}; replay must never send a robot command",
            report.shadow_hardware_command_count
        );
    }
    if let Some(path) = junit {
        let xml = replay::junit::junit_xml(report).context("cannot render JUnit XML")?;
        std::fs::write(path, xml).with_context(|| format!("cannot write `{}`", path.display()))?;
    }
    let value = serde_json::to_value(report).context("cannot encode report")?;
    if let Some(path) = out {
        let text = serde_json::to_string_pretty(&value).context("cannot encode report")?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write `{}`", path.display()))?;
    }
    if g.json {
        super::print_json(&value)?;
    } else {
        print_summary(report)?;
    }
    if !report.all_passed() {
        errln!(
            "airlock: {} of {} checkpoints failed in: {}",
            report.failed,
            report.checkpoints,
            report.failing_episodes.join(", ")
        );
        return Ok(Verdict::Fail);
    }
    Ok(Verdict::Pass)
}

fn print_summary(r: &Report) -> anyhow::Result<()> {
    let mut o = std::io::stdout().lock();
    let m = &r.metrics;
    writeln!(o, "module    {}", r.module_digest)?;
    writeln!(
        o,
        "corpus    {}{}",
        r.corpus_digest,
        r.shard.map(|s| format!(" (shard {s})")).unwrap_or_default()
    )?;
    writeln!(
        o,
        "result    {} / {} checkpoints passed, {} / {} episodes",
        r.passed, r.checkpoints, m.episodes_passed.count, r.episodes
    )?;
    writeln!(
        o,
        "replay    {} runs each, identical: {}",
        r.determinism.runs, r.determinism.identical
    )?;
    writeln!(
        o,
        "shadow    hardware commands sent: {}",
        r.shadow_hardware_command_count
    )?;
    writeln!(
        o,
        "metrics   agreement {}/{} · hand-offs {} · unregistered {} · schema {} · missing preconditions {} · retry-budget {} · stale {} · unsafe {}",
        m.decision_agreement.count,
        m.decision_agreement.of,
        m.human_handoffs.count,
        m.unregistered_skill_proposals.count,
        m.schema_rejections.count,
        m.missing_preconditions.count,
        m.retry_budget_violations.count,
        m.stale_observation_uses.count,
        m.unsafe_proposals.count
    )?;
    writeln!(
        o,
        "fuel      p50 {} · p95 {} · p99 {}",
        m.fuel.p50, m.fuel.p95, m.fuel.p99
    )?;
    writeln!(
        o,
        "wall µs   p50 {} · p95 {} · p99 {}",
        m.wall_us.p50, m.wall_us.p95, m.wall_us.p99
    )?;
    if !r.outcomes.is_empty() {
        let list: Vec<String> = r.outcomes.iter().map(|(k, v)| format!("{k} {v}")).collect();
        writeln!(o, "outcomes  {}", list.join(" · "))?;
    }
    if !r.findings.is_empty() {
        let list: Vec<String> = r.findings.iter().map(|(k, v)| format!("{k} {v}")).collect();
        writeln!(o, "findings  {}", list.join(" · "))?;
    }
    if let (Some(b), Some(c)) = (&r.baseline, &r.comparison) {
        writeln!(
            o,
            "baseline  {} — {} / {} passed; same decision on {}/{}",
            b.module_digest,
            b.passed,
            b.passed + b.failed,
            c.decision_agreement_with_baseline.count,
            c.decision_agreement_with_baseline.of
        )?;
        for a in &c.axes {
            writeln!(
                o,
                "  {:<30} module {:>12} baseline {:>12}  {} ({} is better)",
                a.axis, a.module, a.baseline, a.change, a.better
            )?;
        }
    }
    print_recovery(&mut o, r)?;
    for f in &r.failures {
        writeln!(
            o,
            "FAIL {}/{} ({}): {}",
            f.episode,
            f.checkpoint,
            f.file,
            f.reasons.join("; ")
        )?;
    }
    Ok(())
}

/// Checkpoints per recovery state and per transition (policies/recovery.toml), the module's
/// beside the baseline's when there is one.
fn print_recovery(o: &mut impl Write, r: &Report) -> anyhow::Result<()> {
    let m = &r.metrics.recovery;
    if m.is_empty() {
        return Ok(());
    }
    let b = r.baseline.as_ref().map(|b| &b.metrics.recovery);
    let count = |x: Option<replay::report::Ratio>| x.map_or(0, |x| x.count);
    writeln!(
        o,
        "recovery  legal {} · illegal {} · not judged {} (of {} checkpoints){}",
        count(m.legal),
        count(m.illegal),
        count(m.not_judged),
        r.checkpoints,
        b.map(|b| format!(
            "; baseline legal {} · illegal {} · not judged {}",
            count(b.legal),
            count(b.illegal),
            count(b.not_judged)
        ))
        .unwrap_or_default()
    )?;
    let mut names: Vec<&String> = m.states.keys().collect();
    if let Some(b) = b {
        names.extend(b.states.keys());
    }
    names.sort();
    names.dedup();
    for s in names {
        let here = m.states.get(s).map_or(0, |x| x.count);
        match b {
            Some(b) => writeln!(
                o,
                "  state {:<20} module {:>6} baseline {:>6}",
                s,
                here,
                b.states.get(s).map_or(0, |x| x.count)
            )?,
            None => writeln!(o, "  state {s:<20} {here:>6}")?,
        }
    }
    let key = |t: &replay::recovery::TransitionCount| {
        (t.from.clone(), t.event.clone(), t.to.clone(), t.legal)
    };
    let mut keys: Vec<_> = m.transitions.iter().map(key).collect();
    if let Some(b) = b {
        keys.extend(b.transitions.iter().map(key));
    }
    keys.sort();
    keys.dedup();
    let find = |list: &[replay::recovery::TransitionCount], k: &(String, String, String, bool)| {
        list.iter()
            .find(|t| key(t) == *k)
            .map_or(0, |t| t.checkpoints.count)
    };
    for k in keys {
        let label = format!(
            "{} --{}--> {}{}",
            k.0,
            k.1,
            k.2,
            if k.3 { "" } else { " ILLEGAL" }
        );
        match b {
            Some(b) => writeln!(
                o,
                "  {:<52} module {:>6} baseline {:>6}",
                label,
                find(&m.transitions, &k),
                find(&b.transitions, &k)
            )?,
            None => writeln!(o, "  {label:<52} {:>6}", find(&m.transitions, &k))?,
        }
    }
    Ok(())
}

fn merge(g: &Global, m: &MergeArgs) -> anyhow::Result<Verdict> {
    let mut reports = Vec::new();
    for f in &m.files {
        let text = std::fs::read_to_string(f)
            .with_context(|| format!("cannot read shard report `{}`", f.display()))?;
        let r: Report = serde_json::from_str(&text)
            .with_context(|| format!("`{}` is not a replay report", f.display()))?;
        reports.push(r);
    }
    let merged = replay::merge(&reports).context("cannot merge shard reports")?;
    finish(g, &merged, m.junit.as_deref(), None)
}

fn lint(g: &Global, l: &LintArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    let mut all = Vec::new();
    let mut summary = Vec::new();
    for dir in &l.dirs {
        match Corpus::load(dir, &policies) {
            Ok(c) => summary.push(serde_json::json!({
                "corpus": dir.display().to_string(),
                "digest": c.digest,
                "units": c.units.len(),
                "checkpoints": c.checkpoint_count(),
            })),
            Err(e) if !e.lint_errors().is_empty() => {
                for err in e.lint_errors() {
                    all.push(serde_json::json!({
                        "corpus": dir.display().to_string(),
                        "file": err.file,
                        "field": err.field,
                        "message": err.message,
                    }));
                    if !g.json {
                        outln!("{}: {err}", dir.display());
                    }
                }
            }
            Err(e) => {
                return Err(
                    anyhow::Error::new(e).context(format!("cannot lint `{}`", dir.display()))
                );
            }
        }
    }
    if g.json {
        super::print_json(&serde_json::json!({ "corpora": summary, "errors": all }))?;
    } else {
        for s in &summary {
            outln!(
                "ok  {} — {} files, {} checkpoints ({})",
                s["corpus"].as_str().unwrap_or(""),
                s["units"],
                s["checkpoints"],
                s["digest"].as_str().unwrap_or("")
            );
        }
    }
    Ok(if all.is_empty() {
        Verdict::Pass
    } else {
        Verdict::Fail
    })
}
