//! Crash-freedom: seeded random bytes and random valid modules (wasm-smith) through the
//! static checks and the runner never panic; every result is an outcome code or a refusal.

use rand::{Rng, RngExt, SeedableRng};
use runner::{Outcome, Runner};

use crate::support;

fn small_runner() -> Runner {
    support::runner_with(|l| {
        l.fuel = 2_000_000;
        l.deadline_ms = 200;
        l.memory_bytes = 4 << 20;
    })
}

#[test]
fn random_bytes_never_crash_the_runner() {
    let r = small_runner();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0xa1a0_c0de);
    let header = b"\0asm\x01\0\0\0";
    for i in 0..400 {
        let len = rng.random_range(0..512usize);
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        if i % 2 == 0 {
            bytes.splice(0..0, header.iter().copied());
        }
        let rep = r
            .run_wasm(&bytes, &support::request())
            .expect("not a host error");
        assert!(Outcome::ALL.contains(&rep.outcome));
        assert_ne!(rep.outcome, Outcome::Completed);
    }
}

#[test]
fn random_valid_modules_never_crash_the_runner() {
    let r = small_runner();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5eed);
    let exports =
        wat::parse_str(r#"(module (memory (export "memory") 1) (func (export "_start")))"#)
            .expect("exports");
    let mut counts = std::collections::BTreeMap::new();
    for i in 0..120 {
        let mut seed = vec![0u8; rng.random_range(64..4096usize)];
        rng.fill_bytes(&mut seed);
        let mut u = arbitrary::Unstructured::new(&seed);
        let mut config: wasm_smith::Config = u.arbitrary().expect("config");
        config.max_memories = config.max_memories.min(2);
        config.max_memory32_bytes = config.max_memory32_bytes.min(1 << 26);
        config.threads_enabled = i % 7 == 0;
        config.memory64_enabled = i % 11 == 0;
        config.max_instructions = config.max_instructions.min(200);
        config.max_funcs = config.max_funcs.min(20);
        config.max_data_segments = config.max_data_segments.min(5);
        config.max_type_size = config.max_type_size.min(200);
        if i % 3 != 0 {
            config.exports = Some(exports.clone());
        }
        let Ok(module) = wasm_smith::Module::new(config, &mut u) else {
            continue;
        };
        let wasm = module.to_bytes();
        let rep = r
            .run_wasm(&wasm, &support::request())
            .expect("not a host error");
        *counts.entry(rep.outcome.code()).or_insert(0) += 1;
    }
    // The generator must actually reach the runtime, not only the static checks.
    let ran: usize = counts
        .iter()
        .filter(|(k, _)| !["invalid-module", "forbidden-import", "missing-export"].contains(k))
        .map(|(_, v)| v)
        .sum();
    assert!(ran > 0, "no generated module ran: {counts:?}");
}
