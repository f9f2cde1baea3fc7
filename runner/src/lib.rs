//! The airlock sandbox: runs a planner guest (a WASI preview 1 command module) as a pure
//! transform `plan-request → plan-output`, with no authority and hard limits, and reports
//! exactly how it ended (CONTRACT.md §1–3, §6).
//!
//! ```
//! let policies = policy::Policies::builtin()?;
//! let runner = runner::Runner::new(&policies.runner)?;
//! // A module that imports `env::anything` is refused before it is compiled.
//! let wasm = wat::parse_str(r#"(module (import "env" "anything" (func)) (memory (export "memory") 1)
//!                               (func (export "_start")))"#)?;
//! let refusal = runner.prepare(&wasm).unwrap_err();
//! assert_eq!(refusal.outcome(), runner::Outcome::ForbiddenImport);
//! assert!(refusal.detail().contains("`env::anything`"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # The sandbox knobs
//!
//! Every knob comes from [`policy::RunnerPolicy`] and is recorded in each report's `limits`.
//!
//! - **Fuel** (`limits.fuel`): every wasm instruction costs fuel; running out is `out-of-fuel`.
//!   Deterministic: the same module and request use the same fuel. Host calls (WASI) cost no
//!   fuel, so a guest can still spend wall time in them, which the deadline bounds.
//! - **Deadline** (`limits.deadline_ms`): one ticker thread per [`Runner`] advances the engine
//!   epoch every 5 ms; a guest past its deadline is stopped as `deadline-exceeded`. Enforced to
//!   within about one tick. It also covers a `start` section.
//! - **Memory** (`limits.memory_bytes`, `limits.table_elements`): a growth past the limit
//!   traps (it does not return -1) and is reported as `memory-limit`, as is a module whose
//!   declared initial memory or table is already too big. One memory, one table, one instance.
//! - **Stack** (`limits.stack_bytes`): wasmtime's `max_wasm_stack`; exceeding it is
//!   `stack-overflow`. The guest runs on the calling thread, so call [`Runner::run`] from a
//!   thread whose stack is comfortably larger than this limit (the main thread or a thread
//!   spawned with at least `stack_bytes` + 1 MiB).
//! - **stdout / stderr** (`limits.stdout_bytes`, `limits.stderr_bytes`): stdout past the limit
//!   stops the guest as `output-too-large`; stderr past the limit is silently truncated.
//! - **Determinism**: NaN canonicalization on, relaxed SIMD deterministic (and refused by the
//!   default policy), clocks frozen at the request's `now`, random bytes from ChaCha12
//!   keyed by `sha256(module digest, request digest)` (the stream, byte for byte, is in
//!   guest_sdk/ABI.md §5), args `["planner"]`, empty
//!   environment, no preopened directory.
//! - **Imports and features**: refused statically by the `analysis` crate before compilation
//!   (see [`Runner::prepare`]); the engine is also configured with the refused features off.
//! - **Fresh instance per run**: every run gets a new `Store`, WASI context and instance from
//!   the pooling allocator. A reused slot's linear memory and table are put back to the
//!   module's original contents before reuse (in place for up to 4 MiB of dirty pages when the
//!   kernel has `PAGEMAP_SCAN`, by decommitting otherwise), so no byte of one run is visible to
//!   the next. Each slot reserves exactly `limits.memory_bytes` of address space, with no guard
//!   region: the compiled code checks every memory access against the current size and traps
//!   (`signals_based_traps` off), so no `mprotect` runs per call (why: `engine.rs`).
//! - **Request**: parsed strictly into a plan-request once per distinct request (the result,
//!   its `now` and its sizes, is remembered by the request's sha256); an invalid request is a
//!   host error. With [`Runner::with_envelope`] (every verb and gate sets the policy's
//!   `envelope.toml`) a request beyond the cell's envelope is refused before the run as the
//!   host error [`RunnerError::OutsideEnvelope`] (`request-outside-envelope`).
//!
//! What a malicious guest can still do: burn its fuel and its deadline, fill its memory up to
//! the limit, write up to the caps, and read its own request. It cannot reach a file, socket,
//! clock, device or another run's state.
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
mod cache;
mod check;
mod engine;
mod error;
mod outcome;
mod sandbox;
mod snapshot;
mod wasi;

pub use error::{Refusal, RunnerError};
pub use outcome::{Outcome, RunReport};
pub use sandbox::{CodeSource, HostOptions, Prepared, RunOptions, Runner, request_shape};
pub use snapshot::Snapshot;
