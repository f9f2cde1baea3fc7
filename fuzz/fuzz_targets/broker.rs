//! Fuzz target `broker`: a thin wrapper over `props::check_broker` (fuzz/src/props.rs), whose
//! seeded, bounded version runs in the normal suite (tests/reliability/fuzz_seeded.rs).
#![no_main]

#[path = "../src/props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::check_broker(data));
