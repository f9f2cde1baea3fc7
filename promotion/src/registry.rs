//! The skill registry: an append-only, hash-chained log of promotions and rollbacks.
//!
//! `registry.jsonl` at the store root holds one canonical-JSON [`Entry`] per line. Each entry
//! names the previous line's sha256 (`prev`; the first names [`GENESIS`]) and its position
//! (`seq`), so a changed, reordered or deleted line breaks the chain. `registry.head` holds the
//! sequence number and hash of the last line, so cutting lines off the end is seen too.
//!
//! Writers hold the store lock for the whole read-check-append, so concurrent promotes are
//! serialized. An append rewrites the log to a temporary file, fsyncs it and renames it over
//! `registry.jsonl` (the log is always the old one or the new one), then does the same for
//! the head. A crash between the two leaves the head one entry behind the log, which
//! [`check_chain`] accepts (and the next write repairs); a head two or more behind, or ahead,
//! is tampering.
//!
//! A version is immutable: promoting `skill@version` again, with another digest or the same,
//! is refused. A rollback never deletes: it appends an entry that makes an earlier good
//! version current and marks the version it leaves as bad; a bad version is never made
//! current again.

use std::collections::BTreeMap;
use std::io::Read;

use serde::{Deserialize, Serialize};
use time::OffsetDateTime;

use crate::PromotionError;
use crate::approval;
use crate::atomic::write_atomic;
use crate::attest::{self, open_root};
use crate::canonical::canonical_json;
use crate::clock::rfc3339;
use crate::media::KIND_ATTESTATION;
use crate::refusal::{Refusal, ReviewError};
use crate::status::CandidateStatus;
use crate::store::Store;
use crate::store_err;
use policy::Digest;

/// The log file (at the store root).
pub const LOG_FILE: &str = "registry.jsonl";
/// The head file (at the store root).
pub const HEAD_FILE: &str = "registry.head";
/// `prev` of the first entry.
pub const GENESIS: Digest = Digest::from_bytes([0; 32]);
/// The schema id of an entry.
pub const ENTRY_SCHEMA: &str = "airlock.registry-entry/v1";
/// The interface schema of a promoted planner (what it returns).
pub const PLANNER_SCHEMA_VERSION: &str = "airlock.plan-output/v1";

/// What an entry does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// A new version becomes current.
    Promote,
    /// An earlier good version becomes current again; the one it replaces is marked bad.
    Rollback,
}

/// The approval an entry rests on.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApprovalRef {
    /// The approval id.
    pub approval_id: String,
    /// Manifest digest of the approval artifact.
    pub manifest: Digest,
    /// Digest of the signed envelope blob.
    pub envelope: Digest,
    /// Who approved.
    pub reviewer: String,
    /// Risk classes approved.
    pub risk_classes: Vec<String>,
    /// When it expires.
    pub expires_at: String,
}

/// One registry line.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// Always [`ENTRY_SCHEMA`].
    pub schema: String,
    /// 0-based position in the log.
    pub seq: u64,
    /// Promote or rollback.
    pub action: Action,
    /// Skill name.
    pub skill: String,
    /// The version this entry makes current.
    pub version: String,
    /// `sha256:` of that version's module.
    pub implementation_digest: Digest,
    /// `sha256:` of that version's candidate manifest.
    pub manifest_digest: Digest,
    /// The planner interface schema.
    pub schema_version: String,
    /// The approval of the version made current.
    pub approval: ApprovalRef,
    /// Digests of that version's receipt blobs.
    pub receipts: Vec<Digest>,
    /// Manifest digests of the receipts' attestations.
    pub attestations: Vec<Digest>,
    /// The version that was current before this entry (`null` for the first).
    pub replaces: Option<String>,
    /// What a rollback from this entry's version would restore: for a promote, the version it
    /// replaces; for a rollback, the newest earlier good version (`null` when none).
    pub rollback_target: Option<String>,
    /// For a rollback: the version left, now marked bad.
    pub marked_bad: Option<String>,
    /// RFC 3339 UTC.
    pub at: String,
    /// Who did it.
    pub actor: String,
    /// sha256 of the previous line ([`GENESIS`] for the first).
    pub prev: Digest,
    /// The evidence the version made current rests on: the stage its approval names and what
    /// every stage of the ladder showed (absent on lines written before stages).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evidence: Option<crate::stage::Evidence>,
    /// What a rollback to this version restores (absent on lines written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollback_tuple: Option<RollbackTuple>,
}

/// Everything a rollback to a version restores and the conditions its evidence was gathered
/// under (the design text's rollback tuple).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollbackTuple {
    /// `name@version`.
    pub skill: String,
    /// `sha256:` of the module.
    pub implementation_digest: Digest,
    /// The planner interface schema.
    pub schema_version: String,
    /// `sha256:` of the policy set the gates ran under (their receipts' `policies` input).
    pub policies_digest: Option<Digest>,
    /// `sha256:` of the held-out corpus the replay gates ran on.
    pub corpus_digest: Option<Digest>,
    /// `sha256:` of the counterexample corpus.
    pub counterexamples_digest: Option<Digest>,
    /// `sha256:` of the request log the shadow receipt ran on, when there is one.
    pub shadow_log_digest: Option<Digest>,
    /// The cell's frame-tree generation at promotion (`cell.toml` `frame_tree`).
    pub frame_tree: String,
    /// The cell's calibration generation at promotion (`cell.toml` `calibration`).
    pub calibration: String,
    /// Whether the policies at promotion are the ones the gates ran under (when `false`, the
    /// generations above are the promotion's, not the evidence's).
    pub policies_unchanged: bool,
    /// The generations the held-out evidence was gathered under: every frame tree, calibration
    /// and evaluator id in the corpus's requests (the `held-out-replay` receipt's facts; empty
    /// when the receipt predates them).
    #[serde(default)]
    pub evidence_generations: Generations,
}

/// Frame-tree, calibration and evaluator generations.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Generations {
    /// Frame-tree generations (`cell-tf@11`).
    pub frame_trees: Vec<String>,
    /// Calibration generations (`wrist-cam@8`).
    pub calibrations: Vec<String>,
    /// Evaluator ids with their generation (`insertion-eval@4`).
    pub evaluators: Vec<String>,
}

/// The rollback tuple of candidate `c` from its receipts and the promotion's `policies`.
fn rollback_tuple(
    c: &crate::CandidateEntry,
    receipts: &[attest::StoredReceipt],
    policies: &policy::Policies,
) -> RollbackTuple {
    let input = |gate: crate::Gate, key: &str| {
        receipts
            .iter()
            .rev()
            .find(|r| r.receipt.gate.name == gate.name())
            .and_then(|r| r.receipt.inputs.get(key).copied())
    };
    let held_out = receipts
        .iter()
        .rev()
        .find(|r| r.receipt.gate.name == crate::Gate::HeldOutReplay.name())
        .map(|r| crate::facts::decode::<crate::facts::ReplayFacts>(&r.receipt.facts).facts)
        .unwrap_or_default();
    let policies_digest = input(crate::Gate::PropertyTests, "policies")
        .or_else(|| input(crate::Gate::StaticAnalysis, "policies"));
    RollbackTuple {
        skill: format!("{}@{}", c.skill_name, c.skill_version),
        implementation_digest: c.module_digest,
        schema_version: PLANNER_SCHEMA_VERSION.to_owned(),
        policies_unchanged: policies_digest == Some(policies.digest),
        policies_digest,
        corpus_digest: input(crate::Gate::HeldOutReplay, "corpus"),
        counterexamples_digest: input(crate::Gate::CounterexampleReplay, "corpus"),
        shadow_log_digest: input(crate::Gate::Shadow, "log"),
        frame_tree: policies.cell.frame_tree.clone(),
        calibration: policies.cell.calibration.clone(),
        evidence_generations: Generations {
            frame_trees: held_out.frame_trees.unwrap_or_default(),
            calibrations: held_out.calibrations.unwrap_or_default(),
            evaluators: held_out.evaluators.unwrap_or_default(),
        },
    }
}

impl Entry {
    /// `name@version` made current.
    pub fn id(&self) -> String {
        format!("{}@{}", self.skill, self.version)
    }
}

/// The head record.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Head {
    /// `seq` of the last entry.
    pub seq: u64,
    /// sha256 of the last line, as written in the file: text, not a parsed [`Digest`], so
    /// that a tampered head still reads and [`check_chain`] names what is wrong with it.
    pub hash: String,
}

/// The log as read: raw lines and parsed entries.
#[derive(Clone, Debug, Default)]
pub struct Log {
    /// Each line's bytes (without the newline).
    pub lines: Vec<Vec<u8>>,
    /// The head file, when present.
    pub head: Option<Head>,
}

/// A problem with the chain, naming the first bad line (1-based).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, thiserror::Error)]
#[error("registry line {line}: {message}")]
pub struct ChainError {
    /// 1-based line of `registry.jsonl` (0: the head file).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// Reads `registry.jsonl` and `registry.head` (both may be absent).
pub fn read_log(store: &Store) -> Result<Log, PromotionError> {
    let dir = open_root(store)?;
    let mut log = Log::default();
    if dir.exists(LOG_FILE) {
        let mut bytes = Vec::new();
        dir.open(LOG_FILE)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(attest::io_err("cannot read `registry.jsonl`"))?;
        log.lines = bytes
            .split(|b| *b == b'\n')
            .filter(|l| !l.is_empty())
            .map(<[u8]>::to_vec)
            .collect();
    }
    if dir.exists(HEAD_FILE) {
        let mut bytes = Vec::new();
        dir.open(HEAD_FILE)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(attest::io_err("cannot read `registry.head`"))?;
        log.head = Some(
            serde_json::from_slice(&bytes)
                .map_err(|e| store_err(format!("`registry.head` is not a head record: {e}")))?,
        );
    }
    Ok(log)
}

/// Checks the chain: every line parses as canonical JSON, `seq` counts from 0, `prev` is the
/// previous line's hash, and the head names the last line (or, after an interrupted write, the
/// one before it). Returns the entries, and whether the head lags.
pub fn check_chain(log: &Log) -> Result<(Vec<Entry>, bool), ChainError> {
    let mut entries = Vec::with_capacity(log.lines.len());
    let mut prev = GENESIS;
    let mut hashes = Vec::with_capacity(log.lines.len());
    for (i, line) in log.lines.iter().enumerate() {
        let n = i + 1;
        let bad = |message: String| ChainError { line: n, message };
        let e: Entry =
            serde_json::from_slice(line).map_err(|e| bad(format!("not a registry entry: {e}")))?;
        let canonical = canonical_json(&e).map_err(|e| bad(format!("cannot encode: {e}")))?;
        if &canonical != line {
            return Err(bad("not in canonical form (edited by hand?)".to_owned()));
        }
        if e.schema != ENTRY_SCHEMA {
            return Err(bad(format!(
                "schema `{}` is not `{ENTRY_SCHEMA}`",
                e.schema
            )));
        }
        if e.seq != i as u64 {
            return Err(bad(format!(
                "seq {} where {i} belongs (a line was moved or deleted)",
                e.seq
            )));
        }
        if e.prev != prev {
            return Err(bad(format!(
                "prev `{}` is not the hash of the line before (`{prev}`)",
                e.prev
            )));
        }
        prev = Digest::of(line);
        hashes.push(prev);
        entries.push(e);
    }
    let head_bad = |message: String| ChainError { line: 0, message };
    let lags = match (&log.head, hashes.len()) {
        (None, 0) => false,
        (None, n) => {
            // Only the very first append can crash between log and head.
            if n == 1 {
                true
            } else {
                return Err(head_bad(format!(
                    "`registry.head` is missing but the log has {n} entries"
                )));
            }
        }
        (Some(h), n) => {
            let at = |k: usize| hashes.get(k).is_some_and(|d: &Digest| *d == h.hash);
            if n > 0 && h.seq == (n - 1) as u64 && at(n - 1) {
                false
            } else if n > 1 && h.seq == (n - 2) as u64 && at(n - 2) {
                true
            } else if (h.seq as usize) >= n {
                return Err(head_bad(format!(
                    "`registry.head` names entry {} but the log ends at {n} entries (lines were cut off the end)",
                    h.seq + 1
                )));
            } else {
                return Err(head_bad(format!(
                    "`registry.head` names entry {} with hash `{}`, which is not that line's hash",
                    h.seq + 1,
                    h.hash
                )));
            }
        }
    };
    Ok((entries, lags))
}

/// One skill's state, folded from the log.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SkillState {
    /// The current version.
    pub current: Option<String>,
    /// Every promoted version (in promote order) with its promote entry's seq.
    pub promoted: Vec<(String, u64)>,
    /// Versions marked bad by a rollback.
    pub bad: Vec<String>,
    /// The current version after each entry, oldest first.
    pub history: Vec<String>,
}

/// The state of every skill after `entries`.
pub fn fold(entries: &[Entry]) -> BTreeMap<String, SkillState> {
    let mut out: BTreeMap<String, SkillState> = BTreeMap::new();
    for e in entries {
        let s = out.entry(e.skill.clone()).or_default();
        if e.action == Action::Promote {
            s.promoted.push((e.version.clone(), e.seq));
        }
        if let Some(b) = &e.marked_bad
            && !s.bad.contains(b)
        {
            s.bad.push(b.clone());
        }
        s.current = Some(e.version.clone());
        s.history.push(e.version.clone());
    }
    out
}

impl SkillState {
    /// The newest earlier current version that is good and not `except`.
    fn fallback(&self, except: &str) -> Option<String> {
        self.history
            .iter()
            .rev()
            .find(|v| v.as_str() != except && !self.bad.contains(v))
            .cloned()
    }
}

/// What promote or rollback appended.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Appended {
    /// The entry.
    pub entry: Entry,
    /// sha256 of its line.
    pub hash: Digest,
}

fn chain_refusal(e: ChainError) -> ReviewError {
    Refusal::new(
        "registry-tampered",
        format!("the registry does not verify: {e}"),
    )
    .into()
}

/// Appends `make(entries)` under the store lock. `make` refuses or builds the entry (without
/// `seq`/`prev`, which are filled in here).
fn append(
    store: &Store,
    make: impl FnOnce(&[Entry]) -> Result<Entry, ReviewError>,
) -> Result<Appended, ReviewError> {
    let _lock = store.lock()?;
    let log = read_log(store)?;
    let (entries, lags) = check_chain(&log).map_err(chain_refusal)?;
    let mut entry = make(&entries)?;
    let dir = open_root(store)?;
    if lags && let (Some(last), Some(e)) = (log.lines.last(), entries.last()) {
        // An interrupted append left the head one entry behind the log. Bring it up to the
        // last line before appending: the head may lag by one entry, never by two (a kill
        // between this append's log and head writes must still leave a verifiable store).
        write_head(&dir, e.seq, &Digest::of(last))?;
    }
    entry.seq = entries.len() as u64;
    entry.prev = log.lines.last().map(|l| Digest::of(l)).unwrap_or(GENESIS);
    let line =
        canonical_json(&entry).map_err(|e| store_err(format!("cannot encode entry: {e}")))?;
    let hash = Digest::of(&line);
    let mut bytes = Vec::new();
    for l in log.lines.iter().chain(std::iter::once(&line)) {
        bytes.extend_from_slice(l);
        bytes.push(b'\n');
    }
    write_atomic(&dir, LOG_FILE, &bytes, 0o644)?;
    write_head(&dir, entry.seq, &hash)?;
    Ok(Appended { entry, hash })
}

/// Replaces `registry.head` (atomically) with entry `seq` and its line hash.
fn write_head(dir: &cap_std::fs::Dir, seq: u64, hash: &Digest) -> Result<(), PromotionError> {
    let head = canonical_json(&Head {
        seq,
        hash: hash.to_string(),
    })
    .map_err(|e| store_err(format!("cannot encode head: {e}")))?;
    write_atomic(dir, HEAD_FILE, &head, 0o644)
}

/// Promotes the candidate `digest` (module or manifest digest): its gates all pass and are
/// signed, it has a valid approval now, and its `skill@version` is not in the registry yet.
pub fn promote(
    store: &Store,
    policies: &policy::Policies,
    digest: &str,
    actor: &str,
    now: OffsetDateTime,
) -> Result<Appended, ReviewError> {
    promote_to(store, policies, digest, actor, now, None)
}

/// [`promote`] to evidence stage `stage` (`None`: the stage the approval names). Refused when
/// the approval names another stage (`approval-stage`), when the stage is one this airlock
/// never measures (`stage-not-measured`), or when it or an earlier measured stage has not
/// passed (`stage-evidence-missing`). The entry records the evidence of every stage and the
/// rollback tuple.
pub fn promote_to(
    store: &Store,
    policies: &policy::Policies,
    digest: &str,
    actor: &str,
    now: OffsetDateTime,
    stage: Option<crate::stage::Stage>,
) -> Result<Appended, ReviewError> {
    let c = approval::candidate(store, digest)?;
    approval::check_gates(store, &c)?;
    let (env, a) = approval::valid_approval(store, policies, &c, now)?;
    if let Some(s) = stage
        && s != a.stage
    {
        return Err(Refusal::new(
            "approval-stage",
            format!(
                "the promotion is to stage `{s}`; approval `{}` is for stage `{}`",
                a.approval_id, a.stage
            ),
        )
        .into());
    }
    let evidence = crate::stage::evidence_for(store, &c, a.stage)??;
    let pipeline = attest::pipeline_public_key(store)?;
    let receipts = attest::stored_receipts(store, &c.manifest_digest)?;
    let mut attestations = Vec::new();
    if let Some(key) = &pipeline {
        for e in attest::stored_envelopes(store, &c.manifest_digest, KIND_ATTESTATION)? {
            if let Ok(s) = e.envelope.verified_statement(key)
                && s.receipt_digest()
                    .is_some_and(|d| receipts.iter().any(|r| r.blob == d))
            {
                attestations.push(e.manifest);
            }
        }
    }
    let tuple = rollback_tuple(&c, &receipts, policies);
    let approval_ref = ApprovalRef {
        approval_id: a.approval_id.clone(),
        manifest: env.manifest,
        envelope: env.blob,
        reviewer: a.reviewer.clone(),
        risk_classes: a.risk_classes.clone(),
        expires_at: a.expires_at.clone(),
    };
    let appended = append(store, |entries| {
        let state = fold(entries);
        let s = state.get(&c.skill_name).cloned().unwrap_or_default();
        let id = format!("{}@{}", c.skill_name, c.skill_version);
        if let Some(prior) = entries.iter().find(|e| {
            e.action == Action::Promote && e.skill == c.skill_name && e.version == c.skill_version
        }) {
            if prior.implementation_digest != c.module_digest {
                return Err(Refusal::new(
                    "version-immutable",
                    format!(
                        "`{id}` is already promoted as `{}` (registry line {}); a change is a new version",
                        prior.implementation_digest,
                        prior.seq + 1
                    ),
                )
                .into());
            }
            if s.bad.contains(&c.skill_version) {
                return Err(Refusal::new(
                    "marked-bad",
                    format!("`{id}` was rolled back from and is marked bad"),
                )
                .into());
            }
            return Err(Refusal::new(
                "already-promoted",
                format!(
                    "`{id}` is already promoted (registry line {})",
                    prior.seq + 1
                ),
            )
            .into());
        }
        Ok(Entry {
            schema: ENTRY_SCHEMA.to_owned(),
            seq: 0,
            action: Action::Promote,
            skill: c.skill_name.clone(),
            version: c.skill_version.clone(),
            implementation_digest: c.module_digest,
            manifest_digest: c.manifest_digest,
            schema_version: PLANNER_SCHEMA_VERSION.to_owned(),
            approval: approval_ref.clone(),
            receipts: receipts.iter().map(|r| r.blob).collect(),
            attestations: attestations.clone(),
            replaces: s.current.clone(),
            rollback_target: s.current.clone(),
            marked_bad: None,
            at: rfc3339(now),
            actor: actor.to_owned(),
            prev: GENESIS, // filled in by `append`
            evidence: Some(evidence.clone()),
            rollback_tuple: Some(tuple.clone()),
        })
    })?;
    // Bookkeeping only: the registry, not the index annotation, is the record.
    store.set_status(&c.manifest_digest, CandidateStatus::Promoted)?;
    Ok(appended)
}

/// Rolls `skill` back to `to` (default: the current entry's rollback target, or the newest
/// earlier good version): never deletes, never to a bad version; the version left is marked
/// bad.
pub fn rollback(
    store: &Store,
    skill: &str,
    to: Option<&str>,
    actor: &str,
    now: OffsetDateTime,
) -> Result<Appended, ReviewError> {
    let mut left_manifest = None;
    let appended = append(store, |entries| {
        let state = fold(entries);
        let s = state.get(skill).ok_or_else(|| {
            Refusal::new(
                "no-rollback-target",
                format!("`{skill}` was never promoted"),
            )
        })?;
        let current = s.current.clone().unwrap_or_default();
        let current_entry = entries.iter().rev().find(|e| e.skill == skill);
        let target = match to {
            Some(v) => {
                if v == current {
                    return Err(Refusal::new(
                        "no-rollback-target",
                        format!("`{skill}@{v}` is already current"),
                    )
                    .into());
                }
                if s.bad.iter().any(|b| b == v) {
                    return Err(Refusal::new(
                        "marked-bad",
                        format!("`{skill}@{v}` is marked bad and is never made current again"),
                    )
                    .into());
                }
                if !s.promoted.iter().any(|(p, _)| p == v) {
                    return Err(Refusal::new(
                        "no-rollback-target",
                        format!("`{skill}@{v}` was never promoted"),
                    )
                    .into());
                }
                v.to_owned()
            }
            None => current_entry
                .and_then(|e| e.rollback_target.clone())
                .filter(|v| !s.bad.contains(v) && *v != current)
                .or_else(|| s.fallback(&current))
                .ok_or_else(|| {
                    Refusal::new(
                        "no-rollback-target",
                        format!("`{skill}` has no earlier good version than `{current}`"),
                    )
                })?,
        };
        let promoted = entries
            .iter()
            .find(|e| e.action == Action::Promote && e.skill == skill && e.version == target)
            .ok_or_else(|| store_err(format!("no promote entry for `{skill}@{target}`")))?;
        left_manifest = current_entry.map(|e| e.manifest_digest);
        let mut after = s.clone();
        after.bad.push(current.clone());
        after.history.push(target.clone());
        Ok(Entry {
            schema: ENTRY_SCHEMA.to_owned(),
            seq: 0,
            action: Action::Rollback,
            skill: skill.to_owned(),
            version: target.clone(),
            implementation_digest: promoted.implementation_digest,
            manifest_digest: promoted.manifest_digest,
            schema_version: promoted.schema_version.clone(),
            approval: promoted.approval.clone(),
            receipts: promoted.receipts.clone(),
            attestations: promoted.attestations.clone(),
            replaces: Some(current.clone()),
            rollback_target: after.fallback(&target),
            marked_bad: Some(current),
            at: rfc3339(now),
            actor: actor.to_owned(),
            prev: GENESIS, // filled in by `append`
            evidence: promoted.evidence.clone(),
            rollback_tuple: promoted.rollback_tuple.clone(),
        })
    })?;
    if let Some(m) = left_manifest {
        store.set_status(&m, CandidateStatus::RolledBack)?;
    }
    Ok(appended)
}

/// Where a promoted version stands in the registry listing, one closed set (written as
/// `current`, `bad` or `superseded`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VersionStatus {
    /// The skill's current version.
    Current,
    /// Marked bad by a rollback: never promoted again.
    Bad,
    /// Promoted once and replaced since (a rollback target).
    Superseded,
}

impl VersionStatus {
    /// Every status.
    pub const ALL: [VersionStatus; 3] = [
        VersionStatus::Current,
        VersionStatus::Bad,
        VersionStatus::Superseded,
    ];

    /// The stable name (its serialized form).
    pub const fn as_str(self) -> &'static str {
        match self {
            VersionStatus::Current => "current",
            VersionStatus::Bad => "bad",
            VersionStatus::Superseded => "superseded",
        }
    }
}

impl std::fmt::Display for VersionStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

/// One version in the registry listing.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct VersionView {
    /// The version.
    pub version: String,
    /// `current`, `superseded` or `bad`.
    pub status: VersionStatus,
    /// `sha256:` of the module.
    pub implementation_digest: Digest,
    /// Interface schema.
    pub schema_version: String,
    /// Who approved.
    pub reviewer: String,
    /// The approval id.
    pub approval_id: String,
    /// When promoted.
    pub promoted_at: String,
    /// The version it replaced.
    pub rollback_target: Option<String>,
}

/// One skill in the registry listing.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SkillView {
    /// Skill name.
    pub skill: String,
    /// Current version.
    pub current: Option<String>,
    /// What `airlock rollback` would restore now.
    pub rollback_target: Option<String>,
    /// Every promoted version, newest first.
    pub versions: Vec<VersionView>,
}

/// The registry listing (after checking the chain).
pub fn list(store: &Store) -> Result<Vec<SkillView>, ReviewError> {
    let (entries, _) = check_chain(&read_log(store)?).map_err(chain_refusal)?;
    let state = fold(&entries);
    let mut out = Vec::new();
    for (skill, s) in &state {
        let current = s.current.clone().unwrap_or_default();
        let last = entries.iter().rev().find(|e| &e.skill == skill);
        let rollback_target = last
            .and_then(|e| e.rollback_target.clone())
            .filter(|v| !s.bad.contains(v) && *v != current)
            .or_else(|| s.fallback(&current));
        let mut versions = Vec::new();
        for (v, seq) in s.promoted.iter().rev() {
            let Some(e) = entries.get(*seq as usize) else {
                continue;
            };
            let status = if *v == current {
                VersionStatus::Current
            } else if s.bad.contains(v) {
                VersionStatus::Bad
            } else {
                VersionStatus::Superseded
            };
            versions.push(VersionView {
                version: v.clone(),
                status,
                implementation_digest: e.implementation_digest,
                schema_version: e.schema_version.clone(),
                reviewer: e.approval.reviewer.clone(),
                approval_id: e.approval.approval_id.clone(),
                promoted_at: e.at.clone(),
                rollback_target: e.rollback_target.clone(),
            });
        }
        out.push(SkillView {
            skill: skill.clone(),
            current: s.current.clone(),
            rollback_target,
            versions,
        });
    }
    Ok(out)
}
