//! Authenticated submitters: a submission is an in-toto Statement (subject: the module by
//! sha256, predicate [`SUBMISSION_PREDICATE`]) in a DSSE envelope signed with the submitter's
//! ed25519 key, which `policies/authority.toml` registers as a `[[submitter]]`. The key's
//! registered owner is the submitter: it is the actor of every receipt and the identity the
//! self-approval rule compares, never a name from the environment (`AIRLOCK_ACTOR`, `$USER`).
//!
//! [`Submitter::authenticate`] is the door (an unknown key is refused before any intake work);
//! [`signed_submitters`] re-derives the submitters of a stored candidate from its envelopes
//! (at approve, promote and verify).

use ed25519_dalek::SigningKey;
use policy::Digest;
use serde::{Deserialize, Serialize};

use crate::PromotionError;
use crate::attest::{self, Envelope, Statement, StoredEnvelope};
use crate::canonical::canonical_json;
use crate::media::IN_TOTO_PAYLOAD_TYPE;
pub use crate::media::KIND_SUBMISSION;
use crate::refusal::Refusal;
use crate::store::{CandidateEntry, Store};

/// The in-toto predicate type of a submission.
pub const SUBMISSION_PREDICATE: &str = "https://airlock.invalid/attestations/submission/v1";
/// The schema id of a submission predicate.
pub const SUBMISSION_SCHEMA: &str = "airlock.submission/v1";

/// A submitter whose key is registered in the authority policy. Only
/// [`Submitter::authenticate`] makes one.
pub struct Submitter {
    name: String,
    key: SigningKey,
}

impl std::fmt::Debug for Submitter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Submitter")
            .field("name", &self.name)
            .field("public_key", &self.public_key_hex())
            .finish_non_exhaustive()
    }
}

impl Submitter {
    /// The registered owner of `key`, or the refusal `submitter-unknown`.
    pub fn authenticate(policies: &policy::Policies, key: SigningKey) -> Result<Self, Refusal> {
        let hex = attest::key_hex(&key.verifying_key());
        let registered = policies.authority.submitter_by_key(&hex).ok_or_else(|| {
            Refusal::new(
                "submitter-unknown",
                format!(
                    "key `{hex}` is not a registered submitter (`[[submitter]]` in authority.toml)"
                ),
            )
        })?;
        Ok(Self {
            name: registered.name.clone(),
            key,
        })
    }

    /// The registered name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The public key, hex.
    pub fn public_key_hex(&self) -> String {
        attest::key_hex(&self.key.verifying_key())
    }

    /// The signed submission of `module_digest` as `skill` (`name@version`), made from the
    /// source `source_kind` (`module` or `crate`) with digest `source_digest`.
    pub fn sign(
        &self,
        skill: &str,
        module_digest: &Digest,
        source_kind: &str,
        source_digest: &Digest,
    ) -> Result<Vec<u8>, PromotionError> {
        let predicate = SubmissionPredicate {
            schema: SUBMISSION_SCHEMA.to_owned(),
            skill: skill.to_owned(),
            submitter: self.name.clone(),
            submitter_key: self.public_key_hex(),
            source_kind: source_kind.to_owned(),
            source_digest: *source_digest,
            submitted_at: crate::clock::now(),
        };
        let value = serde_json::to_value(&predicate)
            .map_err(|e| attest::store_err(format!("cannot encode submission: {e}")))?;
        let statement = Statement::about(skill, module_digest, SUBMISSION_PREDICATE, value)?;
        let payload = canonical_json(&statement)
            .map_err(|e| attest::store_err(format!("cannot encode statement: {e}")))?;
        attest::sign_envelope(&self.key, IN_TOTO_PAYLOAD_TYPE, &payload).to_bytes()
    }
}

/// The submission predicate.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubmissionPredicate {
    /// Always [`SUBMISSION_SCHEMA`].
    pub schema: String,
    /// `name@version`.
    pub skill: String,
    /// The registered name of the key's owner.
    pub submitter: String,
    /// The public key (hex) the envelope is signed with.
    pub submitter_key: String,
    /// `module` (a `.wasm` file) or `crate` (a guest crate built by intake).
    pub source_kind: String,
    /// `sha256:` of the module file, or the source-tree digest of the crate.
    pub source_digest: Digest,
    /// RFC 3339 UTC.
    pub submitted_at: String,
}

/// A submitter as a stored, verified envelope proves it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SignedBy {
    /// The registered name.
    pub name: String,
    /// The key (hex).
    pub public_key: String,
}

/// Checks one stored submission envelope of candidate `c`: signed by the key it names, which is
/// a registered submitter under the name it gives, about this module and skill version.
pub fn check_submission(
    policies: &policy::Policies,
    c: &CandidateEntry,
    envelope: &Envelope,
) -> Result<SignedBy, String> {
    let unverified = envelope.unverified_statement().map_err(|e| e.to_string())?;
    let p: SubmissionPredicate = serde_json::from_value(unverified.predicate.clone())
        .map_err(|e| format!("not a submission: {e}"))?;
    let key = attest::public_key_from_hex(&p.submitter_key).map_err(|e| e.to_string())?;
    let statement = envelope
        .verified_statement(&key)
        .map_err(|e| e.to_string())?;
    if statement.predicate_type != SUBMISSION_PREDICATE || p.schema != SUBMISSION_SCHEMA {
        return Err("not a submission statement".to_owned());
    }
    let skill = format!("{}@{}", c.skill_name, c.skill_version);
    if statement.subject_digest() != Some(c.module_digest) || p.skill != skill {
        return Err(format!(
            "is for `{}` `{}`, not `{skill}` `{}`",
            p.skill,
            statement
                .subject_digest()
                .map(|d| d.to_string())
                .unwrap_or_default(),
            c.module_digest
        ));
    }
    match policies.authority.submitter_by_key(&p.submitter_key) {
        Some(s) if s.name == p.submitter => Ok(SignedBy {
            name: s.name.clone(),
            public_key: s.public_key.clone(),
        }),
        Some(s) => Err(format!(
            "names submitter `{}`, but key `{}` is registered to `{}`",
            p.submitter, p.submitter_key, s.name
        )),
        None => Err(format!(
            "key `{}` is not a registered submitter",
            p.submitter_key
        )),
    }
}

/// The stored submission envelopes of candidate `c`.
pub fn stored_submissions(
    store: &Store,
    c: &CandidateEntry,
) -> Result<Vec<StoredEnvelope>, PromotionError> {
    attest::stored_envelopes(store, &c.manifest_digest, KIND_SUBMISSION)
}

/// Everyone whose valid signed submission the candidate carries (a module submitted twice has
/// two). Refused as `submission-unsigned` when there is none.
pub fn signed_submitters(
    store: &Store,
    policies: &policy::Policies,
    c: &CandidateEntry,
) -> Result<Result<Vec<SignedBy>, Refusal>, PromotionError> {
    let mut out: Vec<SignedBy> = Vec::new();
    let mut last = None;
    for e in stored_submissions(store, c)? {
        match check_submission(policies, c, &e.envelope) {
            Ok(s) => {
                if !out.contains(&s) {
                    out.push(s);
                }
            }
            Err(why) => last = Some(format!("submission `{}`: {why}", e.manifest)),
        }
    }
    if out.is_empty() {
        return Ok(Err(Refusal::new(
            "submission-unsigned",
            last.unwrap_or_else(|| {
                format!(
                    "candidate `{}` carries no submission signed by a registered submitter",
                    c.module_digest
                )
            }),
        )));
    }
    Ok(Ok(out))
}

/// Signs `c` as submitted by `submitter` (from `source_kind` with `source_digest`) and attaches
/// the envelope to the candidate manifest; returns the artifact's manifest digest. `submit`
/// records its submission in the same write as the candidate; this is for a candidate recorded
/// another way (tests, a store written by an older airlock).
pub fn attach_submission(
    store: &Store,
    c: &CandidateEntry,
    submitter: &Submitter,
    source_kind: &str,
    source_digest: &Digest,
) -> Result<Digest, PromotionError> {
    let skill = format!("{}@{}", c.skill_name, c.skill_version);
    let bytes = submitter.sign(&skill, &c.module_digest, source_kind, source_digest)?;
    store.attach(
        &c.manifest_digest,
        KIND_SUBMISSION,
        attest::DSSE_MEDIA_TYPE,
        &bytes,
    )
}
