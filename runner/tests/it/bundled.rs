//! The bundled planners (built by `cargo xtask build-guests` into `guests/wasm/`): they
//! complete with a valid plan and are deterministic over many requests and across threads.

use runner::Outcome;

use crate::determinism::{assert_deterministic, requests};
use crate::support::{self, bundled};

const PLANNERS: [&str; 2] = ["baseline_fsm", "candidate_planner"];

#[test]
fn bundled_planners_complete_on_the_example_request() {
    let r = support::runner();
    for name in PLANNERS.into_iter().chain(["echo"]) {
        let rep = r
            .run_wasm(&bundled(name), &support::request())
            .expect("not a host error");
        assert_eq!(
            rep.outcome,
            Outcome::Completed,
            "{name}: {} / {}",
            rep.detail,
            rep.stderr
        );
        assert!(rep.output.is_some());
        assert!(rep.fuel_used > 0);
    }
}

#[test]
fn bundled_planners_are_deterministic_over_many_requests() {
    let r = support::runner();
    let reqs = requests(12);
    for name in PLANNERS {
        let outcomes = assert_deterministic(r, &bundled(name), &reqs);
        assert!(
            outcomes.iter().all(|o| *o == Outcome::Completed),
            "{name}: {outcomes:?}"
        );
    }
}
