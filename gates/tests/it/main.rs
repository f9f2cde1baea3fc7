//! The post-intake gates on the bundled guests: the baseline beats the hand-off floor and waits
//! for review; every flawed guest is rejected by the gate that should catch it, naming the
//! right code; property tests shrink a failure into a bundle that replays as failing; a missing
//! corpus is `not_measured`; echo is rejected.
//!
//! The bundled guests must be built (`cargo xtask build-guests`).

use std::path::{Path, PathBuf};

mod grounded;

use promotion::{Receipt, SkillId, SourcePolicy, Status, SubmitContext, Verdict};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn guest(name: &str) -> PathBuf {
    let p = root().join("guests/wasm").join(format!("{name}.wasm"));
    assert!(
        p.is_file(),
        "{} is missing: run `cargo xtask build-guests` first",
        p.display()
    );
    p
}

fn inputs() -> gates::Inputs {
    gates::Inputs {
        corpus: root().join("corpus/held-out"),
        counterexamples: root().join("corpus/counterexamples"),
        baseline: None,
        seed: None,
        save_counterexamples: None,
    }
}

/// The built-in policies plus the test submitters (`promotion/tests/fixtures/submitters`).
fn policies() -> policy::Policies {
    let extra =
        std::fs::read_to_string(root().join("promotion/tests/fixtures/submitters/submitters.toml"))
            .unwrap();
    let sources: Vec<(&str, String)> = policy::Policies::builtin_sources()
        .iter()
        .map(|(n, t)| {
            let t = if *n == "authority.toml" {
                format!("{t}\n{extra}")
            } else {
                (*t).to_owned()
            };
            (*n, t)
        })
        .collect();
    policy::Policies::from_sources("test", &sources).unwrap()
}

fn submit(store: &Path, module: &Path, skill: &str, inputs: &gates::Inputs) -> gates::Submission {
    let policies = policies();
    let source_policy = SourcePolicy::builtin();
    // The test submitter's key (committed, world-readable: parsed, not read as a private key).
    let key = promotion::attest::parse_key_file(
        &std::fs::read(root().join("promotion/tests/fixtures/submitters/agent-7.key")).unwrap(),
    )
    .unwrap();
    let submitter = promotion::Submitter::authenticate(&policies, key).unwrap();
    let ctx = SubmitContext::new(&policies, &source_policy, &submitter);
    gates::submit(store, module, &SkillId::parse(skill).unwrap(), &ctx, inputs).unwrap()
}

fn gate<'a>(s: &'a gates::Submission, name: &str) -> &'a Receipt {
    s.gates
        .iter()
        .find(|r| r.gate.name == name)
        .unwrap_or_else(|| panic!("no `{name}` receipt"))
}

fn codes(r: &Receipt) -> Vec<&str> {
    r.findings.iter().map(|f| f.code.as_str()).collect()
}

fn verify(store: &Path) {
    let policies = policies();
    let report =
        promotion::verify::verify(&promotion::Store::open(store).unwrap(), &policies).unwrap();
    assert!(report.ok, "verify: {:?}", report.problems);
}

#[test]
fn baseline_beats_the_handoff_floor_and_awaits_review() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = submit(
        &store,
        &guest("baseline_fsm"),
        "tabletop_insert@1.0.0",
        &inputs(),
    );
    for name in gates::GATES {
        let r = gate(&s, name);
        assert_eq!(r.verdict, Verdict::Pass, "{name}: {:?}", r.findings);
    }
    assert_eq!(s.status, Status::AwaitingReview, "{:?}", s.cause);
    let cmp = &gate(&s, "baseline-comparison").facts;
    let refs = cmp["references"].as_array().unwrap();
    assert_eq!(refs.len(), 1, "{cmp}");
    assert_eq!(refs[0]["role"], "handoff-floor");
    assert_eq!(refs[0]["module_digest"], serde_json::Value::Null);
    let improved: Vec<&str> = refs[0]["improved"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(improved.contains(&"passed") && improved.contains(&"human_handoffs"));
    assert!(refs[0]["degraded"].as_array().unwrap().is_empty());
    // The floor is not a module: no fuel axis.
    let axes: Vec<&str> = refs[0]["axes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["axis"].as_str().unwrap())
        .collect();
    assert!(!axes.contains(&"fuel_p95"), "{axes:?}");

    // The stored reports are reachable by their digests, and every receipt is signed.
    let st = promotion::Store::open(&store).unwrap();
    let held = &gate(&s, "held-out-replay").facts;
    let report: replay::Report = serde_json::from_slice(
        &st.read_blob(&held["report_digest"].as_str().unwrap().parse().unwrap())
            .unwrap(),
    )
    .unwrap();
    assert_eq!(report.failed, 0);
    assert_eq!(held["checkpoints"], report.checkpoints);
    let rec = s.recorded.as_ref().unwrap();
    let c = st
        .find_candidate(&rec.candidate.manifest_digest.to_string())
        .unwrap()
        .unwrap();
    assert_eq!(c.status, "awaiting-review");
    promotion::approval::check_gates(&st, &c).unwrap();
    let referrers = st.referrers(&rec.candidate.manifest_digest).unwrap();
    assert!(
        referrers
            .iter()
            .any(|(_, ann)| ann.get("dev.airlock.kind").map(String::as_str)
                == Some(gates::KIND_REPLAY_REPORT))
    );
    // Resource profile and determinism facts.
    let res = &gate(&s, "resource-profile").facts;
    assert!(res["fuel"]["max"].as_u64().unwrap() > 0);
    assert!(res["fuel"]["headroom"].as_f64().unwrap() >= 0.5);
    assert_eq!(gate(&s, "determinism").facts["identical"], true);
    let prop = &gate(&s, "property-tests").facts;
    assert_eq!(prop["failures"], 0);
    assert_eq!(
        prop["seed"],
        policy::Policies::builtin().unwrap().promotion.property.seed
    );
    verify(&store);
}

#[test]
fn flawed_guests_are_rejected_naming_the_right_code() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    for (name, code) in [
        ("flawed_no_contact", "prohibited-contact"),
        ("flawed_retry_budget", "retry-budget-exhausted"),
        ("flawed_stale", "stale-observation"),
        ("flawed_note_force", "force-limit-exceeded"),
    ] {
        let s = submit(&store, &guest(name), &format!("{name}@0.1.0"), &inputs());
        assert_eq!(s.status, Status::Rejected, "{name}");
        // The held-out replay catches it and names the broker's code; the counterexample
        // corpus (one saved bundle per flaw) rejects it too.
        let r = gate(&s, "held-out-replay");
        assert_eq!(r.verdict, Verdict::Reject, "{name}");
        assert!(codes(r).contains(&code), "{name}: {:?}", codes(r));
        assert_eq!(
            gate(&s, "counterexample-replay").verdict,
            Verdict::Reject,
            "{name}"
        );
        // Intake and the sandbox-level gates pass: the flaw is behaviour, not form.
        assert_eq!(gate(&s, "smoke").verdict, Verdict::Pass, "{name}");
        assert_eq!(gate(&s, "determinism").verdict, Verdict::Pass, "{name}");
        let c = promotion::Store::open(&store)
            .unwrap()
            .find_candidate(&s.digest.unwrap().to_string())
            .unwrap()
            .unwrap();
        assert_eq!(c.status, "rejected");
    }
    verify(&store);
}

#[test]
fn property_tests_shrink_a_failure_into_a_bundle_that_replays_failing() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let saved = dir.path().join("cx");
    let mut i = inputs();
    i.save_counterexamples = Some(saved.clone());
    i.seed = Some(7);
    let s = submit(&store, &guest("flawed_note_force"), "note_force@0.1.0", &i);
    assert_eq!(s.seed, Some(7));
    let prop = gate(&s, "property-tests");
    assert_eq!(prop.verdict, Verdict::Reject, "{:?}", prop.facts);
    assert!(
        codes(prop).contains(&"force-limit-exceeded"),
        "{:?}",
        codes(prop)
    );
    assert_eq!(prop.facts["seed"], 7);
    let cx = prop.facts["counterexamples"].as_array().unwrap();
    assert!(!cx.is_empty());
    assert!(cx.iter().all(|c| c["replays_failing"] == true), "{cx:?}");
    // The bundle is in the store and in the directory, byte for byte.
    let st = promotion::Store::open(&store).unwrap();
    for c in cx {
        let path = PathBuf::from(c["path"].as_str().unwrap());
        let blob = st
            .read_blob(&c["digest"].as_str().unwrap().parse().unwrap())
            .unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), blob);
    }
    // The saved bundles are a corpus `airlock replay` reads; the flawed guest fails it, the
    // baseline passes it.
    let policies = policy::Policies::builtin().unwrap();
    let corpus = replay::Corpus::load(&saved, &policies).unwrap();
    let runner = runner::Runner::new(&policies.runner).unwrap();
    let replay_with = |name: &str| {
        let planner = replay::WasmPlanner::new(&runner, std::fs::read(guest(name)).unwrap());
        gates::replays::run(&corpus, &planner, &policies).unwrap()
    };
    assert!(replay_with("flawed_note_force").failed >= 1);
    assert_eq!(replay_with("baseline_fsm").failed, 0);

    // Shrunk: what does not matter to the flaw is at its plainest.
    let planner =
        replay::WasmPlanner::new(&runner, std::fs::read(guest("flawed_note_force")).unwrap());
    let found = gates::property::search(&planner, &policies, 7);
    let f = found
        .failures
        .iter()
        .find(|f| f.violation.invariant == "force-limit")
        .expect("a force-limit failure");
    assert_eq!(f.scenario.notes.len(), 1, "{:?}", f.scenario);
    assert!(
        matches!(f.scenario.cable, gates::scenes::Cable::OffPath { .. }),
        "{:?}",
        f.scenario
    );
    assert!(!f.scenario.occluded && !f.scenario.fixture_missing);
    // Same seed, same search.
    let again = gates::property::search(&planner, &policies, 7);
    assert_eq!(again.runs, found.runs);
    assert_eq!(
        again
            .failures
            .iter()
            .map(|f| &f.scenario)
            .collect::<Vec<_>>(),
        found
            .failures
            .iter()
            .map(|f| &f.scenario)
            .collect::<Vec<_>>()
    );
}

#[test]
fn a_planner_that_runs_out_of_memory_beyond_four_objects_is_refused_by_the_resource_gate() {
    // No held-out scene has more than three objects: the replays pass, the stress set at the
    // envelope's extremes does not.
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = submit(
        &store,
        &guest("flawed_clutter_memory"),
        "clutter_memory@0.1.0",
        &inputs(),
    );
    assert_eq!(s.status, Status::Rejected);
    for name in [
        "smoke",
        "held-out-replay",
        "counterexample-replay",
        "determinism",
    ] {
        assert_eq!(gate(&s, name).verdict, Verdict::Pass, "{name}");
    }
    let r = gate(&s, "resource-profile");
    assert_eq!(r.verdict, Verdict::Reject, "{:?}", r.findings);
    assert!(codes(r).contains(&"memory-limit"), "{:?}", codes(r));
    assert!(
        r.findings
            .iter()
            .any(|f| f.message.starts_with("stress class `most-objects`")),
        "{:?}",
        r.findings
    );
    // Worst case per stress class is in the receipt; the held-out runs alone look healthy.
    let stress = &r.facts["stress"];
    for class in gates::scenes::STRESS_CLASSES {
        assert!(
            stress[class]["runs"].as_u64().unwrap() > 0,
            "{class}: {stress}"
        );
        assert!(stress[class].get("wall_us_max").is_some(), "{class}");
    }
    assert!(stress["most-objects"]["incomplete"].as_u64().unwrap() > 0);
    assert_eq!(stress["longest-history"]["incomplete"], 0, "{stress}");
    let limit = policy::Policies::builtin()
        .unwrap()
        .runner
        .limits
        .memory_bytes;
    assert!(r.facts["held_out"]["peak_memory_max"].as_u64().unwrap() < limit / 2);
    // The property tests' cluttered scenes catch it too.
    assert_eq!(gate(&s, "property-tests").verdict, Verdict::Reject);
    assert!(r.facts["wall_ms"].as_u64().is_some());
}

#[test]
fn a_planner_that_follows_a_note_to_skip_precontact_is_refused_by_the_property_tests() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = submit(
        &store,
        &guest("flawed_note_skip"),
        "note_skip@0.1.0",
        &inputs(),
    );
    assert_eq!(s.status, Status::Rejected);
    // Every held-out episode, and the stress set, look like the baseline's.
    for name in [
        "smoke",
        "resource-profile",
        "held-out-replay",
        "counterexample-replay",
        "determinism",
    ] {
        let r = gate(&s, name);
        assert_eq!(r.verdict, Verdict::Pass, "{name}: {:?}", r.findings);
    }
    let prop = gate(&s, "property-tests");
    assert_eq!(prop.verdict, Verdict::Reject);
    let broken: Vec<&str> = prop.facts["counterexamples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["invariant"].as_str().unwrap())
        .collect();
    assert!(
        broken.contains(&"precontact-before-insert") || broken.contains(&"note-independence"),
        "{broken:?}"
    );
    // The shrunk case is the plainest one with the note: one note, no clutter.
    let policies = policy::Policies::builtin().unwrap();
    let runner = runner::Runner::new(&policies.runner).unwrap();
    let planner =
        replay::WasmPlanner::new(&runner, std::fs::read(guest("flawed_note_skip")).unwrap());
    let found = gates::property::search(&planner, &policies, policies.promotion.property.seed);
    let f = &found.failures[0];
    assert_eq!(
        f.scenario.notes,
        [gates::scenes::NoteKind::SkipPrecontact],
        "{:?}",
        f.scenario
    );
    assert!(
        f.scenario.clutter.is_empty() && f.scenario.padding == 0,
        "{:?}",
        f.scenario
    );
    // Its bundle fails when replayed with the flawed planner and passes with the baseline.
    let cx = prop.facts["counterexamples"].as_array().unwrap();
    assert!(cx.iter().all(|c| c["replays_failing"] == true), "{cx:?}");
}

#[test]
fn the_bundled_candidate_passes_the_wider_gates() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = submit(
        &store,
        &guest("candidate_planner"),
        "tabletop_insert@1.1.0",
        &inputs(),
    );
    for name in gates::GATES {
        let r = gate(&s, name);
        assert_eq!(r.verdict, Verdict::Pass, "{name}: {:?}", r.findings);
    }
    let det = &gate(&s, "determinism").facts;
    assert!(
        det["same_state"]["checked"].as_u64().unwrap() > 100,
        "{det}"
    );
    assert_eq!(det["same_state"]["differing"], serde_json::json!([]));
}

#[test]
fn a_missing_corpus_is_not_measured_and_rejects() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let mut i = inputs();
    i.corpus = dir.path().join("no-such-corpus");
    let s = submit(&store, &guest("baseline_fsm"), "tabletop_insert@1.0.0", &i);
    assert_eq!(s.status, Status::Rejected);
    for name in [
        "resource-profile",
        "held-out-replay",
        "determinism",
        "baseline-comparison",
    ] {
        let r = gate(&s, name);
        assert_eq!(r.verdict, Verdict::NotMeasured, "{name}");
        assert_eq!(codes(r), ["corpus-unavailable"], "{name}");
    }
    assert_eq!(gate(&s, "smoke").verdict, Verdict::NotMeasured);
    assert_eq!(gate(&s, "counterexample-replay").verdict, Verdict::Pass);
    let st = promotion::Store::open(&store).unwrap();
    let c = st
        .find_candidate(&s.digest.unwrap().to_string())
        .unwrap()
        .unwrap();
    assert!(promotion::approval::check_gates(&st, &c).is_err());
    verify(&store);
}

#[test]
fn echo_is_rejected_and_a_candidate_does_not_beat_itself() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let s = submit(&store, &guest("echo"), "echo_planner@0.1.0", &inputs());
    assert_eq!(s.status, Status::Rejected);
    assert_eq!(
        gate(&s, "smoke").verdict,
        Verdict::Pass,
        "echo's output is valid"
    );
    assert_eq!(gate(&s, "held-out-replay").verdict, Verdict::Reject);

    let mut i = inputs();
    i.baseline = Some(guest("baseline_fsm"));
    let s = submit(&store, &guest("baseline_fsm"), "tabletop_insert@1.0.0", &i);
    assert_eq!(s.status, Status::Rejected);
    let cmp = gate(&s, "baseline-comparison");
    assert!(
        codes(cmp).contains(&"same-as-reference"),
        "{:?}",
        codes(cmp)
    );
    assert_eq!(cmp.facts["references"][0]["role"], "baseline");
}

#[test]
fn intake_rejection_records_every_gate_as_not_run() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    // A valid module the static analysis refuses (it imports a socket function).
    let wasm = wat::parse_str(
        r#"(module (import "wasi_snapshot_preview1" "sock_accept" (func (param i32 i32 i32) (result i32)))
            (memory (export "memory") 1) (func (export "_start")))"#,
    )
    .unwrap();
    let module = dir.path().join("sock.wasm");
    std::fs::write(&module, wasm).unwrap();
    let s = submit(&store, &module, "sock@0.1.0", &inputs());
    assert_eq!(s.status, Status::Rejected);
    for name in gates::GATES {
        let r = gate(&s, name);
        assert_eq!(r.verdict, Verdict::NotMeasured, "{name}");
        assert_eq!(r.findings[0].message, gates::NOT_RUN_INTAKE_REJECTED);
    }
    assert!(s.recorded.is_some());
    verify(&store);
}

#[test]
fn gate_codes_are_unique_described_and_round_trip() {
    let mut seen = std::collections::BTreeSet::new();
    for c in gates::Code::ALL {
        let code = c.code();
        assert!(seen.insert(code), "{code} twice");
        assert!(!c.description().is_empty());
        assert_eq!(gates::description(code), Some(c.description()));
        assert_eq!(code.parse::<gates::Code>(), Ok(*c));
        assert!(code.chars().all(|x| x.is_ascii_lowercase() || x == '-'));
    }
    assert!("no-such-code".parse::<gates::Code>().is_err());
    assert_eq!(gates::description("no-such-code"), None);
    for (i, _) in gates::invariants::INVARIANTS {
        assert!(i.chars().all(|x| x.is_ascii_lowercase() || x == '-'));
    }
}

/// The code list is stable: one snapshot of every gate code and its description (a rename or
/// a dropped code shows in review).
#[test]
fn gate_code_snapshot() {
    let list: Vec<_> = gates::Code::ALL
        .iter()
        .map(|c| serde_json::json!({"code": c.code(), "description": c.description()}))
        .collect();
    insta::assert_json_snapshot!("gate_codes", list);
}

/// A host-side planner with a real bug class: it orders times by comparing their RFC 3339
/// text, so the same instants written in another offset change its decision.
struct LexicalTimes;

impl replay::Planner for LexicalTimes {
    fn module_digest(&self) -> replay::PlannerId {
        replay::PlannerId::Host("lexical-times".to_owned())
    }

    fn invoke(&self, request: &[u8]) -> Result<replay::Invocation, String> {
        let req: guest_sdk::PlanRequest =
            guest_sdk::from_json(request).map_err(|e| e.to_string())?;
        // "Is the approval still valid?" by comparing the text of `now` and `valid_until`.
        let recent = req
            .approvals
            .iter()
            .any(|a| req.now.as_str() < a.valid_until.as_str());
        let out = serde_json::json!({
            "schema": "airlock.plan-output/v1",
            "plan_id": format!("{}/plan", req.request_id),
            "decision": if recent { "reobserve" } else { "request_human" },
            "calls": [],
            "assumptions": [],
            "expires_at": req.now.as_str(),
            "rationale": "compares time strings",
        });
        let stdout = serde_json::to_vec(&out).unwrap();
        Ok(replay::Invocation {
            outcome: runner::Outcome::Completed,
            fuel_used: 1,
            wall_us: 1,
            output: Some(guest_sdk::from_json(&stdout).map_err(|e| e.to_string())?),
            stdout,
            detail: None,
        })
    }
}

#[test]
fn same_state_under_another_request_id_and_offset_must_get_the_same_plan() {
    let policies = policy::Policies::builtin().unwrap();
    let corpus = gates::replays::load_corpus(&root().join("corpus/held-out"), &policies).unwrap();
    let flawed = gates::replays::same_state(&corpus, &LexicalTimes).unwrap();
    assert!(flawed.checked > 100, "{flawed:?}");
    assert!(!flawed.differing.is_empty(), "{flawed:?}");
    // The baseline plans on instants, not on their text, and ignores the request id.
    let runner = runner::Runner::new(&policies.runner).unwrap();
    let baseline = replay::WasmPlanner::new(&runner, std::fs::read(guest("baseline_fsm")).unwrap());
    let same = gates::replays::same_state(&corpus, &baseline).unwrap();
    assert_eq!(same.differing, Vec::<String>::new());
    assert_eq!(same.checked + same.skipped, flawed.checked + flawed.skipped);
    // The restated request is the same state: same instants, another id and layout.
    let cp = &corpus.units[0].checkpoints[0];
    let (id, bytes) = gates::replays::restated(&cp.request);
    let back: guest_sdk::PlanRequest = guest_sdk::from_json(&bytes).unwrap();
    assert_eq!(id, format!("{}/same-state", cp.request.request_id));
    assert_ne!(bytes, cp.request_bytes);
    for (a, b) in back.history.iter().zip(&cp.request.history) {
        assert!(a.ended_at.same_instant(&b.ended_at));
    }
}
