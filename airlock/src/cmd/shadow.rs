//! `airlock shadow`: a candidate beside the promoted version over a log of plan requests.
//!
//! - `airlock shadow MODULE --log FILE [--against MODULE] [--skill NAME] [--store DIR]` — run
//!   both on every logged request, pass every call of both through the broker, compare
//!   decisions and calls request by request, send nothing; when MODULE is a candidate in the
//!   store, attach the report and a signed `shadow` receipt to it.
//! - `airlock shadow log [--corpus DIR]... [--scenes N --seed S] [--out FILE]` — write a request
//!   log (`airlock.request-log/v1`) from a corpus's checkpoints and the property generator's
//!   scenes.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde_json::json;

use replay::progress::TerminalProgress;
use replay::shadow::{self, ShadowReport};
use replay::{BrokerChecker, WasmPlanner};

use crate::verb::{Global, Verdict};

/// The largest request log read (bytes).
pub const LOG_LIMIT: u64 = 256 * 1024 * 1024;

/// Who a shadow receipt names as its actor: the pipeline that ran it (the store's pipeline key
/// signs it).
pub const SHADOW_ACTOR: &str = "airlock-shadow";

/// Arguments of `airlock shadow`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct ShadowArgs {
    #[command(subcommand)]
    command: Option<ShadowCommand>,
    /// The candidate module (`.wasm`).
    #[arg(required = true)]
    module: Option<PathBuf>,
    /// The request log (`airlock.request-log/v1`, JSON lines), e.g. `corpus/request-logs/cell.jsonl`.
    #[arg(long, value_name = "FILE", required = true)]
    log: Option<PathBuf>,
    /// Compare with this module instead of the skill's promoted version.
    #[arg(long, value_name = "MODULE")]
    against: Option<PathBuf>,
    /// The skill whose promoted version is the reference [default: the candidate's skill in
    /// the store].
    #[arg(long, value_name = "NAME")]
    skill: Option<String>,
    #[command(flatten)]
    store: super::StoreArg,
    /// Also write the shadow report to FILE.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum ShadowCommand {
    /// Write a request log from corpora and generated scenes.
    Log(LogArgs),
}

/// Arguments of `airlock shadow log`.
#[derive(Debug, Args)]
struct LogArgs {
    /// Every checkpoint request of this corpus, in replay order (repeatable).
    #[arg(long, value_name = "DIR")]
    corpus: Vec<PathBuf>,
    /// Also N scenes of the property generator.
    #[arg(long, value_name = "N", default_value_t = 0)]
    scenes: usize,
    /// Seed of the generated scenes [default: the promotion policy's property seed].
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Write the log here instead of stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// Runs `airlock shadow` or `airlock shadow log`.
///
/// Exit 0: the candidate completed on every request and the broker refused none of its plans
/// where it accepted the reference's (differences from the reference are reported, not failures); 1: it did not; 2: bad input.
pub fn run(g: &Global, a: &ShadowArgs) -> anyhow::Result<Verdict> {
    if let Some(ShadowCommand::Log(l)) = &a.command {
        return log(g, l);
    }
    let (Some(module), Some(log_path)) = (&a.module, &a.log) else {
        bail!("shadow needs MODULE and --log FILE");
    };
    let policies = super::load_policies(g)?;
    let log_bytes = super::read_limited(log_path, "request log", LOG_LIMIT, "the shadow log")?;
    let text = std::str::from_utf8(&log_bytes)
        .with_context(|| format!("request log `{}` is not UTF-8", log_path.display()))?;
    let entries = shadow::read_log(text)
        .with_context(|| format!("invalid request log `{}`", log_path.display()))?;
    let wasm = match super::module_bytes_or_refuse(g, module, &policies)? {
        Ok(w) => w,
        Err(refused) => return Ok(refused),
    };
    let module_digest = policy::Digest::of(&wasm);
    let store = if a.store.dir.join("index.json").is_file() {
        Some(
            promotion::Store::open(&a.store.dir)
                .with_context(|| format!("cannot open the store `{}`", a.store.dir.display()))?,
        )
    } else {
        None
    };
    let candidate = match &store {
        Some(s) => s
            .find_candidate(&module_digest.to_string())
            .context("cannot read the store")?,
        None => None,
    };
    let (reference_name, reference_wasm) = match &a.against {
        Some(path) => match super::module_bytes_or_refuse(g, path, &policies)? {
            Ok(w) => (path.display().to_string(), w),
            Err(refused) => return Ok(refused),
        },
        None => {
            let skill = a
                .skill
                .clone()
                .or_else(|| candidate.as_ref().map(|c| c.skill_name.clone()));
            let (Some(store), Some(skill)) = (&store, skill) else {
                bail!(
                    "no reference: give `--against MODULE`, or `--store DIR` (and `--skill NAME` unless the module is a candidate there) with a promoted version of the skill"
                );
            };
            match gates::compare::promoted(store, &skill).map_err(anyhow::Error::msg)? {
                Some(r) => r,
                None => bail!(
                    "no reference: skill `{skill}` has no promoted version in `{}`; give `--against MODULE`",
                    a.store.dir.display()
                ),
            }
        }
    };
    let done = shadow_run(
        &policies,
        &entries,
        policy::Digest::of(&log_bytes),
        &wasm,
        (&reference_name, reference_wasm),
        store.as_ref().zip(candidate.as_ref()),
    )?;
    if let Some(path) = &a.out {
        std::fs::write(path, &done.report_bytes)
            .with_context(|| format!("cannot write `{}`", path.display()))?;
    }
    let (report, receipt, recorded) = (done.report, done.receipt, done.recorded);
    let verdict = receipt.verdict;
    if g.json {
        let mut v = serde_json::to_value(&report).context("cannot encode the shadow report")?;
        if let Some(o) = v.as_object_mut() {
            o.insert("reference".into(), json!(reference_name));
            o.insert("verdict".into(), json!(verdict));
            o.insert("findings".into(), json!(receipt.findings));
            o.insert("receipt".into(), json!(recorded));
        }
        super::print_json(&v)?;
    } else {
        print_summary(&report, &reference_name, &receipt, recorded.as_ref());
    }
    if recorded.is_none() {
        errln!(
            "airlock: no receipt written: `{}` is not a candidate in the store `{}` (submit it first)",
            module.display(),
            a.store.dir.display()
        );
    }
    Ok(if verdict == promotion::Verdict::Pass {
        Verdict::Pass
    } else {
        Verdict::Fail
    })
}

/// What one shadow run produced.
#[derive(Debug)]
pub struct Shadowed {
    /// The report.
    pub report: ShadowReport,
    /// Its canonical JSON bytes (what is stored).
    pub report_bytes: Vec<u8>,
    /// The shadow receipt.
    pub receipt: promotion::Receipt,
    /// The receipt's manifest digest, when the candidate is in a store.
    pub recorded: Option<policy::Digest>,
}

/// Runs `wasm` beside `reference` (`(name, module)`) over `entries` and, with a store and the
/// candidate's entry there, attaches the report and the signed receipt to the candidate.
pub fn shadow_run(
    policies: &policy::Policies,
    entries: &[shadow::LogEntry],
    log_digest: policy::Digest,
    wasm: &[u8],
    reference: (&str, Vec<u8>),
    store: Option<(&promotion::Store, &promotion::CandidateEntry)>,
) -> anyhow::Result<Shadowed> {
    let (reference_name, reference_wasm) = reference;
    let runner = runner::Runner::new(&policies.runner)
        .context("cannot start the sandbox")?
        .with_envelope(&policies.envelope);
    let planner = WasmPlanner::new(&runner, wasm.to_vec());
    let reference = WasmPlanner::new(&runner, reference_wasm);
    let checker = BrokerChecker::new(policies);
    let progress = TerminalProgress::new("shadow");
    let report = shadow::shadow(
        entries,
        log_digest,
        &planner,
        &reference,
        &checker,
        &policies.registry,
        &progress,
    )
    .map_err(anyhow::Error::msg)?;
    if report.shadow_hardware_command_count != 0 {
        bail!(
            "shadow_hardware_command_count is {}; shadow mode must never send a robot command",
            report.shadow_hardware_command_count
        );
    }
    let report_bytes =
        promotion::store::canonical_json(&report).context("cannot encode the shadow report")?;
    let subject = promotion::ReceiptSubject {
        skill: store
            .map(|(_, c)| format!("{}@{}", c.skill_name, c.skill_version))
            .unwrap_or_else(|| "-".to_owned()),
        digest: Some(policy::Digest::of(wasm)),
    };
    let receipt = gates::shadow::receipt(
        &report,
        &gates::shadow::Against {
            reference: reference_name,
            policies_digest: policies.digest,
            report_digest: policy::Digest::of(&report_bytes),
        },
        &subject,
        SHADOW_ACTOR,
    );
    let recorded = match store {
        Some((s, c)) => Some(
            gates::shadow::record(s, c, wasm, &report_bytes, &receipt)
                .context("cannot record the shadow receipt")?,
        ),
        None => None,
    };
    Ok(Shadowed {
        report,
        report_bytes,
        receipt,
        recorded,
    })
}

fn print_summary(
    r: &ShadowReport,
    reference: &str,
    receipt: &promotion::Receipt,
    recorded: Option<&policy::Digest>,
) {
    outln!("candidate {}", r.candidate_digest);
    outln!("reference {} ({reference})", r.reference_digest);
    outln!("log       {} ({} requests)", r.log_digest, r.requests);
    outln!(
        "same      {} / {} requests; differences: {} outcome, {} decision, {} calls, {} broker",
        r.same,
        r.requests,
        r.outcome_differences,
        r.decision_differences,
        r.call_differences,
        r.broker_differences
    );
    outln!(
        "candidate {} not completed, {} rejected by the broker ({} where the reference was not), {} more cautious than the reference",
        r.candidate_not_completed,
        r.candidate_rejected,
        r.candidate_rejected_alone,
        r.candidate_more_cautious
    );
    outln!("reference {} rejected by the broker", r.reference_rejected);
    outln!(
        "hardware  {} commands sent",
        r.shadow_hardware_command_count
    );
    for d in r.results.iter().filter(|d| d.difference.is_some()).take(10) {
        if let Some(diff) = &d.difference {
            outln!(
                "  seq {:<5} {:<40} {:<8} {}",
                d.seq,
                d.source,
                diff.kind,
                diff.detail
            );
        }
    }
    for f in &receipt.findings {
        outln!("  {} {}: {}", f.verdict.as_str(), f.code, f.message);
    }
    outln!(
        "verdict   {}{}",
        receipt.verdict.as_str(),
        recorded
            .map(|m| format!(" (receipt {m})"))
            .unwrap_or_default()
    );
}

fn log(g: &Global, a: &LogArgs) -> anyhow::Result<Verdict> {
    if a.corpus.is_empty() && a.scenes == 0 {
        bail!("nothing to log: give `--corpus DIR` and/or `--scenes N`");
    }
    let policies = super::load_policies(g)?;
    let mut requests = Vec::new();
    for dir in &a.corpus {
        let corpus = replay::Corpus::load(dir, &policies)
            .with_context(|| format!("invalid corpus `{}`", dir.display()))?;
        requests.extend(shadow::corpus_requests(&corpus));
    }
    let seed = a.seed.unwrap_or(policies.promotion.property.seed);
    for (i, s) in gates::scenes::generated(seed, a.scenes).iter().enumerate() {
        let mut request = s
            .request(&policies)
            .with_context(|| format!("generated scene {i} is not a valid request"))?;
        request.request_id = format!("scene/{seed}-{i}");
        requests.push((format!("scene-{i}"), request));
    }
    let entries = shadow::entries(requests);
    let text = shadow::write_log(&entries).context("cannot encode the request log")?;
    match &a.out {
        Some(path) => {
            std::fs::write(path, &text)
                .with_context(|| format!("cannot write `{}`", path.display()))?;
            if g.json {
                super::print_json(&json!({
                    "log": path,
                    "requests": entries.len(),
                    "digest": policy::Digest::of(text.as_bytes()),
                }))?;
            } else {
                outln!(
                    "log       {} ({} requests, {})",
                    path.display(),
                    entries.len(),
                    policy::Digest::of(text.as_bytes())
                );
            }
        }
        None => crate::out::stdout_raw(&text),
    }
    Ok(Verdict::Pass)
}
