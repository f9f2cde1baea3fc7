//! One module per verb. Each takes the global flags and its own arguments and returns a
//! [`crate::Verdict`] or a host error (exit 2).

pub mod approve;
pub mod check;
pub mod counterexample;
pub mod keygen;
pub mod policies;
pub mod promote;
pub mod registry;
pub mod replay;
pub mod rollback;
pub mod run;
pub mod submit;
pub mod verify;

use anyhow::Context;

use crate::Global;

/// Loads the policy set named by `--policies`, or the built-in one.
pub fn load_policies(g: &Global) -> anyhow::Result<policy::Policies> {
    match &g.policies {
        Some(dir) => policy::Policies::load(dir).context("invalid policies"),
        None => policy::Policies::builtin().context("invalid built-in policies"),
    }
}

/// Prints `value` as one JSON document on stdout.
pub fn print_json(value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).context("cannot encode report")?;
    println!("{text}");
    Ok(())
}
