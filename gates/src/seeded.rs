//! How a gate's generator is seeded: the proptest configuration every generated run uses and
//! the seed bytes of each search pass. A leaf: `scenes` (the generator) and `property` (the
//! gate) both read it, so neither needs the other for it.

use proptest::test_runner::{Config, RngAlgorithm, noop_result_cache};
use sha2::{Digest, Sha256};

/// The seed bytes of search pass `pass` from the recorded `seed`.
pub fn seed_bytes(seed: u64, pass: u32) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(b"airlock-gates/property\0");
    h.update(seed.to_le_bytes());
    h.update(pass.to_le_bytes());
    h.finalize().into()
}

/// proptest's configuration, every field set here (no `PROPTEST_*` variable changes a gate;
/// `fork` and `timeout` do not exist: proptest is built without those features, so a case
/// always runs in this process).
pub fn config(p: &policy::PropertyPolicy) -> Config {
    Config {
        cases: p.cases,
        max_shrink_iters: p.max_shrink_iters,
        max_shrink_time: 0,
        max_local_rejects: 65_536,
        max_global_rejects: 1024,
        max_flat_map_regens: 1_000_000,
        max_default_size_range: 100,
        failure_persistence: None,
        source_file: None,
        test_name: None,
        verbose: 0,
        result_cache: noop_result_cache,
        rng_algorithm: RngAlgorithm::ChaCha,
        ..Config::default()
    }
}
