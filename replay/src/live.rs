//! The production planner and checker: a wasm module run by [`runner`], checked by [`broker`].

use guest_sdk::{PlanOutput, PlanRequest};

use crate::engine::{Check, Checker, Finding, Invocation, Planner};

/// A planner module prepared once and run in a fresh sandbox instance per invocation.
#[derive(Debug)]
pub struct WasmPlanner {
    runner: runner::Runner,
    module: Result<runner::Prepared, runner::Refusal>,
    wasm: Vec<u8>,
    digest: String,
}

impl WasmPlanner {
    /// Prepares `wasm` with `runner`. A refused module is not an error: every invocation
    /// reports the refusal's outcome (`forbidden-import`, `invalid-module`, …).
    pub fn new(runner: &runner::Runner, wasm: Vec<u8>) -> WasmPlanner {
        let module = runner.prepare(&wasm);
        WasmPlanner {
            runner: runner.clone(),
            digest: runner::digest(&wasm),
            module,
            wasm,
        }
    }

    /// The refusal, when the module was refused before it could run.
    pub fn refusal(&self) -> Option<&runner::Refusal> {
        self.module.as_ref().err()
    }
}

impl Planner for WasmPlanner {
    fn module_digest(&self) -> String {
        self.digest.clone()
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        let report = match &self.module {
            Ok(p) => self.runner.run(p, request).map_err(|e| e.to_string())?,
            Err(refusal) => self.runner.refused(&self.wasm, request, refusal),
        };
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

/// The broker with the cell's policies.
#[derive(Debug)]
pub struct BrokerChecker<'p> {
    policies: &'p policy::Policies,
}

impl<'p> BrokerChecker<'p> {
    /// A checker for `policies`.
    pub fn new(policies: &'p policy::Policies) -> Self {
        BrokerChecker { policies }
    }
}

impl Checker for BrokerChecker<'_> {
    fn check(&self, request: &PlanRequest, output: &[u8]) -> Check {
        to_check(broker::check(self.policies, request, output))
    }

    fn check_parsed(&self, request: &PlanRequest, output: &[u8], parsed: &PlanOutput) -> Check {
        to_check(broker::check_parsed(self.policies, request, output, parsed))
    }
}

fn to_check(report: broker::CheckReport) -> Check {
    Check {
        verdict: report.verdict,
        findings: report
            .findings
            .into_iter()
            .map(|f| Finding {
                call_id: f.call_id,
                code: f.code.code().to_owned(),
                verdict: f.verdict,
                message: f.message,
            })
            .collect(),
    }
}
