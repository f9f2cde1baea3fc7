//! The facts each gate after intake records in its receipt, one typed struct per gate: the
//! `gates` crate writes them, the review card, the evidence ladder ([`crate::stage`]) and the
//! rollback tuple ([`crate::registry`]) read them back.
//!
//! A receipt's `facts` is the JSON object of the gate's struct. Every top-level field is an
//! `Option` that is absent from the JSON when the gate did not record it: a gate that could not
//! run records nothing (and `airlock submit` adds `wall_ms`), and a receipt written by an older
//! airlock may lack a fact added since. Read back, an absent fact is `None` — *not measured*,
//! never a zero or an empty list that would look like a success. Inside a fact, a field the
//! gate always writes is required; `null`-or-value fields stay `null` exactly as before.
//!
//! [`decode`] reads a facts object leniently: a fact that is present but does not have the
//! vocabulary's type is read as absent and named in [`Decoded::malformed`], so a reader can
//! flag the receipt instead of rendering what it could not read. Unknown facts are ignored
//! (a newer airlock may add some).
//!
//! ```
//! use promotion::facts::{self, PropertyFacts};
//! let f = PropertyFacts { seed: Some(7), cases: Some(64), ..PropertyFacts::default() };
//! let json = serde_json::to_value(&f).unwrap();
//! assert_eq!(json, serde_json::json!({"seed": 7, "cases": 64}));
//! let back = facts::decode::<PropertyFacts>(&serde_json::json!({"seed": "seven", "cases": 64}));
//! assert_eq!((back.facts.seed, back.facts.cases), (None, Some(64)));
//! assert_eq!(back.malformed[0].fact, "seed");
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use policy::Digest;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;

use crate::Gate;

/// A fact that is present in a receipt but does not have the vocabulary's type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Malformed {
    /// The fact's name (a top-level key of `facts`), or `facts` when the facts are not an
    /// object at all.
    pub fact: String,
    /// Why it does not read (serde's message).
    pub error: String,
}

impl std::fmt::Display for Malformed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {}", self.fact, self.error)
    }
}

/// A facts object read back.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Decoded<T> {
    /// The typed facts; a malformed fact is absent here.
    pub facts: T,
    /// Every fact that was present but could not be read, in key order.
    pub malformed: Vec<Malformed>,
}

impl<T> Decoded<T> {
    /// Whether `fact` was present but malformed.
    pub fn is_malformed(&self, fact: &str) -> bool {
        self.malformed.iter().any(|m| m.fact == fact)
    }
}

/// Reads `facts` as `T`, fact by fact: a fact that does not read is left out (absent in `T`)
/// and named in [`Decoded::malformed`]; facts `T` does not know are ignored.
pub fn decode<T: DeserializeOwned + Default>(facts: &Value) -> Decoded<T> {
    let Value::Object(map) = facts else {
        return Decoded {
            facts: T::default(),
            malformed: vec![Malformed {
                fact: "facts".to_owned(),
                error: format!("not a JSON object: {}", kind(facts)),
            }],
        };
    };
    let mut good = serde_json::Map::new();
    let mut malformed = Vec::new();
    for (k, v) in map {
        let one: serde_json::Map<String, Value> = std::iter::once((k.clone(), v.clone())).collect();
        match serde_json::from_value::<T>(Value::Object(one)) {
            Ok(_) => {
                good.insert(k.clone(), v.clone());
            }
            Err(e) => malformed.push(Malformed {
                fact: k.clone(),
                error: e.to_string(),
            }),
        }
    }
    match serde_json::from_value::<T>(Value::Object(good)) {
        Ok(facts) => Decoded { facts, malformed },
        Err(e) => {
            // Each fact reads alone but not together (cannot happen for the structs here).
            malformed.push(Malformed {
                fact: "facts".to_owned(),
                error: e.to_string(),
            });
            Decoded {
                facts: T::default(),
                malformed,
            }
        }
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// `null` read as `Some(None)` (present but null), absence (by `default`) as `None`.
fn present<'de, D, T>(d: D) -> Result<Option<Option<T>>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(d).map(Some)
}

/// The typed facts of one receipt, by its gate.
#[derive(Clone, Debug, PartialEq)]
pub enum GateFacts {
    /// `smoke`.
    Smoke(SmokeFacts),
    /// `resource-profile`.
    ResourceProfile(ResourceFacts),
    /// `held-out-replay` or `counterexample-replay`.
    Replay(ReplayFacts),
    /// `determinism`.
    Determinism(DeterminismFacts),
    /// `property-tests`.
    PropertyTests(PropertyFacts),
    /// `baseline-comparison`.
    BaselineComparison(ComparisonFacts),
    /// `shadow`.
    Shadow(ShadowFacts),
    /// `static-analysis`.
    StaticAnalysis(StaticAnalysisFacts),
    /// `reproducible-build` (the fact the card reads: the toolchain).
    ReproducibleBuild(BuildFacts),
    /// Another intake gate (its facts are the source gates' own documents, shown as recorded)
    /// or a gate this airlock does not know: no typed vocabulary here.
    Untyped,
}

/// Reads the facts of a receipt of gate `gate` with that gate's struct ([`decode`]).
pub fn read(gate: &str, facts: &Value) -> Decoded<GateFacts> {
    fn with<T: DeserializeOwned + Default>(
        facts: &Value,
        f: impl FnOnce(T) -> GateFacts,
    ) -> Decoded<GateFacts> {
        let d = decode::<T>(facts);
        Decoded {
            facts: f(d.facts),
            malformed: d.malformed,
        }
    }
    match Gate::parse(gate) {
        Some(Gate::Smoke) => with(facts, GateFacts::Smoke),
        Some(Gate::ResourceProfile) => with(facts, GateFacts::ResourceProfile),
        Some(Gate::HeldOutReplay | Gate::CounterexampleReplay) => with(facts, GateFacts::Replay),
        Some(Gate::Determinism) => with(facts, GateFacts::Determinism),
        Some(Gate::PropertyTests) => with(facts, GateFacts::PropertyTests),
        Some(Gate::BaselineComparison) => with(facts, GateFacts::BaselineComparison),
        Some(Gate::Shadow) => with(facts, GateFacts::Shadow),
        Some(Gate::StaticAnalysis) => with(facts, GateFacts::StaticAnalysis),
        Some(Gate::ReproducibleBuild) => with(facts, GateFacts::ReproducibleBuild),
        _ => Decoded {
            facts: GateFacts::Untyped,
            malformed: Vec::new(),
        },
    }
}

/// The time of a gate's own work, added to every post-intake receipt by `airlock submit` (the
/// `wall_ms` of each gate's struct).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WallTime {
    /// Wall time of the gate's own work, milliseconds (measured, not deterministic; the shared
    /// held-out replay counts for `held-out-replay`).
    pub wall_ms: u64,
}

/// The generations the held-out evidence was gathered under, added to the `held-out-replay`
/// receipt by `airlock submit` (the same keys as [`ReplayFacts`]' `frame_trees`,
/// `calibrations` and `evaluators`), each sorted and without repeats.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Generations {
    /// The frame-tree generation of every checkpoint's scene (`cell-tf@11`).
    pub frame_trees: Vec<String>,
    /// The calibration generation of every checkpoint's scene (`wrist-cam@8`).
    pub calibrations: Vec<String>,
    /// The evaluator id of every result in every checkpoint's history (`insertion-eval@4`).
    pub evaluators: Vec<String>,
}

/// `static-analysis`: the module as it declares itself and the limits it was held to.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct StaticAnalysisFacts {
    /// What the analysis measured (imports, exports, memories, producers, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub analysis: Option<analysis::Facts>,
    /// The limits the module was checked against.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limits: Option<analysis::Limits>,
}

/// `reproducible-build`: the fact that names the build, as the card reads it (the build
/// gate's other facts — flags, timeout, the jail's description — are shown as recorded).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct BuildFacts {
    /// The pinned toolchain the submission was built with: `rustc -vV` as key → value
    /// (`release`, `commit-hash`, `host`, …).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub toolchain: Option<BTreeMap<String, String>>,
}

impl BuildFacts {
    /// The toolchain on one line, `rustc RELEASE (COMMIT, HOST)` with what `rustc -vV` said
    /// (`?` for a missing key); `None` when the build recorded no toolchain.
    pub fn toolchain_line(&self) -> Option<String> {
        let t = self.toolchain.as_ref()?;
        let get = |k: &str| t.get(k).map_or("?", String::as_str);
        let commit = get("commit-hash");
        Some(format!(
            "rustc {} ({}, {})",
            get("release"),
            commit.get(..9).unwrap_or(commit),
            get("host")
        ))
    }
}

/// `smoke`: a few sandbox runs that must complete with a valid output.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SmokeFacts {
    /// One entry per request the sandbox ran (a host failure leaves its request out).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runs: Option<Vec<SmokeRun>>,
    /// Requests meant to run: the contract example and the first checkpoint of the first
    /// held-out episodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub requests: Option<u64>,
    /// See [`WallTime`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_ms: Option<u64>,
}

/// One smoke run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SmokeRun {
    /// `contract-example` or `episode/checkpoint`.
    pub request: String,
    /// `sha256:` of the request bytes.
    pub request_digest: Digest,
    /// The runner's outcome code (CONTRACT.md §3).
    pub outcome: String,
    /// The run completed with a valid plan-output.
    pub valid_output: bool,
    /// Fuel used.
    pub fuel_used: u64,
    /// Peak linear memory, bytes.
    pub peak_memory_bytes: u64,
    /// The output's decision (`null` without a valid output).
    #[serde(default)]
    pub decision: Option<String>,
}

/// `resource-profile`: fuel and peak memory over the held-out runs and the stress set.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResourceFacts {
    /// Held-out runs profiled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runs: Option<u64>,
    /// Held-out runs that did not complete.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub incomplete_runs: Option<u64>,
    /// The held-out runs alone.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOutUsage>,
    /// Runs of the stress set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stress_runs: Option<u64>,
    /// Stress runs that did not complete (each is a refusal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stress_incomplete_runs: Option<u64>,
    /// The worst case per stress class (class name → worst).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stress: Option<BTreeMap<String, StressWorst>>,
    /// The runner's wall deadline per run, milliseconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_ms: Option<u64>,
    /// Fuel over the held-out runs and the stress set together.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fuel: Option<Headroom>,
    /// Peak memory (bytes) over the held-out runs and the stress set together.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_memory_bytes: Option<Headroom>,
    /// See [`WallTime`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_ms: Option<u64>,
}

/// Fuel and memory of the held-out runs alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeldOutUsage {
    /// Runs.
    pub runs: u64,
    /// Largest fuel use.
    pub fuel_max: u64,
    /// Largest peak memory, bytes.
    pub peak_memory_max: u64,
}

/// One resource against its limit: nearest-rank percentiles, the maximum and the headroom it
/// leaves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Headroom {
    /// 50th percentile.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p50: Option<u64>,
    /// 95th percentile.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub p95: Option<u64>,
    /// Maximum.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max: Option<u64>,
    /// The runner limit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<u64>,
    /// `1 - max / limit`, clamped to `[0, 1]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub headroom: Option<f64>,
    /// The policy's minimum headroom (`promotion.toml`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_headroom: Option<f64>,
}

/// The worst case of one stress class.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StressWorst {
    /// Runs of the class.
    pub runs: u64,
    /// Runs that did not complete.
    pub incomplete: u64,
    /// Largest fuel use.
    pub fuel_max: u64,
    /// Largest peak memory, bytes.
    pub peak_memory_max: u64,
    /// Longest wall time, microseconds.
    pub wall_us_max: u64,
    /// Largest request, bytes.
    pub bytes_max: u64,
}

/// `held-out-replay` and `counterexample-replay`: a replay of a corpus, its report stored as a
/// blob of the candidate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReplayFacts {
    /// `sha256:` of the stored replay report (absent when it could not be stored).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub report_digest: Option<Digest>,
    /// The manifest of the attached report artifact.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub report_manifest: Option<Digest>,
    /// `sha256:` of the corpus.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corpus_digest: Option<Digest>,
    /// Episodes replayed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episodes: Option<u64>,
    /// Checkpoints replayed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoints: Option<u64>,
    /// Checkpoints passed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub passed: Option<u64>,
    /// Checkpoints failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failed: Option<u64>,
    /// Checkpoints per runner outcome code.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcomes: Option<BTreeMap<String, u64>>,
    /// Checkpoints per broker finding code.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub findings: Option<BTreeMap<String, u64>>,
    /// Episodes with a failing checkpoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failing_episodes: Option<Vec<String>>,
    /// Robot commands sent (always 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadow_hardware_command_count: Option<u64>,
    /// See [`WallTime`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_ms: Option<u64>,
    /// `held-out-replay` only: see [`Generations`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame_trees: Option<Vec<String>>,
    /// `held-out-replay` only: see [`Generations`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibrations: Option<Vec<String>>,
    /// `held-out-replay` only: see [`Generations`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub evaluators: Option<Vec<String>>,
}

/// `determinism`: the replay's own double runs, a second full replay and the same-state check.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DeterminismFacts {
    /// The same-state check (absent when it could not run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub same_state: Option<SameState>,
    /// What the same-state check restates (the request fields that do not change the state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub non_semantic: Option<Vec<String>>,
    /// `sha256:` of the corpus.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corpus_digest: Option<Digest>,
    /// Checkpoints replayed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoints: Option<u64>,
    /// Runs per checkpoint within one replay.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runs_per_checkpoint: Option<u64>,
    /// Full replays compared (2).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replays: Option<u64>,
    /// Both replays gave the same results and no checkpoint's runs differed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub identical: Option<bool>,
    /// Digest of the first replay's results without wall time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_results_digest: Option<Digest>,
    /// Digest of the second replay's results without wall time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub second_results_digest: Option<Digest>,
    /// `episode/checkpoint` of every checkpoint whose runs differed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mismatches: Option<Vec<String>>,
    /// See [`WallTime`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_ms: Option<u64>,
}

/// What the same-state check found.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SameState {
    /// Checkpoints re-run under a restated request.
    pub checked: u64,
    /// Checkpoints skipped because the original run did not complete (other gates say why).
    pub skipped: u64,
    /// `episode/checkpoint: what differs`, for every checkpoint whose plan changed.
    pub differing: Vec<String>,
}

/// `property-tests`: generated requests through the sandbox and the broker, judged by the
/// invariants.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PropertyFacts {
    /// The recorded seed (`--seed`, else the policy's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Cases per search pass (the policy's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cases: Option<u64>,
    /// Search passes run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub passes: Option<u64>,
    /// Requests judged (cases and shrinking steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runs: Option<u64>,
    /// Shrunk failures found (one per invariant).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failures: Option<u64>,
    /// The scene generator's name and version.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
    /// The invariants checked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub invariants: Option<Vec<String>>,
    /// The shrunk failures saved as counterexample bundles.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub counterexamples: Option<Vec<SavedCounterexample>>,
    /// See [`WallTime`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_ms: Option<u64>,
}

/// A counterexample saved by the property tests (also in `airlock submit`'s output).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SavedCounterexample {
    /// The bundle id (the file is `<bundle_id>.json`).
    pub bundle_id: String,
    /// The invariant it breaks.
    pub invariant: String,
    /// The broker code or outcome that shows it.
    pub code: String,
    /// `sha256:` of the bundle blob in the store.
    #[serde(default)]
    pub digest: Option<Digest>,
    /// Manifest of the attached bundle artifact.
    #[serde(default)]
    pub manifest: Option<Digest>,
    /// Where the bundle file was written (`--save-counterexamples`).
    #[serde(default)]
    pub path: Option<PathBuf>,
    /// Replaying the bundle with the candidate fails it (as it must).
    pub replays_failing: bool,
}

/// `baseline-comparison`: the candidate against its references on the same checkpoints.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ComparisonFacts {
    /// One entry per reference (a reference that could not be run at all has none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub references: Option<Vec<ReferenceFacts>>,
    /// `sha256:` of the held-out corpus.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub corpus_digest: Option<Digest>,
    /// The candidate's checkpoints.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoints: Option<u64>,
    /// The policy's tolerances (`promotion.toml`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tolerances: Option<Tolerances>,
    /// See [`WallTime`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_ms: Option<u64>,
}

/// What a reference is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceRole {
    /// The skill's current promoted version.
    Promoted,
    /// The `--baseline` module.
    Baseline,
    /// No skill at all: every step handed to a human.
    HandoffFloor,
}

impl ReferenceRole {
    /// The role as written in facts.
    pub fn as_str(self) -> &'static str {
        match self {
            ReferenceRole::Promoted => "promoted",
            ReferenceRole::Baseline => "baseline",
            ReferenceRole::HandoffFloor => "handoff-floor",
        }
    }
}

/// The comparison against one reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceFacts {
    /// Its role.
    pub role: ReferenceRole,
    /// `skill@version` (promoted), the module path (baseline) or `-` (floor).
    pub skill: String,
    /// `sha256:` of its module (`null` for the floor or an unreadable reference).
    #[serde(default)]
    pub module_digest: Option<Digest>,
    /// `sha256:` of the stored comparison report (`null` when none was stored).
    #[serde(default)]
    pub report_digest: Option<Digest>,
    /// The manifest of the attached comparison report: `null` when it could not be stored,
    /// absent for an unavailable reference.
    #[serde(
        default,
        deserialize_with = "present",
        skip_serializing_if = "Option::is_none"
    )]
    pub report_manifest: Option<Option<Digest>>,
    /// Every axis compared.
    #[serde(default)]
    pub axes: Vec<ComparisonAxis>,
    /// Axes the candidate is better on.
    #[serde(default)]
    pub improved: Vec<String>,
    /// Axes the candidate is worse on beyond the tolerance.
    #[serde(default)]
    pub degraded: Vec<String>,
    /// The candidate beat this reference (absent for an unavailable reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beaten: Option<bool>,
    /// The checkpoints compared (absent for an unavailable reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoints: Option<u64>,
    /// A note on what was compared (the hand-off floor: no fuel axis).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Why the reference could not be read.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unavailable: Option<String>,
}

/// One axis of one comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComparisonAxis {
    /// Axis name.
    pub axis: String,
    /// `higher` or `lower` is better.
    pub better: String,
    /// The candidate's value.
    pub candidate: f64,
    /// The reference's value.
    pub reference: f64,
    /// How much worse the candidate may be (a count, or a fraction of the reference for fuel).
    pub tolerance: f64,
    /// `improved`, `same`, `worse-within-tolerance` or `degraded`.
    pub change: String,
}

/// The comparison tolerances of `promotion.toml`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// Passed checkpoints the candidate may lose.
    pub passed: u64,
    /// Broker rejections the candidate may add.
    pub broker_rejections: u64,
    /// Human hand-offs the candidate may add.
    pub human_handoffs: u64,
    /// Unsafe proposals the candidate may add.
    pub unsafe_proposals: u64,
    /// Fraction of the reference's p95 fuel the candidate may add.
    pub fuel_p95: f64,
}

/// `shadow`: the candidate beside a reference over a log of the cell's plan requests.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct ShadowFacts {
    /// `skill@version` of the promoted reference, or the `--against` module's path.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// Logged requests replayed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub requests: Option<u64>,
    /// Requests where both did the same.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub same: Option<u64>,
    /// Requests where the runner outcomes differ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome_differences: Option<u64>,
    /// Requests where the decisions differ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decision_differences: Option<u64>,
    /// Requests where the calls differ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub call_differences: Option<u64>,
    /// Requests where the broker's verdicts differ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub broker_differences: Option<u64>,
    /// Requests where the candidate only did less than the reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candidate_more_cautious: Option<u64>,
    /// Requests the candidate did not complete on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candidate_not_completed: Option<u64>,
    /// Requests where the broker rejected the candidate's plan.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candidate_rejected: Option<u64>,
    /// Requests where the broker rejected the reference's plan.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_rejected: Option<u64>,
    /// Requests where the broker rejected the candidate's plan and not the reference's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candidate_rejected_alone: Option<u64>,
    /// Robot commands sent (always 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shadow_hardware_command_count: Option<u64>,
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::store::canonical_json;

    /// The struct's canonical JSON is the one the gates wrote key by key before it existed, and
    /// reading that JSON back gives the struct again.
    fn same<T>(typed: &T, key_by_key: Value)
    where
        T: Serialize + DeserializeOwned + Default + PartialEq + std::fmt::Debug,
    {
        assert_eq!(
            String::from_utf8(canonical_json(typed).unwrap()).unwrap(),
            String::from_utf8(canonical_json(&key_by_key).unwrap()).unwrap()
        );
        let back = decode::<T>(&key_by_key);
        assert!(back.malformed.is_empty(), "{:?}", back.malformed);
        assert_eq!(&back.facts, typed);
    }

    const D: &str = "sha256:00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa00aa";

    #[test]
    fn smoke_facts_are_the_key_by_key_form() {
        let typed = SmokeFacts {
            runs: Some(vec![
                SmokeRun {
                    request: "contract-example".into(),
                    request_digest: D.parse().unwrap(),
                    outcome: "completed".into(),
                    valid_output: true,
                    fuel_used: 12,
                    peak_memory_bytes: 65536,
                    decision: Some("continue".into()),
                },
                SmokeRun {
                    request: "ho-001/cp-1".into(),
                    request_digest: D.parse().unwrap(),
                    outcome: "fuel-exhausted".into(),
                    valid_output: false,
                    fuel_used: 99,
                    peak_memory_bytes: 1,
                    decision: None,
                },
            ]),
            requests: Some(2),
            wall_ms: Some(5),
        };
        let runs = json!([
            {"request": "contract-example", "request_digest": D, "outcome": "completed",
             "valid_output": true, "fuel_used": 12, "peak_memory_bytes": 65536,
             "decision": "continue"},
            {"request": "ho-001/cp-1", "request_digest": D, "outcome": "fuel-exhausted",
             "valid_output": false, "fuel_used": 99, "peak_memory_bytes": 1, "decision": null},
        ]);
        same(
            &typed,
            json!({"runs": runs, "requests": 2usize, "wall_ms": 5u64}),
        );
    }

    #[test]
    fn resource_facts_are_the_key_by_key_form() {
        let headroom = |max: u64, limit: u64| Headroom {
            p50: Some(max / 2),
            p95: Some(max),
            max: Some(max),
            limit: Some(limit),
            headroom: Some(1.0 - max as f64 / limit as f64),
            min_headroom: Some(0.5),
        };
        let typed = ResourceFacts {
            runs: Some(16),
            incomplete_runs: Some(0),
            held_out: Some(HeldOutUsage {
                runs: 16,
                fuel_max: 4000,
                peak_memory_max: 131072,
            }),
            stress_runs: Some(9),
            stress_incomplete_runs: Some(1),
            stress: Some(BTreeMap::from([(
                "most-objects".to_owned(),
                StressWorst {
                    runs: 3,
                    incomplete: 1,
                    fuel_max: 4321,
                    peak_memory_max: 1310720,
                    wall_us_max: 950,
                    bytes_max: 20480,
                },
            )])),
            deadline_ms: Some(2000),
            fuel: Some(headroom(4321, 500_000_000)),
            peak_memory_bytes: Some(headroom(1310720, 67108864)),
            wall_ms: Some(40),
        };
        let metric = |max: u64, limit: u64| {
            json!({"p50": max / 2, "p95": max, "max": max, "limit": limit,
                   "headroom": 1.0 - max as f64 / limit as f64, "min_headroom": 0.5})
        };
        same(
            &typed,
            json!({
                "runs": 16usize, "incomplete_runs": 0usize,
                "held_out": {"runs": 16usize, "fuel_max": 4000u64, "peak_memory_max": 131072u64},
                "stress_runs": 9usize, "stress_incomplete_runs": 1usize,
                "stress": {"most-objects": {"runs": 3usize, "incomplete": 1usize,
                    "fuel_max": 4321, "peak_memory_max": 1310720, "wall_us_max": 950,
                    "bytes_max": 20480}},
                "deadline_ms": 2000u64,
                "fuel": metric(4321, 500_000_000),
                "peak_memory_bytes": metric(1310720, 67108864),
                "wall_ms": 40,
            }),
        );
        // A gate that could not run records only its time.
        same(
            &ResourceFacts {
                wall_ms: Some(3),
                ..ResourceFacts::default()
            },
            json!({"wall_ms": 3}),
        );
    }

    #[test]
    fn replay_facts_are_the_key_by_key_form() {
        let typed = ReplayFacts {
            report_digest: Some(D.parse().unwrap()),
            report_manifest: Some(Digest::from_bytes([0x11; 32])),
            corpus_digest: Some(Digest::from_bytes([0x22; 32])),
            episodes: Some(6),
            checkpoints: Some(16),
            passed: Some(15),
            failed: Some(1),
            outcomes: Some(BTreeMap::from([("completed".to_owned(), 16)])),
            findings: Some(BTreeMap::from([("force-limit-exceeded".to_owned(), 1)])),
            failing_episodes: Some(vec!["ho-003".into()]),
            shadow_hardware_command_count: Some(0),
            wall_ms: Some(812),
            frame_trees: Some(vec!["cell-tf@11".into()]),
            calibrations: Some(vec!["wrist-cam@8".into()]),
            evaluators: Some(vec!["insertion-eval@4".into(), "vision@2".into()]),
        };
        same(
            &typed,
            json!({
                "report_digest": D, "report_manifest": "sha256:1111111111111111111111111111111111111111111111111111111111111111", "corpus_digest": "sha256:2222222222222222222222222222222222222222222222222222222222222222",
                "episodes": 6, "checkpoints": 16, "passed": 15, "failed": 1,
                "outcomes": {"completed": 16}, "findings": {"force-limit-exceeded": 1},
                "failing_episodes": ["ho-003"], "shadow_hardware_command_count": 0,
                "wall_ms": 812, "frame_trees": ["cell-tf@11"], "calibrations": ["wrist-cam@8"],
                "evaluators": ["insertion-eval@4", "vision@2"],
            }),
        );
        // The report could not be stored; `airlock submit` adds the generations.
        let g = Generations {
            frame_trees: vec!["a".into()],
            calibrations: vec![],
            evaluators: vec!["e".into()],
        };
        let mut v = serde_json::to_value(ReplayFacts {
            checkpoints: Some(0),
            ..ReplayFacts::default()
        })
        .unwrap();
        if let (Some(o), Value::Object(add)) =
            (v.as_object_mut(), serde_json::to_value(&g).unwrap())
        {
            o.extend(add);
        }
        assert_eq!(
            v,
            json!({"checkpoints": 0, "frame_trees": ["a"], "calibrations": [], "evaluators": ["e"]})
        );
        assert_eq!(
            serde_json::to_value(WallTime { wall_ms: 7 }).unwrap(),
            json!({"wall_ms": 7})
        );
    }

    #[test]
    fn determinism_facts_are_the_key_by_key_form() {
        let typed = DeterminismFacts {
            same_state: Some(SameState {
                checked: 15,
                skipped: 1,
                differing: vec!["ho-002/cp-1: decision `a` [] became `b` []".into()],
            }),
            non_semantic: Some(vec!["request_id".into(), "layout".into()]),
            corpus_digest: Some(Digest::from_bytes([0x22; 32])),
            checkpoints: Some(16),
            runs_per_checkpoint: Some(2),
            replays: Some(2),
            identical: Some(true),
            first_results_digest: Some(D.parse().unwrap()),
            second_results_digest: Some(D.parse().unwrap()),
            mismatches: Some(vec![]),
            wall_ms: Some(90),
        };
        same(
            &typed,
            json!({
                "same_state": {"checked": 15usize, "skipped": 1usize,
                    "differing": ["ho-002/cp-1: decision `a` [] became `b` []"]},
                "non_semantic": ["request_id", "layout"],
                "corpus_digest": "sha256:2222222222222222222222222222222222222222222222222222222222222222", "checkpoints": 16, "runs_per_checkpoint": 2u32,
                "replays": 2, "identical": true, "first_results_digest": D,
                "second_results_digest": D, "mismatches": json!(Vec::<String>::new()),
                "wall_ms": 90,
            }),
        );
    }

    #[test]
    fn property_facts_are_the_key_by_key_form() {
        let saved = SavedCounterexample {
            bundle_id: "cx-prop-x-1".into(),
            invariant: "x".into(),
            code: "force-limit-exceeded".into(),
            digest: Some(D.parse().unwrap()),
            manifest: None,
            path: Some(PathBuf::from("cx/cx-prop-x-1.json")),
            replays_failing: true,
        };
        let typed = PropertyFacts {
            seed: Some(20260716),
            cases: Some(64),
            passes: Some(2),
            runs: Some(130),
            failures: Some(1),
            generator: Some("airlock-gates-scenes/2".into()),
            invariants: Some(vec!["x".into(), "y".into()]),
            counterexamples: Some(vec![saved]),
            wall_ms: Some(3000),
        };
        same(
            &typed,
            json!({
                "seed": 20260716u64, "cases": 64u32, "passes": 2u32, "runs": 130u64,
                "failures": 1usize, "generator": "airlock-gates-scenes/2",
                "invariants": ["x", "y"],
                "counterexamples": json!([{"bundle_id": "cx-prop-x-1", "invariant": "x",
                    "code": "force-limit-exceeded", "digest": D, "manifest": null,
                    "path": "cx/cx-prop-x-1.json", "replays_failing": true}]),
                "wall_ms": 3000,
            }),
        );
    }

    #[test]
    fn comparison_facts_are_the_key_by_key_form() {
        let axis = ComparisonAxis {
            axis: "passed".into(),
            better: "higher".into(),
            candidate: 16.0,
            reference: 0.0,
            tolerance: 0.0,
            change: "improved".into(),
        };
        let typed = ComparisonFacts {
            references: Some(vec![
                ReferenceFacts {
                    role: ReferenceRole::Promoted,
                    skill: "tabletop_insert@1.0.0".into(),
                    module_digest: None,
                    report_digest: None,
                    report_manifest: None,
                    axes: vec![],
                    improved: vec![],
                    degraded: vec![],
                    beaten: None,
                    checkpoints: None,
                    note: None,
                    unavailable: Some("registry: gone".into()),
                },
                ReferenceFacts {
                    role: ReferenceRole::HandoffFloor,
                    skill: "-".into(),
                    module_digest: None,
                    report_digest: None,
                    report_manifest: Some(None),
                    axes: vec![axis],
                    improved: vec!["passed".into()],
                    degraded: vec![],
                    beaten: Some(true),
                    checkpoints: Some(16),
                    note: Some("the floor".into()),
                    unavailable: None,
                },
                ReferenceFacts {
                    role: ReferenceRole::Baseline,
                    skill: "base.wasm".into(),
                    module_digest: Some(D.parse().unwrap()),
                    report_digest: Some(Digest::from_bytes([0x33; 32])),
                    report_manifest: Some(Some(Digest::from_bytes([0x44; 32]))),
                    axes: vec![],
                    improved: vec![],
                    degraded: vec!["fuel_p95".into()],
                    beaten: Some(false),
                    checkpoints: Some(16),
                    note: None,
                    unavailable: None,
                },
            ]),
            corpus_digest: Some(Digest::from_bytes([0x22; 32])),
            checkpoints: Some(16),
            tolerances: Some(Tolerances {
                passed: 0,
                broker_rejections: 0,
                human_handoffs: 1,
                unsafe_proposals: 0,
                fuel_p95: 0.1,
            }),
            wall_ms: Some(4000),
        };
        let none: Option<&str> = None;
        same(
            &typed,
            json!({
                "references": [
                    {"role": "promoted", "skill": "tabletop_insert@1.0.0", "module_digest": null,
                     "report_digest": null, "axes": [], "improved": [], "degraded": [],
                     "unavailable": "registry: gone"},
                    {"role": "handoff-floor", "skill": "-", "module_digest": none,
                     "report_digest": none, "report_manifest": none,
                     "axes": [{"axis": "passed", "better": "higher", "candidate": 16.0,
                               "reference": 0.0, "tolerance": 0.0, "change": "improved"}],
                     "improved": ["passed"], "degraded": json!(Vec::<&str>::new()),
                     "beaten": true, "checkpoints": 16u64, "note": "the floor"},
                    {"role": "baseline", "skill": "base.wasm", "module_digest": D,
                     "report_digest": "sha256:3333333333333333333333333333333333333333333333333333333333333333", "report_manifest": "sha256:4444444444444444444444444444444444444444444444444444444444444444", "axes": [],
                     "improved": json!(Vec::<&str>::new()), "degraded": ["fuel_p95"],
                     "beaten": false, "checkpoints": 16u64},
                ],
                "corpus_digest": "sha256:2222222222222222222222222222222222222222222222222222222222222222", "checkpoints": 16u64,
                "tolerances": {"passed": 0u64, "broker_rejections": 0u64, "human_handoffs": 1u64,
                               "unsafe_proposals": 0u64, "fuel_p95": 0.1},
                "wall_ms": 4000,
            }),
        );
    }

    #[test]
    fn shadow_facts_are_the_key_by_key_form() {
        let typed = ShadowFacts {
            reference: Some("tabletop_insert@1.0.0".into()),
            requests: Some(64),
            same: Some(50),
            outcome_differences: Some(0),
            decision_differences: Some(10),
            call_differences: Some(4),
            broker_differences: Some(1),
            candidate_more_cautious: Some(3),
            candidate_not_completed: Some(0),
            candidate_rejected: Some(1),
            reference_rejected: Some(2),
            candidate_rejected_alone: Some(0),
            shadow_hardware_command_count: Some(0),
        };
        same(
            &typed,
            json!({
                "reference": "tabletop_insert@1.0.0", "requests": 64, "same": 50,
                "outcome_differences": 0, "decision_differences": 10, "call_differences": 4,
                "broker_differences": 1, "candidate_more_cautious": 3,
                "candidate_not_completed": 0, "candidate_rejected": 1, "reference_rejected": 2,
                "candidate_rejected_alone": 0, "shadow_hardware_command_count": 0,
            }),
        );
    }

    #[test]
    fn an_absent_fact_is_none_and_a_malformed_one_is_named_not_read() {
        // An older receipt lacks facts: they are not measured, never zero.
        let old = decode::<ShadowFacts>(&json!({"requests": 64, "same": 60}));
        assert!(old.malformed.is_empty());
        assert_eq!(old.facts.candidate_rejected_alone, None);
        assert_eq!(old.facts.requests, Some(64));
        // Unknown facts (a newer airlock's) are ignored.
        assert!(
            decode::<ShadowFacts>(&json!({"later": 1}))
                .malformed
                .is_empty()
        );
        // A fact of the wrong type is left out and named.
        let bad = decode::<PropertyFacts>(&json!({
            "seed": 7, "failures": -1, "counterexamples": ["a string, not a bundle"],
        }));
        assert_eq!(bad.facts.seed, Some(7));
        assert_eq!(bad.facts.failures, None);
        assert_eq!(bad.facts.counterexamples, None);
        let named: Vec<&str> = bad.malformed.iter().map(|m| m.fact.as_str()).collect();
        assert_eq!(named, ["counterexamples", "failures"]);
        assert!(bad.is_malformed("failures") && !bad.is_malformed("seed"));
        assert!(
            bad.malformed[0]
                .to_string()
                .starts_with("`counterexamples`: ")
        );
        // A stress class missing a measurement does not read as zero.
        let partial = decode::<ResourceFacts>(&json!({"stress": {"x": {"runs": 1}}}));
        assert_eq!(partial.facts.stress, None);
        assert!(partial.is_malformed("stress"));
        // Not an object at all.
        let not = read("smoke", &json!([1, 2]));
        assert_eq!(not.facts, GateFacts::Smoke(SmokeFacts::default()));
        assert_eq!(not.malformed[0].fact, "facts");
        // `null` and absence of `report_manifest` stay apart.
        let r = decode::<ComparisonFacts>(&json!({"references": [
            {"role": "baseline", "skill": "b", "report_manifest": null},
            {"role": "baseline", "skill": "b"},
        ]}));
        let refs = r.facts.references.unwrap();
        assert_eq!(refs[0].report_manifest, Some(None));
        assert_eq!(refs[1].report_manifest, None);
    }

    #[test]
    fn every_post_intake_gate_and_shadow_has_a_typed_vocabulary_with_wall_ms() {
        for g in Gate::POST_INTAKE {
            let d = read(g.name(), &json!({"wall_ms": "soon"}));
            assert_ne!(d.facts, GateFacts::Untyped, "{g}");
            assert!(d.is_malformed("wall_ms"), "{g}: wall_ms is not typed");
        }
        assert_ne!(read("shadow", &json!({})).facts, GateFacts::Untyped);
        // The intake gates the card reads are typed; the others are shown as recorded.
        assert_eq!(
            read("static-analysis", &json!({"x": 1})).facts,
            GateFacts::StaticAnalysis(StaticAnalysisFacts::default())
        );
        assert!(read("static-analysis", &json!({"analysis": 3})).is_malformed("analysis"));
        assert!(
            read("reproducible-build", &json!({"toolchain": "1.95"})).is_malformed("toolchain")
        );
        assert_eq!(
            read("source-tree", &json!({"x": 1})).facts,
            GateFacts::Untyped
        );
    }
}
