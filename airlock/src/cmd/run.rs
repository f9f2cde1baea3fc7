//! `airlock run MODULE --request FILE`: run a guest once in the sandbox and report its outcome.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The guest module (`.wasm`, WASI preview 1 command).
    #[arg(value_name = "MODULE")]
    pub module: PathBuf,
    /// The `airlock.plan-request/v1` document to give the guest on stdin.
    #[arg(long, value_name = "FILE")]
    pub request: PathBuf,
}

/// Exit 0 only for `completed`; 1 for any other outcome; a host error (unreadable file,
/// invalid request, bad policy) is exit 2.
pub fn run(g: &Global, a: &RunArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    let module = super::read_module(&a.module, &policies)?;
    let request = super::read_limited(
        &a.request,
        "request",
        policies.runner.limits.request_bytes,
        "runner.toml limits.request_bytes",
    )?;
    let runner = runner::Runner::new(&policies.runner)
        .context("cannot start the sandbox")?
        .with_envelope(&policies.envelope);
    let report = match module {
        analysis::ModuleFile::Bytes(wasm) => runner
            .run_wasm(&wasm, &request)
            .with_context(|| format!("cannot run on request `{}`", a.request.display()))?,
        // Over the size limit: refused as `invalid-module` without ever being held in memory.
        analysis::ModuleFile::TooLarge(an) => runner
            .refused_file(&an, &request)
            .context("an oversized module was not refused")?,
    };
    if g.json {
        super::print_json(&report.to_json())?;
    } else {
        print_human(&report)?;
    }
    Ok(if report.is_completed() {
        Verdict::Pass
    } else {
        Verdict::Fail
    })
}

fn print_human(r: &runner::RunReport) -> anyhow::Result<()> {
    let l = &r.limits;
    outln!("outcome   {}", r.outcome);
    outln!("fuel      {} of {}", r.fuel_used, l.fuel);
    outln!(
        "memory    {} bytes peak (limit {})",
        r.peak_memory_bytes,
        l.memory_bytes
    );
    outln!("wall      {} µs (deadline {} ms)", r.wall_us, l.deadline_ms);
    outln!("module    {}", r.module_digest);
    if !r.detail.is_empty() {
        outln!("detail    {}", r.detail);
    }
    if let Some(code) = r.exit_code {
        outln!("exit      {code}");
    }
    if !r.stderr.is_empty() {
        outln!("stderr    {} bytes (kept in --json)", r.stderr.len());
    }
    if let Some(o) = &r.output {
        let text = serde_json::to_string_pretty(o).context("cannot encode output")?;
        outln!("output\n{text}");
    }
    Ok(())
}
