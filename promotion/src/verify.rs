//! `airlock verify`: recompute everything the store and the registry claim.
//!
//! In order: the `oci-layout` file (exactly `{"imageLayoutVersion":"1.0.0"}`); every blob's
//! digest against its name; every manifest the index lists (and every
//! blob it references, with its size); every receipt's pipeline signature and every
//! attestation; every submission's signature by a registered submitter (a candidate must carry
//! one); every approval's signature, binding and reviewer authority; the registry's hash
//! chain and head; and every registry entry against the store (candidate, module digest,
//! receipts, attestations, approval valid when the entry was written, rollbacks only to
//! earlier good versions). Every problem names what is wrong; the first is the report's
//! `first_bad`.

use std::io::Read;

use serde::Serialize;

use crate::PromotionError;
use crate::approval::{self, KIND_APPROVAL, ReviewError, parse_time};
use crate::attest::{self, KIND_ATTESTATION, open_root};
use crate::registry::{self, Action, Head};
use crate::store::{Store, oci_digest};
use policy::Digest;

/// One problem found.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Problem {
    /// `layout`, `blob`, `index`, `submission`, `receipt`, `attestation`, `approval` or
    /// `registry`.
    pub kind: &'static str,
    /// What is bad: a digest, or `registry.jsonl:N`.
    pub name: String,
    /// Why.
    pub message: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} `{}`: {}", self.kind, self.name, self.message)
    }
}

/// What `verify` checked and found.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct VerifyReport {
    /// True when nothing is wrong.
    pub ok: bool,
    /// The pipeline public key (hex), when the store has one: pin it outside the store.
    pub pipeline_key: Option<String>,
    /// Blobs whose digest was recomputed.
    pub blobs: usize,
    /// Candidates.
    pub candidates: usize,
    /// Receipts.
    pub receipts: usize,
    /// Attestations whose signature was checked.
    pub attestations: usize,
    /// Approvals whose signature was checked.
    pub approvals: usize,
    /// Submissions whose signature was checked.
    pub submissions: usize,
    /// Registry entries.
    pub entries: usize,
    /// The registry head (seq and hash of the last entry).
    pub head: Option<Head>,
    /// Things that are not wrong but worth knowing (an interrupted write).
    pub notes: Vec<String>,
    /// Every problem, in the order checked.
    pub problems: Vec<Problem>,
    /// The first problem.
    pub first_bad: Option<Problem>,
}

struct Acc {
    problems: Vec<Problem>,
}

impl Acc {
    fn bad(&mut self, kind: &'static str, name: impl Into<String>, message: impl Into<String>) {
        self.problems.push(Problem {
            kind,
            name: name.into(),
            message: message.into(),
        });
    }
}

/// Verifies the store at `store` with the authority of `policies`.
pub fn verify(store: &Store, policies: &policy::Policies) -> Result<VerifyReport, PromotionError> {
    let mut acc = Acc {
        problems: Vec::new(),
    };
    let mut notes = Vec::new();

    // 0. The layout marker.
    let root = open_root(store)?;
    let mut layout = Vec::new();
    match root
        .open("oci-layout")
        .and_then(|f| f.take(4096).read_to_end(&mut layout))
    {
        Err(e) => acc.bad("layout", "oci-layout", format!("unreadable: {e}")),
        Ok(_) => {
            let v: Option<serde_json::Value> = serde_json::from_slice(&layout).ok();
            let expected = serde_json::json!({"imageLayoutVersion": "1.0.0"});
            if v.as_ref() != Some(&expected) {
                acc.bad(
                    "layout",
                    "oci-layout",
                    format!(
                        "is `{}`, not `{{\"imageLayoutVersion\":\"1.0.0\"}}`",
                        crate::sanitize::line(&String::from_utf8_lossy(&layout))
                    ),
                );
            }
        }
    }

    // 1. Blobs.
    let mut blobs = 0;
    let mut names: Vec<String> = Vec::new();
    for entry in root
        .read_dir("blobs/sha256")
        .map_err(attest::io_err("cannot list `blobs/sha256`"))?
    {
        let entry = entry.map_err(attest::io_err("cannot list `blobs/sha256`"))?;
        names.push(entry.file_name().to_string_lossy().into_owned());
    }
    names.sort();
    for name in names {
        if name.starts_with(".tmp-") {
            notes.push(format!(
                "blobs/sha256/{name}: a temporary file left by an interrupted write (ignored)"
            ));
            continue;
        }
        let Ok(digest) = Digest::from_hex(&name) else {
            acc.bad(
                "blob",
                format!("blobs/sha256/{name}"),
                "not a sha256 blob name",
            );
            continue;
        };
        let mut bytes = Vec::new();
        root.open(format!("blobs/sha256/{name}"))
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(attest::io_err(format!("cannot read blob `{digest}`")))?;
        blobs += 1;
        let actual = Digest::of(&bytes);
        if actual != digest {
            acc.bad(
                "blob",
                digest,
                format!("content hashes to `{actual}`: the blob was changed"),
            );
        }
    }

    // 2. Index and manifests.
    let index = store.index()?;
    for d in index.manifests() {
        let digest = match oci_digest(d) {
            Ok(digest) => digest,
            Err(e) => {
                acc.bad("index", d.digest().to_string(), e.to_string());
                continue;
            }
        };
        let bytes = match store.read_blob(&digest) {
            Ok(b) => b,
            Err(e) => {
                acc.bad("index", digest, e.to_string());
                continue;
            }
        };
        if bytes.len() as u64 != d.size() {
            acc.bad(
                "index",
                digest,
                format!("size {} where the index says {}", bytes.len(), d.size()),
            );
        }
        let m = match store.manifest(&digest) {
            Ok(m) => m,
            Err(e) => {
                acc.bad("index", digest, e.to_string());
                continue;
            }
        };
        for r in std::iter::once(m.config()).chain(m.layers().iter()) {
            let rd = r.digest().to_string();
            match oci_digest(r).and_then(|rd| store.read_blob(&rd)) {
                Ok(b) if b.len() as u64 == r.size() => {}
                Ok(b) => acc.bad(
                    "index",
                    digest,
                    format!(
                        "blob `{rd}` has size {} where the manifest says {}",
                        b.len(),
                        r.size()
                    ),
                ),
                Err(e) => acc.bad("index", digest, format!("references {e}")),
            }
        }
    }

    // 3. Candidates: receipts, attestations, approvals.
    let pipeline = match attest::pipeline_public_key(store) {
        Ok(k) => k,
        Err(e) => {
            acc.bad("attestation", "keys/pipeline.ed25519", e.to_string());
            None
        }
    };
    let candidates = store.candidates()?;
    let (mut receipts, mut attestations, mut approvals, mut submissions) = (0, 0, 0, 0);
    for c in &candidates {
        match crate::submitter::stored_submissions(store, c) {
            Err(e) => acc.bad("submission", c.manifest_digest, e.to_string()),
            Ok(list) => {
                if list.is_empty() {
                    acc.bad(
                        "submission",
                        c.manifest_digest,
                        "the candidate carries no signed submission",
                    );
                }
                for e in list {
                    submissions += 1;
                    if let Err(why) = crate::submitter::check_submission(policies, c, &e.envelope) {
                        acc.bad("submission", e.manifest, why);
                    }
                }
            }
        }
        match attest::stored_receipts(store, &c.manifest_digest) {
            Ok(r) => receipts += r.len(),
            Err(e) => {
                acc.bad("receipt", c.manifest_digest, e.to_string());
                continue;
            }
        }
        match attest::stored_envelopes(store, &c.manifest_digest, KIND_ATTESTATION) {
            Ok(e) => attestations += e.len(),
            Err(e) => acc.bad("attestation", c.manifest_digest, e.to_string()),
        }
        match attest::check_attestations(
            store,
            &c.manifest_digest,
            &c.module_digest,
            pipeline.as_ref(),
        ) {
            Ok(problems) => {
                for p in problems {
                    let kind = if p.starts_with("receipt") {
                        "receipt"
                    } else {
                        "attestation"
                    };
                    acc.bad(kind, c.manifest_digest, p);
                }
            }
            Err(e) => acc.bad("attestation", c.manifest_digest, e.to_string()),
        }
        let envelopes = match attest::stored_envelopes(store, &c.manifest_digest, KIND_APPROVAL) {
            Ok(e) => e,
            Err(e) => {
                acc.bad("approval", c.manifest_digest, e.to_string());
                continue;
            }
        };
        for env in envelopes {
            approvals += 1;
            // Judged at its own issue time: expiry matters at promote, not afterwards.
            let issued = env
                .envelope
                .unverified_statement()
                .ok()
                .and_then(|s| s.predicate.get("issued_at")?.as_str().and_then(parse_time));
            let Some(at) = issued else {
                acc.bad("approval", env.manifest, "no valid `issued_at`");
                continue;
            };
            match approval::check_approval(store, policies, c, &env, at) {
                Ok(_) => {}
                Err(ReviewError::Refused(r)) => acc.bad("approval", env.manifest, r.to_string()),
                Err(ReviewError::Host(e)) => acc.bad("approval", env.manifest, e.to_string()),
            }
        }
    }

    // 4. Registry.
    let log = registry::read_log(store)?;
    let head = log.head.clone();
    let mut entries_n = 0;
    match registry::check_chain(&log) {
        Err(e) => {
            let name = if e.line == 0 {
                registry::HEAD_FILE.to_owned()
            } else {
                format!("{}:{}", registry::LOG_FILE, e.line)
            };
            acc.bad("registry", name, e.message);
        }
        Ok((entries, lags)) => {
            entries_n = entries.len();
            if lags {
                notes.push(
                    "registry.head is one entry behind the log: an interrupted promote (repaired by the next write)"
                        .to_owned(),
                );
            }
            for (i, e) in entries.iter().enumerate() {
                let name = format!("{}:{}", registry::LOG_FILE, i + 1);
                if let Err(msg) = check_entry(store, policies, &entries, i) {
                    acc.bad("registry", name, format!("{}: {msg}", e.id()));
                    break;
                }
            }
        }
    }

    let first_bad = acc.problems.first().cloned();
    Ok(VerifyReport {
        ok: acc.problems.is_empty(),
        pipeline_key: pipeline.as_ref().map(attest::key_hex),
        blobs,
        candidates: candidates.len(),
        receipts,
        attestations,
        approvals,
        submissions,
        entries: entries_n,
        head,
        notes,
        problems: acc.problems,
        first_bad,
    })
}

/// Checks entry `i` against the store and the entries before it.
fn check_entry(
    store: &Store,
    policies: &policy::Policies,
    entries: &[registry::Entry],
    i: usize,
) -> Result<(), String> {
    let e = entries.get(i).ok_or("no such entry")?;
    let before = entries.get(..i).unwrap_or_default();
    let state = registry::fold(before);
    let s = state.get(&e.skill).cloned().unwrap_or_default();
    if e.replaces != s.current {
        return Err(format!(
            "says it replaces `{}` but `{}` was current",
            e.replaces.as_deref().unwrap_or("nothing"),
            s.current.as_deref().unwrap_or("nothing")
        ));
    }
    let c = store
        .candidates()
        .map_err(|x| x.to_string())?
        .into_iter()
        .find(|c| c.manifest_digest == e.manifest_digest)
        .ok_or_else(|| format!("candidate `{}` is not in the store", e.manifest_digest))?;
    if c.module_digest != e.implementation_digest
        || c.skill_name != e.skill
        || c.skill_version != e.version
    {
        return Err(format!(
            "the store holds `{}@{}` `{}` under `{}`, not `{}` `{}`",
            c.skill_name,
            c.skill_version,
            c.module_digest,
            e.manifest_digest,
            e.id(),
            e.implementation_digest
        ));
    }
    let stored: Vec<Digest> = attest::stored_receipts(store, &c.manifest_digest)
        .map_err(|x| x.to_string())?
        .into_iter()
        .map(|r| r.blob)
        .collect();
    for r in &e.receipts {
        if !stored.contains(r) {
            return Err(format!("receipt `{r}` is not attached to the candidate"));
        }
    }
    let attested: Vec<Digest> =
        attest::stored_envelopes(store, &c.manifest_digest, KIND_ATTESTATION)
            .map_err(|x| x.to_string())?
            .into_iter()
            .map(|a| a.manifest)
            .collect();
    for a in &e.attestations {
        if !attested.contains(a) {
            return Err(format!(
                "attestation `{a}` is not attached to the candidate"
            ));
        }
    }
    match e.action {
        Action::Promote => {
            if let Some(prior) = before.iter().find(|p| {
                p.action == Action::Promote && p.skill == e.skill && p.version == e.version
            }) {
                return Err(format!(
                    "promotes `{}` again (already promoted on line {})",
                    e.id(),
                    prior.seq + 1
                ));
            }
            if e.rollback_target != s.current {
                return Err(format!(
                    "rollback target `{}` is not the version it replaces",
                    e.rollback_target.as_deref().unwrap_or("nothing")
                ));
            }
            let at = parse_time(&e.at).ok_or_else(|| format!("bad time `{}`", e.at))?;
            let env = attest::stored_envelopes(store, &c.manifest_digest, KIND_APPROVAL)
                .map_err(|x| x.to_string())?
                .into_iter()
                .find(|a| a.manifest == e.approval.manifest)
                .ok_or_else(|| {
                    format!(
                        "approval `{}` is not attached to the candidate",
                        e.approval.manifest
                    )
                })?;
            if env.blob != e.approval.envelope {
                return Err(format!(
                    "approval envelope is `{}`, the entry names `{}`",
                    env.blob, e.approval.envelope
                ));
            }
            let a = approval::check_approval(store, policies, &c, &env, at)
                .map_err(|x| format!("approval not valid when promoted: {x}"))?;
            if a.approval_id != e.approval.approval_id || a.reviewer != e.approval.reviewer {
                return Err(format!(
                    "names approval `{}` by `{}`, the envelope holds `{}` by `{}`",
                    e.approval.approval_id, e.approval.reviewer, a.approval_id, a.reviewer
                ));
            }
        }
        Action::Rollback => {
            let promoted = before
                .iter()
                .find(|p| {
                    p.action == Action::Promote && p.skill == e.skill && p.version == e.version
                })
                .ok_or_else(|| format!("rolls back to `{}`, which was never promoted", e.id()))?;
            if promoted.implementation_digest != e.implementation_digest
                || promoted.approval != e.approval
            {
                return Err(format!(
                    "rolls back to `{}` with another digest or approval than it was promoted with",
                    e.id()
                ));
            }
            if s.bad.contains(&e.version) {
                return Err(format!("rolls back to `{}`, which is marked bad", e.id()));
            }
            if e.marked_bad != s.current || s.current.as_deref() == Some(e.version.as_str()) {
                return Err("marks another version bad than the one it leaves".to_owned());
            }
        }
    }
    Ok(())
}
