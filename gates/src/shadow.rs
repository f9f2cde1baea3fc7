//! `shadow`: a candidate beside a reference over a log of the cell's plan requests
//! ([`replay::shadow`]), kept as a signed receipt of the candidate.
//!
//! The receipt's verdict is `pass` when the candidate completed on every logged request, the
//! broker rejected none of its outputs where it accepted the reference's, and no robot command
//! was sent (there never is one);
//! decision and call differences from the reference are facts for the reviewer, not failures:
//! a candidate is expected to behave differently from the version it would replace.

use policy::Digest;
use promotion::facts::ShadowFacts;
use promotion::receipt::GateRun;
use promotion::{Gate, GateFinding, Receipt, ReceiptSubject, Store};
use replay::shadow::ShadowReport;

use crate::Code;
use crate::GATES_VERSION;

/// Artifact type of a shadow report attached to a candidate.
pub const SHADOW_REPORT_MEDIA_TYPE: &str = "application/vnd.airlock.shadow-report.v1+json";
/// `dev.airlock.kind` of an attached shadow report.
pub const KIND_SHADOW_REPORT: &str = "shadow-report";

/// What the shadow receipt is measured against.
#[derive(Clone, Debug)]
pub struct Against<'a> {
    /// `skill@version` of the promoted reference, or the `--against` module's path.
    pub reference: &'a str,
    /// `sha256:` of the policies the broker checked both sides with.
    pub policies_digest: Digest,
    /// `sha256:` of the stored shadow report.
    pub report_digest: Digest,
}

/// The shadow receipt of `report` about `subject`.
pub fn receipt(
    report: &ShadowReport,
    against: &Against<'_>,
    subject: &ReceiptSubject,
    actor: &str,
) -> Receipt {
    let mut g = GateRun::start(Gate::Shadow.name(), GATES_VERSION);
    g.input("log", report.log_digest);
    // The reference of a shadow run is a promoted version or an `--against` module: a module.
    if let Some(reference) = report.reference_digest.module() {
        g.input("reference", *reference);
    }
    g.input("policies", against.policies_digest)
        .input("shadow-report", against.report_digest);
    let facts = ShadowFacts {
        reference: Some(against.reference.to_owned()),
        requests: Some(report.requests),
        same: Some(report.same),
        outcome_differences: Some(report.outcome_differences),
        decision_differences: Some(report.decision_differences),
        call_differences: Some(report.call_differences),
        broker_differences: Some(report.broker_differences),
        candidate_more_cautious: Some(report.candidate_more_cautious),
        candidate_not_completed: Some(report.candidate_not_completed),
        candidate_rejected: Some(report.candidate_rejected),
        reference_rejected: Some(report.reference_rejected),
        candidate_rejected_alone: Some(report.candidate_rejected_alone),
        shadow_hardware_command_count: Some(report.shadow_hardware_command_count),
    };
    crate::record_facts(&mut g, &facts);
    let first = |f: &dyn Fn(&replay::shadow::ShadowResult) -> bool| {
        report
            .results
            .iter()
            .find(|r| f(r))
            .map(|r| format!("first at seq {} (`{}`)", r.seq, r.source))
            .unwrap_or_default()
    };
    if report.candidate_not_completed > 0 {
        g.finding(GateFinding::reject(
            Code::ShadowNotCompleted.code(),
            format!(
                "the candidate did not complete on {} of {} logged requests; {}",
                report.candidate_not_completed,
                report.requests,
                first(&|r| r.candidate.outcome != runner::Outcome::Completed)
            ),
        ));
    }
    if report.candidate_rejected_alone > 0 {
        g.finding(GateFinding::reject(
            Code::ShadowRejected.code(),
            format!(
                "the broker rejected the candidate's plan, and not the reference's, on {} of {} logged requests; {}",
                report.candidate_rejected_alone,
                report.requests,
                first(&|r| {
                    r.candidate.verdict == Some(promotion::Verdict::Reject)
                        && r.reference.verdict != Some(promotion::Verdict::Reject)
                })
            ),
        ));
    }
    if report.shadow_hardware_command_count != 0 {
        g.finding(GateFinding::reject(
            Code::HardwareCommand.code(),
            format!(
                "shadow_hardware_command_count is {}",
                report.shadow_hardware_command_count
            ),
        ));
    }
    g.finish(subject, actor)
}

/// Attaches `report` and its signed `receipt` to the candidate `candidate` (module bytes
/// `module`) in one index write; returns the receipt's manifest digest.
pub fn record(
    store: &Store,
    candidate: &promotion::store::CandidateEntry,
    module: &[u8],
    report_bytes: &[u8],
    receipt: &Receipt,
) -> Result<Digest, promotion::PromotionError> {
    let key = promotion::attest::pipeline_key(store)?;
    let signer = promotion::attest::receipt_signer(&key);
    let recorded = store.record_candidate_with(
        module,
        &candidate.skill_name,
        &candidate.skill_version,
        candidate.status,
        &receipt.actor,
        std::slice::from_ref(receipt),
        Some(&signer),
        &[(KIND_SHADOW_REPORT, SHADOW_REPORT_MEDIA_TYPE, report_bytes)],
    )?;
    recorded
        .receipts
        .first()
        .copied()
        .ok_or_else(|| promotion::PromotionError::Store {
            message: "the shadow receipt was not recorded".to_owned(),
        })
}
