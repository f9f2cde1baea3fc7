//! Static analysis of a guest module against the sandbox policy, before anything runs it.
//!
//! [`analyze`] reads a WebAssembly binary with `wasmparser` and returns an [`Analysis`]: one
//! [`Finding`] per problem, each with a stable kebab-case [`Code`], and the [`Facts`] measured
//! (sizes, counts, imports, exports, memories, tables, the `producers` section). Nothing is
//! compiled or instantiated here.
//!
//! ```
//! let policy = policy::Policies::builtin().unwrap().runner;
//! let a = analysis::analyze(b"not wasm", &policy);
//! assert_eq!(a.findings[0].code, analysis::Code::NotWasm);
//! assert_eq!(a.findings[0].code.runner_outcome(), Some(analysis::RunnerOutcome::InvalidModule));
//! assert!(!a.passed());
//! ```
//!
//! Each finding maps to the runner outcome it implies ([`Code::runner_outcome`]), so the runner
//! refuses a module before instantiation with the same reasons the intake gate records
//! ([`Analysis::runner_refusal`] picks the finding it refuses with). One code is not a refusal
//! for the runner: a start section is rejected by the intake gate but, when the runner is asked
//! to run such a module, its start function runs under the same fuel and deadline as `_start`.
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

mod analyze;
mod file;
mod report;

pub use analyze::{analyze, analyze_with};
pub use file::{ModuleFile, read_module, read_module_with};
pub use report::{
    ANALYSIS_VERSION, Analysis, Code, Facts, Finding, Limits, MemoryFact, RunnerOutcome, TableFact,
};
