//! Fuzz target `episode`: a thin wrapper over `props_episode::check_episode`
//! (fuzz/src/props_episode.rs), whose seeded, bounded version runs in the normal suite
//! (tests/reliability/fuzz_seeded.rs). Needs the `sandbox` feature (replay links wasmtime).
#![no_main]

#[path = "../src/props.rs"]
mod props;
#[path = "../src/props_episode.rs"]
mod props_episode;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props_episode::check_episode(data));
