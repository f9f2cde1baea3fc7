//! Facts are read with each gate's struct (`promotion::facts`): a receipt whose facts are
//! malformed is flagged `not_measured`, never rendered as passing; an older receipt that lacks
//! a fact still renders, the fact as not measured.

use super::*;

/// Every gate passing, then `edit` applied to the facts of gate `name`.
fn with_facts(
    f: &Fx,
    module: &[u8],
    id: &str,
    name: &str,
    edit: impl Fn(&mut serde_json::Map<String, serde_json::Value>),
) -> ReviewCard {
    let held_out = report(sha256(module), &[("continue", true, 10)]);
    let mut rs = full_receipts(module, id, &held_out, None);
    for r in rs.iter_mut().filter(|r| r.gate.name == name) {
        edit(r.facts.as_object_mut().unwrap());
    }
    record(f, module, id, &rs, &[&held_out, &cx_report(module)]);
    card(f, &sha256(module))
}

#[test]
fn the_fixture_passes_so_each_flag_below_is_the_malformed_fact() {
    let f = fx();
    let m = b"\0asm\x01\0\0\0 well formed".to_vec();
    let c = with_facts(&f, &m, "tabletop-planner@1.0.0", "smoke", |_| {});
    assert_eq!(c.verdict, Verdict::Pass, "{}", c.text());
    assert!(c.ready_for_approval);
}

#[test]
fn a_passing_receipt_with_a_malformed_fact_is_not_measured_and_blocks_approval() {
    let f = fx();
    let m = b"\0asm\x01\0\0\0 malformed".to_vec();
    let c = with_facts(&f, &m, "tabletop-planner@1.0.0", "held-out-replay", |o| {
        o.insert("passed".into(), json!("all of them"));
    });
    let g = gate_view(&c, "held-out-replay");
    assert_eq!(g.verdict, Verdict::NotMeasured, "{}", g.summary);
    assert!(g.summary.starts_with("not measured: "), "{}", g.summary);
    assert!(
        g.summary
            .contains("malformed facts, not measured: `passed`: invalid type: string"),
        "{}",
        g.summary
    );
    assert!(!g.summary.contains("passed all"), "{}", g.summary);
    assert_eq!(c.verdict, Verdict::NotMeasured);
    assert!(!c.ready_for_approval);
    assert!(
        c.html()
            .contains(r#"data-gate="held-out-replay" data-verdict="not_measured""#)
    );
    assert!(
        c.text().contains("not pass  held-out-replay"),
        "{}",
        c.text()
    );
}

#[test]
fn facts_that_are_not_an_object_are_not_measured() {
    let f = fx();
    let m = b"\0asm\x01\0\0\0 not an object".to_vec();
    let held_out = report(sha256(&m), &[("continue", true, 10)]);
    let mut rs = full_receipts(&m, "tabletop-planner@1.0.0", &held_out, None);
    for r in rs.iter_mut().filter(|r| r.gate.name == "determinism") {
        r.facts = json!(["identical"]);
    }
    record(&f, &m, "tabletop-planner@1.0.0", &rs, &[&held_out]);
    let c = card(&f, &sha256(&m));
    let g = gate_view(&c, "determinism");
    assert_eq!(g.verdict, Verdict::NotMeasured, "{}", g.summary);
    assert!(
        g.summary.contains("`facts`: not a JSON object"),
        "{}",
        g.summary
    );
}

#[test]
fn an_unreadable_stress_class_or_counterexample_list_is_not_measured_not_empty() {
    let f = fx();
    let m = b"\0asm\x01\0\0\0 partial stress".to_vec();
    let c = with_facts(&f, &m, "tabletop-planner@1.0.0", "resource-profile", |o| {
        // A class without its incomplete count: not zero incomplete runs.
        o.insert("stress".into(), json!({"most-objects": {"runs": 8}}));
    });
    assert!(c.worst_case.is_empty());
    assert!(c.text().contains("worst case not measured"), "{}", c.text());
    assert_eq!(
        gate_view(&c, "resource-profile").verdict,
        Verdict::NotMeasured
    );

    let m = b"\0asm\x01\0\0\0 unreadable counterexamples".to_vec();
    let c = with_facts(&f, &m, "tabletop-planner@1.1.0", "property-tests", |o| {
        o.insert("counterexamples".into(), json!({"cx-1": "force"}));
    });
    assert_eq!(
        gate_view(&c, "property-tests").verdict,
        Verdict::NotMeasured
    );
    assert_eq!(c.counterexamples.found.len(), 1, "{:?}", c.counterexamples);
    assert!(
        c.counterexamples.found[0].starts_with("not measured: `counterexamples`: "),
        "{:?}",
        c.counterexamples.found
    );
    assert!(!c.html().contains("No counterexample found."));
}

#[test]
fn an_older_receipt_without_a_fact_renders_it_not_measured() {
    let f = fx();
    let m = b"\0asm\x01\0\0\0 older".to_vec();
    // Property tests from before `failures` was recorded, a comparison without `beaten`.
    let c = with_facts(&f, &m, "tabletop-planner@1.0.0", "property-tests", |o| {
        o.remove("failures");
    });
    let g = gate_view(&c, "property-tests");
    assert_eq!(g.verdict, Verdict::Pass, "{}", g.summary);
    assert_eq!(g.summary, "seed 20260716, 64 cases, ? failures");
    assert_eq!(c.counterexamples.failures, None);
    assert!(c.text().contains("64 cases, - failures"), "{}", c.text());
}

/// The intake gates' facts are typed too: the build's toolchain (`rustc -vV` as a map, which
/// the card used to look for as a string and so never showed) and the analysis' producers and
/// size reach the identity section; a malformed analysis fact is said, not shown as empty.
#[test]
fn the_build_toolchain_and_the_analysis_facts_reach_the_identity() {
    let f = fx();
    let module = b"\0asm\x01\0\0\0 built from source".to_vec();
    let id = "tabletop-planner@1.0.0";
    let analysis = json!({"analysis": {
        "module_digest": sha256(&module), "module_bytes": 4242, "imports": ["wasi::fd_read"],
        "exports": ["_start"], "imported_functions": 1, "defined_functions": 7,
        "largest_function_body_bytes": 100, "memories": [], "tables": [], "data_segments": 0,
        "data_bytes": 0, "start_function": null, "custom_sections": ["producers"],
        "producers": {"language": ["Rust"], "processed-by": ["rustc 1.95.0"]},
        "refused_features_used": []
    }});
    let build = json!({"toolchain": {
        "release": "1.95.0", "commit-hash": "59807616e1fa2540724bfbac14d7976d7e4a3860",
        "host": "x86_64-unknown-linux-gnu", "binary": "rustc"
    }});
    record(
        &f,
        &module,
        id,
        &[
            gate(&module, id, "static-analysis", analysis, None),
            gate(&module, id, "reproducible-build", build, None),
        ],
        &[],
    );
    let c = card(&f, &sha256(&module));
    assert_eq!(
        c.identity.toolchain.as_deref(),
        Some("rustc 1.95.0 (59807616e, x86_64-unknown-linux-gnu)")
    );
    assert_eq!(c.identity.module_bytes, Some(4242));
    assert_eq!(
        c.identity.producers,
        ["language: Rust", "processed-by: rustc 1.95.0"]
    );
    assert!(
        gate_view(&c, "static-analysis")
            .summary
            .contains("4242 bytes, 1 imports, 7 defined functions"),
        "{}",
        gate_view(&c, "static-analysis").summary
    );

    let module = b"\0asm\x01\0\0\0 malformed analysis".to_vec();
    record(
        &f,
        &module,
        id,
        &[gate(
            &module,
            id,
            "static-analysis",
            json!({"analysis": "big"}),
            None,
        )],
        &[],
    );
    let c = card(&f, &sha256(&module));
    assert_eq!(
        c.identity.producers,
        ["not measured: the `analysis` fact is malformed"]
    );
    assert_eq!(c.identity.module_bytes, None);
    assert_eq!(
        gate_view(&c, "static-analysis").verdict,
        Verdict::NotMeasured
    );
}
