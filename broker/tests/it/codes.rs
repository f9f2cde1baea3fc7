//! The code list is stable: one snapshot of every code, its default verdict and description.

use broker::{Code, Verdict};

#[test]
fn every_code_snapshot() {
    let list: Vec<_> = Code::ALL
        .iter()
        .map(|c| {
            serde_json::json!({
                "code": c.code(),
                "default_verdict": c.default_verdict(),
                "stage": c.stage().name(),
                "description": c.description(),
            })
        })
        .collect();
    insta::assert_json_snapshot!("codes", list);
}

#[test]
fn codes_are_unique_kebab_case_and_round_trip() {
    let mut seen = std::collections::BTreeSet::new();
    for c in Code::ALL {
        assert!(seen.insert(c.code()), "duplicate code {c}");
        assert!(
            c.code()
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b == b'-'),
            "{c} is not kebab-case"
        );
        assert_eq!(c.code().parse::<Code>().unwrap(), *c);
        assert_eq!(serde_json::to_value(c).unwrap(), c.code());
        assert!(!c.description().is_empty());
    }
    assert!("no-such-code".parse::<Code>().is_err());
}

#[test]
fn contract_codes_are_all_present() {
    // CONTRACT.md §5, verbatim.
    let contract = "unknown-field missing-field invalid-value wrong-schema-version non-finite-number \
        unknown-skill skill-version-mismatch skill-not-offered forged-authority \
        argument-out-of-range unit-mismatch \
        stale-observation observation-mismatch frame-tree-mismatch calibration-mismatch unknown-frame deadline-passed \
        force-limit-exceeded torque-limit-exceeded \
        outside-workspace prohibited-contact collision \
        unknown-object low-identity-confidence \
        approval-missing approval-expired approval-scope \
        duplicate-idempotency-key already-executed retry-budget-exhausted no-automatic-retry safe-stop-active decision-mismatch";
    for code in contract.split_whitespace() {
        assert!(
            code.parse::<Code>().is_ok(),
            "contract code `{code}` missing"
        );
    }
    assert_eq!(Code::AlreadyExecuted.default_verdict(), Verdict::Pass);
}

#[test]
fn severity_order_matches_the_contract() {
    let order: Vec<&str> = Verdict::BY_SEVERITY.iter().map(|v| v.as_str()).collect();
    assert_eq!(
        order,
        [
            "pass",
            "not_measured",
            "unknown",
            "stale",
            "incompatible",
            "reject"
        ]
    );
    for v in Verdict::BY_SEVERITY {
        assert_eq!(serde_json::to_value(v).unwrap(), v.as_str());
    }
    let r = broker::CheckReport::from_findings(vec![
        broker::Finding::with_verdict(None, Code::StaleObservation, Verdict::Stale, "a"),
        broker::Finding::with_verdict(None, Code::FrameTreeMismatch, Verdict::Incompatible, "b"),
        broker::Finding::with_verdict(None, Code::LowIdentityConfidence, Verdict::Unknown, "c"),
    ]);
    assert_eq!(r.verdict, Verdict::Incompatible);
    assert_eq!(
        broker::CheckReport::from_findings(vec![]).verdict,
        Verdict::Pass
    );
}
