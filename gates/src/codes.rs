//! The post-intake gates' own finding codes (stable, kebab-case), one closed set.
//!
//! A gate finding may also carry a broker code ([`broker::Code`], what the candidate's plan did)
//! or a runner outcome code ([`runner::Outcome`], how its run ended); the codes here say what the
//! gate itself found.

use std::fmt;
use std::str::FromStr;

macro_rules! codes {
    ($( $(#[$meta:meta])* $variant:ident = $code:literal, $desc:literal; )*) => {
        /// A finding code of the post-intake gates.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Code {
            $( $(#[$meta])* $variant, )*
        }

        impl Code {
            /// Every code, in the order the gates run.
            pub const ALL: &'static [Code] = &[ $( Code::$variant, )* ];

            /// The stable kebab-case code.
            pub const fn code(self) -> &'static str {
                match self { $( Code::$variant => $code, )* }
            }

            /// One line saying what the code means.
            pub const fn description(self) -> &'static str {
                match self { $( Code::$variant => $desc, )* }
            }
        }
    };
}

codes! {
    /// The gate did not run because intake rejected the candidate.
    NotRun = "not-run", "the gate did not run because intake rejected the candidate";
    /// The corpus directory is missing, empty or malformed: nothing was measured.
    CorpusUnavailable = "corpus-unavailable", "the corpus directory is missing, empty or malformed: nothing was measured";
    /// The gate could not run (sandbox, store or replay host failure).
    HostError = "host-error", "the gate could not run (sandbox, store or replay host failure)";
    /// A smoke run did not complete with a valid plan-output.
    InvalidOutput = "invalid-output", "a smoke run did not complete with a valid plan-output";
    /// The largest fuel use leaves less headroom below the runner limit than the policy asks.
    FuelHeadroom = "fuel-headroom", "the largest fuel use leaves less headroom below the runner limit than the policy asks";
    /// The largest peak memory leaves less headroom below the runner limit than the policy asks.
    MemoryHeadroom = "memory-headroom", "the largest peak memory leaves less headroom below the runner limit than the policy asks";
    /// A checkpoint's expectation did not hold (wrong decision, skill or call count).
    CheckpointFailed = "checkpoint-failed", "a checkpoint's expectation did not hold (wrong decision, skill or call count)";
    /// Two runs of the same request gave different bytes, fuel, outcome or findings.
    ReplayMismatch = "replay-mismatch", "two runs of the same request gave different bytes, fuel, outcome or findings";
    /// A generated request broke an invariant (the finding names it and the broker code).
    InvariantViolated = "invariant-violated", "a generated request broke an invariant (the finding names it and the broker code)";
    /// A reference module (promoted version or --baseline) could not be read.
    ReferenceUnavailable = "reference-unavailable", "a reference module (promoted version or --baseline) could not be read";
    /// The candidate is the reference module itself: it cannot beat it.
    SameAsReference = "same-as-reference", "the candidate is the reference module itself: it cannot beat it";
    /// The candidate is not strictly better than a reference on any axis.
    NoImprovement = "no-improvement", "the candidate is not strictly better than a reference on any axis";
    /// The candidate is worse than a reference on an axis by more than the policy tolerance.
    AxisRegressed = "axis-regressed", "the candidate is worse than a reference on an axis by more than the policy tolerance";
    /// Candidate and reference were not judged on the same checkpoints.
    DenominatorMismatch = "denominator-mismatch", "candidate and reference were not judged on the same checkpoints";
    /// A shrunk failure could not be written as a counterexample bundle.
    CounterexampleNotSaved = "counterexample-not-saved", "a shrunk failure could not be written as a counterexample bundle";
    /// A replay reports a robot command sent (never allowed).
    HardwareCommand = "hardware-command", "a replay reports a robot command sent (never allowed)";
    /// The same state under another request id (or time offset, or JSON layout) got another decision or calls.
    StateNondeterminism = "state-nondeterminism", "the same state under another request id (or time offset, or JSON layout) got another decision or calls";
    /// In shadow mode the candidate did not complete on a logged request.
    ShadowNotCompleted = "shadow-not-completed", "in shadow mode the candidate did not complete on a logged request";
    /// In shadow mode the broker rejected the candidate's plan for a logged request, and not the reference's.
    ShadowRejected = "shadow-rejected", "in shadow mode the broker rejected the candidate's plan for a logged request, and not the reference's";
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.code())
    }
}

/// A text that is no gate code.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown gate code `{0}`")]
pub struct UnknownCode(pub String);

impl FromStr for Code {
    type Err = UnknownCode;

    fn from_str(s: &str) -> Result<Code, UnknownCode> {
        Code::ALL
            .iter()
            .copied()
            .find(|c| c.code() == s)
            .ok_or_else(|| UnknownCode(s.to_owned()))
    }
}
