//! Shared helpers: runners for the built-in policy (and tweaks of it), fixtures, WAT loading.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use runner::{Outcome, RunReport, Runner};

/// The workspace root (`runner/..`).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("runner has a parent directory")
        .to_owned()
}

/// The built-in runner policy.
pub fn policy() -> policy::RunnerPolicy {
    policy::Policies::builtin()
        .expect("built-in policies load")
        .runner
}

/// Fuel of the shared test runner: loops end in well under a second.
pub const TEST_FUEL: u64 = 50_000_000;

/// One runner shared by the tests: the built-in policy with less fuel and a long deadline, so
/// that fuel (deterministic), never wall time on a loaded machine, stops the looping guests.
pub fn runner() -> &'static Runner {
    static R: OnceLock<Runner> = OnceLock::new();
    R.get_or_init(|| {
        let mut p = policy();
        p.limits.fuel = TEST_FUEL;
        p.limits.deadline_ms = 120_000;
        Runner::new(&p).expect("runner for the test policy")
    })
}

/// A runner for the test policy (see [`runner`]) changed by `f`.
pub fn runner_with(f: impl FnOnce(&mut policy::RunLimits)) -> Runner {
    let mut p = policy();
    p.limits.fuel = TEST_FUEL;
    p.limits.deadline_ms = 120_000;
    f(&mut p.limits);
    Runner::new(&p).expect("runner for a tweaked policy")
}

/// The example plan-request from CONTRACT.md §4.
pub fn request() -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/request.json"))
        .expect("fixture request")
}

/// The fixture request with `request_id` and `now` replaced.
pub fn request_variant(id: &str, now: &str) -> Vec<u8> {
    let mut v: serde_json::Value = serde_json::from_slice(&request()).expect("fixture is JSON");
    v["request_id"] = serde_json::Value::String(id.to_owned());
    v["now"] = serde_json::Value::String(now.to_owned());
    serde_json::to_vec(&v).expect("encode request")
}

/// `runner/tests/hostile/<name>.wat`, compiled to wasm.
pub fn hostile(name: &str) -> Vec<u8> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/hostile")
        .join(format!("{name}.wat"));
    wat::parse_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Runs the well-behaved guest and asserts the host is still healthy.
pub fn assert_healthy(r: &Runner) {
    let report = r
        .run_wasm(&hostile("healthy"), &request())
        .expect("healthy run is not a host error");
    assert_eq!(report.outcome, Outcome::Completed, "{}", report.detail);
    assert_eq!(
        report.output.as_ref().map(|o| o.plan_id.as_str()),
        Some("ok")
    );
}

/// The plan_id of a completed report.
pub fn plan_id(report: &RunReport) -> String {
    assert_eq!(report.outcome, Outcome::Completed, "{}", report.detail);
    report.output.as_ref().expect("output").plan_id.clone()
}

/// Decodes the hex plan_id written by the `*_hex` guests into its 16 bytes.
pub fn plan_bytes(report: &RunReport) -> Vec<u8> {
    hex::decode(plan_id(report)).expect("hex plan_id")
}

/// A bundled guest module, built by `cargo xtask build-guests`.
pub fn bundled(name: &str) -> Vec<u8> {
    let path = workspace().join("guests/wasm").join(format!("{name}.wasm"));
    std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "bundled guest `{}` is missing ({e}): run `cargo xtask build-guests` first",
            path.display()
        )
    })
}
