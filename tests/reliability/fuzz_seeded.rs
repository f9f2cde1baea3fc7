//! The fuzz targets' properties (`fuzz/src/props.rs`, shared with `fuzz/fuzz_targets/*.rs`),
//! run on a fixed, seeded set of inputs in the normal test suite: bounded, deterministic, and
//! the same code libFuzzer drives.

use crate::{props, props_episode};

/// SplitMix64: a fixed-seed byte source (no dependency, same inputs on every machine).
struct Seeded(u64);

impl Seeded {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// An input: random bytes of a random length up to `max`, sometimes prefixed with a
    /// valid document or the wasm header so the parsers get past the first byte.
    fn input(&mut self, max: usize, prefixes: &[&[u8]]) -> Vec<u8> {
        let len = (self.next() as usize) % (max + 1);
        let mut out = Vec::with_capacity(len + 8);
        if !prefixes.is_empty() && self.next().is_multiple_of(3) {
            let p = prefixes[(self.next() as usize) % prefixes.len()];
            let cut = (self.next() as usize) % (p.len() + 1);
            out.extend_from_slice(&p[..cut]);
        }
        let keep = out.len().max(len);
        while out.len() < keep {
            out.extend_from_slice(&self.next().to_le_bytes());
        }
        out.truncate(keep);
        out
    }
}

fn drive(name: &str, seed: u64, n: usize, max: usize, prefixes: &[&[u8]], f: fn(&[u8])) {
    let mut r = Seeded(seed);
    for i in 0..n {
        let data = r.input(max, prefixes);
        let caught = std::panic::catch_unwind(|| f(&data));
        if caught.is_err() {
            let path = std::env::temp_dir().join(format!("airlock-{name}-{seed}-{i}.bin"));
            std::fs::write(&path, &data).unwrap();
            panic!(
                "{name}: input {i} (seed {seed}) fails; saved to {}",
                path.display()
            );
        }
    }
}

#[test]
fn seeded_documents() {
    let p: &[&[u8]] = &[
        props::REQUEST.as_bytes(),
        props::OUTPUT.as_bytes(),
        b"{\"schema\":",
    ];
    drive("documents", 1, 600, 2048, p, props::check_documents);
}

#[test]
fn seeded_policies() {
    let sources = props::policy_sources();
    let p: Vec<&[u8]> = sources.iter().map(|(_, t)| t.as_bytes()).collect();
    drive("policies", 2, 300, 1024, &p, props::check_policies);
}

#[test]
fn seeded_episodes() {
    let p: Vec<&[u8]> = props_episode::EPISODES
        .iter()
        .map(|t| t.as_bytes())
        .collect();
    drive("episodes", 3, 300, 2048, &p, props_episode::check_episode);
}

#[test]
fn seeded_analysis() {
    let p: &[&[u8]] = &[b"\0asm\x01\0\0\0"];
    drive("analysis", 4, 300, 4096, p, props::check_analysis);
}

#[test]
fn seeded_broker() {
    let p: Vec<&[u8]> = props::BROKER_PAIRS
        .iter()
        .map(|(_, o)| o.as_bytes())
        .collect();
    drive("broker", 5, 400, 2048, &p, props::check_broker);
}
