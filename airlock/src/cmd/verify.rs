//! `airlock verify`: recompute every blob digest, every receipt and approval signature and the
//! registry's hash chain; name the first bad thing (exit 1).

use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock verify`.
#[derive(Debug, Args)]
pub struct VerifyArgs {
    #[command(flatten)]
    pub store: super::StoreArg,
}

/// Exit 0 verified, 1 something does not verify, 2 not a store or unreadable.
pub fn run(g: &Global, a: &VerifyArgs) -> anyhow::Result<Verdict> {
    let policies = super::load_policies(g)?;
    let store = promotion::Store::open(&a.store.dir)?;
    let r = promotion::verify::verify(&store, &policies)?;
    if g.json {
        super::print_json(&serde_json::to_value(&r)?)?;
    } else {
        outln!(
            "verify    {} blobs, {} candidates, {} submissions, {} receipts, {} attestations, {} approvals, {} registry entries",
            r.blobs,
            r.candidates,
            r.submissions,
            r.receipts,
            r.attestations,
            r.approvals,
            r.entries
        );
        if let Some(k) = &r.pipeline_key {
            outln!("          pipeline key {k}");
        }
        if let Some(h) = &r.head {
            outln!("          registry head {} ({})", h.seq + 1, h.hash);
        }
        for n in &r.notes {
            outln!("note      {n}");
        }
        for p in &r.problems {
            outln!("BAD       {p}");
        }
        outln!("{}", if r.ok { "verified" } else { "NOT verified" });
    }
    if let Some(p) = &r.first_bad {
        errln!("airlock: verify: first bad: {p}");
    }
    Ok(if r.ok { Verdict::Pass } else { Verdict::Fail })
}
