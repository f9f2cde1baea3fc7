//! The status of a candidate, one closed set: the `dev.airlock.status` annotation of its index
//! entry (a leaf: depends on nothing else in the crate).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Where a candidate is on the path to promotion (bookkeeping in `index.json`; the registry,
/// not this annotation, is the record of what is promoted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CandidateStatus {
    /// Every gate passed; the candidate waits for review ([`crate::Status::AwaitingReview`]).
    AwaitingReview,
    /// A gate refused it ([`crate::Status::Rejected`]).
    Rejected,
    /// The registry made it current (`airlock promote`).
    Promoted,
    /// A rollback left it (`airlock rollback`); the registry marks the version bad.
    RolledBack,
}

/// A status annotation that is none of [`CandidateStatus::ALL`] (a store written by something
/// else, or tampered with).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown candidate status `{0}` (expected one of awaiting-review, rejected, promoted, rolled-back)"
)]
pub struct UnknownStatus(pub String);

impl CandidateStatus {
    /// Every status, in the order a candidate can reach them.
    pub const ALL: [CandidateStatus; 4] = [
        CandidateStatus::AwaitingReview,
        CandidateStatus::Rejected,
        CandidateStatus::Promoted,
        CandidateStatus::RolledBack,
    ];

    /// The annotation value.
    pub const fn as_str(self) -> &'static str {
        match self {
            CandidateStatus::AwaitingReview => "awaiting-review",
            CandidateStatus::Rejected => "rejected",
            CandidateStatus::Promoted => "promoted",
            CandidateStatus::RolledBack => "rolled-back",
        }
    }
}

impl FromStr for CandidateStatus {
    type Err = UnknownStatus;

    fn from_str(s: &str) -> Result<CandidateStatus, UnknownStatus> {
        CandidateStatus::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| UnknownStatus(s.to_owned()))
    }
}

impl fmt::Display for CandidateStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.as_str())
    }
}

impl PartialEq<str> for CandidateStatus {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<&str> for CandidateStatus {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_are_the_annotation_strings_and_parse_back() {
        for s in CandidateStatus::ALL {
            assert_eq!(s.as_str().parse::<CandidateStatus>(), Ok(s));
            assert_eq!(serde_json::to_value(s).unwrap(), s.as_str());
            assert_eq!(
                serde_json::from_value::<CandidateStatus>(s.as_str().into()).unwrap(),
                s
            );
            assert_eq!(format!("{s}"), s.as_str());
        }
        assert_eq!(
            CandidateStatus::ALL.map(CandidateStatus::as_str),
            ["awaiting-review", "rejected", "promoted", "rolled-back"]
        );
        let e = "approved".parse::<CandidateStatus>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown candidate status `approved` (expected one of awaiting-review, rejected, promoted, rolled-back)"
        );
        assert!("".parse::<CandidateStatus>().is_err());
        assert!("Promoted".parse::<CandidateStatus>().is_err());
        assert_eq!(
            format!("{:<16}|", CandidateStatus::Promoted),
            "promoted        |"
        );
    }
}
