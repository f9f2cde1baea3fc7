//! Feeds raw bytes and wasm-smith modules through the runner's static checks and a run.
//! Every input must end as an outcome or a refusal: a panic, abort or host error is a bug.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

const REQUEST: &[u8] = include_bytes!("../../runner/tests/fixtures/request.json");

fn runner() -> &'static runner::Runner {
    static R: OnceLock<runner::Runner> = OnceLock::new();
    R.get_or_init(|| {
        let mut p = policy::Policies::builtin()
            .expect("built-in policies")
            .runner;
        p.limits.fuel = 1_000_000;
        p.limits.deadline_ms = 200;
        p.limits.memory_bytes = 4 << 20;
        runner::Runner::new(&p).expect("runner")
    })
}

fuzz_target!(|data: &[u8]| {
    let r = runner();
    // Raw bytes as a module.
    let report = r
        .run_wasm(data, REQUEST)
        .expect("raw bytes: not a host error");
    assert!(runner::Outcome::ALL.contains(&report.outcome));
    // The same bytes as wasm-smith input: a valid module that must also end as an outcome.
    let mut u = arbitrary::Unstructured::new(data);
    let Ok(mut config) = u.arbitrary::<wasm_smith::Config>() else {
        return;
    };
    config.max_memory32_bytes = config.max_memory32_bytes.min(1 << 26);
    let Ok(module) = wasm_smith::Module::new(config, &mut u) else {
        return;
    };
    let report = r
        .run_wasm(&module.to_bytes(), REQUEST)
        .expect("wasm-smith module: not a host error");
    assert!(runner::Outcome::ALL.contains(&report.outcome));
});
