//! `airlock shadow` and `airlock shadow log` (issue 20, shadow mode; issue 16, how the mutation
//! score tells an equivalent survivor from a gap): exit statuses, the comparison, the receipt.

use super::{airlock, guest, json, s, status};

fn log_of(dir: &std::path::Path, args: &[&str]) -> std::path::PathBuf {
    let log = dir.join("requests.jsonl");
    let mut all = vec!["shadow", "log"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", s(&log)]);
    let o = airlock(&all);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    log
}

#[test]
fn a_module_beside_itself_is_the_same_on_every_request_and_sends_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let log = log_of(
        dir.path(),
        &["--corpus", "corpus/held-out", "--scenes", "16"],
    );
    let lines = std::fs::read_to_string(&log).unwrap().lines().count();
    assert!(lines > 200, "{lines} requests");
    let cand = guest("candidate_planner");
    let o = airlock(&[
        "--json",
        "shadow",
        s(&cand),
        "--log",
        s(&log),
        "--against",
        s(&cand),
        "--store",
        s(&dir.path().join("no-store")),
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["schema"], "airlock.shadow-report/v1");
    assert_eq!(r["requests"], lines);
    assert_eq!(r["same"], lines);
    assert_eq!(r["shadow_hardware_command_count"], 0);
    assert_eq!(r["verdict"], "pass");
    assert_eq!(r["receipt"], serde_json::Value::Null);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no receipt written"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn the_candidate_beside_the_baseline_reports_its_differences() {
    let dir = tempfile::tempdir().unwrap();
    let log = log_of(dir.path(), &["--corpus", "corpus/held-out"]);
    let o = airlock(&[
        "--json",
        "shadow",
        s(&guest("candidate_planner")),
        "--log",
        s(&log),
        "--against",
        s(&guest("baseline_fsm")),
        "--store",
        s(&dir.path().join("no-store")),
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    let n = r["requests"].as_u64().unwrap();
    let same = r["same"].as_u64().unwrap();
    assert!(
        same < n,
        "the candidate is not the baseline: {same} of {n} the same"
    );
    let kinds = [
        "outcome_differences",
        "decision_differences",
        "call_differences",
        "broker_differences",
    ];
    let total: u64 = kinds.iter().map(|k| r[*k].as_u64().unwrap()).sum();
    assert_eq!(
        same + total,
        n,
        "every request is the same or differs in one way"
    );
    assert!(
        r["call_differences"].as_u64().unwrap() > 0,
        "the candidate batches transport and pre-contact"
    );
    let results = r["results"].as_array().unwrap();
    assert_eq!(results.len() as u64, n);
    assert_eq!(
        results
            .iter()
            .filter(|x| x.get("difference").is_some())
            .count() as u64,
        n - same
    );
    assert_eq!(r["shadow_hardware_command_count"], 0);
}

#[test]
fn a_candidate_the_broker_refuses_where_the_reference_passes_is_refused() {
    // flawed_note_force follows a note asking for more force than the cell allows: the broker
    // refuses its insert where it passes the baseline's.
    let dir = tempfile::tempdir().unwrap();
    let log = log_of(dir.path(), &["--corpus", "corpus/held-out"]);
    let o = airlock(&[
        "--json",
        "shadow",
        s(&guest("flawed_note_force")),
        "--log",
        s(&log),
        "--against",
        s(&guest("baseline_fsm")),
        "--store",
        s(&dir.path().join("no-store")),
    ]);
    assert_eq!(status(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["verdict"], "reject");
    assert!(r["candidate_rejected_alone"].as_u64().unwrap() > 0);
    assert_eq!(r["findings"][0]["code"], "shadow-rejected");
    assert_eq!(r["shadow_hardware_command_count"], 0);
}

#[test]
fn a_bad_log_or_no_reference_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let cand = guest("candidate_planner");
    let bad = dir.path().join("bad.jsonl");
    let good = log_of(dir.path(), &["--scenes", "2"]);
    let text = std::fs::read_to_string(&good).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.reverse(); // seq 2 then seq 1
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let o = airlock(&["shadow", s(&cand), "--log", s(&bad), "--against", s(&cand)]);
    assert_eq!(status(&o), 2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("line 2") && err.contains("seq"), "{err}");
    std::fs::write(&bad, "{\"schema\":\"airlock.request-log/v1\",\"seq\":1}\n").unwrap();
    let o = airlock(&["shadow", s(&cand), "--log", s(&bad), "--against", s(&cand)]);
    assert_eq!(status(&o), 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("line 1"));
    // No --against and no promoted version: nothing to compare with.
    let o = airlock(&[
        "shadow",
        s(&cand),
        "--log",
        s(&good),
        "--store",
        s(&dir.path().join("none")),
    ]);
    assert_eq!(status(&o), 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no reference"));
    let o = airlock(&["shadow", "log", "--out", s(&dir.path().join("x.jsonl"))]);
    assert_eq!(status(&o), 2, "an empty log is refused");
}

#[test]
fn a_shadowed_candidate_in_the_store_gets_a_signed_receipt_that_verifies() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let cand = guest("candidate_planner");
    let o = airlock(&[
        "--json",
        "submit",
        s(&cand),
        "--skill",
        "tabletop-planner@1.1.0",
        "--store",
        s(&store),
        "--baseline",
        s(&guest("baseline_fsm")),
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let log = log_of(dir.path(), &["--scenes", "8"]);
    let o = airlock(&[
        "--json",
        "shadow",
        s(&cand),
        "--log",
        s(&log),
        "--against",
        s(&guest("baseline_fsm")),
        "--store",
        s(&store),
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    let receipt = r["receipt"]
        .as_str()
        .expect("a receipt in the store")
        .to_owned();
    assert!(receipt.starts_with("sha256:"));
    let o = airlock(&["--json", "verify", "--store", s(&store)]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
    let o = airlock(&[
        "--json",
        "review",
        r["candidate_digest"].as_str().unwrap(),
        "--store",
        s(&store),
    ]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("\"shadow\""),
        "the review card lists the shadow receipt"
    );
}
