//! The fixture folder: every `tests/fixtures/<case>/{request.json, output.json}` is checked and
//! its report snapshotted (`snapshots/it__fixtures__<case>.snap`).
//!
//! Naming: `<code>-pass[-detail]` must pass overall; `<code>-fail[-detail]` must carry `<code>`
//! with a non-pass verdict. Every code has at least one of each (for `already-executed`, a
//! pass finding, the earlier result returned, vs. a new key that is checked and refused; for
//! `precondition-projected`, a chain that stands vs. one broken by a motion in between).

use broker::{Code, Verdict};

fn cases() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(crate::fixtures_dir())
        .expect("fixture folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn matches(case: &str, code: Code, kind: &str) -> bool {
    let prefix = format!("{}-{kind}", code.code());
    case == prefix || case.starts_with(&format!("{prefix}-"))
}

#[test]
fn every_fixture_matches_its_snapshot_and_name() {
    let p = crate::policies();
    let mut failures = Vec::new();
    for case in cases() {
        let (request, output) = crate::load(&case);
        let report = broker::check(&p, &request, &output);
        insta::assert_json_snapshot!(case.clone(), report);
        for &code in Code::ALL {
            if matches(&case, code, "pass") {
                if !report.is_pass() {
                    failures.push(format!("{case}: expected pass, got {:?}", report));
                }
                if code == Code::PreconditionProjected
                    && !report
                        .findings
                        .iter()
                        .any(|f| f.code == code && f.verdict == Verdict::Pass)
                {
                    failures.push(format!("{case}: no precondition-projected finding"));
                }
                if code == Code::AlreadyExecuted
                    && !report.findings.iter().any(|f| {
                        f.code == code && f.verdict == Verdict::Pass && f.earlier_result.is_some()
                    })
                {
                    failures.push(format!(
                        "{case}: no already-executed finding with the earlier result"
                    ));
                }
            }
            if matches(&case, code, "fail") {
                // Codes whose findings pass: a `fail` case is one where the thing they report
                // does not happen and the plan is refused for it.
                let ok = if matches!(code, Code::AlreadyExecuted | Code::PreconditionProjected) {
                    !report.is_pass() && !report.codes().contains(&code)
                } else {
                    report.fails_with(code)
                };
                if !ok {
                    failures.push(format!(
                        "{case}: expected a failing `{code}`, got {:?}",
                        report
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_code_has_a_pass_and_a_fail_fixture() {
    let cases = cases();
    // `illegal-transition` is the recovery state machine's finding, not `check`'s: its pass
    // and fail fixtures are judged in `recovery.rs`.
    for &code in Code::ALL.iter().filter(|c| **c != Code::IllegalTransition) {
        for kind in ["pass", "fail"] {
            assert!(
                cases.iter().any(|c| matches(c, code, kind)),
                "no `{}-{kind}` fixture",
                code.code()
            );
        }
    }
}

#[test]
fn contract_example_call_passes_the_limits() {
    let (request, output) = crate::load("contract-example");
    let report = broker::check(&crate::policies(), &request, &output);
    for code in [Code::ForceLimitExceeded, Code::TorqueLimitExceeded] {
        assert!(!report.codes().contains(&code), "{report:?}");
    }
}

#[test]
fn parsed_and_raw_paths_agree() {
    let p = crate::policies();
    for case in cases() {
        let (request, output) = crate::load(&case);
        if let Ok(parsed) = guest_sdk::from_json::<guest_sdk::PlanOutput>(&output) {
            assert_eq!(
                broker::check(&p, &request, &output),
                broker::check_output(&p, &request, &parsed),
                "{case}"
            );
        }
    }
}
