//! The hostile-guest suite: every module ends with its exact outcome, and the next run on the
//! same runner is healthy.

use runner::{Outcome, Runner};

use crate::support::{self, assert_healthy, hostile, request};

/// `(module, expected outcome, text the detail must contain)` under the built-in policy.
const CASES: &[(&str, Outcome, &str)] = &[
    ("loop_forever", Outcome::OutOfFuel, "fuel"),
    ("start_section_loop", Outcome::OutOfFuel, "fuel"),
    ("start_section_trap", Outcome::Trap, "unreachable"),
    ("memory_grow_4gib", Outcome::MemoryLimit, "memory growth"),
    ("memory_grow_loop", Outcome::MemoryLimit, "memory growth"),
    ("giant_data_segment", Outcome::MemoryLimit, "memory growth"),
    ("data_segment_out_of_bounds", Outcome::Trap, "out of bounds"),
    ("unbounded_recursion", Outcome::StackOverflow, "stack"),
    ("table_grow_bomb", Outcome::MemoryLimit, "table growth"),
    ("unreachable", Outcome::Trap, "unreachable"),
    ("divide_by_zero", Outcome::Trap, "divide by zero"),
    ("out_of_bounds_load", Outcome::Trap, "out of bounds"),
    ("load_second_page", Outcome::Trap, "out of bounds"),
    ("grow_and_write", Outcome::InvalidOutput, "not-json"),
    (
        "stdout_flood",
        Outcome::OutputTooLarge,
        "stdout exceeded 1048576 bytes",
    ),
    ("stderr_flood", Outcome::Completed, ""),
    ("invalid_utf8_output", Outcome::InvalidOutput, "not-json"),
    ("not_json_output", Outcome::InvalidOutput, "not-json"),
    ("empty_output", Outcome::InvalidOutput, "not-json"),
    (
        "unknown_field_output",
        Outcome::InvalidOutput,
        "unknown-field at `authority`",
    ),
    (
        "wrong_schema_output",
        Outcome::InvalidOutput,
        "wrong-schema-version at `schema`",
    ),
    (
        "nan_output",
        Outcome::InvalidOutput,
        "non-finite-number at `plan_id`",
    ),
    ("two_documents_output", Outcome::InvalidOutput, "not-json"),
    ("proc_exit_3", Outcome::GuestExit, "status 3"),
    ("proc_exit_0", Outcome::Completed, ""),
    (
        "import_sock_accept",
        Outcome::ForbiddenImport,
        "`wasi_snapshot_preview1::sock_accept`",
    ),
    (
        "import_path_open",
        Outcome::ForbiddenImport,
        "`wasi_snapshot_preview1::path_open`",
    ),
    ("import_env", Outcome::ForbiddenImport, "`env::anything`"),
    ("import_memory", Outcome::ForbiddenImport, "`env::memory`"),
    ("wrong_wasi_signature", Outcome::InvalidModule, "fd_write"),
    ("shared_memory", Outcome::InvalidModule, "shared memory"),
    ("two_memories", Outcome::InvalidModule, "2 memories"),
    ("memory64", Outcome::InvalidModule, "64-bit memory"),
    ("relaxed_simd", Outcome::InvalidModule, "relaxed"),
    ("no_start", Outcome::MissingExport, "`_start`"),
    ("no_memory", Outcome::MissingExport, "`memory`"),
    ("start_wrong_type", Outcome::MissingExport, "`_start`"),
    ("huge_random", Outcome::Trap, ""),
    ("read_request", Outcome::Completed, ""),
];

#[test]
fn every_hostile_module_ends_with_its_exact_outcome_and_the_host_stays_healthy() {
    let r = support::runner();
    let mut failures = Vec::new();
    for (name, expected, detail) in CASES {
        let report = r
            .run_wasm(&hostile(name), &request())
            .unwrap_or_else(|e| panic!("{name}: host error {e}"));
        if report.outcome != *expected || !report.detail.contains(detail) {
            failures.push(format!(
                "{name}: expected {expected} with detail containing {detail:?}, got {} ({})",
                report.outcome, report.detail
            ));
        }
        if *expected == Outcome::Completed {
            assert!(report.output.is_some(), "{name}: completed without output");
        } else {
            assert!(
                report.output.is_none(),
                "{name}: output on {}",
                report.outcome
            );
        }
        assert_healthy(r);
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn the_suite_covers_every_outcome_code() {
    let mut seen: Vec<Outcome> = CASES.iter().map(|c| c.1).collect();
    seen.push(Outcome::DeadlineExceeded); // `deadline_exceeded_with_a_huge_fuel_budget`
    for o in Outcome::ALL {
        assert!(seen.contains(&o), "no hostile case for `{o}`");
    }
    let files = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/hostile"))
        .expect("hostile dir")
        .count();
    assert!(files >= 25, "only {files} hostile modules");
}

#[test]
fn deadline_exceeded_with_a_huge_fuel_budget() {
    let r = support::runner_with(|l| {
        l.fuel = 1 << 50;
        l.deadline_ms = 60;
    });
    for name in ["loop_forever_huge_fuel", "loop_forever"] {
        let report = r
            .run_wasm(&hostile(name), &request())
            .expect("not a host error");
        assert_eq!(
            report.outcome,
            Outcome::DeadlineExceeded,
            "{name}: {}",
            report.detail
        );
        assert_eq!(report.limits.deadline_ms, 60);
        assert_healthy(&r);
    }
}

#[test]
fn the_start_section_is_bounded_by_the_deadline_too() {
    let r = support::runner_with(|l| {
        l.fuel = 1 << 50;
        l.deadline_ms = 40;
    });
    let report = r
        .run_wasm(&hostile("start_section_loop"), &request())
        .expect("not a host error");
    assert_eq!(
        report.outcome,
        Outcome::DeadlineExceeded,
        "{}",
        report.detail
    );
    assert_healthy(&r);
}

#[test]
fn random_bytes_and_truncated_wasm_are_invalid_modules() {
    let r = support::runner();
    let mut noise = vec![0u8; 4096];
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for b in noise.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *b = x as u8;
    }
    let healthy = hostile("healthy");
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("random bytes", noise.clone()),
        (
            "random bytes after a wasm header",
            [&healthy[..8], &noise[..]].concat(),
        ),
        ("truncated wasm", healthy[..healthy.len() / 2].to_vec()),
        ("empty", Vec::new()),
    ];
    for (what, bytes) in cases {
        let report = r.run_wasm(&bytes, &request()).expect("not a host error");
        assert_eq!(
            report.outcome,
            Outcome::InvalidModule,
            "{what}: {}",
            report.detail
        );
        assert!(
            report.detail.contains("not a valid wasm module"),
            "{what}: {}",
            report.detail
        );
        assert_healthy(r);
    }
    // A bare header is a valid empty module: it exports nothing.
    let report = r
        .run_wasm(&healthy[..8], &request())
        .expect("not a host error");
    assert_eq!(report.outcome, Outcome::MissingExport, "{}", report.detail);
}

#[test]
fn a_module_over_the_size_limit_is_an_invalid_module() {
    let r = support::runner_with(|l| l.module_bytes = 64);
    let report = r
        .run_wasm(&hostile("healthy"), &request())
        .expect("not a host error");
    assert_eq!(report.outcome, Outcome::InvalidModule);
    assert!(report.detail.contains("limit 64"), "{}", report.detail);
}

#[test]
fn a_component_is_an_invalid_module() {
    let component = wat::parse_str("(component)").expect("component");
    let report = support::runner()
        .run_wasm(&component, &request())
        .expect("not a host error");
    assert_eq!(report.outcome, Outcome::InvalidModule);
    assert!(report.detail.contains("component"), "{}", report.detail);
}

#[test]
fn stderr_is_kept_but_capped() {
    let r = support::runner();
    let report = r
        .run_wasm(&hostile("stderr_flood"), &request())
        .expect("run");
    assert_eq!(report.outcome, Outcome::Completed, "{}", report.detail);
    assert_eq!(report.stderr.len() as u64, report.limits.stderr_bytes);
}

#[test]
fn memory_growth_is_reported_not_silently_refused() {
    // A smaller limit: growth to 3 pages is fine, 4 is refused.
    let r = support::runner_with(|l| l.memory_bytes = 3 * 65_536);
    let grow = |pages: u32| {
        wat::parse_str(format!(
            r#"(module (memory (export "memory") 1)
                 (func (export "_start") (drop (memory.grow (i32.const {pages})))))"#
        ))
        .expect("wat")
    };
    let ok = r.run_wasm(&grow(2), &request()).expect("run");
    assert_eq!(ok.outcome, Outcome::InvalidOutput, "{}", ok.detail); // it writes no plan
    assert_eq!(ok.peak_memory_bytes, 3 * 65_536);
    let refused = r.run_wasm(&grow(3), &request()).expect("run");
    assert_eq!(refused.outcome, Outcome::MemoryLimit, "{}", refused.detail);
    assert_eq!(refused.peak_memory_bytes, 65_536);
}

#[test]
fn the_clock_is_frozen_at_the_request_now() {
    let r = support::runner();
    let module = r.prepare(&hostile("read_clock")).expect("prepare");
    for now in [
        "2026-07-16T10:22:31.450+09:00",
        "1999-12-31T23:59:59.999999999Z",
    ] {
        let req = support::request_variant("clock", now);
        let bytes = support::plan_bytes(&r.run(&module, &req).expect("run"));
        let expected = guest_sdk::Timestamp::parse(now).expect("time").unix_nanos() as u64;
        let wall = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
        let mono = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
        assert_eq!(wall, expected, "realtime clock for {now}");
        assert_eq!(mono, expected, "monotonic clock for {now}");
    }
}

#[test]
fn random_bytes_are_identical_across_runs_and_differ_per_request() {
    let r = support::runner();
    let module = r.prepare(&hostile("read_random")).expect("prepare");
    let first = support::plan_id(&r.run(&module, &request()).expect("run"));
    let second = support::plan_id(&r.run(&module, &request()).expect("run"));
    assert_eq!(
        first, second,
        "same module + request must see the same random bytes"
    );
    // A fresh runner (another engine) sees the same bytes too.
    let other = Runner::new(&support::policy()).expect("runner");
    let third = support::plan_id(
        &other
            .run_wasm(&hostile("read_random"), &request())
            .expect("run"),
    );
    assert_eq!(first, third);
    let req = support::request_variant("another", "2026-07-16T10:22:31.450+09:00");
    let different = support::plan_id(&r.run(&module, &req).expect("run"));
    assert_ne!(
        first, different,
        "another request must see other random bytes"
    );
    assert_ne!(first, "0".repeat(32));
}

#[test]
fn writing_a_file_fails_and_the_snapshot_directory_is_unchanged() {
    let r = support::runner();
    let module = r.prepare(&hostile("write_file")).expect("prepare");

    // No snapshot: fd 3 does not exist; stdin is not writable.
    let report = r.run(&module, &request()).expect("run");
    let errnos = support::plan_bytes(&report);
    let fd3 = u16::from_le_bytes([errnos[0], errnos[1]]);
    let fd0 = u16::from_le_bytes([errnos[2], errnos[3]]);
    assert_ne!(fd3, 0, "fd_write to fd 3 must fail");
    assert_ne!(fd0, 0, "fd_write to stdin must fail");
    assert_eq!(report.snapshot_digest, None);

    // A read-only snapshot at fd 3: the write fails, the directory is unchanged.
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("scene.json"), b"{\"frames\":[]}").expect("write");
    std::fs::create_dir(dir.path().join("sub")).expect("mkdir");
    std::fs::write(dir.path().join("sub/a.txt"), b"a").expect("write");
    let snap = runner::Snapshot::open(dir.path()).expect("snapshot");
    let report = r
        .run_with(
            &module,
            &request(),
            runner::RunOptions {
                snapshot: Some(&snap),
            },
        )
        .expect("run");
    let errnos = support::plan_bytes(&report);
    assert_ne!(
        u16::from_le_bytes([errnos[0], errnos[1]]),
        0,
        "write to the snapshot dir fd must fail"
    );
    assert_eq!(report.snapshot_digest, Some(snap.digest()));
    let after = runner::Snapshot::open(dir.path()).expect("snapshot");
    assert_eq!(after.digest(), snap.digest(), "snapshot directory changed");
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    names.sort();
    assert_eq!(names, ["scene.json", "sub"]);
    assert_eq!(
        std::fs::read(dir.path().join("scene.json")).expect("read"),
        b"{\"frames\":[]}"
    );
    assert_healthy(r);
}

#[test]
fn the_snapshot_digest_covers_content() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("a"), b"1").expect("write");
    let one = runner::Snapshot::open(dir.path()).expect("snapshot");
    std::fs::write(dir.path().join("a"), b"2").expect("write");
    let two = runner::Snapshot::open(dir.path()).expect("snapshot");
    assert_ne!(one.digest(), two.digest());
    // The same content is the same digest (the walk is in name order, nothing else counts).
    std::fs::write(dir.path().join("a"), b"1").expect("write");
    let again = runner::Snapshot::open(dir.path()).expect("snapshot");
    assert_eq!(again.digest(), one.digest());
}
