//! `airlock review` and `airlock demo` end to end (issue 7 items 3 and 6).

use super::{airlock, guest, json, root, s, status};

/// Exit 0 exactly when the card's verdict is `pass` and it is ready for approval, else 1; the
/// page and the JSON show the same verdict for every gate; an unknown digest is exit 2.
#[test]
fn review_prints_the_card_writes_the_page_and_exits_by_the_verdicts() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let module = guest("baseline_fsm");
    let o = airlock(&[
        "submit",
        s(&module),
        "--skill",
        "tabletop-planner@1.0.0",
        "--store",
        s(&store),
        "--json",
    ]);
    assert!(status(&o) <= 1, "{}", String::from_utf8_lossy(&o.stderr));
    let digest = json(&o)["digest"].as_str().unwrap().to_owned();

    let page = dir.path().join("card.html");
    let o = airlock(&[
        "review",
        &digest,
        "--store",
        s(&store),
        "--html",
        s(&page),
        "--json",
    ]);
    let card = json(&o);
    let ready = card["verdict"] == "pass" && card["ready_for_approval"] == true;
    assert_eq!(status(&o), if ready { 0 } else { 1 }, "{card}");
    assert_eq!(card["schema"], "airlock.review-card/v1");
    assert_eq!(card["identity"]["module_digest"], digest.as_str());
    assert_eq!(card["identity"]["skill"], "tabletop-planner@1.0.0");
    assert_eq!(card["rollback"]["explanation"], "none: first version");
    let html = std::fs::read_to_string(&page).unwrap();
    let gates = card["gates"].as_array().unwrap();
    for gate in [
        "static-analysis",
        "held-out-replay",
        "counterexample-replay",
        "property-tests",
        "baseline-comparison",
    ] {
        let g = gates
            .iter()
            .find(|g| g["gate"] == gate)
            .unwrap_or_else(|| panic!("the card lacks gate `{gate}`: {card}"));
        let row = format!(
            r#"data-gate="{gate}" data-verdict="{}""#,
            g["verdict"].as_str().unwrap()
        );
        assert!(html.contains(&row), "the page lacks `{row}`");
        // A gate with no receipt is never shown as a pass.
        if g["receipt"].is_null() {
            assert_eq!(g["verdict"], "not_measured", "{g}");
        }
    }
    assert!(!html.contains("<script"));

    // The terminal summary names the verdict of every gate.
    let o = airlock(&["review", &digest, "--store", s(&store)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.starts_with("review    tabletop-planner@1.0.0"),
        "{text}"
    );
    assert!(text.contains("gate      static-analysis"), "{text}");
    assert!(text.contains("rollback  none: first version"), "{text}");

    let o = airlock(&[
        "review",
        "sha256:0000000000000000000000000000000000000000000000000000000000000000",
        "--store",
        s(&store),
    ]);
    assert_eq!(status(&o), 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no candidate"));
    let o = airlock(&["review", &digest, "--store", s(&dir.path().join("nowhere"))]);
    assert_eq!(status(&o), 2);
}

/// The acceptance of issue 7: the demo runs the whole path, every flawed guest is refused at a
/// gate that replays or generates scenes, the candidate is approved by a reviewer who is not
/// its submitter, promoted, rolled back, and the registry verifies.
#[test]
fn demo_runs_the_whole_path_and_ends_with_a_verified_registry() {
    let dir = tempfile::tempdir().unwrap();
    // AIRLOCK_DEMO_KEEP=DIR keeps this demo (DIR/demo) and its JSON (DIR/demo.json) for
    // `.ci/review_card_browser.sh` (AIRLOCK_DEMO_FROM), so CI runs the main job once.
    let kept = std::env::var_os("AIRLOCK_DEMO_KEEP").map(std::path::PathBuf::from);
    let keep = kept.as_deref().unwrap_or(dir.path()).join("demo");
    let o = airlock(&["demo", "--keep", s(&keep), "--json"]);
    if let Some(k) = &kept {
        std::fs::write(k.join("demo.json"), &o.stdout).unwrap();
    }
    let d = json(&o);
    let steps = d["steps"].as_array().unwrap();
    let step = |name: &str| {
        steps
            .iter()
            .find(|x| x["step"] == name)
            .unwrap_or_else(|| panic!("no step `{name}`: {d}"))
    };
    // Truthful: the exit status is the conjunction of the steps.
    let all_ok = steps.iter().all(|x| x["ok"] == true);
    assert_eq!(d["ok"], all_ok);
    assert_eq!(status(&o), if all_ok { 0 } else { 1 }, "{d}");
    // What holds whatever the gates decide.
    for name in [
        "keygen",
        "policies",
        "review card",
        "verify",
        "verify again",
    ] {
        assert_eq!(step(name)["ok"], true, "{}", step(name));
    }
    let card = d["review_card"].as_str().unwrap();
    assert!(
        std::fs::read_to_string(card)
            .unwrap()
            .contains("Review card: tabletop-planner@1.1.0")
    );
    let flawed: Vec<&serde_json::Value> = steps
        .iter()
        .filter(|x| x["step"].as_str().unwrap().starts_with("submit flawed_"))
        .collect();
    // Every bundled flawed guest is submitted (and refused: the demo checks that).
    let bundled = std::fs::read_dir(root().join("guests/wasm"))
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            let name = name.to_string_lossy();
            name.starts_with("flawed_") && name.ends_with(".wasm")
        })
        .count();
    assert!(bundled >= 6, "{bundled}");
    assert_eq!(flawed.len(), bundled, "{d}");
    // The kept store verifies from the command line too, and its registry agrees with the steps.
    // (The demo's reviewer is in the policies it wrote, not the built-in ones.)
    let store = keep.join("store");
    let policies = keep.join("policies");
    let o = airlock(&[
        "verify",
        "--store",
        s(&store),
        "--policies",
        s(&policies),
        "--json",
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
    let o = airlock(&["registry", "--store", s(&store), "--json"]);
    let reg = json(&o);
    if step("rollback tabletop-planner")["ok"] == true {
        assert_eq!(reg["skills"][0]["current"], "1.0.0", "{reg}");
    }

    // The acceptance itself.
    for x in &flawed {
        assert_eq!(x["result"], "rejected", "{x}");
        assert_eq!(x["ok"], true, "{x}");
    }
    assert_eq!(
        step("approve a flawed guest")["result"],
        "refused gate-not-passed"
    );
    for name in [
        "submit baseline_fsm",
        "approve baseline",
        "promote baseline",
        "submit candidate_planner",
        "approve candidate",
        "promote candidate",
        "rollback tabletop-planner",
        "registry",
    ] {
        assert_eq!(step(name)["ok"], true, "{}", step(name));
    }
    assert_eq!(d["ok"], true);

    // --keep refuses a non-empty directory; missing guests say how to build them.
    let o = airlock(&["demo", "--keep", s(&keep)]);
    assert_eq!(status(&o), 2);
    let o = airlock(&["demo", "--guests", s(&dir.path().join("no-guests"))]);
    assert_eq!(status(&o), 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("cargo xtask build-guests"));
}
