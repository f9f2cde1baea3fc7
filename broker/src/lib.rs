//! The airlock broker: decides whether each skill-call candidate of a plan could be admitted.
//!
//! It never trusts the planner. Digests and approvals come from the registry and the request's
//! cell-supplied fields; force, torque, workspace, clearance and freshness limits come from the
//! cell policy, and a call or a note can only ever lower them. Every check yields findings with
//! the stable codes and verdicts of CONTRACT.md §5.
//!
//! ```
//! let policies = policy::Policies::builtin().unwrap();
//! let request: guest_sdk::PlanRequest = guest_sdk::from_json_str(include_str!(
//!     "../tests/fixtures/base-pass/request.json"
//! ))
//! .unwrap();
//! let output = include_bytes!("../tests/fixtures/base-pass/output.json");
//! let report = broker::check(&policies, &request, output);
//! assert_eq!(report.verdict, broker::Verdict::Pass);
//!
//! let forged = br#"{"schema": "airlock.plan-output/v1", "implementation_digest": "sha256:00"}"#;
//! let report = broker::check(&policies, &request, forged);
//! assert_eq!(report.verdict, broker::Verdict::Reject);
//! assert_eq!(report.findings[0].code, broker::Code::ForgedAuthority);
//! ```
//!
//! Findings are deterministic and ordered: plan-level findings (`call_id` null) first, then
//! each call's findings in call order, each call's in check order (idempotency, registry,
//! preconditions, arguments, freshness, geometry, approvals, execution rules). The overall
//! verdict is `pass` only when every finding passes, otherwise the most severe present.
//!
//! Every claim is grounded in evidence the planner does not control (`checks/`, one module
//! per family): a listed precondition holds only when the registry's definition of it holds
//! over the request's history and scene (`preconditions`); a repeated idempotency key is
//! `already-executed` only for the same content (`execution`); a motion sweeps the tool body
//! and the carried part (`geometry`); a missing start pose or frame is `unknown`, never a pass;
//! parts, fixtures and poses bind to the task's goal (`arguments`); a plan is valid no longer
//! than its observation (`freshness`, `plan`).
//!
//! Geometry is described in [`geometry`]: exact point/segment-vs-box distances from parry3d
//! 0.25 (the last parry3d on nalgebra; 0.26 moved to glam), with a documented 10 µm `f32`
//! tolerance.
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

mod call;
mod checks;
mod codes;
mod finding;
mod fmt;
pub mod geometry;
mod raw;
pub mod recovery;
mod report;

pub use call::call_digest;
pub use checks::NO_CONTACT;
pub use codes::{Code, UnknownCode, Verdict, outcome_of};
pub use finding::{EarlierResult, Finding};
pub use report::{CheckReport, check, check_output, check_parsed};
