//! End-to-end tests of the `airlock` binary: the acceptance commands of the runner, broker,
//! replay and intake issues, run exactly as a user or CI would, checking stdout JSON and the
//! exit statuses of CONTRACT.md §6 (0 pass · 1 the checked thing failed · 2 usage/host error).
//!
//! The bundled guests must be built first (`cargo xtask build-guests`, which `cargo xtask test`
//! does); a missing module fails the test with that instruction.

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

fn airlock(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_airlock"))
        .args(args)
        .current_dir(root())
        .env_remove("AIRLOCK_POLICIES")
        .env_remove("AIRLOCK_STORE")
        .output()
        .expect("spawn airlock")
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
            // `already-executed` is a passing finding: its `-fail` case fails on something else.
            if code != "already-executed" {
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
fn submit_bundled_module_awaits_review_and_bad_input_is_refused() {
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
    assert_eq!(status(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let r = json(&o);
    assert_eq!(r["status"], "awaiting-review");
    let wasm = std::fs::read(&echo).unwrap();
    assert!(r["digest"].as_str().unwrap().contains(&sha256_hex(&wasm)));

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
