//! Who a replay ran: a module, by its digest, or a host-side planner, by name.
//!
//! Written as the module's `sha256:<hex>` or as `host:<name>` (the hand-off floor is
//! `host:handoff-floor@1`): the `module_digest` of a report, a baseline and a recovery trace.
//!
//! ```
//! use replay::PlannerId;
//! let floor: PlannerId = "host:handoff-floor@1".parse().unwrap();
//! assert_eq!(floor, PlannerId::Host("handoff-floor@1".into()));
//! let m = PlannerId::Module(policy::Digest::of(b"wasm"));
//! assert_eq!(m.to_string().parse::<PlannerId>().unwrap(), m);
//! assert!("sha256:00".parse::<PlannerId>().is_err());
//! assert!("host:".parse::<PlannerId>().is_err());
//! ```

use std::fmt;
use std::str::FromStr;

use policy::{Digest, DigestError};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The prefix of a host-side planner's id.
pub const HOST_PREFIX: &str = "host:";

/// A replayed planner's identity.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PlannerId {
    /// A guest module, by the digest of its bytes.
    Module(Digest),
    /// A planner the host implements (no module), by name.
    Host(String),
}

impl PlannerId {
    /// The module digest, when it is a module.
    pub fn module(&self) -> Option<&Digest> {
        match self {
            PlannerId::Module(d) => Some(d),
            PlannerId::Host(_) => None,
        }
    }
}

impl From<Digest> for PlannerId {
    fn from(d: Digest) -> PlannerId {
        PlannerId::Module(d)
    }
}

impl PartialEq<Digest> for PlannerId {
    fn eq(&self, other: &Digest) -> bool {
        self.module() == Some(other)
    }
}

impl fmt::Display for PlannerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlannerId::Module(d) => fmt::Display::fmt(d, f),
            PlannerId::Host(name) => write!(f, "{HOST_PREFIX}{name}"),
        }
    }
}

/// Why a text is not a planner id.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PlannerIdError {
    /// `host:` with no name.
    #[error("a host planner id is `host:` and a name")]
    EmptyHost,
    /// Neither `host:` nor a digest.
    #[error("a planner id is `host:<name>` or a module digest: {0}")]
    Digest(#[from] DigestError),
}

impl FromStr for PlannerId {
    type Err = PlannerIdError;

    fn from_str(s: &str) -> Result<PlannerId, PlannerIdError> {
        match s.strip_prefix(HOST_PREFIX) {
            Some("") => Err(PlannerIdError::EmptyHost),
            Some(name) => Ok(PlannerId::Host(name.to_owned())),
            None => Ok(PlannerId::Module(s.parse()?)),
        }
    }
}

impl Serialize for PlannerId {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for PlannerId {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<PlannerId, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}
