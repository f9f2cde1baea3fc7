//! One module per verb. Each takes the global flags and its own arguments and returns a
//! [`crate::Verdict`] or a host error (exit 2).

pub mod approve;
pub mod check;
pub mod counterexample;
pub mod demo;
pub mod keygen;
pub mod policies;
pub mod promote;
pub mod registry;
pub mod replay;
pub mod review;
pub mod rollback;
pub mod run;
pub mod submit;
pub mod verify;

use std::io::Read;
use std::path::Path;

use anyhow::Context;

use crate::Global;

/// Reads the `what` file at `path`, refusing it without reading it when it is larger than
/// `limit` bytes (the policy field `limit_name`): an oversized input costs no memory.
pub fn read_limited(
    path: &Path,
    what: &str,
    limit: u64,
    limit_name: &str,
) -> anyhow::Result<Vec<u8>> {
    let cannot = || format!("cannot read {what} `{}`", path.display());
    let file = std::fs::File::open(path).with_context(cannot)?;
    let too_large = |size: &str| {
        anyhow::anyhow!(
            "{what} `{}` is {size} bytes, over the {limit_name} limit of {limit} bytes",
            path.display()
        )
    };
    let len = file.metadata().with_context(cannot)?.len();
    if len > limit {
        return Err(too_large(&len.to_string()));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    // A file that grows while read, or a pipe, is capped all the same.
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .with_context(cannot)?;
    if bytes.len() as u64 > limit {
        return Err(too_large("more than"));
    }
    Ok(bytes)
}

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
