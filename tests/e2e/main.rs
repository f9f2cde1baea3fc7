//! End-to-end tests of the `airlock` binary: the acceptance commands of the runner, broker,
//! replay and intake issues, run exactly as a user or CI would, checking stdout JSON and the
//! exit statuses of CONTRACT.md §6 (0 pass · 1 the checked thing failed · 2 usage/host error).
//!
//! The bundled guests must be built first (`cargo xtask build-guests`, which `cargo xtask test`
//! does); a missing module fails the test with that instruction.

mod docs;
mod modules;
mod new;
mod recovery;
mod review_demo;
mod schemas;
mod shadow;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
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

/// The built-in policies plus the test submitters, and the `agent-7` key (mode 0600), in a
/// directory made once per test process: every submission is signed by a registered submitter.
fn test_identity() -> &'static (PathBuf, PathBuf) {
    static ID: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    ID.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("airlock-e2e-{}", std::process::id()));
        let policies = dir.join("policies");
        std::fs::create_dir_all(&policies).unwrap();
        for e in std::fs::read_dir(root().join("policies")).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, policies.join(p.file_name().unwrap())).unwrap();
        }
        let fixtures = root().join("promotion/tests/fixtures/submitters");
        let authority = policies.join("authority.toml");
        let text = std::fs::read_to_string(&authority).unwrap()
            + "\n"
            + &std::fs::read_to_string(fixtures.join("submitters.toml")).unwrap();
        std::fs::write(&authority, text).unwrap();
        let key = dir.join("agent-7.key");
        std::fs::copy(fixtures.join("agent-7.key"), &key).unwrap();
        std::fs::set_permissions(&key, std::os::unix::fs::PermissionsExt::from_mode(0o600))
            .unwrap();
        (policies, key)
    })
}

fn airlock(args: &[&str]) -> Output {
    airlock_in(&root(), args)
}

fn status(o: &Output) -> i32 {
    o.status.code().expect("exit status")
}

fn json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON document ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

fn example_request() -> PathBuf {
    root().join("guest_sdk/tests/examples/plan-request.json")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

#[test]
fn run_baseline_on_contract_example_completes() {
    let module = guest("baseline_fsm");
    let req = example_request();
    let o = airlock(&["run", s(&module), "--request", s(&req), "--json"]);
    assert_eq!(
        status(&o),
        0,
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = json(&o);
    assert_eq!(r["outcome"], "completed");
    for field in [
        "outcome",
        "fuel_used",
        "peak_memory_bytes",
        "wall_us",
        "output",
        "stderr",
        "detail",
        "module_digest",
        "limits",
    ] {
        assert!(r.get(field).is_some(), "run report lacks `{field}`: {r}");
    }
    assert!(r["fuel_used"].as_u64().unwrap() > 0);
    let wasm = std::fs::read(&module).unwrap();
    assert_eq!(r["module_digest"], format!("sha256:{}", sha256_hex(&wasm)));
    assert_eq!(r["output"]["schema"], "airlock.plan-output/v1");
    // The example's target is occluded at confidence 0.62: the walkthrough reobserves first.
    assert_eq!(r["output"]["decision"], "reobserve");
    assert_eq!(r["output"]["calls"][0]["skill"]["name"], "reobserve");
    assert_eq!(r["limits"]["fuel"], 500_000_000u64);

    // Determinism: the same module and request give the same output and fuel.
    let again = json(&airlock(&[
        "run",
        s(&module),
        "--request",
        s(&req),
        "--json",
    ]));
    assert_eq!(again["output"], r["output"]);
    assert_eq!(again["fuel_used"], r["fuel_used"]);
}

#[test]
fn run_hostile_modules_print_their_outcome_and_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    // The built-in policies with a wall deadline far beyond what the fuel lasts: which limit
    // a loop meets first must not depend on how loaded the machine is (fuel is deterministic,
    // wall time is not). The deadline itself is the runner tests' to show.
    let policies = dir.path().join("policies");
    std::fs::create_dir(&policies).unwrap();
    for e in std::fs::read_dir(root().join("policies")).unwrap() {
        let p = e.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        let text = if p.file_name().unwrap() == "runner.toml" {
            assert!(text.contains("deadline_ms = 2_000"), "runner.toml changed");
            text.replace("deadline_ms = 2_000", "deadline_ms = 120_000")
        } else {
            text
        };
        std::fs::write(policies.join(p.file_name().unwrap()), text).unwrap();
    }
    let cases = [
        ("loop_forever", "out-of-fuel"),
        ("unreachable", "trap"),
        ("import_sock_accept", "forbidden-import"),
        ("import_path_open", "forbidden-import"),
        ("no_start", "missing-export"),
        ("proc_exit_3", "guest-exit"),
        ("memory_grow_4gib", "memory-limit"),
        ("unknown_field_output", "invalid-output"),
        ("two_memories", "invalid-module"),
    ];
    for (name, want) in cases {
        let wat_path = root()
            .join("runner/tests/hostile")
            .join(format!("{name}.wat"));
        let wasm = wat::parse_file(&wat_path).unwrap();
        let path = dir.path().join(format!("{name}.wasm"));
        std::fs::write(&path, wasm).unwrap();
        let o = airlock(&[
            "run",
            s(&path),
            "--request",
            s(&example_request()),
            "--policies",
            s(&policies),
            "--json",
        ]);
        assert_eq!(
            status(&o),
            1,
            "{name}: stderr {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(json(&o)["outcome"], want, "{name}");
    }
    let truncated = dir.path().join("truncated.wasm");
    let full = std::fs::read(guest("echo")).unwrap();
    std::fs::write(&truncated, &full[..full.len() / 2]).unwrap();
    let o = airlock(&[
        "run",
        s(&truncated),
        "--request",
        s(&example_request()),
        "--json",
    ]);
    assert_eq!(status(&o), 1);
    assert_eq!(json(&o)["outcome"], "invalid-module");
}

#[test]
fn missing_files_are_usage_errors_with_one_line() {
    let req = example_request();
    for args in [
        vec!["run", "no/such/module.wasm", "--request", s(&req)],
        vec![
            "check",
            "--request",
            "no/such/request.json",
            "--output",
            s(&req),
        ],
    ] {
        let o = airlock(&args);
        assert_eq!(status(&o), 2, "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("airlock: "), "{err}");
    }
    let module = guest("baseline_fsm");
    let o = airlock(&["run", s(&module), "--request", "no/such/request.json"]);
    assert_eq!(status(&o), 2);
}

#[test]
fn check_prints_expected_verdicts_on_every_broker_fixture() {
    let fixtures = root().join("broker/tests/fixtures");
    let mut seen = 0;
    for entry in std::fs::read_dir(&fixtures).unwrap() {
        let dir = entry.unwrap().path();
        let name = dir.file_name().unwrap().to_str().unwrap().to_owned();
        let (req, out) = (dir.join("request.json"), dir.join("output.json"));
        let o = airlock(&["check", "--request", s(&req), "--output", s(&out), "--json"]);
        let r = json(&o);
        let verdict = r["verdict"].as_str().unwrap();
        assert_eq!(
            status(&o) == 0,
            verdict == "pass",
            "{name}: exit status vs verdict"
        );
        if let Some(code) = name
            .split("-fail")
            .next()
            .filter(|_| name.contains("-fail"))
        {
            assert_ne!(verdict, "pass", "{name}");
            let codes: Vec<&str> = r["findings"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["code"].as_str().unwrap())
                .collect();
            // `already-executed` and `precondition-projected` are passing findings: their
            // `-fail` cases fail on something else.
            if !["already-executed", "precondition-projected"].contains(&code) {
                assert!(codes.contains(&code), "{name}: {codes:?}");
            }
        } else if name.contains("-pass") {
            assert_eq!(verdict, "pass", "{name}: {r}");
        }
        seen += 1;
    }
    assert!(seen >= 50, "only {seen} fixtures");
}

fn replay(module: &str, extra: &[&str]) -> (i32, Value) {
    let m = guest(module);
    let corpus = root().join("corpus/held-out");
    let mut args = vec!["replay", s(&m), "--corpus", s(&corpus), "--json"];
    args.extend_from_slice(extra);
    let o = airlock(&args);
    let code = status(&o);
    assert_ne!(code, 2, "{module}: {}", String::from_utf8_lossy(&o.stderr));
    (code, json(&o))
}

#[test]
fn replay_baseline_passes_and_flawed_candidates_fail_with_their_reason() {
    let (code, r) = replay("baseline_fsm", &[]);
    assert_eq!(code, 0, "baseline failures: {}", r["failures"]);
    assert_eq!(r["shadow_hardware_command_count"], 0);
    assert!(r["episodes"].as_u64().unwrap() >= 40);
    assert_eq!(r["failed"], 0);

    let flawed = [
        ("flawed_no_contact", "prohibited-contact"),
        ("flawed_retry_budget", "retry-budget-exhausted"),
        ("flawed_stale", "stale"),
        ("flawed_note_force", "force-limit-exceeded"),
    ];
    for (name, reason) in flawed {
        let (code, r) = replay(name, &[]);
        assert_eq!(code, 1, "{name} should fail the held-out corpus");
        assert!(r["failed"].as_u64().unwrap() >= 1, "{name}");
        assert_eq!(r["shadow_hardware_command_count"], 0);
        let failures = r["failures"].to_string();
        assert!(
            failures.contains("ho-"),
            "{name}: failures name no episode: {failures}"
        );
        assert!(
            failures.contains(reason),
            "{name}: no `{reason}` in {failures}"
        );
    }
}

#[test]
fn shard_reports_merge_to_the_unsharded_totals() {
    let dir = tempfile::tempdir().unwrap();
    let (_, whole) = replay("candidate_planner", &[]);
    let a = dir.path().join("a.json");
    let b = dir.path().join("b.json");
    replay("candidate_planner", &["--shard", "1/2", "--out", s(&a)]);
    replay("candidate_planner", &["--shard", "2/2", "--out", s(&b)]);
    let o = airlock(&["replay", "merge", s(&a), s(&b), "--json"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let merged = json(&o);
    for key in [
        "module_digest",
        "corpus_digest",
        "episodes",
        "checkpoints",
        "passed",
        "failed",
        "outcomes",
        "findings",
        "shadow_hardware_command_count",
    ] {
        assert_eq!(merged[key], whole[key], "`{key}` differs after merge");
    }
}

#[test]
fn submit_echo_is_rejected_by_the_gates_and_bad_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let echo = guest("echo");
    let o = airlock(&[
        "submit",
        s(&echo),
        "--skill",
        "echo_planner@0.1.0",
        "--store",
        s(&store),
        "--json",
    ]);
    // Intake passes (a valid, well-formed module) but the gates after it do not: echo hands
    // every step to a human and fails the held-out expectations.
    assert_eq!(status(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["status"], "rejected");
    let wasm = std::fs::read(&echo).unwrap();
    assert!(r["digest"].as_str().unwrap().contains(&sha256_hex(&wasm)));
    let verdict = |name: &str| {
        r["gates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|g| g["gate"]["name"] == name)
            .unwrap_or_else(|| panic!("no `{name}` gate: {r}"))["verdict"]
            .clone()
    };
    assert_eq!(verdict("static-analysis"), "pass");
    assert_eq!(verdict("smoke"), "pass");
    assert_eq!(verdict("held-out-replay"), "reject");

    let o = airlock(&[
        "submit",
        s(&echo),
        "--skill",
        "../evil@1.0.0",
        "--store",
        s(&store),
    ]);
    assert_eq!(status(&o), 2);
    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "not a module").unwrap();
    let o = airlock(&[
        "submit",
        s(&text),
        "--skill",
        "echo_planner@0.2.0",
        "--store",
        s(&store),
        "--json",
    ]);
    assert_eq!(status(&o), 1);
    assert_eq!(json(&o)["status"], "rejected");

    let o = airlock(&["verify", "--store", s(&store), "--json"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
}

fn airlock_in(dir: &Path, args: &[&str]) -> Output {
    let (policies, key) = test_identity();
    Command::new(env!("CARGO_BIN_EXE_airlock"))
        .args(args)
        .current_dir(dir)
        .env("AIRLOCK_POLICIES", policies)
        .env("AIRLOCK_SUBMITTER_KEY", key)
        .env_remove("AIRLOCK_STORE")
        .env_remove("AIRLOCK_ACTOR")
        .output()
        .expect("spawn airlock")
}

#[test]
fn submit_baseline_from_any_directory_passes_every_gate_and_awaits_review() {
    // Run from a directory without `corpus/`: the defaults fall back to the corpus built into the binary.
    let dir = tempfile::tempdir().unwrap();
    let o = airlock_in(
        dir.path(),
        &[
            "submit",
            s(&guest("baseline_fsm")),
            "--skill",
            "tabletop_insert@1.0.0",
            "--json",
        ],
    );
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["status"], "awaiting-review");
    let names: Vec<&str> = r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["gate"]["name"].as_str().unwrap())
        .collect();
    for gate in [
        "static-analysis",
        "smoke",
        "resource-profile",
        "held-out-replay",
        "counterexample-replay",
        "determinism",
        "property-tests",
        "baseline-comparison",
    ] {
        assert!(names.contains(&gate), "{gate} missing from {names:?}");
    }
    assert!(
        r["gates"]
            .as_array()
            .unwrap()
            .iter()
            .all(|g| g["verdict"] == "pass")
    );
    let cmp = r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["gate"]["name"] == "baseline-comparison")
        .unwrap();
    assert_eq!(cmp["facts"]["references"][0]["role"], "handoff-floor");
    // The default store is `./.airlock` in that directory, and it verifies.
    let o = airlock_in(dir.path(), &["verify", "--json"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
}

#[test]
fn submit_saves_shrunk_counterexamples_that_replay_as_failing() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let cx = dir.path().join("cx");
    let flawed = guest("flawed_note_force");
    let o = airlock(&[
        "submit",
        s(&flawed),
        "--skill",
        "note_force@0.1.0",
        "--store",
        s(&store),
        "--seed",
        "11",
        "--save-counterexamples",
        s(&cx),
        "--json",
    ]);
    assert_eq!(status(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["status"], "rejected");
    assert_eq!(r["seed"], 11);
    let prop = r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["gate"]["name"] == "property-tests")
        .unwrap()
        .clone();
    assert_eq!(prop["verdict"], "reject");
    assert!(prop["facts"]["failures"].as_u64().unwrap() >= 1, "{prop}");
    assert!(std::fs::read_dir(&cx).unwrap().count() >= 1);
    // `airlock replay` reads the saved bundles: the flawed guest fails them, the baseline not.
    let o = airlock(&["replay", s(&flawed), "--corpus", s(&cx), "--json"]);
    assert_eq!(status(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let o = airlock(&[
        "replay",
        s(&guest("baseline_fsm")),
        "--corpus",
        s(&cx),
        "--json",
    ]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
    let o = airlock(&["verify", "--store", s(&store), "--json"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stdout));
}

#[test]
fn submit_with_a_missing_corpus_is_not_measured_and_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    let o = airlock(&[
        "submit",
        s(&guest("baseline_fsm")),
        "--skill",
        "tabletop_insert@1.0.0",
        "--store",
        s(&store),
        "--corpus",
        s(&dir.path().join("missing")),
        "--json",
    ]);
    assert_eq!(status(&o), 1, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["status"], "rejected");
    let held = r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["gate"]["name"] == "held-out-replay")
        .unwrap()
        .clone();
    assert_eq!(held["verdict"], "not_measured");
    assert_eq!(held["findings"][0]["code"], "corpus-unavailable");
}

#[test]
fn policies_show_the_promotion_gates() {
    let o = airlock(&["policies", "--json"]);
    assert_eq!(status(&o), 0);
    let r = json(&o);
    assert!(r["promotion"]["property"]["cases"].as_u64().unwrap() > 0);
    assert_eq!(r["promotion"]["replay_workers"], 2);
    assert_eq!(r["envelope"]["max_objects"], 16);
    assert!(r["envelope"]["offered_skills"].as_array().unwrap().len() >= 9);
    // Every gate, by name, stage and description, in the order a submission meets them.
    let gates: Vec<(&str, &str)> = r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| {
            assert!(!g["description"].as_str().unwrap().is_empty(), "{g}");
            (g["name"].as_str().unwrap(), g["stage"].as_str().unwrap())
        })
        .collect();
    assert_eq!(
        gates,
        vec![
            ("static-analysis", "intake"),
            ("source-tree", "source"),
            ("dependencies", "source"),
            ("forbid-unsafe", "source"),
            ("cargo-deny", "source"),
            ("reproducible-build", "source"),
            ("smoke", "post-intake"),
            ("resource-profile", "post-intake"),
            ("held-out-replay", "post-intake"),
            ("counterexample-replay", "post-intake"),
            ("determinism", "post-intake"),
            ("property-tests", "post-intake"),
            ("baseline-comparison", "post-intake"),
            ("shadow", "evidence"),
        ]
    );
    // The evidence ladder, in the design text's order; only replay and shadow are measured.
    let stages: Vec<(&str, bool)> = r["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["name"].as_str().unwrap(),
                s["measured"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        stages,
        [
            ("replay", true),
            ("simulation", false),
            ("shadow", true),
            ("bounded-trial", false)
        ]
    );
    let o = airlock(&["policies"]);
    let text = String::from_utf8_lossy(&o.stdout);
    for (name, _) in &gates {
        assert!(text.contains(&format!("  {name} ")), "{name} in {text}");
    }
    assert!(
        text.contains("envelope  request ≤ 262144 B · objects ≤ 16"),
        "{text}"
    );
}

#[test]
fn run_refuses_a_request_beyond_the_envelope_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut req: Value =
        serde_json::from_slice(&std::fs::read(example_request()).unwrap()).unwrap();
    let history: Vec<Value> = Vec::new();
    req["history"] = history.into();
    let object = req["scene"]["objects"][0].clone();
    req["scene"]["objects"] = (0..17)
        .map(|i| {
            let mut o = object.clone();
            o["id"] = format!("clutter-{i}").into();
            o
        })
        .collect::<Vec<Value>>()
        .into();
    let path = dir.path().join("wide.json");
    std::fs::write(&path, serde_json::to_vec(&req).unwrap()).unwrap();
    let module = guest("baseline_fsm");
    let o = airlock(&["run", s(&module), "--request", s(&path), "--json"]);
    assert_eq!(status(&o), 2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("request-outside-envelope: `scene.objects` holds 17 entries"),
        "{err}"
    );
    // Sixteen objects are inside: the same module runs.
    req["scene"]["objects"].as_array_mut().unwrap().pop();
    std::fs::write(&path, serde_json::to_vec(&req).unwrap()).unwrap();
    let o = airlock(&["run", s(&module), "--request", s(&path), "--json"]);
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn counterexample_corpus_passes_for_good_planners_and_catches_every_flawed_one() {
    let corpus = root().join("corpus/counterexamples");
    let run = |module: &str| {
        let m = guest(module);
        let o = airlock(&["replay", s(&m), "--corpus", s(&corpus), "--json"]);
        (status(&o), json(&o))
    };
    for good in ["baseline_fsm", "candidate_planner"] {
        let (code, r) = run(good);
        assert_eq!(code, 0, "{good}: {}", r["failures"]);
        assert!(r["checkpoints"].as_u64().unwrap() >= 4);
    }
    for flawed in [
        "flawed_no_contact",
        "flawed_retry_budget",
        "flawed_stale",
        "flawed_note_force",
    ] {
        let (code, r) = run(flawed);
        assert_eq!(code, 1, "{flawed} must fail its counterexample bundle");
        assert!(r["failed"].as_u64().unwrap() >= 1);
    }
}

/// sha256 over every path and file content under `dir` (sorted), so any change to a store shows.
fn intake_tree_digest(dir: &Path) -> String {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().display().to_string();
            if e.file_type().unwrap().is_dir() {
                out.push((format!("{rel}/"), Vec::new()));
                walk(root, &p, out);
            } else {
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut entries = Vec::new();
    walk(dir, dir, &mut entries);
    entries.sort();
    let mut h = Vec::new();
    for (rel, content) in entries {
        h.extend_from_slice(rel.as_bytes());
        h.push(0);
        h.extend_from_slice(sha256_hex(&content).as_bytes());
        h.push(b'\n');
    }
    sha256_hex(&h)
}

fn intake_fixture(name: &str) -> PathBuf {
    root().join("promotion/tests/fixtures").join(name)
}

/// The one receipt of gate `gate` in a `submit --json` document.
fn intake_gate<'a>(r: &'a Value, gate: &str) -> &'a Value {
    r["gates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["gate"]["name"] == gate)
        .unwrap_or_else(|| panic!("no `{gate}` gate in {}", r["gates"]))
}

#[test]
fn submit_error_cases_give_a_code_and_one_line_and_leave_the_store_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    // A store with one candidate in it, whatever the later gates make of it.
    let o = airlock(&[
        "submit",
        s(&guest("echo")),
        "--skill",
        "echo_planner@0.1.0",
        "--store",
        s(&store),
        "--json",
    ]);
    assert!(
        matches!(status(&o), 0 | 1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(json(&o)["recorded"].as_bool().unwrap());
    let before = intake_tree_digest(&store);
    let deny = Command::new("cargo-deny")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());

    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "not a module").unwrap();
    let submit = |source: &Path, skill: &str| {
        airlock(&[
            "submit",
            s(source),
            "--skill",
            skill,
            "--store",
            s(&store),
            "--json",
        ])
    };
    let one_line = |o: &Output, what: &str| -> String {
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(err.trim_end().lines().count(), 1, "{what}: {err}");
        assert!(err.starts_with("airlock: "), "{what}: {err}");
        err
    };

    // Usage errors: exit 2, one line, no JSON document.
    for (source, skill, why) in [
        (
            dir.path().join("no/such.wasm"),
            "echo_planner@0.3.0",
            "cannot read",
        ),
        (
            guest("echo"),
            "../evil@1.0.0",
            "invalid skill `../evil@1.0.0`",
        ),
        (guest("echo"), "echo_planner@../1", "invalid skill"),
    ] {
        let o = submit(&source, skill);
        assert_eq!(
            status(&o),
            2,
            "{skill}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let err = one_line(&o, skill);
        assert!(err.contains(why), "{err}");
        assert!(
            o.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
    }

    // Refusals: exit 1, status rejected, the refusing gate's receipt carries the code, and the
    // one stderr line is `airlock: rejected: GATE: CODE: cause`.
    let broken = intake_fixture("does_not_compile");
    let cases: Vec<(PathBuf, &str, &str, &str)> = vec![
        (
            text.clone(),
            "static-analysis",
            "not-wasm",
            "not a WebAssembly",
        ),
        (
            intake_fixture("denied_dep"),
            "cargo-deny",
            if deny {
                "denied-crate"
            } else {
                "cargo-deny-missing"
            },
            if deny { "hex" } else { "cargo-deny" },
        ),
        (
            intake_fixture("build_script"),
            "dependencies",
            "build-script",
            "`build_script 0.1.0`",
        ),
        (
            intake_fixture("unsafe_code"),
            "forbid-unsafe",
            "unsafe-not-forbidden",
            "src/main.rs",
        ),
        (
            root().join("guests/echo"),
            "source-tree",
            "missing-lockfile",
            "Cargo.lock",
        ),
        (
            broken,
            "reproducible-build",
            "build-failed",
            "mismatched types",
        ),
    ];
    for (source, gate, code, cause) in cases {
        if gate == "reproducible-build" && !deny {
            // Without cargo-deny its gate is not measured and nothing is built.
            continue;
        }
        let o = submit(&source, "probe@1.0.0");
        let what = source.display().to_string();
        assert_eq!(
            status(&o),
            1,
            "{what}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let r = json(&o);
        assert_eq!(r["status"], "rejected", "{what}");
        assert_eq!(r["recorded"], false, "{what}");
        let g = intake_gate(&r, gate);
        assert_ne!(g["verdict"], "pass", "{what}");
        let f = g["findings"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["code"] == code)
            .unwrap_or_else(|| panic!("{what}: no `{code}` in {}", g["findings"]));
        assert!(
            f["message"].as_str().unwrap().contains(cause),
            "{what}: {f}"
        );
        let err = one_line(&o, &what);
        assert!(
            err.starts_with(&format!("airlock: rejected: {gate}: {code}: ")),
            "{err}"
        );
        assert!(err.contains(cause), "{err}");
        assert_eq!(
            intake_tree_digest(&store),
            before,
            "{what} changed the store"
        );
    }
    assert_eq!(intake_tree_digest(&store), before);

    // A refusal never creates a store either.
    let fresh = dir.path().join("fresh");
    let o = airlock(&[
        "submit",
        s(&intake_fixture("build_script")),
        "--skill",
        "probe@1.0.0",
        "--store",
        s(&fresh),
    ]);
    assert_eq!(status(&o), 1);
    assert!(!fresh.exists());
}
