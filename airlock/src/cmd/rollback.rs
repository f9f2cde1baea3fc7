//! `airlock rollback SKILL [--to VERSION]`: append an entry making an earlier good version
//! current (never deletes, never to a version marked bad).

use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock rollback`.
#[derive(Debug, Args)]
pub struct RollbackArgs {
    /// The skill name.
    #[arg(value_name = "SKILL")]
    pub skill: String,
    /// The version to make current (default: the current version's rollback target).
    #[arg(long, value_name = "VERSION")]
    pub to: Option<String>,
    #[command(flatten)]
    pub store: super::StoreArg,
}

/// Exit 0 rolled back, 1 refused (one-line reason), 2 host error.
pub fn run(g: &Global, a: &RollbackArgs) -> anyhow::Result<Verdict> {
    let store = promotion::Store::open(&a.store.dir)?;
    let now = promotion::approval::now_utc();
    let actor = promotion::default_actor();
    match promotion::registry::rollback(&store, &a.skill, a.to.as_deref(), &actor, now) {
        Ok(done) => {
            super::promote::report(g, "rolled_back", &done)?;
            Ok(Verdict::Pass)
        }
        Err(promotion::approval::ReviewError::Refused(r)) => {
            super::promote::refused(g, "rolled_back", &r)
        }
        Err(promotion::approval::ReviewError::Host(e)) => Err(e.into()),
    }
}
