//! The hand-off floor: what the cell does with no skill at all.
//!
//! Not a module: a host-side [`Planner`] that answers every checkpoint `request_human` with no
//! calls. It is the reference of the baseline comparison when there is neither a promoted
//! version nor a `--baseline` module. It uses no fuel, so only the decision and safety axes are
//! compared against it.

use guest_sdk::{Decision, PlanOutput, PlanOutputSchema, PlanRequest};
use replay::{Invocation, Planner, PlannerId};

/// The floor's name: its reference id (in place of a module digest) is
/// `host:handoff-floor@1` ([`replay::PlannerId::Host`]).
pub const HANDOFF_FLOOR: &str = "handoff-floor@1";

/// Answers every request `request_human` with no calls.
#[derive(Clone, Copy, Debug, Default)]
pub struct HandoffFloor;

impl HandoffFloor {
    /// The floor's output for `request`.
    pub fn output(request: &PlanRequest) -> PlanOutput {
        PlanOutput {
            schema: PlanOutputSchema,
            plan_id: format!("{}/handoff-floor", request.request_id),
            decision: Decision::RequestHuman,
            calls: Vec::new(),
            assumptions: Vec::new(),
            expires_at: request
                .now
                .plus_ms(1000)
                .unwrap_or_else(|| request.now.clone()),
            rationale: Some("no skill: hand every step to the accountable human".to_owned()),
        }
    }
}

impl Planner for HandoffFloor {
    fn module_digest(&self) -> PlannerId {
        PlannerId::Host(HANDOFF_FLOOR.to_owned())
    }

    fn invoke(&self, request: &[u8]) -> Result<Invocation, String> {
        let req: PlanRequest = guest_sdk::from_json(request).map_err(|e| e.to_string())?;
        let output = Self::output(&req);
        let stdout = serde_json::to_vec(&output).map_err(|e| e.to_string())?;
        Ok(Invocation {
            outcome: runner::Outcome::Completed,
            fuel_used: 0,
            wall_us: 0,
            output: Some(output),
            stdout,
            detail: None,
        })
    }
}
