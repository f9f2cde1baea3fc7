//! `airlock registry`: current and past versions of every promoted skill.

use clap::Args;
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock registry`.
#[derive(Debug, Args)]
pub struct RegistryArgs {
    #[command(flatten)]
    pub store: super::StoreArg,
}

/// Exit 0 listed, 1 the registry's chain does not verify, 2 host error.
pub fn run(g: &Global, a: &RegistryArgs) -> anyhow::Result<Verdict> {
    let store = promotion::Store::open(&a.store.dir)?;
    let skills = match promotion::registry::list(&store) {
        Ok(s) => s,
        Err(promotion::approval::ReviewError::Refused(r)) => {
            return super::promote::refused(g, "listed", &r);
        }
        Err(promotion::approval::ReviewError::Host(e)) => return Err(e.into()),
    };
    if g.json {
        super::print_json(&json!({ "skills": skills }))?;
        return Ok(Verdict::Pass);
    }
    if skills.is_empty() {
        outln!(
            "registry  empty (nothing promoted in `{}`)",
            a.store.dir.display()
        );
    }
    for s in &skills {
        outln!(
            "{}  current {}  rollback target {}",
            s.skill,
            s.current.as_deref().unwrap_or("none"),
            s.rollback_target.as_deref().unwrap_or("none")
        );
        for v in &s.versions {
            outln!(
                "  {:<10} {:<10} {} approved by {} ({}), promoted {}",
                v.version,
                v.status,
                v.implementation_digest,
                v.reviewer,
                v.approval_id,
                v.promoted_at
            );
        }
    }
    Ok(Verdict::Pass)
}
