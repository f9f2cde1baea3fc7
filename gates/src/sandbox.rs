//! The candidate in the sandbox: a [`replay::Planner`] that also records what every run used.

use std::collections::BTreeMap;
use std::sync::Mutex;

use replay::{Invocation, Planner, WasmPlanner};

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

/// A [`replay::WasmPlanner`] that also records what every run used: the gates' view of the
/// candidate (one sandbox configuration, one way to run a module, shared with replay).
#[derive(Debug)]
pub struct SandboxPlanner {
    planner: WasmPlanner,
    usage: Mutex<BTreeMap<policy::Digest, Usage>>,
}

impl SandboxPlanner {
    /// Prepares `wasm` with `runner`. A refused module is not an error: every invocation
    /// reports the refusal's outcome.
    pub fn new(runner: &runner::Runner, wasm: Vec<u8>) -> SandboxPlanner {
        SandboxPlanner {
            planner: WasmPlanner::new(runner, wasm),
            usage: Mutex::new(BTreeMap::new()),
        }
    }

    /// One run, with the full runner report; its fuel and peak memory are recorded.
    pub fn run(&self, request: &[u8]) -> Result<runner::RunReport, String> {
        let report = self.planner.run(request)?;
        if let Ok(mut u) = self.usage.lock() {
            let e = u.entry(report.request_digest).or_default();
            e.fuel = e.fuel.max(report.fuel_used);
            e.peak_memory_bytes = e.peak_memory_bytes.max(report.peak_memory_bytes);
            e.completed = report.is_completed();
        }
        Ok(report)
    }

    /// Usage per request digest, of every run so far.
    pub fn usage(&self) -> BTreeMap<policy::Digest, Usage> {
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
        self.planner.limits()
    }
}

impl Planner for SandboxPlanner {
    fn module_digest(&self) -> replay::PlannerId {
        self.planner.module_digest()
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        self.run(request).map(Invocation::from)
    }
}
