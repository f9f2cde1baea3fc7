//! The benchmark guest: a valid plan that does nothing, carrying the request back.
//!
//! It reads the request, takes from it only what its answer needs (`schema`, `request_id`,
//! `now`: serde skips every other value without building it), and answers `request_human` with
//! no calls, `plan_id` `<request_id>/echo`, `expires_at` = `now` + 1 s and the request text as
//! received (surrounding JSON whitespace trimmed) in `rationale`. Its cost is the ABI's floor: read,
//! scan, write the request back as a JSON string, proportional to the request's size. The host
//! has already validated the request strictly; a request the echo cannot read is exit 2 like
//! the glue's.
//!
//! [`respond`] is the guest's whole work (the wasm binary and the native benchmark rows call
//! it); [`plan`] is the same answer from a parsed request, for hosts that hold one. On the
//! compact JSON the replay feeds planners both give the same bytes.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{Decision, PlanError, PlanOutput, PlanOutputSchema, PlanRequest, Timestamp};
use serde::Deserialize;

/// The [`PlanError`] code of a request [`respond`] cannot read.
pub const INVALID_REQUEST: &str = "invalid-request";

/// What the echo reads from a request; serde skips the other fields.
#[derive(Deserialize)]
struct Head {
    /// Only checked: deserializing refuses another document's schema id.
    #[serde(rename = "schema")]
    _schema: guest_sdk::PlanRequestSchema,
    request_id: String,
    now: Timestamp,
}

/// The echo planner on request bytes: the plan-output document, compact JSON, no newline.
///
/// `Err` with code `invalid-request` when the bytes are not UTF-8 or not a plan-request with
/// a `request_id` and a `now`.
pub fn respond(input: &[u8]) -> Result<Vec<u8>, PlanError> {
    let text = std::str::from_utf8(input)
        .map_err(|e| PlanError::new(INVALID_REQUEST, e.to_string()))?
        .trim_matches(|c| matches!(c, ' ' | '\t' | '\n' | '\r'));
    let head: Head =
        serde_json::from_str(text).map_err(|e| PlanError::new(INVALID_REQUEST, e.to_string()))?;
    let out = answer(&head.request_id, &head.now, text.to_owned())?;
    serde_json::to_vec(&out).map_err(|e| PlanError::new("serialize", e.to_string()))
}

/// The echo planner on a parsed request: the request re-serialised as compact JSON in
/// `rationale` (the text [`respond`] carries back when it is given that JSON).
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    let text =
        serde_json::to_string(req).map_err(|e| PlanError::new("serialize", e.to_string()))?;
    answer(&req.request_id, &req.now, text)
}

fn answer(request_id: &str, now: &Timestamp, rationale: String) -> Result<PlanOutput, PlanError> {
    let expires_at = now
        .plus_ms(1000)
        .ok_or_else(|| PlanError::new("time-out-of-range", "`now` + 1 s is not representable"))?;
    Ok(PlanOutput {
        schema: PlanOutputSchema,
        plan_id: format!("{request_id}/echo"),
        decision: Decision::RequestHuman,
        calls: Vec::new(),
        assumptions: Vec::new(),
        expires_at,
        rationale: Some(rationale),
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

    #[test]
    fn respond_carries_the_request_text_back_and_matches_plan_on_compact_json() {
        let req: PlanRequest = from_json_str(EXAMPLE).unwrap();
        let compact = serde_json::to_vec(&req).unwrap();
        let bytes = super::respond(&compact).unwrap();
        assert_eq!(
            bytes,
            serde_json::to_vec(&super::plan(&req).unwrap()).unwrap()
        );
        // Any formatting of the request: its text comes back as received, trimmed.
        let padded = format!("\n {EXAMPLE} \n");
        let out: PlanOutput = from_json_str(
            std::str::from_utf8(&super::respond(padded.as_bytes()).unwrap()).unwrap(),
        )
        .unwrap();
        assert_eq!(out.rationale.as_deref(), Some(EXAMPLE.trim()));
        assert_eq!(out.plan_id, "ep-001/step-0/echo");
        assert_eq!(out.expires_at.millis_since(&req.now), 1000);
    }

    #[test]
    fn respond_refuses_what_is_not_a_request() {
        for bad in [
            &b"{}"[..],
            b"not json",
            b"\xff\xfe",
            br#"{"schema":"airlock.plan-output/v1","request_id":"a","now":"2026-01-01T00:00:00Z"}"#,
            br#"{"schema":"airlock.plan-request/v1","request_id":"a","now":"yesterday"}"#,
        ] {
            let e = super::respond(bad).unwrap_err();
            assert_eq!(e.code, "invalid-request", "{bad:?}");
        }
    }
}
