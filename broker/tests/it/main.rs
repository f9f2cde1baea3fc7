//! The broker's integration tests: fixture folder with snapshots, code list, properties.

mod codes;
mod fixtures;
mod flawed;
mod grounding;
mod props;
mod recovery;

use std::path::PathBuf;

/// `broker/tests/fixtures`.
pub fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// The built-in policies.
pub fn policies() -> policy::Policies {
    policy::Policies::builtin().expect("built-in policies validate")
}

/// Loads one fixture: the parsed request and the raw output bytes.
pub fn load(case: &str) -> (guest_sdk::PlanRequest, Vec<u8>) {
    let dir = fixtures_dir().join(case);
    let req = std::fs::read(dir.join("request.json")).expect("request.json");
    let request = guest_sdk::from_json(&req)
        .unwrap_or_else(|e| panic!("fixture `{case}`: request.json is not a plan-request: {e}"));
    let output = std::fs::read(dir.join("output.json")).expect("output.json");
    (request, output)
}
