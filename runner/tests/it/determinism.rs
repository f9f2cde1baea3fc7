//! Determinism and isolation: same module + request ⇒ same stdout bytes and fuel, across
//! repeated runs and across threads; no state leaks from one run to the next.

use std::sync::Arc;

use runner::{Outcome, Prepared, Runner};

use crate::support::{self, hostile};

/// Requests that differ in id, time and scene (all valid plan-requests).
pub fn requests(n: usize) -> Vec<Vec<u8>> {
    let base: serde_json::Value = serde_json::from_slice(&support::request()).expect("fixture");
    (0..n)
        .map(|i| {
            let mut v = base.clone();
            v["request_id"] = format!("ep-{i:03}/step-{}", i % 4).into();
            v["now"] = format!(
                "2026-07-16T10:22:{:02}.{:03}+09:00",
                31 + i % 20,
                (i * 37) % 1000
            )
            .into();
            let x = 0.40 + (i as f64) * 0.003;
            v["scene"]["objects"][0]["pose"]["value"][0] = x.into();
            v["scene"]["objects"][0]["identity_confidence"] = (0.5 + (i % 5) as f64 * 0.1).into();
            v["scene"]["objects"][0]["occluded"] = (i % 3 == 0).into();
            serde_json::to_vec(&v).expect("encode")
        })
        .collect()
}

/// `(stdout, fuel, outcome)` of each request, in order.
fn fingerprints(r: &Runner, m: &Prepared, reqs: &[Vec<u8>]) -> Vec<(Vec<u8>, u64, Outcome)> {
    reqs.iter()
        .map(|q| {
            let rep = r.run(m, q).expect("not a host error");
            (rep.stdout, rep.fuel_used, rep.outcome)
        })
        .collect()
}

/// Asserts identical results repeated and across two concurrent threads; returns the outcomes.
pub fn assert_deterministic(r: &Runner, wasm: &[u8], reqs: &[Vec<u8>]) -> Vec<Outcome> {
    let module = r.prepare(wasm).expect("prepare");
    let first = fingerprints(r, &module, reqs);
    let second = fingerprints(r, &module, reqs);
    assert_eq!(first, second, "repeated runs differ");
    let reqs = Arc::new(reqs.to_vec());
    let handles: Vec<_> = (0..2)
        .map(|_| {
            let (r, m, q) = (r.clone(), module.clone(), Arc::clone(&reqs));
            std::thread::Builder::new()
                .stack_size(8 << 20)
                .spawn(move || fingerprints(&r, &m, &q))
                .expect("spawn")
        })
        .collect();
    for h in handles {
        assert_eq!(
            h.join().expect("thread"),
            first,
            "a concurrent thread saw other results"
        );
    }
    first.into_iter().map(|f| f.2).collect()
}

#[test]
fn wat_guests_are_deterministic_repeated_and_across_threads() {
    let r = support::runner();
    let reqs = requests(8);
    for name in ["read_random", "read_clock", "global_counter", "healthy"] {
        let outcomes = assert_deterministic(r, &hostile(name), &reqs);
        assert!(
            outcomes.iter().all(|o| *o == outcomes[0]),
            "{name}: {outcomes:?}"
        );
    }
}

#[test]
fn out_of_fuel_is_deterministic() {
    let r = support::runner_with(|l| l.fuel = 3_000_000);
    let outcomes = assert_deterministic(&r, &hostile("loop_forever"), &requests(3));
    assert!(
        outcomes.iter().all(|o| *o == Outcome::OutOfFuel),
        "{outcomes:?}"
    );
}

#[test]
fn out_of_fuel_uses_exactly_the_budget() {
    let r = support::runner_with(|l| l.fuel = 1_000_000);
    let rep = r
        .run_wasm(&hostile("loop_forever"), &support::request())
        .expect("run");
    assert_eq!(rep.outcome, Outcome::OutOfFuel);
    assert_eq!(rep.fuel_used, 1_000_000);
}

#[test]
fn no_state_leaks_between_runs() {
    let r = support::runner();
    let module = r.prepare(&hostile("global_counter")).expect("prepare");
    for _ in 0..20 {
        let bytes = support::plan_bytes(&r.run(&module, &support::request()).expect("run"));
        let global = u32::from_le_bytes(bytes[..4].try_into().expect("4"));
        let memory = u32::from_le_bytes(bytes[4..8].try_into().expect("4"));
        assert_eq!(
            (global, memory),
            (1, 1),
            "a run saw state from an earlier run"
        );
    }
    // Also through `run_wasm` (memory cache) and a fresh prepare on another runner.
    let other = support::runner_with(|_| {});
    for r in [r, &other] {
        let bytes = support::plan_bytes(
            &r.run_wasm(&hostile("global_counter"), &support::request())
                .expect("run"),
        );
        assert_eq!(&bytes[..8], &[1, 0, 0, 0, 1, 0, 0, 0]);
    }
}

#[test]
fn many_threads_share_one_runner() {
    let r = support::runner();
    let module = r.prepare(&hostile("read_random")).expect("prepare");
    let expected = r.run(&module, &support::request()).expect("run").stdout;
    let handles: Vec<_> = (0..8)
        .map(|_| {
            let (r, m) = (r.clone(), module.clone());
            std::thread::spawn(move || {
                (0..25)
                    .map(|_| r.run(&m, &support::request()).expect("run").stdout)
                    .collect::<Vec<_>>()
            })
        })
        .collect();
    for h in handles {
        for out in h.join().expect("thread") {
            assert_eq!(out, expected);
        }
    }
}
