//! The candidate in the sandbox: a [`replay::Planner`] that also records what every run used.

use std::collections::BTreeMap;
use std::sync::Mutex;

use replay::{Invocation, Planner};

/// What one request cost (the largest of its runs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Usage {
    /// Fuel used.
    pub fuel: u64,
    /// Peak linear memory, bytes.
    pub peak_memory_bytes: u64,
    /// The run completed with a valid output.
    pub completed: bool,
}

/// A module prepared once and run in a fresh sandbox instance per invocation (like
/// [`replay::WasmPlanner`]), recording fuel and peak memory per request digest.
#[derive(Debug)]
pub struct SandboxPlanner {
    runner: runner::Runner,
    module: Result<runner::Prepared, runner::Refusal>,
    wasm: Vec<u8>,
    digest: String,
    usage: Mutex<BTreeMap<String, Usage>>,
}

impl SandboxPlanner {
    /// Prepares `wasm` with `runner`. A refused module is not an error: every invocation
    /// reports the refusal's outcome.
    pub fn new(runner: &runner::Runner, wasm: Vec<u8>) -> SandboxPlanner {
        SandboxPlanner {
            module: runner.prepare(&wasm),
            runner: runner.clone(),
            digest: runner::digest(&wasm),
            wasm,
            usage: Mutex::new(BTreeMap::new()),
        }
    }

    /// One run, with the full runner report.
    pub fn run(&self, request: &[u8]) -> Result<runner::RunReport, String> {
        let report = match &self.module {
            Ok(p) => self.runner.run(p, request).map_err(|e| e.to_string())?,
            Err(refusal) => self.runner.refused(&self.wasm, request, refusal),
        };
        if let Ok(mut u) = self.usage.lock() {
            let e = u.entry(report.request_digest.clone()).or_default();
            e.fuel = e.fuel.max(report.fuel_used);
            e.peak_memory_bytes = e.peak_memory_bytes.max(report.peak_memory_bytes);
            e.completed = report.is_completed();
        }
        Ok(report)
    }

    /// Usage per request digest, of every run so far.
    pub fn usage(&self) -> BTreeMap<String, Usage> {
        self.usage.lock().map(|u| u.clone()).unwrap_or_default()
    }

    /// Forgets the recorded usage.
    pub fn reset_usage(&self) {
        if let Ok(mut u) = self.usage.lock() {
            u.clear();
        }
    }

    /// The runner's limits.
    pub fn limits(&self) -> &policy::RunLimits {
        self.runner.limits()
    }
}

impl Planner for SandboxPlanner {
    fn module_digest(&self) -> String {
        self.digest.clone()
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        let report = self.run(request)?;
        Ok(Invocation {
            outcome: report.outcome,
            fuel_used: report.fuel_used,
            wall_us: report.wall_us,
            output: report.output,
            stdout: report.stdout,
            detail: (!report.detail.is_empty()).then_some(report.detail),
        })
    }
}
