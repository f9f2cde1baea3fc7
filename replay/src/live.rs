//! The production planner and checker: a wasm module run by [`runner`], checked by [`broker`].

use guest_sdk::{PlanOutput, PlanRequest};
use policy::Digest;

use crate::engine::{Check, Checker, Finding, Invocation, Planner};

/// A planner module prepared once and run in a fresh sandbox instance per invocation.
#[derive(Debug)]
pub struct WasmPlanner {
    runner: runner::Runner,
    module: Result<runner::Prepared, runner::Refusal>,
    wasm: Vec<u8>,
    digest: Digest,
}

impl WasmPlanner {
    /// Prepares `wasm` with `runner`. A refused module is not an error: every invocation
    /// reports the refusal's outcome (`forbidden-import`, `invalid-module`, …).
    pub fn new(runner: &runner::Runner, wasm: Vec<u8>) -> WasmPlanner {
        let module = runner.prepare(&wasm);
        WasmPlanner {
            runner: runner.clone(),
            digest: Digest::of(&wasm),
            module,
            wasm,
        }
    }

    /// The refusal, when the module was refused before it could run.
    pub fn refusal(&self) -> Option<&runner::Refusal> {
        self.module.as_ref().err()
    }

    /// One run in a fresh sandbox instance, with the runner's full report (a refused module
    /// gives the refusal's report without running). `Err` only on a host failure.
    pub fn run(&self, request: &[u8]) -> Result<runner::RunReport, String> {
        match &self.module {
            Ok(p) => self.runner.run(p, request).map_err(|e| e.to_string()),
            Err(refusal) => Ok(self.runner.refused(&self.wasm, request, refusal)),
        }
    }

    /// The runner's limits.
    pub fn limits(&self) -> &policy::RunLimits {
        self.runner.limits()
    }
}

impl From<runner::RunReport> for Invocation {
    fn from(report: runner::RunReport) -> Invocation {
        Invocation {
            outcome: report.outcome,
            fuel_used: report.fuel_used,
            wall_us: report.wall_us,
            output: report.output,
            stdout: report.stdout,
            detail: (!report.detail.is_empty()).then_some(report.detail),
        }
    }
}

impl Planner for WasmPlanner {
    fn module_digest(&self) -> crate::PlannerId {
        crate::PlannerId::Module(self.digest)
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        self.run(request).map(Invocation::from)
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

    fn recovery(
        &self,
        request: &PlanRequest,
        output: Option<(&PlanOutput, &Check)>,
    ) -> Option<crate::recovery::Checkpoint> {
        let p = self.policies;
        let j = match output {
            Some((out, check)) => {
                // The broker's outcome from its failing codes (a code this broker does not
                // know cannot be placed: it counts as rejected, never as admitted).
                let outcome = check
                    .findings
                    .iter()
                    .filter(|f| f.verdict != guest_sdk::Verdict::Pass)
                    .map(|f| {
                        f.code
                            .parse::<broker::Code>()
                            .map_or(policy::BrokerOutcome::Rejected, |c| c.stage())
                    })
                    .filter(|s| *s != policy::BrokerOutcome::Admitted)
                    .min()
                    .unwrap_or(policy::BrokerOutcome::Admitted);
                broker::recovery::judge(p, request, out, outcome)
            }
            None => broker::recovery::unjudged(p, request),
        };
        Some(to_recovery(p, j))
    }
}

fn to_recovery(
    p: &policy::Policies,
    j: broker::recovery::Judgement,
) -> crate::recovery::Checkpoint {
    let end = j.end().to_owned();
    crate::recovery::Checkpoint {
        machine: p.recovery.version.clone(),
        state: j.state,
        rule: j.rule,
        event: j.event,
        to: j.to,
        legal: j.legal,
        why: j.why,
        path: j
            .path
            .into_iter()
            .map(|s| crate::recovery::Step {
                from: s.from,
                event: s.event,
                to: s.to,
            })
            .collect(),
        end,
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
