//! What a replay runs: checkpoints with their requests built and frozen, the units (episodes
//! and counterexample bundles) that hold them, and the shards a corpus splits into.
//!
//! A leaf of the crate: the corpus builds these, the counterexample bundles turn into them, the
//! engine runs them and the report names shards; none of those is needed here.

use policy::Digest;
use std::fmt;

use guest_sdk::PlanRequest;

use crate::episode::Expectation;

/// One checkpoint, ready to run: its request is built and frozen.
#[derive(Clone, Debug)]
pub struct PreparedCheckpoint {
    /// Checkpoint id (unique in its unit).
    pub id: String,
    /// The request the planner sees.
    pub request: PlanRequest,
    /// The request as canonical JSON bytes (what is fed to the planner).
    pub request_bytes: Vec<u8>,
    /// `sha256:` of `request_bytes` (computed once, when the checkpoint is prepared).
    pub request_digest: Digest,
    /// What the output must satisfy.
    pub expect: Expectation,
    /// Other acceptable behaviours.
    pub alternatives: Vec<Expectation>,
}

impl PreparedCheckpoint {
    /// The checkpoint `id` with `request` frozen: its canonical bytes ([`request_bytes`]) and
    /// their digest.
    pub fn new(
        id: String,
        request: PlanRequest,
        expect: Expectation,
        alternatives: Vec<Expectation>,
    ) -> PreparedCheckpoint {
        let bytes = request_bytes(&request);
        PreparedCheckpoint {
            id,
            request_digest: Digest::of(&bytes),
            request_bytes: bytes,
            request,
            expect,
            alternatives,
        }
    }
}

/// An episode or a counterexample bundle, ready to run.
#[derive(Clone, Debug)]
pub struct Unit {
    /// Episode id or bundle id.
    pub id: String,
    /// File name relative to the corpus directory.
    pub file: String,
    /// Case tags.
    pub cases: Vec<String>,
    /// Checkpoints in time order.
    pub checkpoints: Vec<PreparedCheckpoint>,
}

/// Canonical request bytes: compact JSON of the typed request.
pub fn request_bytes(req: &PlanRequest) -> Vec<u8> {
    serde_json::to_vec(req).unwrap_or_default()
}

/// A deterministic slice of a corpus: shard `k` of `n` (1-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// This shard, `1..=n`.
    pub k: u32,
    /// Number of shards.
    pub n: u32,
}

impl Shard {
    /// Parses `K/N` with `1 ≤ K ≤ N`.
    pub fn parse(text: &str) -> Option<Shard> {
        let (k, n) = text.split_once('/')?;
        let k: u32 = k.trim().parse().ok()?;
        let n: u32 = n.trim().parse().ok()?;
        (k >= 1 && n >= 1 && k <= n).then_some(Shard { k, n })
    }

    /// Whether the unit with this id belongs to the shard. Assignment depends only on the id
    /// (sha256 of it, modulo `n`), so adding an episode never moves another one.
    pub fn holds(&self, id: &str) -> bool {
        let h = Digest::of(id.as_bytes());
        let mut b = [0u8; 8];
        b.copy_from_slice(h.bytes().get(..8).unwrap_or(&[0; 8]));
        u64::from_be_bytes(b) % u64::from(self.n.max(1)) == u64::from(self.k.saturating_sub(1))
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}
