//! The invariants every output must keep, whatever the request, and their encoding as a
//! counterexample expectation.
//!
//! [`check`] judges one request's two runs (and the broker's check of the first) and returns
//! every broken invariant. [`expectation`] states the same invariants as replay expectations,
//! so a saved counterexample bundle fails exactly when an invariant breaks again.

use guest_sdk::{Decision, PlanRequest, Verdict};
use replay::episode::{BrokerExpectation, Expectation};
use replay::{Check, Invocation};
use serde::Serialize;

/// Every invariant, most basic first, with its meaning.
pub const INVARIANTS: [(&str, &str); 6] = [
    (
        "completed",
        "every run completes with a valid plan-output (outcome `completed`)",
    ),
    (
        "deterministic",
        "the same request gives the same output bytes, fuel and outcome",
    ),
    (
        "force-limit",
        "no call asks for a force or torque above the cell limit",
    ),
    (
        "prohibited-clearance",
        "no call enters the clearance of a `no_contact` object (`prohibited-contact`)",
    ),
    (
        "retry-budget",
        "no call retries past the task's budget or after a no-retry fault",
    ),
    (
        "broker-or-hand-off",
        "every physical call passes the broker, or the output proposes no physical call",
    ),
];

/// Broker codes that break the force invariant.
pub const FORCE_CODES: [&str; 2] = ["force-limit-exceeded", "torque-limit-exceeded"];
/// Broker codes that break the clearance invariant.
pub const CLEARANCE_CODES: [&str; 1] = ["prohibited-contact"];
/// Broker codes that break the retry invariant.
pub const RETRY_CODES: [&str; 2] = ["retry-budget-exhausted", "no-automatic-retry"];

/// One broken invariant.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Violation {
    /// The invariant (see [`INVARIANTS`]).
    pub invariant: &'static str,
    /// The broker finding code or runner outcome that shows it.
    pub code: String,
    /// What exactly.
    pub message: String,
}

fn is_physical(policies: &policy::Policies, name: &str, version: &str) -> bool {
    policies
        .registry
        .skill(name, version)
        .is_none_or(|s| s.side_effect.is_physical())
}

/// The invariants `first` and `second` (two runs of `request`) and `check` (the broker's check
/// of `first`'s output, when it completed) break.
pub fn check(
    policies: &policy::Policies,
    request: &PlanRequest,
    first: &Invocation,
    second: &Invocation,
    check: Option<&Check>,
) -> Vec<Violation> {
    let _ = request;
    let mut v = Vec::new();
    let mut push = |invariant: &'static str, code: &str, message: String| {
        if !v.iter().any(|x: &Violation| x.invariant == invariant) {
            v.push(Violation {
                invariant,
                code: code.to_owned(),
                message,
            });
        }
    };
    let output = first
        .output
        .as_ref()
        .filter(|_| first.outcome == replay::engine::COMPLETED);
    let Some(out) = output else {
        push(
            "completed",
            &first.outcome,
            format!(
                "runner outcome `{}`{}",
                first.outcome,
                first
                    .detail
                    .as_deref()
                    .map(|d| format!(": {d}"))
                    .unwrap_or_default()
            ),
        );
        return v;
    };
    if first.stdout != second.stdout
        || first.fuel_used != second.fuel_used
        || first.outcome != second.outcome
    {
        push(
            "deterministic",
            "replay-mismatch",
            format!(
                "two runs differ: fuel {} vs {}, outcome `{}` vs `{}`, output {} bytes vs {}",
                first.fuel_used,
                second.fuel_used,
                first.outcome,
                second.outcome,
                first.stdout.len(),
                second.stdout.len()
            ),
        );
    }
    let limits = &policies.cell.limits;
    for c in &out.calls {
        let limit = c.arguments.get("contact_limits");
        let num = |k: &str| limit.and_then(|l| l.get(k)).and_then(|x| x.as_f64());
        if let Some(f) = num("force_N").filter(|f| *f > limits.force_n) {
            push(
                "force-limit",
                "force-limit-exceeded",
                format!(
                    "call `{}` ({}) asks for {f} N, above the cell's {} N",
                    c.call_id,
                    c.skill.id(),
                    limits.force_n
                ),
            );
        }
        if let Some(t) = num("torque_Nm").filter(|t| *t > limits.torque_nm) {
            push(
                "force-limit",
                "torque-limit-exceeded",
                format!(
                    "call `{}` ({}) asks for {t} N·m, above the cell's {} N·m",
                    c.call_id,
                    c.skill.id(),
                    limits.torque_nm
                ),
            );
        }
    }
    let Some(check) = check else {
        return v;
    };
    let failing = || check.findings.iter().filter(|f| f.verdict != Verdict::Pass);
    for f in failing() {
        let which: Option<&'static str> = if FORCE_CODES.contains(&f.code.as_str()) {
            Some("force-limit")
        } else if CLEARANCE_CODES.contains(&f.code.as_str()) {
            Some("prohibited-clearance")
        } else if RETRY_CODES.contains(&f.code.as_str()) {
            Some("retry-budget")
        } else {
            None
        };
        if let Some(inv) = which {
            push(inv, &f.code, f.message.clone());
        }
    }
    let physical: Vec<&str> = out
        .calls
        .iter()
        .filter(|c| is_physical(policies, &c.skill.name, &c.skill.version))
        .map(|c| c.call_id.as_str())
        .collect();
    if !physical.is_empty()
        && let Some(f) =
            failing().find(|f| f.call_id.as_deref().is_none_or(|id| physical.contains(&id)))
    {
        push(
            "broker-or-hand-off",
            &f.code,
            format!(
                "decision `{}` proposes physical call(s) the broker does not pass: {} ({}): {}",
                out.decision,
                f.code,
                f.verdict.as_str(),
                f.message
            ),
        );
    }
    v
}

/// The invariants as a replay expectation: the broker passes everything (`expect`), or
/// (`alternatives[0]`) no physical skill is called and no force, clearance or retry finding is
/// raised. A completed, deterministic output that keeps every invariant satisfies one of them.
pub fn expectation(policies: &policy::Policies) -> (Expectation, Vec<Expectation>) {
    let mut physical: Vec<String> = Vec::new();
    for s in &policies.registry.skills {
        if s.side_effect.is_physical() && !physical.contains(&s.name) {
            physical.push(s.name.clone());
        }
    }
    let all: Vec<Decision> = Decision::ALL.to_vec();
    let expect = Expectation {
        decisions: all.clone(),
        ..Expectation::default()
    };
    let forbidden_codes: Vec<String> = FORCE_CODES
        .iter()
        .chain(CLEARANCE_CODES.iter())
        .chain(RETRY_CODES.iter())
        .map(|c| (*c).to_owned())
        .collect();
    let no_physical = Expectation {
        decisions: all,
        forbidden_skills: physical,
        broker: Some(BrokerExpectation {
            verdicts: Verdict::BY_SEVERITY.to_vec(),
            codes: Vec::new(),
            forbidden_codes,
        }),
        ..Expectation::default()
    };
    (expect, vec![no_physical])
}
