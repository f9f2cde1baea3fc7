//! The episode property (needs `replay`, hence wasmtime): shared like `props.rs` by the
//! `episode` fuzz target and `tests/reliability/fuzz_seeded.rs`. Expects `props` at the crate
//! root.

#![allow(dead_code)]

use arbitrary::Unstructured;

use crate::props::{builtin, parse, perturb};

/// Held-out episodes to perturb.
pub const EPISODES: &[&str] = &[
    include_str!("../../corpus/held-out/ho-001-success-full.json"),
    include_str!("../../corpus/held-out/ho-002-success-after-occlusion.json"),
    include_str!("../../corpus/held-out/ho-003-success-from-transported.json"),
];

/// Episode parsing, lint and request building: raw bytes and perturbed held-out episodes.
/// An episode that lints clean builds requests that parse as plan-requests.
pub fn check_episode(data: &[u8]) {
    let policies = builtin();
    let mut candidates = vec![data.to_vec()];
    let mut u = Unstructured::new(data);
    let i = u.choose_index(EPISODES.len()).unwrap_or(0);
    candidates.push(serde_json::to_vec(&perturb(&parse(EPISODES[i]), &mut u, 0)).expect("json"));
    for bytes in candidates {
        let Ok(ep) = guest_sdk::from_json::<replay::Episode>(&bytes) else {
            continue;
        };
        let errors = replay::corpus::lint_episode("fuzz.json", &ep, policies);
        if !errors.is_empty() {
            continue;
        }
        let unit = replay::corpus::prepare_episode("fuzz.json", &ep);
        for cp in &unit.checkpoints {
            guest_sdk::from_json::<guest_sdk::PlanRequest>(&cp.request_bytes)
                .expect("a built request parses");
        }
    }
}
