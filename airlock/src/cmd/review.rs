//! `airlock review DIGEST [--html FILE]`: the review card of a candidate — identity, every gate
//! and its verdict, candidate vs baseline vs promoted on the same episodes, the fuel/latency
//! distribution, counterexamples, approvals and the exact rollback tuple.
//!
//! Exit status: 0 the card was produced and every gate passed (ready for approval) · 1 the card
//! was produced but a gate is not `pass` (a `not_measured` or missing gate included) · 2 unknown
//! digest, not a store, or the HTML file cannot be written. The card (and the HTML page) is
//! produced in both the 0 and 1 cases: the verdicts are shown, the exit status reports them,
//! nothing is enforced here (`airlock approve` refuses a non-pass gate).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock review`.
#[derive(Debug, Args)]
pub struct ReviewArgs {
    /// The candidate: its module digest or manifest digest (`sha256:…`).
    #[arg(value_name = "DIGEST")]
    pub digest: String,
    /// Also write the card as one self-contained HTML page (no script, no network).
    #[arg(long, value_name = "FILE")]
    pub html: Option<PathBuf>,
    #[command(flatten)]
    pub store: super::StoreArg,
}

/// Builds the card; writes the page when asked. Returns the card.
pub fn card(
    policies: &policy::Policies,
    store: &std::path::Path,
    digest: &str,
    html: Option<&std::path::Path>,
) -> anyhow::Result<review::ReviewCard> {
    let store = promotion::Store::open(store)?;
    let card = review::build(&store, policies, digest, promotion::approval::now_utc())
        .context("cannot build the review card")?;
    if let Some(path) = html {
        std::fs::write(path, card.html())
            .with_context(|| format!("cannot write `{}`", path.display()))?;
    }
    Ok(card)
}

/// Exit 0 ready for approval, 1 a gate is not `pass`, 2 unknown digest or host error.
pub fn run(g: &Global, a: &ReviewArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    let card = card(&policies, &a.store.dir, &a.digest, a.html.as_deref())?;
    if g.json {
        let mut v = serde_json::to_value(&card).context("cannot encode the card")?;
        if let (Some(obj), Some(path)) = (v.as_object_mut(), &a.html) {
            obj.insert("html".to_owned(), serde_json::json!(path));
        }
        super::print_json(&v)?;
    } else {
        out!("{}", card.text());
        if let Some(path) = &a.html {
            outln!("html      {}", path.display());
        }
    }
    Ok(
        if card.verdict == promotion::Verdict::Pass && card.ready_for_approval {
            Verdict::Pass
        } else {
            Verdict::Fail
        },
    )
}
