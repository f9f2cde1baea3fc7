//! The code lists are stable: one snapshot of each (intake finding codes, refusal codes, the
//! gates, the candidate statuses, the evidence stage statuses, the registry version statuses),
//! so a rename or a new entry shows in review.

use promotion::registry::VersionStatus;
use promotion::stage::{Stage, StageStatus};
use promotion::{CandidateStatus, Gate};

#[test]
fn intake_codes_snapshot() {
    let list: Vec<_> = promotion::codes::CODES
        .iter()
        .map(|(code, description)| serde_json::json!({"code": code, "description": description}))
        .collect();
    insta::assert_json_snapshot!("intake_codes", list);
}

#[test]
fn refusal_codes_snapshot() {
    let list: Vec<_> = promotion::approval::REFUSAL_CODES
        .iter()
        .map(|(code, description)| serde_json::json!({"code": code, "description": description}))
        .collect();
    insta::assert_json_snapshot!("refusal_codes", list);
}

#[test]
fn gates_snapshot() {
    let list: Vec<_> = Gate::ALL
        .iter()
        .map(|g| {
            // The evidence stage a gate's receipt counts towards (`stage::ladder`), or intake.
            let stage = if Gate::POST_INTAKE.contains(g) {
                Stage::Replay.name()
            } else if *g == Gate::Shadow {
                Stage::Shadow.name()
            } else {
                "intake"
            };
            serde_json::json!({
                "name": g.name(),
                "description": g.description(),
                "stage": stage,
                "kind": if g.is_test() { "test-result" } else { "verification" },
                "predicate_type": promotion::attest::predicate_type_for(g.name()),
                "source_only": Gate::SOURCE.contains(g),
                "every_candidate": Gate::EVERY_CANDIDATE.contains(g),
            })
        })
        .collect();
    insta::assert_json_snapshot!("gates", list);
}

/// The names of a closed set, each checked to be what serde writes for it.
fn names<T: serde::Serialize>(all: &[T], name: fn(&T) -> &'static str) -> Vec<&'static str> {
    all.iter()
        .map(|v| {
            assert_eq!(
                serde_json::to_value(v).unwrap(),
                name(v),
                "serialized as its name"
            );
            name(v)
        })
        .collect()
}

#[test]
fn candidate_statuses_snapshot() {
    let list = names(CandidateStatus::ALL.as_slice(), |s| s.as_str());
    insta::assert_json_snapshot!("candidate_statuses", list);
}

#[test]
fn stage_statuses_snapshot() {
    let list = names(StageStatus::ALL.as_slice(), |s| s.as_str());
    insta::assert_json_snapshot!("stage_statuses", list);
}

#[test]
fn version_statuses_snapshot() {
    let list = names(VersionStatus::ALL.as_slice(), |s| s.as_str());
    insta::assert_json_snapshot!("version_statuses", list);
}
