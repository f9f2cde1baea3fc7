//! `airlock demo [--keep DIR] [--guests DIR]`: the whole promotion path on the bundled guests,
//! the built-in policies and the corpus, in a store that is kept: `./airlock-demo/` by default
//! (an earlier demo there is replaced), or `--keep DIR` (new or empty). Every path it prints
//! exists after it exits, so the review card can be opened and the store inspected.
//!
//! The steps are the table of [`table`]; this verb runs it, prints one line per step as
//! it completes and the summary (or, with `--json`, the summary document it wrote to
//! `summary.json`). Exit 0 only when every step did what it should, 1 when one did not (said on
//! its line, never hidden: a candidate that does not beat the baseline is refused and the demo
//! says so), 2 when the guests or corpus are missing or the store cannot be written.

mod table;

use std::path::PathBuf;

use clap::Args;

use crate::verb::{Global, Verdict};
use table::{Demo, Step};

/// Arguments of `airlock demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Write the store, policies, keys and review card to DIR (created; must be new or empty)
    /// instead of `./airlock-demo/`, which is created or, when it holds an earlier demo,
    /// replaced. Both are kept after the demo exits.
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// Where the bundled guest modules are (default: `guests/wasm` here, else the source tree's).
    #[arg(long, value_name = "DIR")]
    pub guests: Option<PathBuf>,
}

/// The line of one step: `ok`/`FAIL`, its name, what it did, its detail.
fn line(s: &Step) {
    outln!(
        "{:<4} {:<34} {:<22} {}",
        if s.ok { "ok" } else { "FAIL" },
        s.step,
        s.result,
        s.detail
    );
}

/// Runs the demo.
pub fn run(g: &Global, a: &DemoArgs) -> anyhow::Result<Verdict> {
    let mut demo = Demo::prepare(g, a.keep.as_deref(), a.guests.as_deref())?;
    if !g.json {
        outln!("demo in {}", demo.paths.dir.display());
    }
    let done = table::run(&mut demo, &mut |s| {
        if !g.json {
            line(s);
        }
    })?;
    let summary = &done.summary;
    if g.json {
        super::print_json(&done.document)?;
    } else {
        let failed: Vec<&str> = summary
            .steps
            .iter()
            .filter(|s| !s.ok)
            .map(|s| s.step.as_str())
            .collect();
        if summary.ok {
            outln!("demo ok: every step did what it should");
        } else {
            outln!("demo FAILED at: {}", failed.join(", "));
        }
        outln!("review card {}", demo.paths.card.display());
        outln!(
            "kept in {} (e.g. `airlock verify --store {} --policies {}`; summary.json is the \
             --json summary)",
            summary.dir.display(),
            summary.store.display(),
            summary.policies.display()
        );
    }
    Ok(if summary.ok {
        Verdict::Pass
    } else {
        Verdict::Fail
    })
}
