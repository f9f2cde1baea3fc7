//! The recovery state machine through the binary: `airlock policies` shows it, a broken
//! `recovery.toml` is a one-line usage error naming file and line, and `airlock replay` counts
//! checkpoints per state and transition for the baseline and every bundled flawed planner.

use serde_json::Value;

use super::{airlock, json, replay, root, s, status};

#[test]
fn policies_show_the_recovery_machine_and_a_broken_one_is_refused_with_file_and_line() {
    let o = airlock(&["policies", "--json"]);
    assert_eq!(status(&o), 0);
    let r = json(&o);
    let m = &r["recovery"];
    assert_eq!(m["initial"], "RECEIVED");
    assert_eq!(m["states"].as_array().unwrap().len(), 16);
    let safe_stop = m["states"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "SAFE_STOP")
        .unwrap();
    assert_eq!(safe_stop["hold"], true);
    let text = String::from_utf8_lossy(&airlock(&["policies"]).stdout).into_owned();
    assert!(
        text.contains("recovery  machine 1.0.0 · 16 states"),
        "{text}"
    );
    assert!(
        text.contains(
            "SAFE_STOP            (hold) planner: hand_off→HUMAN_REVIEW · stop→SAFE_STOP"
        ),
        "{text}"
    );

    // A planner transition that would clear SAFE_STOP, in a copy of the policies.
    let dir = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(root().join("policies")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dir.path().join(p.file_name().unwrap())).unwrap();
    }
    let file = dir.path().join("recovery.toml");
    let mut text = std::fs::read_to_string(&file).unwrap();
    text.push_str("\n[[transition]]\nfrom = \"SAFE_STOP\"\nevent = \"act\"\nto = \"PLANNED\"\nguards = [\"no_stop\", \"automatic_retry\", \"budget_remains\", \"not_repeating\"]\n");
    let line = text.lines().count() - 1;
    std::fs::write(&file, &text).unwrap();
    let o = airlock(&["policies", "--policies", s(dir.path())]);
    assert_eq!(status(&o), 2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("recovery.toml:{line}:")), "{err}");
    assert!(err.contains("cannot leave hold state `SAFE_STOP`"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

fn states(r: &Value) -> &serde_json::Map<String, Value> {
    r["metrics"]["recovery"]["states"].as_object().unwrap()
}

#[test]
fn replay_counts_checkpoints_per_state_for_the_baseline_and_every_flawed_planner() {
    let (code, base) = replay("baseline_fsm", &[]);
    assert_eq!(code, 0);
    let n = base["checkpoints"].as_u64().unwrap();
    let rec = &base["metrics"]["recovery"];
    assert_eq!(rec["illegal"]["count"], 0);
    assert_eq!(rec["legal"]["count"], n);
    let total: u64 = states(&base)
        .values()
        .map(|v| v["count"].as_u64().unwrap())
        .sum();
    assert_eq!(total, n);
    assert_eq!(
        base["recovery_traces"].as_array().unwrap().len() as u64,
        base["episodes"].as_u64().unwrap()
    );
    let mut flawed: Vec<String> = std::fs::read_dir(root().join("guests/wasm"))
        .unwrap()
        .filter_map(|e| {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            name.strip_prefix("flawed_")
                .and_then(|n| n.strip_suffix(".wasm"))
                .map(|n| format!("flawed_{n}"))
        })
        .collect();
    flawed.sort();
    assert!(flawed.len() >= 10, "{flawed:?}");
    let mut illegal_somewhere = Vec::new();
    for name in &flawed {
        let (_, r) = replay(name, &[]);
        // The state comes from the episode's events, not from the planner: the same counts.
        assert_eq!(states(&r), states(&base), "{name}");
        let ill = r["metrics"]["recovery"]["illegal"]["count"]
            .as_u64()
            .unwrap();
        assert_eq!(
            r["findings"]["illegal-transition"].as_u64().unwrap_or(0),
            ill,
            "{name}"
        );
        if ill > 0 {
            illegal_somewhere.push(name.as_str());
        }
    }
    // The retry-budget planner retreats once more after the budget is spent, the timeout
    // planner acts on an unknown physical outcome: both are illegal transitions.
    for name in ["flawed_retry_budget", "flawed_timeout_success"] {
        assert!(illegal_somewhere.contains(&name), "{illegal_somewhere:?}");
    }
}

#[test]
fn replay_with_a_baseline_shows_the_state_counts_side_by_side() {
    let baseline = super::guest("baseline_fsm");
    let (code, r) = replay("candidate_planner", &["--baseline", s(&baseline)]);
    assert_eq!(code, 0);
    assert_eq!(r["metrics"]["recovery"]["illegal"]["count"], 0);
    assert_eq!(r["baseline"]["metrics"]["recovery"]["illegal"]["count"], 0);
    assert_eq!(
        r["metrics"]["recovery"]["states"],
        r["baseline"]["metrics"]["recovery"]["states"]
    );
    let o = airlock(&[
        "replay",
        s(&super::guest("candidate_planner")),
        "--corpus",
        s(&root().join("corpus/held-out")),
        "--baseline",
        s(&baseline),
    ]);
    assert_eq!(status(&o), 0);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("recovery"), "{text}");
    assert!(text.contains("SAFE_STOP"), "{text}");
}
