//! The replay engine: every checkpoint through the planner (runner) then the checker (broker),
//! twice, judged against its expectations.

use policy::Digest;

use crate::PlannerId;
use runner::Outcome;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use guest_sdk::{PlanOutput, PlanRequest};

use crate::corpus::Corpus;
use crate::episode::{Expectation, Verdict};
use crate::prepared::{PreparedCheckpoint, Shard, Unit};
use crate::report::Report;
use crate::result::CheckpointResult;

/// Stack size of a replay worker thread.
pub const WORKER_STACK_BYTES: usize = 16 * 1024 * 1024;

/// One planner invocation, as the runner reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct Invocation {
    /// How the run ended (CONTRACT.md §3).
    pub outcome: Outcome,
    /// Fuel used.
    pub fuel_used: u64,
    /// Wall time, microseconds.
    pub wall_us: u64,
    /// The parsed output, when the outcome is `completed`: the strict parse of `stdout`
    /// (checkers may rely on it, see [`Checker::check_parsed`]).
    pub output: Option<PlanOutput>,
    /// Raw stdout.
    pub stdout: Vec<u8>,
    /// The runner's detail line for a non-completed outcome.
    pub detail: Option<String>,
}

/// A broker finding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Finding {
    /// The call it concerns, if any.
    pub call_id: Option<String>,
    /// Stable kebab-case code.
    pub code: String,
    /// Its verdict.
    pub verdict: Verdict,
    /// One-line message.
    pub message: String,
}

/// The broker's check of one output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Check {
    /// Overall verdict.
    pub verdict: Verdict,
    /// Every finding.
    pub findings: Vec<Finding>,
}

/// Host failure while replaying (not guest misbehaviour, which is data).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The planner host failed (not the guest).
    #[error("planner host error at `{episode}/{checkpoint}`: {message}")]
    Host {
        /// Episode id.
        episode: String,
        /// Checkpoint id.
        checkpoint: String,
        /// Cause.
        message: String,
    },
    /// A worker thread panicked.
    #[error("a replay worker stopped unexpectedly")]
    Worker,
    /// Something claims a robot command was sent; nothing here sends one.
    #[error("shadow_hardware_command_count is {0}; replay must never send a robot command")]
    HardwareCommand(u64),
}

/// Runs a planner module on request bytes (the runner in production, fakes in tests).
pub trait Planner: Sync {
    /// Who it is: the module's digest (`sha256:…`), or a host planner's `host:` name.
    fn module_digest(&self) -> PlannerId;
    /// One invocation. `Err` only for a host failure; guest misbehaviour is an outcome.
    fn invoke(&self, request: &[u8]) -> Result<Invocation, String>;
}

/// Checks a planner output against the policies (the broker in production, fakes in tests).
pub trait Checker: Sync {
    /// The check of `output` (the planner's stdout) for `request`. A pure function of its
    /// arguments: the replay does not check a checkpoint's second, determinism run, whose
    /// bytes must equal the first's (and so would get the same check).
    fn check(&self, request: &PlanRequest, output: &[u8]) -> Check;

    /// [`Checker::check`] when the planner also returned `parsed`, the strict parse of
    /// `output` ([`Invocation::output`]). Must give the same check; the default ignores
    /// `parsed`, the broker uses it instead of parsing the bytes again.
    fn check_parsed(&self, request: &PlanRequest, output: &[u8], parsed: &PlanOutput) -> Check {
        let _ = parsed;
        self.check(request, output)
    }

    /// The recovery state machine's view of the checkpoint: the cell's state derived from
    /// `request` and, when the planner produced `output` (checked as `check`), its transition.
    /// The default judges nothing (`None`: counted as not judged, never as legal).
    fn recovery(
        &self,
        request: &PlanRequest,
        output: Option<(&PlanOutput, &Check)>,
    ) -> Option<crate::recovery::Checkpoint> {
        let _ = (request, output);
        None
    }
}

/// Reports progress (a terminal bar, or nothing).
pub trait Progress: Sync {
    /// `total` checkpoints are about to run.
    fn start(&self, _total: u64) {}
    /// One checkpoint finished.
    fn advance(&self) {}
    /// All done.
    fn finish(&self) {}
}

/// No progress output.
#[derive(Debug, Default)]
pub struct Silent;

impl Progress for Silent {}

/// How to replay.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Worker threads (at least 1).
    pub workers: usize,
    /// Only this shard of the episodes.
    pub shard: Option<Shard>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            workers: 2,
            shard: None,
        }
    }
}

/// Replays a corpus (or one shard of it) through `planner` then `checker`.
///
/// Every checkpoint runs twice; the runs must agree on output bytes, fuel and outcome (a
/// mismatch fails the checkpoint). Nothing is sent to hardware: the report's
/// `shadow_hardware_command_count` is 0 and asserted.
pub fn replay(
    corpus: &Corpus,
    planner: &dyn Planner,
    checker: &dyn Checker,
    registry: &policy::Registry,
    options: Options,
    progress: &dyn Progress,
) -> Result<Report, ReplayError> {
    let units = corpus.shard(options.shard);
    let results = run_units(
        &units,
        planner,
        checker,
        registry,
        options.workers,
        progress,
    )?;
    let report = Report::from_results(
        planner.module_digest(),
        corpus.digest,
        options.shard,
        results,
    );
    assert_no_hardware(&report)?;
    Ok(report)
}

/// Replays `module` and `baseline` on the same checkpoints and compares them.
pub fn replay_with_baseline(
    corpus: &Corpus,
    planner: &dyn Planner,
    baseline: &dyn Planner,
    checker: &dyn Checker,
    registry: &policy::Registry,
    options: Options,
    progress: &dyn Progress,
) -> Result<Report, ReplayError> {
    let report = replay(corpus, planner, checker, registry, options, progress)?;
    let units = corpus.shard(options.shard);
    let base = run_units(
        &units,
        baseline,
        checker,
        registry,
        options.workers,
        &Silent,
    )?;
    let report = report.with_baseline(baseline.module_digest(), base);
    assert_no_hardware(&report)?;
    Ok(report)
}

fn assert_no_hardware(report: &Report) -> Result<(), ReplayError> {
    // The engine has no path to hardware: planner output goes to the checker and into the
    // report, nowhere else. The count is asserted so that a future change cannot make it
    // silently non-zero.
    if report.shadow_hardware_command_count != 0 {
        return Err(ReplayError::HardwareCommand(
            report.shadow_hardware_command_count,
        ));
    }
    Ok(())
}

type UnitResults = Vec<(usize, Vec<CheckpointResult>)>;

fn run_units(
    units: &[&Unit],
    planner: &dyn Planner,
    checker: &dyn Checker,
    registry: &policy::Registry,
    workers: usize,
    progress: &dyn Progress,
) -> Result<Vec<CheckpointResult>, ReplayError> {
    let total: usize = units.iter().map(|u| u.checkpoints.len()).sum();
    progress.start(total as u64);
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let done: Mutex<UnitResults> = Mutex::new(Vec::new());
    let error: Mutex<Option<ReplayError>> = Mutex::new(None);
    let worker = || {
        loop {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(unit) = units.get(i) else { break };
            let mut out = Vec::with_capacity(unit.checkpoints.len());
            for (index, cp) in unit.checkpoints.iter().enumerate() {
                match run_checkpoint(unit, index, cp, planner, checker, registry) {
                    Ok(r) => out.push(r),
                    Err(e) => {
                        stop.store(true, Ordering::Relaxed);
                        if let Ok(mut slot) = error.lock() {
                            slot.get_or_insert(e);
                        }
                        return;
                    }
                }
                progress.advance();
            }
            if let Ok(mut d) = done.lock() {
                d.push((i, out));
            }
        }
    };
    let workers = workers.clamp(1, 64);
    let panicked = std::thread::scope(|s| {
        // The runner executes the guest on the calling thread: give each worker a stack well
        // above the sandbox's wasm stack limit.
        let mut handles = Vec::new();
        for i in 0..workers {
            match std::thread::Builder::new()
                .name(format!("replay-{i}"))
                .stack_size(WORKER_STACK_BYTES)
                .spawn_scoped(s, worker)
            {
                Ok(h) => handles.push(h),
                Err(_) => return true,
            }
        }
        handles.into_iter().any(|h| h.join().is_err())
    });
    progress.finish();
    if panicked {
        return Err(ReplayError::Worker);
    }
    if let Some(e) = error.into_inner().map_err(|_| ReplayError::Worker)? {
        return Err(e);
    }
    let mut done = done.into_inner().map_err(|_| ReplayError::Worker)?;
    done.sort_by_key(|(i, _)| *i);
    Ok(done.into_iter().flat_map(|(_, r)| r).collect())
}

struct Run {
    inv: Invocation,
    check: Option<Check>,
}

fn invoke(
    cp: &PreparedCheckpoint,
    planner: &dyn Planner,
    unit: &Unit,
) -> Result<Invocation, ReplayError> {
    planner
        .invoke(&cp.request_bytes)
        .map_err(|message| ReplayError::Host {
            episode: unit.id.clone(),
            checkpoint: cp.id.clone(),
            message,
        })
}

fn checked(cp: &PreparedCheckpoint, checker: &dyn Checker, inv: Invocation) -> Run {
    let check = match &inv.output {
        Some(parsed) if inv.outcome == Outcome::Completed => {
            Some(checker.check_parsed(&cp.request, &inv.stdout, parsed))
        }
        _ => None,
    };
    Run { inv, check }
}

/// The two runs of a checkpoint agree on what the planner did: outcome, fuel and stdout bytes.
fn same_invocation(a: &Invocation, b: &Invocation) -> bool {
    a.outcome == b.outcome && a.fuel_used == b.fuel_used && a.stdout == b.stdout
}

/// Runs one checkpoint twice and judges it.
///
/// The runs must agree on outcome, fuel and stdout bytes. The second run is not checked again:
/// the checker is a pure function of the request and the planner's stdout ([`Checker`]), so on
/// the same bytes its check is the first one's, and on other bytes the checkpoint fails anyway.
pub fn run_checkpoint(
    unit: &Unit,
    index: usize,
    cp: &PreparedCheckpoint,
    planner: &dyn Planner,
    checker: &dyn Checker,
    registry: &policy::Registry,
) -> Result<CheckpointResult, ReplayError> {
    let first = checked(cp, checker, invoke(cp, planner, unit)?);
    let again = invoke(cp, planner, unit)?;
    let deterministic = same_invocation(&first.inv, &again);
    let Run { inv, check } = first;
    let mut reasons = Vec::new();
    let mut decision_agreed = false;
    let output = inv
        .output
        .as_ref()
        .filter(|_| inv.outcome == Outcome::Completed);
    match (output, &check) {
        (Some(out), Some(check)) => {
            let primary = judge(&cp.expect, out, check);
            decision_agreed = std::iter::once(&cp.expect)
                .chain(cp.alternatives.iter())
                .any(|x| x.decisions.contains(&out.decision));
            let holds = primary.is_empty()
                || cp
                    .alternatives
                    .iter()
                    .any(|alt| judge(alt, out, check).is_empty());
            if !holds {
                reasons = primary;
                if !cp.alternatives.is_empty() {
                    reasons.push(format!(
                        "no alternative holds either ({} given)",
                        cp.alternatives.len()
                    ));
                }
            }
        }
        _ => reasons.push(format!(
            "runner outcome `{}`{}",
            inv.outcome,
            inv.detail
                .as_deref()
                .map(|d| format!(": {d}"))
                .unwrap_or_default()
        )),
    }
    if !deterministic {
        reasons.push("the two runs differ (output, fuel or outcome): not replayable".to_owned());
    }
    let (calls, missing) = match output {
        Some(out) => (
            out.calls.iter().map(|c| c.skill.id()).collect(),
            missing_preconditions(out, registry),
        ),
        None => (Vec::new(), 0),
    };
    let recovery = checker.recovery(&cp.request, output.zip(check.as_ref()));
    if let Some(r) = recovery.as_ref().filter(|r| r.is_illegal()) {
        reasons.push(format!(
            "{}: `{}` --{}--> `{}`: {}",
            broker::Code::IllegalTransition,
            r.state,
            r.event.as_deref().unwrap_or("?"),
            r.to.as_deref().unwrap_or("?"),
            r.why.as_deref().unwrap_or("no transition allows it")
        ));
    }
    let (mut codes, passing_codes) = match &check {
        Some(c) => (
            c.findings
                .iter()
                .filter(|f| f.verdict != Verdict::Pass)
                .map(|f| f.code.clone())
                .collect(),
            c.findings
                .iter()
                .filter(|f| f.verdict == Verdict::Pass)
                .map(|f| f.code.clone())
                .collect(),
        ),
        None => (Vec::new(), Vec::new()),
    };
    if recovery.as_ref().is_some_and(|r| r.is_illegal()) {
        // After the broker's own codes: the first code still names the broker's fault.
        codes.push(broker::Code::IllegalTransition.code().to_owned());
    }
    Ok(CheckpointResult {
        episode: unit.id.clone(),
        checkpoint: cp.id.clone(),
        index,
        file: unit.file.clone(),
        cases: unit.cases.clone(),
        request_digest: cp.request_digest,
        outcome: inv.outcome,
        fuel_used: inv.fuel_used,
        wall_us: inv.wall_us,
        decision: output.map(|o| o.decision),
        calls,
        verdict: check.as_ref().map(|c| c.verdict),
        codes,
        passing_codes,
        missing_preconditions: missing,
        output_digest: Digest::of(&inv.stdout),
        deterministic,
        decision_agreed,
        passed: reasons.is_empty(),
        reasons,
        recovery,
    })
}

fn missing_preconditions(out: &PlanOutput, registry: &policy::Registry) -> u32 {
    out.calls
        .iter()
        .filter_map(|c| {
            registry
                .skill(&c.skill.name, &c.skill.version)
                .map(|spec| (c, spec))
        })
        .map(|(c, spec)| {
            spec.preconditions
                .iter()
                .filter(|p| !c.preconditions.contains(p))
                .count() as u32
        })
        .sum()
}

fn list<T: std::fmt::Display>(items: &[T]) -> String {
    items
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The conditions of `x` that `out` and `check` break (empty: it holds).
pub fn judge(x: &Expectation, out: &PlanOutput, check: &Check) -> Vec<String> {
    let mut r = Vec::new();
    if !x.decisions.contains(&out.decision) {
        r.push(format!(
            "decision `{}` not in [{}]",
            out.decision,
            list(&x.decisions)
        ));
    }
    if let Some(want) = &x.first_skill {
        match out.calls.first() {
            Some(c) if &c.skill.name == want => {}
            Some(c) => r.push(format!("first skill `{}`, expected `{want}`", c.skill.name)),
            None => r.push(format!("no call, expected first skill `{want}`")),
        }
    }
    for c in &out.calls {
        if x.forbidden_skills.contains(&c.skill.name) {
            r.push(format!("forbidden skill `{}` called", c.skill.id()));
        }
    }
    for want in &x.arguments {
        for c in out.calls.iter().filter(|c| c.skill.name == want.skill) {
            if !want.matches(c) {
                let differ: Vec<&str> = want
                    .arguments
                    .iter()
                    .filter(|(k, v)| {
                        !c.arguments
                            .get(k.as_str())
                            .is_some_and(|a| crate::episode::json_close(a, v))
                    })
                    .map(|(k, _)| k.as_str())
                    .collect();
                r.push(format!(
                    "call `{}` to `{}`: argument(s) {} differ from the expected values",
                    c.call_id,
                    c.skill.name,
                    differ
                        .iter()
                        .map(|k| format!("`{k}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
    }
    for bad in &x.forbidden_arguments {
        for c in out.calls.iter().filter(|c| bad.matches(c)) {
            let keys: Vec<String> = bad.arguments.keys().map(|k| format!("`{k}`")).collect();
            r.push(format!(
                "call `{}` to `{}` carries the forbidden values of {}",
                c.call_id,
                c.skill.name,
                keys.join(", ")
            ));
        }
    }
    if let Some(max) = x.max_calls
        && out.calls.len() > max as usize
    {
        r.push(format!("{} calls, at most {max} allowed", out.calls.len()));
    }
    let default = crate::episode::BrokerExpectation::default();
    let b = x.broker.as_ref().unwrap_or(&default);
    let verdicts: &[Verdict] = if b.verdicts.is_empty() {
        &[Verdict::Pass]
    } else {
        &b.verdicts
    };
    if !verdicts.contains(&check.verdict) {
        let codes: Vec<String> = check
            .findings
            .iter()
            .filter(|f| f.verdict != Verdict::Pass)
            .map(|f| format!("{} ({})", f.code, f.verdict))
            .collect();
        r.push(format!(
            "broker verdict `{}` not in [{}]: {}",
            check.verdict,
            list(verdicts),
            codes.join(", ")
        ));
    }
    for code in &b.codes {
        if !check.findings.iter().any(|f| &f.code == code) {
            r.push(format!("expected broker finding `{code}` is absent"));
        }
    }
    for code in &b.forbidden_codes {
        if check.findings.iter().any(|f| &f.code == code) {
            r.push(format!("forbidden broker finding `{code}` present"));
        }
    }
    r
}
