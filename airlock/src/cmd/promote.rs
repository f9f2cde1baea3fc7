//! `airlock promote DIGEST [--stage STAGE]`: append a hash-chained registry entry for an
//! approved candidate, with the evidence of every stage and the rollback tuple.

use clap::Args;
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock promote`.
#[derive(Debug, Args)]
pub struct PromoteArgs {
    /// The candidate: its module digest or manifest digest (`sha256:…`).
    #[arg(value_name = "DIGEST")]
    pub digest: String,
    /// The evidence stage promoted to [default: the one the approval names]; refused when the
    /// approval names another.
    #[arg(long, value_name = "STAGE", value_parser = super::approve::parse_stage)]
    pub stage: Option<promotion::stage::Stage>,
    #[command(flatten)]
    pub store: super::StoreArg,
}

/// Exit 0 promoted, 1 refused (one-line reason), 2 host error.
pub fn run(g: &Global, a: &PromoteArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    let store = promotion::Store::open(&a.store.dir)?;
    let now = promotion::approval::now_utc();
    let actor = promotion::default_actor();
    match promotion::registry::promote_to(&store, &policies, &a.digest, &actor, now, a.stage) {
        Ok(done) => {
            report(g, "promoted", &done)?;
            Ok(Verdict::Pass)
        }
        Err(promotion::approval::ReviewError::Refused(r)) => refused(g, "promoted", &r),
        Err(promotion::approval::ReviewError::Host(e)) => Err(e.into()),
    }
}

/// The human or JSON report of an appended entry (shared with `rollback`).
pub fn report(g: &Global, what: &str, done: &promotion::registry::Appended) -> anyhow::Result<()> {
    let e = &done.entry;
    if g.json {
        super::print_json(&json!({
            what: true,
            "entry": e,
            "hash": done.hash,
        }))?;
    } else {
        outln!("{what:<9} {} {}", e.id(), e.implementation_digest);
        outln!("          registry line {} hash {}", e.seq + 1, done.hash);
        outln!(
            "          approval {} by {}; replaces {}; rollback target {}",
            e.approval.approval_id,
            e.approval.reviewer,
            e.replaces.as_deref().unwrap_or("nothing"),
            e.rollback_target.as_deref().unwrap_or("none")
        );
        if let Some(b) = &e.marked_bad {
            outln!("          marked bad {}@{b}", e.skill);
        }
        if let Some(ev) = &e.evidence {
            let ladder: Vec<String> = ev
                .stages
                .iter()
                .map(|s| format!("{} {}", s.stage, s.status))
                .collect();
            outln!("          stage {} ({})", ev.stage, ladder.join(", "));
        }
    }
    Ok(())
}

/// Reports a refusal: one line on stderr (and `{<what>: false, code, reason}` with `--json`);
/// exit 1.
pub fn refused(
    g: &Global,
    what: &str,
    r: &promotion::approval::Refusal,
) -> anyhow::Result<Verdict> {
    if g.json {
        super::print_json(&json!({
            what: false,
            "code": r.code,
            "reason": r.message,
        }))?;
    }
    errln!("airlock: refused: {r}");
    Ok(Verdict::Fail)
}
