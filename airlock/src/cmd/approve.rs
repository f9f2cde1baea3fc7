//! `airlock approve DIGEST --reviewer NAME --key FILE --expires TIME [--risk-class C]...
//! [--stage STAGE]`: a signed approval bound to the digest, `skill@version`, the risk classes,
//! the evidence stage and the expiry.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock approve`.
#[derive(Debug, Args)]
pub struct ApproveArgs {
    /// The candidate: its module digest or manifest digest (`sha256:…`).
    #[arg(value_name = "DIGEST")]
    pub digest: String,
    /// The reviewer's name in the authority policy.
    #[arg(long, value_name = "NAME")]
    pub reviewer: String,
    /// The reviewer's key file (from `airlock keygen`).
    #[arg(long, value_name = "FILE")]
    pub key: PathBuf,
    /// When the approval expires: RFC 3339 with offset, or a duration such as `8h`, `2d`.
    #[arg(long, value_name = "TIME")]
    pub expires: String,
    /// A risk class approved (repeat for several; default: every class of the cell registry).
    #[arg(long = "risk-class", value_name = "C")]
    pub risk_class: Vec<String>,
    /// The evidence stage approved (`replay`, `simulation`, `shadow`, `bounded-trial`): the
    /// candidate must have passed it and every earlier stage this airlock measures (`shadow`
    /// needs a passing `airlock shadow` receipt); `promote` records it in the registry.
    #[arg(long, value_name = "STAGE", default_value = "replay", value_parser = parse_stage)]
    pub stage: promotion::stage::Stage,
    #[command(flatten)]
    pub store: super::StoreArg,
}

/// Parses `--stage STAGE`.
pub fn parse_stage(s: &str) -> Result<promotion::stage::Stage, String> {
    promotion::stage::Stage::parse(s).ok_or_else(|| {
        format!(
            "`{s}` is not an evidence stage ({})",
            promotion::stage::Stage::names()
        )
    })
}

/// Exit 0 approved, 1 refused (one-line reason), 2 bad input or host error.
pub fn run(g: &Global, a: &ApproveArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    // Bad input first (the key file, the expiry), before the store is touched.
    let key = promotion::attest::read_key_file(&a.key)?;
    let now = promotion::approval::now_utc();
    let expires_at = promotion::approval::parse_expiry(&a.expires, now)?;
    let store = promotion::Store::open(&a.store.dir)?;
    let req = promotion::approval::ApproveRequest {
        digest: &a.digest,
        reviewer: &a.reviewer,
        key: &key,
        expires_at,
        risk_classes: a.risk_class.clone(),
        now,
        stage: a.stage,
    };
    match promotion::approval::approve(&store, &policies, &req) {
        Ok(done) => {
            if g.json {
                super::print_json(&json!({
                    "approved": true,
                    "approval": done.approval,
                    "manifest_digest": done.manifest,
                    "envelope_digest": done.envelope,
                }))?;
            } else {
                let ap = &done.approval;
                outln!("approved  {} {}", ap.skill, ap.implementation_digest);
                outln!(
                    "          {} by {} for [{}] at stage {} until {}",
                    ap.approval_id,
                    ap.reviewer,
                    ap.risk_classes.join(", "),
                    ap.stage,
                    ap.expires_at
                );
                outln!("          artifact {}", done.manifest);
            }
            Ok(Verdict::Pass)
        }
        Err(promotion::approval::ReviewError::Refused(r)) => {
            super::promote::refused(g, "approved", &r)
        }
        Err(promotion::approval::ReviewError::Host(e)) => Err(e.into()),
    }
}
