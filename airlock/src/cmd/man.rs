//! `airlock man [--out DIR]`: the manual page, generated from the clap definition the binary
//! parses with (clap_mangen). Without `--out`, `airlock(1)` in roff on stdout
//! (`airlock man | man -l -`); with `--out DIR`, `airlock.1` and one `airlock-VERB.1` per verb
//! (and sub-verb) written to DIR (`man -M DIR airlock-submit` after moving them into a `man1/`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock man`.
#[derive(Debug, Args)]
pub struct ManArgs {
    /// Write `airlock.1` and an `airlock-VERB.1` page per verb to DIR (created) instead of
    /// printing `airlock.1`.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// `airlock.1` in roff, of `cli` (the binary's clap definition).
pub fn page(cli: clap::Command) -> anyhow::Result<String> {
    let mut buf = Vec::new();
    clap_mangen::Man::new(cli)
        .render(&mut buf)
        .context("cannot render the manual page")?;
    String::from_utf8(buf).context("the manual page is not UTF-8")
}

/// Writes every page of `cli` to `dir`; returns the files written, top page first.
pub fn write_pages(cli: clap::Command, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create `{}`", dir.display()))?;
    let mut cmd = cli.disable_help_subcommand(true);
    cmd.build();
    let mut written = Vec::new();
    write_tree(&cmd, dir, &mut written)?;
    Ok(written)
}

/// The page of `cmd` (named `airlock-verb-subverb` by clap's display name), then its verbs'.
fn write_tree(cmd: &clap::Command, dir: &Path, written: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let man = clap_mangen::Man::new(cmd.clone());
    let path = dir.join(man.get_filename());
    let mut buf = Vec::new();
    man.render(&mut buf)
        .with_context(|| format!("cannot render `{}`", path.display()))?;
    std::fs::write(&path, buf).with_context(|| format!("cannot write `{}`", path.display()))?;
    written.push(path);
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        write_tree(sub, dir, written)?;
    }
    Ok(())
}

/// Prints `airlock.1`, or writes every page (`--json`: `{page}` or `{written}`), of `cli`.
pub fn run(g: &Global, a: &ManArgs, cli: clap::Command) -> anyhow::Result<Verdict> {
    match &a.out {
        None => {
            let text = page(cli)?;
            if g.json {
                super::print_json(&serde_json::json!({ "page": text }))?;
            } else {
                crate::out::stdout_raw(&text);
            }
        }
        Some(dir) => {
            let written = write_pages(cli, dir)?;
            if g.json {
                super::print_json(&serde_json::json!({ "written": written }))?;
            } else {
                for p in &written {
                    outln!("written {}", p.display());
                }
            }
        }
    }
    Ok(Verdict::Pass)
}
