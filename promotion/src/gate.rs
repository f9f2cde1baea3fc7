//! The gates, one closed set: every receipt names one of these, and every list of gates (the
//! gates after intake, the ones a review card expects, the ones whose receipts are test
//! results) is derived from it, never written out again.

/// One gate of the path to promotion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Gate {
    /// Intake: the module's imports, exports, sizes and features (`analysis`).
    StaticAnalysis,
    /// Source intake: the crate's tree is self-contained, without special files or links out.
    SourceTree,
    /// Source intake: every dependency is locked, from crates.io, on the allow list.
    Dependencies,
    /// Source intake: no `unsafe` in the crate or anything it pulls in.
    ForbidUnsafe,
    /// Source intake: `cargo deny check` with the guest policy.
    CargoDeny,
    /// Source intake: two jailed builds give the same module.
    ReproducibleBuild,
    /// The module runs the first held-out episodes to `completed`.
    Smoke,
    /// Fuel and memory headroom over the held-out corpus and the stress scenes.
    ResourceProfile,
    /// Every held-out checkpoint meets its expectation.
    HeldOutReplay,
    /// Every saved counterexample stays fixed.
    CounterexampleReplay,
    /// Two replays give the same bytes, fuel and outcomes, and the same state.
    Determinism,
    /// Generated scenes over the cell's envelope keep every invariant.
    PropertyTests,
    /// No axis worse than the baseline's beyond the tolerances.
    BaselineComparison,
    /// Evidence after the gates (`airlock shadow`): the candidate beside the promoted version
    /// over a log of the cell's plan requests, every call through the broker, nothing sent.
    Shadow,
}

impl Gate {
    /// Every gate, in the order a submission meets them.
    pub const ALL: [Gate; 14] = [
        Gate::StaticAnalysis,
        Gate::SourceTree,
        Gate::Dependencies,
        Gate::ForbidUnsafe,
        Gate::CargoDeny,
        Gate::ReproducibleBuild,
        Gate::Smoke,
        Gate::ResourceProfile,
        Gate::HeldOutReplay,
        Gate::CounterexampleReplay,
        Gate::Determinism,
        Gate::PropertyTests,
        Gate::BaselineComparison,
        Gate::Shadow,
    ];

    /// The gates after intake, in the order the `gates` crate runs them. A candidate is
    /// approvable only with a passing receipt of each.
    pub const POST_INTAKE: [Gate; 7] = [
        Gate::Smoke,
        Gate::ResourceProfile,
        Gate::HeldOutReplay,
        Gate::CounterexampleReplay,
        Gate::Determinism,
        Gate::PropertyTests,
        Gate::BaselineComparison,
    ];

    /// The gates every candidate has a receipt of: static analysis, then [`Gate::POST_INTAKE`]
    /// (a crate's source gates come on top).
    pub const EVERY_CANDIDATE: [Gate; 8] = intake_then(Gate::POST_INTAKE);

    /// The gates of a crate's source intake (a `.wasm` submission has none).
    pub const SOURCE: [Gate; 5] = [
        Gate::SourceTree,
        Gate::Dependencies,
        Gate::ForbidUnsafe,
        Gate::CargoDeny,
        Gate::ReproducibleBuild,
    ];

    /// The stable kebab-case name receipts carry.
    pub const fn name(self) -> &'static str {
        match self {
            Gate::StaticAnalysis => "static-analysis",
            Gate::SourceTree => "source-tree",
            Gate::Dependencies => "dependencies",
            Gate::ForbidUnsafe => "forbid-unsafe",
            Gate::CargoDeny => "cargo-deny",
            Gate::ReproducibleBuild => "reproducible-build",
            Gate::Smoke => "smoke",
            Gate::ResourceProfile => "resource-profile",
            Gate::HeldOutReplay => "held-out-replay",
            Gate::CounterexampleReplay => "counterexample-replay",
            Gate::Determinism => "determinism",
            Gate::PropertyTests => "property-tests",
            Gate::BaselineComparison => "baseline-comparison",
            Gate::Shadow => "shadow",
        }
    }

    /// One line saying what the gate shows.
    pub const fn description(self) -> &'static str {
        match self {
            Gate::StaticAnalysis => {
                "the module's imports, exports, sizes and features are within the runner policy"
            }
            Gate::SourceTree => {
                "the crate's tree is self-contained: no special files, no links or paths out"
            }
            Gate::Dependencies => {
                "every dependency is locked, from crates.io, and on the guest allow list"
            }
            Gate::ForbidUnsafe => "no `unsafe` in the crate or in anything it pulls in",
            Gate::CargoDeny => "`cargo deny check` passes with the guest policy",
            Gate::ReproducibleBuild => "two jailed builds of the crate give the same module",
            Gate::Smoke => "the first held-out episodes run to `completed`",
            Gate::ResourceProfile => {
                "fuel and memory headroom over the held-out corpus and the stress scenes"
            }
            Gate::HeldOutReplay => "every held-out checkpoint meets its expectation",
            Gate::CounterexampleReplay => "every saved counterexample stays fixed",
            Gate::Determinism => "two replays give the same output bytes, fuel, outcomes and state",
            Gate::PropertyTests => "generated scenes over the cell's envelope keep every invariant",
            Gate::BaselineComparison => {
                "no axis worse than the baseline's beyond the promotion policy's tolerances"
            }
            Gate::Shadow => {
                "beside the promoted version over a request log: it completes, the broker refuses none of its plans, nothing is sent"
            }
        }
    }

    /// Whether the gate's receipt is an in-toto test result (it runs the module), rather than
    /// a verification verdict over the artifact.
    pub const fn is_test(self) -> bool {
        matches!(
            self,
            Gate::Smoke
                | Gate::ResourceProfile
                | Gate::HeldOutReplay
                | Gate::CounterexampleReplay
                | Gate::Determinism
                | Gate::PropertyTests
                | Gate::BaselineComparison
                | Gate::Shadow
        )
    }

    /// The gate named `name`, if it is one.
    pub fn parse(name: &str) -> Option<Gate> {
        Gate::ALL.into_iter().find(|g| g.name() == name)
    }
}

impl std::fmt::Display for Gate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Static analysis followed by `post`.
#[allow(clippy::indexing_slicing)] // `i < 7` on both arrays
const fn intake_then(post: [Gate; 7]) -> [Gate; 8] {
    let mut out = [Gate::StaticAnalysis; 8];
    let mut i = 0;
    while i < 7 {
        out[i + 1] = post[i];
        i += 1;
    }
    out
}

/// The names of `gates`, in order (for the `&str` lists receipts are compared with).
#[allow(clippy::indexing_slicing)] // `i < N` on both arrays
pub const fn names<const N: usize>(gates: [Gate; N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = gates[i].name();
        i += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_kebab_case_and_parse_back() {
        for g in Gate::ALL {
            assert_eq!(Gate::parse(g.name()), Some(g));
            assert!(g.name().chars().all(|c| c.is_ascii_lowercase() || c == '-'));
            assert!(!g.description().is_empty());
        }
        assert_eq!(Gate::parse("replay"), None);
        for g in Gate::POST_INTAKE {
            assert!(g.is_test(), "{g}");
        }
        for g in Gate::SOURCE.into_iter().chain([Gate::StaticAnalysis]) {
            assert!(!g.is_test(), "{g}");
        }
    }
}
