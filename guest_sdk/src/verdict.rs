//! The gate verdicts of CONTRACT.md §5, shared by the broker, the replay engine and the
//! promotion gates.

use serde::{Deserialize, Serialize};

/// What a check or gate concluded. Exhaustive on purpose: a new verdict breaks every caller's
/// `match`. Only `pass` is success; unknown, stale, incompatible and not-measured never are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Measured, nothing wrong.
    Pass,
    /// Measured and refused: must not be admitted.
    Reject,
    /// Could not tell (e.g. identity below threshold). Never true.
    Unknown,
    /// Measured against evidence that is too old (observation age, deadline).
    Stale,
    /// Measured against another generation or version (frame tree, calibration, skill).
    Incompatible,
    /// Not measured (a tool missing, a step skipped). Never a pass.
    NotMeasured,
}

impl Verdict {
    /// Every verdict, from least to most severe.
    pub const BY_SEVERITY: [Verdict; 6] = [
        Verdict::Pass,
        Verdict::NotMeasured,
        Verdict::Unknown,
        Verdict::Stale,
        Verdict::Incompatible,
        Verdict::Reject,
    ];

    /// Severity rank: `pass` 0 < `not_measured` < `unknown` < `stale` < `incompatible` <
    /// `reject` 5.
    pub fn severity(self) -> u8 {
        match self {
            Verdict::Pass => 0,
            Verdict::NotMeasured => 1,
            Verdict::Unknown => 2,
            Verdict::Stale => 3,
            Verdict::Incompatible => 4,
            Verdict::Reject => 5,
        }
    }

    /// The name as written in documents.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Reject => "reject",
            Verdict::Unknown => "unknown",
            Verdict::Stale => "stale",
            Verdict::Incompatible => "incompatible",
            Verdict::NotMeasured => "not_measured",
        }
    }

    /// The more severe of two verdicts.
    pub fn worst(self, other: Verdict) -> Verdict {
        if other.severity() > self.severity() {
            other
        } else {
            self
        }
    }

    /// The overall verdict of several: pass only when all pass (or there are none), else the
    /// most severe present.
    pub fn overall(verdicts: impl IntoIterator<Item = Verdict>) -> Verdict {
        verdicts.into_iter().fold(Verdict::Pass, Verdict::worst)
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overall_is_the_most_severe_and_pass_only_when_all_pass() {
        assert_eq!(Verdict::overall([]), Verdict::Pass);
        assert_eq!(
            Verdict::overall([Verdict::Pass, Verdict::Pass]),
            Verdict::Pass
        );
        assert_eq!(
            Verdict::overall([Verdict::Unknown, Verdict::Pass, Verdict::Stale]),
            Verdict::Stale
        );
        assert_eq!(
            Verdict::overall([Verdict::NotMeasured, Verdict::Pass]),
            Verdict::NotMeasured
        );
        assert_eq!(
            Verdict::overall([Verdict::Incompatible, Verdict::Reject, Verdict::Stale]),
            Verdict::Reject
        );
    }
}
