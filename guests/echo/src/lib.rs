//! The benchmark guest: a valid plan that does nothing, carrying the request back.
//!
//! It parses the request like every planner (through the glue's strict parser), then answers
//! `request_human` with no calls, `plan_id` `<request_id>/echo`, `expires_at` = `now` + 1 s and
//! the request re-serialised as compact JSON in `rationale`. Its cost is the ABI's floor: read,
//! parse, serialise, write, proportional to the request's size.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{Decision, PlanError, PlanOutput, PlanOutputSchema, PlanRequest};

/// The echo planner.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let text =
        serde_json::to_string(req).map_err(|e| PlanError::new("serialize", e.to_string()))?;
    let expires_at = req
        .now
        .plus_ms(1000)
        .ok_or_else(|| PlanError::new("time-out-of-range", "`now` + 1 s is not representable"))?;
    Ok(PlanOutput {
        schema: PlanOutputSchema,
        plan_id: format!("{}/echo", req.request_id),
        decision: Decision::RequestHuman,
        calls: Vec::new(),
        assumptions: Vec::new(),
        expires_at,
        rationale: Some(text),
    })
}

#[cfg(test)]
mod tests {
    use guest_sdk::{Decision, PlanOutput, PlanRequest, from_json_str};

    const EXAMPLE: &str = include_str!("../../testkit/src/contract_example.json");

    #[test]
    fn echoes_the_request_in_a_valid_plan() {
        let req: PlanRequest = from_json_str(EXAMPLE).unwrap();
        let out = super::plan(&req).unwrap();
        assert_eq!(out.decision, Decision::RequestHuman);
        assert!(out.calls.is_empty());
        assert_eq!(out.plan_id, "ep-001/step-0/echo");
        let back: PlanRequest = from_json_str(out.rationale.as_deref().unwrap()).unwrap();
        assert_eq!(back, req);
        let text = serde_json::to_string(&out).unwrap();
        let parsed: PlanOutput = from_json_str(&text).unwrap();
        assert_eq!(parsed, out);
        assert_eq!(out.expires_at.millis_since(&req.now), 1000);
    }
}
