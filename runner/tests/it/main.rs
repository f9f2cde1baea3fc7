//! The runner's integration tests: the hostile-guest suite, determinism and isolation,
//! crash-freedom, the compiled-module cache and the bundled planners.

mod bundled;
mod cache;
mod crash;
mod determinism;
mod host_options;
mod hostile;
mod random;
mod report;
mod support;
