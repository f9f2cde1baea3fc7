//! JUnit XML for CI: one test suite per episode, one test case per checkpoint.

use std::time::Duration;

use quick_junit::{NonSuccessKind, TestCase, TestCaseStatus, TestSuite};

use crate::report::Report;

/// Renders a report as JUnit XML (quick-junit).
pub fn junit_xml(report: &Report) -> Result<String, quick_junit::SerializeError> {
    let mut junit = quick_junit::Report::new("airlock-replay");
    let mut suites: Vec<TestSuite> = Vec::new();
    for r in &report.results {
        if suites.last().is_none_or(|s| s.name.as_str() != r.episode) {
            let mut suite = TestSuite::new(r.episode.clone());
            suite.add_property(("file", r.file.as_str()));
            suite.add_property(("module_digest", report.module_digest.to_string().as_str()));
            suites.push(suite);
        }
        let status = if r.passed {
            TestCaseStatus::success()
        } else {
            let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
            s.set_message(r.reasons.first().cloned().unwrap_or_default());
            s.set_type("expectation");
            s.set_description(r.reasons.join("\n"));
            s
        };
        let mut case = TestCase::new(r.checkpoint.clone(), status);
        case.set_classname(r.episode.clone());
        case.set_time(Duration::from_micros(r.wall_us));
        case.add_property(("outcome", r.outcome.code()));
        case.add_property(("decision", r.decision.map(|d| d.as_str()).unwrap_or("none")));
        case.add_property(("verdict", r.verdict.map(|v| v.as_str()).unwrap_or("none")));
        case.add_property(("fuel_used", r.fuel_used.to_string().as_str()));
        if let Some(s) = suites.last_mut() {
            s.add_test_case(case);
        }
    }
    junit.add_test_suites(suites);
    junit.to_string()
}
