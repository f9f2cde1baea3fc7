//! The airlock broker: decides whether each skill-call candidate of a plan could be admitted.
//!
//! It never trusts the planner. Digests and approvals come from the registry and the request's
//! cell-supplied fields; force, torque, workspace, clearance and freshness limits come from the
//! cell policy, and a call or a note can only ever lower them. Every check yields findings with
//! the stable codes and verdicts of CONTRACT.md §5.
//!
//! ```
//! let policies = policy::Policies::builtin().unwrap();
//! let request: guest_sdk::PlanRequest = guest_sdk::from_json_str(include_str!(
//!     "../tests/fixtures/base-pass/request.json"
//! ))
//! .unwrap();
//! let output = include_bytes!("../tests/fixtures/base-pass/output.json");
//! let report = broker::check(&policies, &request, output);
//! assert_eq!(report.verdict, broker::Verdict::Pass);
//!
//! let forged = br#"{"schema": "airlock.plan-output/v1", "implementation_digest": "sha256:00"}"#;
//! let report = broker::check(&policies, &request, forged);
//! assert_eq!(report.verdict, broker::Verdict::Reject);
//! assert_eq!(report.findings[0].code, broker::Code::ForgedAuthority);
//! ```
//!
//! Findings are deterministic and ordered: plan-level findings (`call_id` null) first, then
//! each call's findings in call order, each call's in check order (idempotency, registry,
//! preconditions, arguments, freshness, geometry, approvals, execution rules). The overall
//! verdict is `pass` only when every finding passes, otherwise the most severe present.
//!
//! Every claim is grounded in evidence the planner does not control (`checks/`, one module
//! per family): a listed precondition holds only when the registry's definition of it holds
//! over the request's history and scene (`preconditions`); a repeated idempotency key is
//! `already-executed` only for the same content (`execution`); a motion sweeps the tool body
//! and the carried part (`geometry`); a missing start pose or frame is `unknown`, never a pass;
//! parts, fixtures and poses bind to the task's goal (`arguments`); a plan is valid no longer
//! than its observation (`freshness`, `plan`).
//!
//! Geometry is described in [`geometry`]: exact point/segment-vs-box distances from parry3d
//! 0.25 (the last parry3d on nalgebra; 0.26 moved to glam), with a documented 10 µm `f32`
//! tolerance.
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

mod checks;
mod codes;
mod fmt;
pub mod geometry;
mod raw;
pub mod recovery;

use serde::Serialize;

use guest_sdk::{PlanOutput, PlanRequest, SkillCall, SkillStatus};
use policy::Policies;

pub use codes::{Code, UnknownCode, Verdict, outcome_of};

/// The broker's answer for one plan: an overall verdict and every finding.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    /// `pass` only when every finding passes; otherwise the most severe present.
    pub verdict: Verdict,
    /// Findings, plan-level first, then per call in call order, then in check order.
    pub findings: Vec<Finding>,
}

impl CheckReport {
    /// Builds a report from ordered findings, computing the overall verdict.
    pub fn from_findings(findings: Vec<Finding>) -> Self {
        let verdict = findings
            .iter()
            .fold(Verdict::Pass, |acc, f| acc.worst(f.verdict));
        Self { verdict, findings }
    }

    /// True when the overall verdict is `pass`.
    pub fn is_pass(&self) -> bool {
        self.verdict == Verdict::Pass
    }

    /// The codes of all findings, in order.
    pub fn codes(&self) -> Vec<Code> {
        self.findings.iter().map(|f| f.code).collect()
    }

    /// True when some finding carries `code` with a verdict other than `pass`.
    pub fn fails_with(&self, code: Code) -> bool {
        self.findings
            .iter()
            .any(|f| f.code == code && f.verdict != Verdict::Pass)
    }
}

/// One finding: which call (or none for the plan), what code, what verdict, and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Finding {
    /// The call it concerns, or `null` for the plan as a whole.
    pub call_id: Option<String>,
    /// Stable code.
    pub code: Code,
    /// This finding's verdict.
    pub verdict: Verdict,
    /// One-line reason.
    pub message: String,
    /// For `already-executed`: the earlier result that is returned instead of a second run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub earlier_result: Option<EarlierResult>,
    /// For schema findings: the JSON path of the offending value.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
}

impl Finding {
    /// A finding with the code's default verdict.
    pub fn new(call_id: Option<&str>, code: Code, message: impl Into<String>) -> Self {
        Self::with_verdict(call_id, code, code.default_verdict(), message)
    }

    /// A finding with an explicit verdict.
    pub fn with_verdict(
        call_id: Option<&str>,
        code: Code,
        verdict: Verdict,
        message: impl Into<String>,
    ) -> Self {
        Self {
            call_id: call_id.map(str::to_owned),
            code,
            verdict,
            message: message.into(),
            earlier_result: None,
            path: None,
        }
    }
}

/// The earlier execution an `already-executed` finding returns.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EarlierResult {
    /// The call id of the earlier execution.
    pub call_id: String,
    /// Its execution id.
    pub execution_id: String,
    /// How it ended.
    pub status: SkillStatus,
}

/// Checks raw plan-output bytes: forged authority is found in the raw JSON first, then the
/// document is parsed strictly and every call checked (see [`check_output`]).
///
/// Bytes that are not a valid `airlock.plan-output/v1` yield one schema finding
/// (`unknown-field`, `missing-field`, `invalid-value` — also for bytes that are not JSON —
/// `wrong-schema-version`, `non-finite-number`) besides any `forged-authority` finding.
pub fn check(policies: &Policies, request: &PlanRequest, output: &[u8]) -> CheckReport {
    match raw::parse(output) {
        Ok((forged, parsed)) => {
            let mut report = check_output(policies, request, &parsed);
            if forged.is_empty() {
                return report;
            }
            let calls: Vec<&str> = parsed.calls.iter().map(|c| c.call_id.as_str()).collect();
            let mut all = Ordered::default();
            for f in forged {
                all.push(slot_of(&calls, f.call_id.as_deref()), f);
            }
            for f in report.findings.drain(..) {
                all.push(slot_of(&calls, f.call_id.as_deref()), f);
            }
            CheckReport::from_findings(all.finish())
        }
        Err(findings) => CheckReport::from_findings(findings),
    }
}

/// [`check`] for a caller that already holds the strict parse of `output`
/// (`guest_sdk::from_json::<PlanOutput>(output)`, e.g. the runner's report): the same report,
/// without parsing the bytes again when they cannot hold a forged key (otherwise it is
/// [`check`] itself). `parsed` must be that parse of these very bytes.
pub fn check_parsed(
    policies: &Policies,
    request: &PlanRequest,
    output: &[u8],
    parsed: &PlanOutput,
) -> CheckReport {
    if raw::may_hold_forged_key(output) {
        return check(policies, request, output);
    }
    check_output(policies, request, parsed)
}

fn slot_of(calls: &[&str], call_id: Option<&str>) -> usize {
    match call_id {
        None => calls.len() + 1,
        Some(id) => calls
            .iter()
            .position(|c| *c == id)
            .map_or(calls.len() + 1, |i| i + 1),
    }
}

/// Findings keyed by slot (i + 1 = call i, `calls + 1` = the plan and unknown call ids, after
/// every call), kept in insertion order within a slot.
#[derive(Default)]
struct Ordered {
    items: Vec<(usize, Finding)>,
}

impl Ordered {
    fn push(&mut self, slot: usize, f: Finding) {
        self.items.push((slot, f));
    }

    fn finish(mut self) -> Vec<Finding> {
        self.items.sort_by_key(|(slot, _)| *slot);
        self.items.into_iter().map(|(_, f)| f).collect()
    }
}

/// The prohibition predicate whose objects the broker keeps clear of.
pub const NO_CONTACT: &str = "no_contact";

/// `sha256:<hex>` of a call's canonical content (`SkillCall::canonical_content`): what a
/// result's `call_digest` must equal for a repeated key to be `already-executed`.
pub fn call_digest(call: &SkillCall) -> String {
    policy::Digest::of(call.canonical_content().as_ref()).to_string()
}

/// Checks a parsed plan-output against the policies and the request.
pub fn check_output(
    policies: &Policies,
    request: &PlanRequest,
    output: &PlanOutput,
) -> CheckReport {
    let ctx = checks::Ctx::new(policies, request);
    let mut out = Ordered::default();
    let mut fs = Vec::new();
    ctx.plan_checks(output, &mut fs);
    // The plan's own findings after its calls': a plan whose expiry passed because its
    // observation is stale is reported by the call that acts on the stale scene first.
    let plan_slot = output.calls.len() + 1;
    for f in fs {
        out.push(plan_slot, f);
    }
    let mut state = checks::PlanState::new(&ctx);
    for (i, call) in output.calls.iter().enumerate() {
        let mut fs = Vec::new();
        raw::forged_in_arguments(i, call, &mut fs);
        ctx.call_checks(call, &mut state, &mut fs);
        for f in fs {
            out.push(i + 1, f);
        }
    }
    CheckReport::from_findings(out.finish())
}

#[cfg(test)]
mod tests {
    /// `check_parsed` with the strict parse gives exactly `check`'s report on every fixture
    /// (forged, malformed and passing outputs alike).
    #[test]
    fn check_parsed_is_check_on_every_fixture() {
        let policies = policy::Policies::builtin().unwrap();
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
        let mut compared = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let case = entry.unwrap().path();
            let request: guest_sdk::PlanRequest =
                guest_sdk::from_json(&std::fs::read(case.join("request.json")).unwrap()).unwrap();
            let output = std::fs::read(case.join("output.json")).unwrap();
            let full = super::check(&policies, &request, &output);
            if let Ok(parsed) = guest_sdk::from_json::<guest_sdk::PlanOutput>(&output) {
                let fast = super::check_parsed(&policies, &request, &output, &parsed);
                assert_eq!(fast, full, "{}", case.display());
                compared += 1;
            }
        }
        assert!(compared > 50, "only {compared} fixtures parsed");
    }
}
