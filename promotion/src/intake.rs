//! `airlock submit`: take a module or a guest crate into the proposal store.

use std::path::Path;

use serde::Serialize;

use crate::PromotionError;
use crate::media::{DSSE_MEDIA_TYPE, KIND_SUBMISSION};
use crate::receipt::{GateFinding, GateRun, Receipt, ReceiptSubject, Verdict};
use crate::source::{SourcePolicy, intake_crate};
use crate::status::CandidateStatus;
use crate::store::{Recorded, Store};
use crate::submitter::Submitter;
use policy::Digest;

/// A skill id `NAME@VERSION` as submitted, validated so it can never name a path: the one
/// rule of [`policy::skill_id`] (a semantic version).
pub use policy::SkillId;

/// A refused skill id is bad input (exit 2), with the one line that says why.
impl From<policy::SkillIdError> for PromotionError {
    fn from(e: policy::SkillIdError) -> Self {
        PromotionError::Usage {
            message: e.to_string(),
        }
    }
}

/// Outcome of a submission (CONTRACT.md §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// Every intake gate passed; the candidate waits for the later gates and review.
    AwaitingReview,
    /// A gate refused it (the receipts say which and why).
    Rejected,
}

impl Status {
    /// The status code.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::AwaitingReview => "awaiting-review",
            Status::Rejected => "rejected",
        }
    }
}

impl From<Status> for CandidateStatus {
    fn from(s: Status) -> Self {
        match s {
            Status::AwaitingReview => CandidateStatus::AwaitingReview,
            Status::Rejected => CandidateStatus::Rejected,
        }
    }
}

/// What a submission did: intake's result ([`submit`]), or the whole airlock's when the
/// post-intake gates ran after it (`gates::submit`, which fills the same fields).
#[derive(Clone, Debug, Serialize)]
pub struct Submission {
    /// `sha256:` of the module (the implementation digest); `null` when no module was built.
    pub digest: Option<Digest>,
    /// `awaiting-review` or `rejected`.
    pub status: Status,
    /// One receipt per gate that ran (or was recorded as not run), in order.
    pub gates: Vec<Receipt>,
    /// Where it was recorded; `null` when the store was left unchanged (nothing to record).
    pub recorded: Option<Recorded>,
    /// The first refusal, on one line; `null` when awaiting review.
    pub cause: Option<String>,
    /// The property-test seed used; `null` when the property gate did not run.
    pub seed: Option<u64>,
    /// Counterexamples the property tests saved.
    pub counterexamples: Vec<crate::facts::SavedCounterexample>,
}

/// Inputs that are the same for every submission.
#[derive(Debug)]
pub struct SubmitContext<'a> {
    /// The policy set (runner policy for static analysis).
    pub policies: &'a policy::Policies,
    /// The source-intake policy.
    pub source_policy: &'a SourcePolicy,
    /// Who submits: the registered name of the submitter's key (recorded in every receipt).
    /// [`submit`] refuses a context whose actor is not [`SubmitContext::submitter`]'s name.
    pub actor: String,
    /// The authenticated submitter, who signs the submission.
    pub submitter: &'a Submitter,
}

impl<'a> SubmitContext<'a> {
    /// The context of `submitter`'s submissions (the actor is its registered name).
    pub fn new(
        policies: &'a policy::Policies,
        source_policy: &'a SourcePolicy,
        submitter: &'a Submitter,
    ) -> Self {
        Self {
            policies,
            source_policy,
            actor: submitter.name().to_owned(),
            submitter,
        }
    }
}

/// Version of the static-analysis gate.
pub const STATIC_ANALYSIS_GATE_VERSION: &str = analysis::ANALYSIS_VERSION;

/// Runs the static-analysis gate on `module`.
pub fn static_analysis_gate(
    module: &[u8],
    subject: &ReceiptSubject,
    policies: &policy::Policies,
    actor: &str,
) -> Receipt {
    analysis_receipt(
        &analysis::analyze(module, &policies.runner),
        subject,
        policies,
        actor,
    )
}

/// The static-analysis receipt of an analysis already made (of bytes, or of a file too large to
/// read: [`analysis::read_module`]).
fn analysis_receipt(
    a: &analysis::Analysis,
    subject: &ReceiptSubject,
    policies: &policy::Policies,
    actor: &str,
) -> Receipt {
    let mut g = GateRun::start(
        crate::Gate::StaticAnalysis.name(),
        STATIC_ANALYSIS_GATE_VERSION,
    );
    g.input("module", a.facts.module_digest)
        .input("policies", policies.digest);
    for f in &a.findings {
        g.finding(GateFinding::reject(f.code.as_str(), f.message.clone()));
    }
    let facts = crate::facts::StaticAnalysisFacts {
        analysis: Some(a.facts.clone()),
        limits: Some(a.limits),
    };
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(&facts) {
        for (k, v) in m {
            g.fact(&k, v);
        }
    }
    g.finish(subject, actor)
}

/// Submits `source` (a `.wasm` file or a guest crate directory) as `skill` to the store at
/// `store_path`. Host errors and bad input (missing file, not a crate) are `Err` and leave the
/// store unchanged; a module that exists but is refused is recorded with status `rejected`.
pub fn submit(
    store_path: &Path,
    source: &Path,
    skill: &SkillId,
    ctx: &SubmitContext<'_>,
) -> Result<Submission, PromotionError> {
    // The door: the submitter's key must (still) be registered under the actor's name.
    let registered = ctx
        .policies
        .authority
        .submitter_by_key(&ctx.submitter.public_key_hex());
    if registered.map(|s| s.name.as_str()) != Some(ctx.actor.as_str())
        || ctx.submitter.name() != ctx.actor
    {
        return Err(PromotionError::Usage {
            message: format!(
                "submitter-unknown: `{}` is not the registered owner of key `{}`",
                crate::sanitize::line(&ctx.actor),
                ctx.submitter.public_key_hex()
            ),
        });
    }
    let meta = std::fs::metadata(source).map_err(|e| PromotionError::Usage {
        message: format!("cannot read `{}`: {e}", source.display()),
    })?;
    let mut subject = ReceiptSubject {
        skill: skill.id(),
        digest: None,
    };
    let mut gates = Vec::new();
    let module = if meta.is_dir() {
        if !source.join("Cargo.toml").is_file() {
            return Err(PromotionError::Usage {
                message: format!("`{}` is not a crate (no Cargo.toml)", source.display()),
            });
        }
        let out = intake_crate(source, &subject, ctx.source_policy, &ctx.actor)?;
        gates.extend(out.receipts);
        out.module
    } else {
        let read = analysis::read_module(source, &ctx.policies.runner).map_err(|e| {
            PromotionError::Usage {
                message: format!("cannot read `{}`: {e}", source.display()),
            }
        })?;
        match read {
            analysis::ModuleFile::Bytes(b) => Some(b),
            // Over the size limit: never held in memory and never stored; the rejection names
            // it by its real digest and length.
            analysis::ModuleFile::TooLarge(a) => {
                subject.digest = Some(a.facts.module_digest);
                gates.push(analysis_receipt(&a, &subject, ctx.policies, &ctx.actor));
                None
            }
        }
    };
    let mut recordable = false;
    if let Some(m) = &module {
        subject.digest = Some(Digest::of(m));
        for g in &mut gates {
            g.subject = subject.clone();
        }
        let r = static_analysis_gate(m, &subject, ctx.policies, &ctx.actor);
        recordable = !r
            .findings
            .iter()
            .any(|f| f.code == analysis::Code::NotWasm.as_str());
        gates.push(r);
    }
    let verdict = Verdict::overall(gates.iter().map(|g| g.verdict));
    let status = if verdict == Verdict::Pass && module.is_some() {
        Status::AwaitingReview
    } else {
        Status::Rejected
    };
    let cause = gates.iter().find_map(|g| {
        g.findings
            .first()
            .map(|f| format!("{}: {}: {}", g.gate.name, f.code, f.message))
    });
    let (source_kind, source_digest) = if meta.is_dir() {
        let tree = gates
            .iter()
            .find(|g| g.gate.name == "source-tree")
            .and_then(|g| g.inputs.get("source-tree"))
            .copied();
        ("crate", tree)
    } else {
        ("module", subject.digest)
    };
    let recorded = match (&module, recordable) {
        (Some(m), true) => {
            // A module from a crate has the source-tree gate's digest, a file its own.
            let source_digest = source_digest.ok_or_else(|| PromotionError::Store {
                message: "the source-tree receipt names no `source-tree` digest".to_owned(),
            })?;
            let submission =
                ctx.submitter
                    .sign(&skill.id(), &Digest::of(m), source_kind, &source_digest)?;
            let store = Store::open_or_init(store_path)?;
            // Every receipt is signed (in-toto Statement in a DSSE envelope) as it lands, in
            // the same index write: a crash never leaves an unsigned receipt behind.
            let key = crate::attest::pipeline_key(&store)?;
            let signer = crate::attest::receipt_signer(&key);
            let sign: &crate::store::Signer<'_> = &signer;
            let rec = store.record_candidate_with(
                m,
                &skill.name,
                &skill.version,
                status.into(),
                &ctx.actor,
                &gates,
                Some(sign),
                &[(KIND_SUBMISSION, DSSE_MEDIA_TYPE, submission.as_slice())],
            )?;
            // Idempotent: signs nothing new (kept for receipts recorded before this change).
            crate::attest::attest_candidate(&store, &rec.candidate.manifest_digest)?;
            Some(rec)
        }
        _ => None,
    };
    Ok(Submission {
        digest: subject.digest,
        status,
        gates,
        recorded,
        cause,
        seed: None,
        counterexamples: Vec::new(),
    })
}

/// The acting user's name for records that need no authority (the registry's `actor` of a
/// promote or rollback): `AIRLOCK_ACTOR`, else `USER`, else `unknown`. Never an identity for
/// an authority check: submitters are the owners of registered keys ([`Submitter`]).
pub fn default_actor() -> String {
    std::env::var("AIRLOCK_ACTOR")
        .or_else(|_| std::env::var("USER"))
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".to_owned())
}
