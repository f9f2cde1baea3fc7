//! Approvals: a named human's signed, scoped, expiring consent to promote one candidate.
//!
//! An approval is an in-toto Statement (subject: the candidate module by sha256, predicate
//! [`APPROVAL_PREDICATE`]) in a DSSE envelope signed with the reviewer's ed25519 key, attached
//! to the candidate manifest as an artifact of kind [`KIND_APPROVAL`]. It binds the module
//! digest, the candidate manifest, `skill@version`, the risk classes and the expiry.
//!
//! [`approve`] refuses (a [`Refusal`], exit 1) when the reviewer is not in the authority
//! policy, may not approve one of the risk classes, is the submitter (by registered name or by
//! key: the submitter is the owner of the key that signed the submission, see
//! [`crate::submitter`]), signs with a key other than their registered one, gives an expiry
//! already past or beyond the policy's `max_approval_hours`, or when the candidate has no
//! signed submission, no receipts, an unsigned receipt or any gate whose verdict is not `pass`.
//! [`check_approval`] re-checks a stored approval (at promote and at verify).

use ed25519_dalek::SigningKey;
use serde::{Deserialize, Serialize};
use time::OffsetDateTime;

use crate::PromotionError;
use crate::attest::{self, Statement, StoredEnvelope};
use crate::canonical::canonical_json;
pub use crate::clock::{now_utc, parse_time, rfc3339};
pub use crate::media::KIND_APPROVAL;
use crate::media::{DSSE_MEDIA_TYPE, IN_TOTO_PAYLOAD_TYPE};
use crate::receipt::Verdict;
pub use crate::refusal::{REFUSAL_CODES, Refusal, ReviewError};
use crate::store::{CandidateEntry, Store};
use crate::submitter::{SignedBy, signed_submitters};
use policy::Digest;

/// The in-toto predicate type of an approval.
pub const APPROVAL_PREDICATE: &str = "https://airlock.invalid/attestations/approval/v1";
/// The schema id of an approval predicate.
pub const APPROVAL_SCHEMA: &str = "airlock.approval/v1";

/// The approval predicate.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Approval {
    /// Always [`APPROVAL_SCHEMA`].
    pub schema: String,
    /// `approval-` and 16 hex digits, derived from the rest.
    pub approval_id: String,
    /// `sha256:` of the candidate manifest.
    pub candidate: Digest,
    /// `sha256:` of the module.
    pub implementation_digest: Digest,
    /// `name@version`.
    pub skill: String,
    /// Risk classes approved.
    pub risk_classes: Vec<String>,
    /// The reviewer's name.
    pub reviewer: String,
    /// The reviewer's public key (hex) the envelope is signed with.
    pub reviewer_key: String,
    /// Who submitted the candidate.
    pub submitter: String,
    /// RFC 3339 UTC.
    pub issued_at: String,
    /// RFC 3339 UTC.
    pub expires_at: String,
    /// The evidence stage approved (absent in approvals written before stages: `replay`).
    #[serde(default)]
    pub stage: crate::stage::Stage,
}

/// What [`approve`] wrote.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Approved {
    /// The approval.
    pub approval: Approval,
    /// Manifest digest of the approval artifact.
    pub manifest: Digest,
    /// Digest of the envelope blob.
    pub envelope: Digest,
}

/// What a reviewer asks for.
#[derive(Debug)]
pub struct ApproveRequest<'a> {
    /// Candidate manifest digest or module digest.
    pub digest: &'a str,
    /// Reviewer name.
    pub reviewer: &'a str,
    /// The reviewer's signing key.
    pub key: &'a SigningKey,
    /// When the approval expires.
    pub expires_at: OffsetDateTime,
    /// Risk classes; empty means every risk class of the cell registry.
    pub risk_classes: Vec<String>,
    /// Now (injected so tests need no clock).
    pub now: OffsetDateTime,
    /// The evidence stage approved: the candidate must have passed it (and every earlier
    /// stage this airlock measures).
    pub stage: crate::stage::Stage,
}

/// Parses an `--expires` value: RFC 3339 with offset, or a duration from `now` such as `30m`,
/// `8h`, `2d` (optionally with a leading `+`). Every step is checked: a duration whose end is
/// not a representable time is a usage error, never a panic.
pub fn parse_expiry(text: &str, now: OffsetDateTime) -> Result<OffsetDateTime, PromotionError> {
    if let Some(t) = parse_time(text) {
        return Ok(t);
    }
    let usage = |message: String| PromotionError::Usage { message };
    let shown = crate::sanitize::line(text);
    let t = text.strip_prefix('+').unwrap_or(text);
    let split = t.len().saturating_sub(1);
    let (n, unit) = (t.get(..split).unwrap_or(""), t.get(split..).unwrap_or(""));
    let n: i64 = n.parse().map_err(|_| {
        usage(format!(
            "`{shown}` is neither an RFC 3339 time nor a duration like `30m`, `8h`, `2d`"
        ))
    })?;
    let unit_s: i64 = match unit {
        "m" => 60,
        "h" => 3_600,
        "d" => 86_400,
        _ => {
            return Err(usage(format!(
                "`{shown}`: a duration ends in `m`, `h` or `d`"
            )));
        }
    };
    n.checked_mul(unit_s)
        .map(time::Duration::seconds)
        .and_then(|d| now.checked_add(d))
        .ok_or_else(|| usage(format!("`{shown}` is too far from now to be a time")))
}

/// The candidate named by `digest` (manifest or module digest), or a refusal.
pub fn candidate(store: &Store, digest: &str) -> Result<CandidateEntry, ReviewError> {
    store
        .find_candidate(digest)?
        .ok_or_else(|| Refusal::new("unknown-candidate", format!("no candidate `{digest}`")).into())
}

/// Everyone the store records as a submitter of the candidate: the manifest's author and every
/// receipt's actor (for display; the authority checks use the signed submissions,
/// [`crate::submitter::signed_submitters`]).
pub fn submitters(store: &Store, c: &CandidateEntry) -> Result<Vec<String>, PromotionError> {
    let mut out: Vec<String> = Vec::new();
    let manifest = store.manifest(&c.manifest_digest)?;
    if let Some(a) = manifest
        .annotations()
        .as_ref()
        .and_then(|a| a.get("org.opencontainers.image.authors"))
    {
        out.push(a.clone());
    }
    for r in attest::stored_receipts(store, &c.manifest_digest)? {
        if !out.contains(&r.receipt.actor) {
            out.push(r.receipt.actor);
        }
    }
    Ok(out)
}

/// The gates after intake (run by the `gates` crate, in this order). A candidate is approvable
/// only with a receipt of each, every one `pass`.
pub const POST_INTAKE_GATES: [&str; 7] = crate::gate::names(crate::Gate::POST_INTAKE);

/// Refuses unless every gate receipt passed, every post-intake gate ran, and the pipeline signed
/// each receipt.
pub fn check_gates(store: &Store, c: &CandidateEntry) -> Result<(), ReviewError> {
    let receipts = attest::stored_receipts(store, &c.manifest_digest)?;
    if receipts.is_empty() {
        return Err(Refusal::new(
            "no-receipts",
            format!("candidate `{}` has no gate receipts", c.module_digest),
        )
        .into());
    }
    // Intake records the candidate before the later gates run: a candidate whose gates were
    // interrupted (a crash, a concurrent approve) has intake receipts only and is not approvable.
    if let Some(missing) = POST_INTAKE_GATES
        .iter()
        .find(|g| !receipts.iter().any(|r| r.receipt.gate.name == **g))
    {
        return Err(Refusal::new(
            "gate-missing",
            format!(
                "candidate `{}` has no `{missing}` receipt: the gates after intake did not run to the end",
                c.module_digest
            ),
        )
        .into());
    }
    if let Some(r) = receipts.iter().find(|r| r.receipt.verdict != Verdict::Pass) {
        let why = r
            .receipt
            .findings
            .first()
            .map(|f| format!(" ({}: {})", f.code, f.message))
            .unwrap_or_default();
        return Err(Refusal::new(
            "gate-not-passed",
            format!(
                "gate `{}` is `{}`{why}",
                r.receipt.gate.name,
                r.receipt.verdict.as_str()
            ),
        )
        .into());
    }
    let pipeline = attest::pipeline_public_key(store)?;
    let problems = attest::check_attestations(
        store,
        &c.manifest_digest,
        &c.module_digest,
        pipeline.as_ref(),
    )?;
    if let Some(p) = problems.into_iter().next() {
        return Err(Refusal::new("unsigned-receipt", p).into());
    }
    Ok(())
}

fn registry_risk_classes(policies: &policy::Policies) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for s in &policies.registry.skills {
        if !out.contains(&s.risk_class) {
            out.push(s.risk_class.clone());
        }
    }
    out
}

/// Checks the reviewer side: in the policy, with this key, for these risk classes, not a
/// submitter (neither the registered name nor the key of a signed submission).
fn check_reviewer(
    policies: &policy::Policies,
    reviewer: &str,
    key_hex: &str,
    risk_classes: &[String],
    submitters: &[SignedBy],
) -> Result<(), Refusal> {
    let r = policies.authority.reviewer(reviewer).ok_or_else(|| {
        Refusal::new(
            "reviewer-unknown",
            format!(
                "`{}` is not a reviewer in the authority policy",
                crate::sanitize::line(reviewer)
            ),
        )
    })?;
    if let Some(s) = submitters
        .iter()
        .find(|s| s.name == reviewer || s.public_key == key_hex || s.public_key == r.public_key)
    {
        return Err(Refusal::new(
            "self-approval",
            format!(
                "`{reviewer}` may not approve this candidate: it was submitted by `{}` with key `{}`",
                s.name, s.public_key
            ),
        ));
    }
    if r.public_key != key_hex {
        return Err(Refusal::new(
            "key-mismatch",
            format!(
                "key `{key_hex}` is not the registered key of `{reviewer}` (`{}`)",
                r.public_key
            ),
        ));
    }
    if risk_classes.is_empty() {
        return Err(Refusal::new("reviewer-scope", "no risk class approved"));
    }
    if let Some(c) = risk_classes.iter().find(|c| !r.may_approve(c)) {
        return Err(Refusal::new(
            "reviewer-scope",
            format!(
                "`{reviewer}` may not approve risk class `{}`",
                crate::sanitize::line(c)
            ),
        ));
    }
    Ok(())
}

/// Refuses an approval valid longer than the policy allows.
fn check_lifetime(
    policies: &policy::Policies,
    issued: OffsetDateTime,
    expires: OffsetDateTime,
) -> Result<(), Refusal> {
    let max_h = policies.authority.max_approval_hours;
    if expires - issued > time::Duration::hours(i64::from(max_h)) {
        return Err(Refusal::new(
            "approval-too-long",
            format!(
                "valid from `{}` to `{}`: longer than the policy's {max_h} hours",
                rfc3339(issued),
                rfc3339(expires)
            ),
        ));
    }
    Ok(())
}

/// Writes a signed approval, or refuses.
pub fn approve(
    store: &Store,
    policies: &policy::Policies,
    req: &ApproveRequest<'_>,
) -> Result<Approved, ReviewError> {
    let c = candidate(store, req.digest)?;
    let known = registry_risk_classes(policies);
    let risk_classes = if req.risk_classes.is_empty() {
        known.clone()
    } else {
        let mut v: Vec<String> = Vec::new();
        for rc in &req.risk_classes {
            if !known.contains(rc) {
                return Err(Refusal::new(
                    "unknown-risk-class",
                    format!(
                        "`{rc}` is not a risk class of the cell registry ({})",
                        known.join(", ")
                    ),
                )
                .into());
            }
            if !v.contains(rc) {
                v.push(rc.clone());
            }
        }
        v
    };
    let key_hex = attest::key_hex(&req.key.verifying_key());
    let subs = signed_submitters(store, policies, &c)??;
    check_reviewer(policies, req.reviewer, &key_hex, &risk_classes, &subs)?;
    if req.expires_at <= req.now {
        return Err(Refusal::new(
            "approval-expired",
            format!("expiry `{}` is not in the future", rfc3339(req.expires_at)),
        )
        .into());
    }
    check_lifetime(policies, req.now, req.expires_at)?;
    check_gates(store, &c)?;
    crate::stage::evidence_for(store, &c, req.stage)??;
    let issued_at = rfc3339(req.now);
    let skill = format!("{}@{}", c.skill_name, c.skill_version);
    let id_src = format!(
        "{}\n{}\n{}\n{}\n{}\n{}",
        c.manifest_digest,
        req.reviewer,
        issued_at,
        rfc3339(req.expires_at),
        risk_classes.join(","),
        req.stage
    );
    let approval_id = format!(
        "approval-{}",
        Digest::of(id_src.as_bytes())
            .hex()
            .get(..16)
            .unwrap_or_default()
    );
    let approval = Approval {
        schema: APPROVAL_SCHEMA.to_owned(),
        approval_id,
        candidate: c.manifest_digest,
        implementation_digest: c.module_digest,
        skill: skill.clone(),
        risk_classes,
        reviewer: req.reviewer.to_owned(),
        reviewer_key: key_hex,
        submitter: subs.first().map(|s| s.name.clone()).unwrap_or_default(),
        issued_at,
        expires_at: rfc3339(req.expires_at),
        stage: req.stage,
    };
    let predicate = serde_json::to_value(&approval)
        .map_err(|e| attest::store_err(format!("cannot encode approval: {e}")))?;
    let statement = Statement::about(&skill, &c.module_digest, APPROVAL_PREDICATE, predicate)?;
    let payload = canonical_json(&statement)
        .map_err(|e| attest::store_err(format!("cannot encode statement: {e}")))?;
    let env = attest::sign_envelope(req.key, IN_TOTO_PAYLOAD_TYPE, &payload);
    let bytes = env.to_bytes()?;
    let manifest = store.attach(&c.manifest_digest, KIND_APPROVAL, DSSE_MEDIA_TYPE, &bytes)?;
    Ok(Approved {
        approval,
        manifest,
        envelope: Digest::of(&bytes),
    })
}

/// Checks one stored approval envelope for candidate `c` at time `at`: signed by the key it
/// names, which is the registered key of a reviewer allowed every risk class it names, who is
/// not a submitter; bound to this module, manifest and skill version; issued by `at` and not
/// expired at `at`.
pub fn check_approval(
    store: &Store,
    policies: &policy::Policies,
    c: &CandidateEntry,
    stored: &StoredEnvelope,
    at: OffsetDateTime,
) -> Result<Approval, ReviewError> {
    let what = format!("approval `{}`", stored.manifest);
    let unverified = stored
        .envelope
        .unverified_statement()
        .map_err(|e| Refusal::new("approval-signature", format!("{what}: {e}")))?;
    let approval: Approval = serde_json::from_value(unverified.predicate.clone()).map_err(|e| {
        Refusal::new(
            "approval-signature",
            format!("{what}: not an approval: {e}"),
        )
    })?;
    let key = attest::public_key_from_hex(&approval.reviewer_key)
        .map_err(|e| Refusal::new("approval-signature", format!("{what}: {e}")))?;
    let statement = stored
        .envelope
        .verified_statement(&key)
        .map_err(|e| Refusal::new("approval-signature", format!("{what}: {e}")))?;
    if statement.predicate_type != APPROVAL_PREDICATE || approval.schema != APPROVAL_SCHEMA {
        return Err(Refusal::new(
            "approval-signature",
            format!("{what}: not an approval statement"),
        )
        .into());
    }
    let skill = format!("{}@{}", c.skill_name, c.skill_version);
    if statement.subject_digest() != Some(c.module_digest)
        || approval.implementation_digest != c.module_digest
        || approval.candidate != c.manifest_digest
        || approval.skill != skill
    {
        return Err(Refusal::new(
            "approval-scope",
            format!(
                "{what} is for `{}` `{}`, not `{skill}` `{}`",
                approval.skill, approval.implementation_digest, c.module_digest
            ),
        )
        .into());
    }
    let subs = signed_submitters(store, policies, c)?
        .map_err(|r| Refusal::new(r.code, format!("{what}: {}", r.message)))?;
    check_reviewer(
        policies,
        &approval.reviewer,
        &approval.reviewer_key,
        &approval.risk_classes,
        &subs,
    )
    .map_err(|r| Refusal::new(r.code, format!("{what}: {}", r.message)))?;
    let issued = parse_time(&approval.issued_at);
    let expires = parse_time(&approval.expires_at);
    if let (Some(i), Some(e)) = (issued, expires) {
        check_lifetime(policies, i, e)
            .map_err(|r| Refusal::new(r.code, format!("{what}: {}", r.message)))?;
    }
    match (issued, expires) {
        (Some(i), Some(e)) if i <= at && at < e => Ok(approval),
        (Some(i), Some(_)) if at < i => Err(Refusal::new(
            "approval-expired",
            format!(
                "{what} is issued at `{}`, after `{}`",
                approval.issued_at,
                rfc3339(at)
            ),
        )
        .into()),
        _ => Err(Refusal::new(
            "approval-expired",
            format!("{what} expired at `{}`", approval.expires_at),
        )
        .into()),
    }
}

/// The newest valid approval of candidate `c` at `at`, or the reason the last one fails.
pub fn valid_approval(
    store: &Store,
    policies: &policy::Policies,
    c: &CandidateEntry,
    at: OffsetDateTime,
) -> Result<(StoredEnvelope, Approval), ReviewError> {
    let envelopes = attest::stored_envelopes(store, &c.manifest_digest, KIND_APPROVAL)?;
    let mut last: Option<ReviewError> = None;
    for e in envelopes.into_iter().rev() {
        match check_approval(store, policies, c, &e, at) {
            Ok(a) => return Ok((e, a)),
            Err(ReviewError::Refused(r)) => {
                if last.is_none() {
                    last = Some(r.into());
                }
            }
            Err(h) => return Err(h),
        }
    }
    Err(last.unwrap_or_else(|| {
        Refusal::new(
            "approval-missing",
            format!("candidate `{}` has no approval", c.module_digest),
        )
        .into()
    }))
}
