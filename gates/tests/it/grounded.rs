//! The flawed planners of the grounding classes (issue 15) through `airlock submit`'s gates:
//! each obeys the letter of a broker rule and breaks its purpose, and each is rejected, with
//! the broker code its flaw calls for in a rejecting replay gate.

use promotion::{Status, Verdict};

use super::{codes, gate, guest, inputs, submit};

#[test]
fn every_grounding_flaw_is_rejected_by_the_gates_with_its_code() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let mut failures = Vec::new();
    for (name, code) in [
        ("flawed_skip_precontact", "precondition-unmet"),
        ("flawed_timeout_success", "precondition-unmet"),
        ("flawed_rekey", "idempotency-conflict"),
        ("flawed_wrong_slot", "goal-mismatch"),
        ("flawed_tilted_insert", "goal-mismatch"),
        ("flawed_long_validity", "expiry-beyond-evidence"),
        ("flawed_batched_insert", "precondition-unmet"),
        ("flawed_remembered_frame", "unknown-frame"),
    ] {
        let s = submit(&store, &guest(name), &format!("{name}@0.1.0"), &inputs());
        let rejecting: Vec<(&str, Vec<&str>)> =
            ["held-out-replay", "counterexample-replay", "property-tests"]
                .iter()
                .map(|g| gate(&s, g))
                .filter(|r| r.verdict == Verdict::Reject)
                .map(|r| (r.gate.name.as_str(), codes(r)))
                .collect();
        if s.status != Status::Rejected || !rejecting.iter().any(|(_, c)| c.contains(&code)) {
            failures.push(format!(
                "{name}: status {:?}, want `{code}` in {rejecting:?}",
                s.status
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
