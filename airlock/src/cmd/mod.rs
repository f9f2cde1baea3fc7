//! One module per verb. Each takes the global flags and its own arguments and returns a
//! [`crate::verb::Verdict`] or a host error (exit 2).

pub mod approve;
pub mod check;
pub mod completions;
pub mod counterexample;
pub mod demo;
pub mod keygen;
pub mod man;
pub mod new;
pub mod policies;
pub mod promote;
pub mod registry;
pub mod replay;
pub mod review;
pub mod rollback;
pub mod run;
pub mod shadow;
pub mod submit;
pub mod verify;

use std::io::Read;
use std::path::Path;

use anyhow::Context;

use crate::verb::Global;

/// Reads the `what` file at `path`, refusing it without reading it when it is larger than
/// `limit` bytes (the policy field `limit_name`): an oversized input costs no memory.
/// The checkout this binary was built from (its guests, corpus and policies sit under it).
const BUILT_CHECKOUT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// `relative` (a path inside the repository, such as `corpus/held-out`) under the current
/// directory when it is a directory there, else under the checkout the binary was built from.
/// The default of `airlock demo --guests` (built modules are not in the binary; the corpus and
/// policies are).
pub fn checkout_dir(relative: &str) -> std::path::PathBuf {
    let here = Path::new(relative);
    if here.is_dir() {
        here.to_path_buf()
    } else {
        Path::new(BUILT_CHECKOUT).join(relative)
    }
}

/// `--store DIR`: the proposal store, for every verb that reads or writes it.
#[derive(Debug, clap::Args)]
pub struct StoreArg {
    /// The proposal store (an OCI image layout).
    #[arg(
        id = "store",
        long = "store",
        value_name = "DIR",
        env = "AIRLOCK_STORE",
        default_value = ".airlock"
    )]
    pub dir: std::path::PathBuf,
}

/// Reads a module file with memory bounded by the runner's module-size limit
/// ([`analysis::read_module`]): a larger file is streamed through its digest, never held.
pub fn read_module(
    path: &Path,
    policies: &policy::Policies,
) -> anyhow::Result<analysis::ModuleFile> {
    analysis::read_module(path, &policies.runner)
        .with_context(|| format!("cannot read module `{}`", path.display()))
}

/// [`read_module`] for the verbs that need the module's bytes (replay, counterexample): a
/// module over the size limit is refused there and then with one line on stderr (and
/// `{module_digest, module_bytes, refused, detail}` with `--json`), exit 1: the module was
/// checked and failed; nothing ran.
pub fn module_bytes_or_refuse(
    g: &Global,
    path: &Path,
    policies: &policy::Policies,
) -> anyhow::Result<Result<Vec<u8>, crate::verb::Verdict>> {
    match read_module(path, policies)? {
        analysis::ModuleFile::Bytes(b) => Ok(Ok(b)),
        analysis::ModuleFile::TooLarge(a) => {
            let detail = a
                .findings
                .first()
                .map(|f| f.message.clone())
                .unwrap_or_default();
            if g.json {
                print_json(&serde_json::json!({
                    "module_digest": a.facts.module_digest,
                    "module_bytes": a.facts.module_bytes,
                    "refused": analysis::Code::ModuleTooLarge.as_str(),
                    "detail": detail,
                }))?;
            }
            errln!(
                "airlock: refused: {}: `{}`: {detail}",
                analysis::Code::ModuleTooLarge.as_str(),
                path.display()
            );
            Ok(Err(crate::verb::Verdict::Fail))
        }
    }
}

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

/// Prints `value` as one JSON document on stdout. serde_json escapes C0 controls; the other
/// characters the sanitizer escapes (DEL, C1, bidi overrides) can only occur inside strings and
/// are written as JSON `\uXXXX` escapes, so the document stays valid and terminal-safe.
pub fn print_json(value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value).context("cannot encode report")?;
    let mut out = String::with_capacity(text.len() + 1);
    for c in text.chars() {
        if c != '\n' && promotion::sanitize::is_unsafe_char(c) {
            for unit in c.encode_utf16(&mut [0; 2]) {
                out.push_str(&format!("\\u{unit:04x}"));
            }
        } else {
            out.push(c);
        }
    }
    out.push('\n');
    crate::out::stdout_raw(&out);
    Ok(())
}
