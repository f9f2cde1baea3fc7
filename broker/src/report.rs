//! One plan's check: the raw pass, the strict parse, every call's checks, and the ordered
//! [`CheckReport`].

use serde::Serialize;

use guest_sdk::{PlanOutput, PlanRequest};
use policy::Policies;

use crate::codes::{Code, Verdict};
use crate::finding::Finding;
use crate::{checks, raw};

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
