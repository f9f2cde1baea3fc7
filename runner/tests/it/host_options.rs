//! Host options change the host's resources, never a run: a small pool gives the same reports.

use runner::{HostOptions, Runner};

use crate::determinism::requests;
use crate::support::{self, hostile};

fn test_policy() -> policy::RunnerPolicy {
    let mut p = support::policy();
    p.limits.fuel = support::TEST_FUEL;
    p.limits.deadline_ms = 120_000;
    p
}

#[test]
fn a_two_slot_pool_gives_the_same_stdout_fuel_and_outcome_as_the_default() {
    let small = Runner::with_host_options(&test_policy(), HostOptions { pool_slots: 2 })
        .expect("a two-slot runner");
    let reqs = requests(6);
    for wasm in [
        support::bundled("baseline_fsm"),
        support::bundled("echo"),
        hostile("memory_grow_loop"),
        hostile("unreachable"),
    ] {
        let a = support::runner()
            .prepare(&wasm)
            .expect("prepare (default pool)");
        let b = small.prepare(&wasm).expect("prepare (two slots)");
        for q in &reqs {
            let x = support::runner().run(&a, q).expect("run (default pool)");
            let y = small.run(&b, q).expect("run (two slots)");
            assert_eq!(
                (
                    &x.stdout,
                    x.fuel_used,
                    x.outcome,
                    &x.detail,
                    x.peak_memory_bytes
                ),
                (
                    &y.stdout,
                    y.fuel_used,
                    y.outcome,
                    &y.detail,
                    y.peak_memory_bytes
                )
            );
        }
    }
    assert_eq!(small.settings(), support::runner().settings());
}

#[test]
fn pool_sizes_outside_the_range_are_refused_with_a_cause() {
    for bad in ["0", "1025", "-1", "two", ""] {
        let e = HostOptions::parse_pool_slots(bad).unwrap_err();
        assert!(e.contains(HostOptions::POOL_SLOTS_ENV), "{e}");
    }
    assert_eq!(HostOptions::parse_pool_slots(" 2 "), Ok(2));
    assert_eq!(HostOptions::default().pool_slots, 64);
    let e = Runner::with_host_options(&test_policy(), HostOptions { pool_slots: 0 }).unwrap_err();
    assert!(e.to_string().contains("pool_slots 0"), "{e}");
}

#[test]
fn a_slot_that_held_a_grown_memory_gives_the_next_instance_only_its_own_pages() {
    // One slot, so every run reuses it. The bounds are checked in the compiled code (no guard
    // pages), and wasmtime leaves a grown page mapped across reuse: the check must still stop
    // the next instance at its own size, whichever module it is.
    let one = Runner::with_host_options(&test_policy(), HostOptions { pool_slots: 1 })
        .expect("a one-slot runner");
    let grow = one.prepare(&hostile("grow_and_write")).expect("prepare");
    let load = one.prepare(&hostile("load_second_page")).expect("prepare");
    for round in 0..5 {
        for (module, expected, detail) in [
            (&grow, runner::Outcome::InvalidOutput, "not-json"),
            (&grow, runner::Outcome::InvalidOutput, "not-json"),
            (&load, runner::Outcome::Trap, "out of bounds"),
        ] {
            let rep = one.run(module, &support::request()).expect("run");
            assert_eq!(
                (rep.outcome, rep.detail.contains(detail)),
                (expected, true),
                "round {round}: {} ({})",
                rep.outcome,
                rep.detail
            );
        }
    }
}
