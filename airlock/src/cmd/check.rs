//! `airlock check --request FILE --output FILE`: the broker's verdict on one plan-output.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The `airlock.plan-request/v1` the plan was made for.
    #[arg(long, value_name = "FILE")]
    pub request: PathBuf,
    /// The `airlock.plan-output/v1` to check (its contents are checked, never trusted).
    #[arg(long, value_name = "FILE")]
    pub output: PathBuf,
}

/// Prints `{verdict, findings}`; exit 0 only on `pass`, 1 otherwise, 2 when a file cannot be
/// read or the request is not a valid plan-request.
pub fn run(g: &Global, a: &CheckArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    let limits = policies.runner.limits;
    let request_bytes = super::read_limited(
        &a.request,
        "request",
        limits.request_bytes,
        "runner.toml limits.request_bytes",
    )?;
    let request: guest_sdk::PlanRequest = guest_sdk::from_json(&request_bytes)
        .with_context(|| format!("`{}` is not a valid plan-request", a.request.display()))?;
    // No guest can write more than the sandbox's stdout cap.
    let output = super::read_limited(
        &a.output,
        "output",
        limits.stdout_bytes,
        "runner.toml limits.stdout_bytes",
    )?;
    let report = broker::check(&policies, &request, &output);
    if g.json {
        super::print_json(&serde_json::to_value(&report).context("cannot encode report")?)?;
    } else {
        outln!("verdict   {}", report.verdict);
        for f in &report.findings {
            outln!(
                "  {:<12} {:<26} {:<12} {}",
                f.verdict.as_str(),
                f.code.code(),
                f.call_id.as_deref().unwrap_or("(plan)"),
                f.message
            );
        }
    }
    Ok(if report.is_pass() {
        Verdict::Pass
    } else {
        Verdict::Fail
    })
}
