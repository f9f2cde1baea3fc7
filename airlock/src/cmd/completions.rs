//! `airlock completions SHELL`: the shell completion script for every verb and flag, generated
//! from the same clap definition the binary parses with (clap_complete), on stdout.
//!
//! ```sh
//! airlock completions bash > ~/.local/share/bash-completion/completions/airlock
//! airlock completions zsh > "${fpath[1]}/_airlock"
//! airlock completions fish > ~/.config/fish/completions/airlock.fish
//! ```

use anyhow::Context;
use clap::Args;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock completions`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    #[arg(value_name = "SHELL", value_enum)]
    pub shell: clap_complete::Shell,
}

/// The completion script of `cli` (the binary's clap definition) for `shell`.
pub fn script(mut cli: clap::Command, shell: clap_complete::Shell) -> anyhow::Result<String> {
    let mut buf = Vec::new();
    clap_complete::generate(shell, &mut cli, "airlock", &mut buf);
    String::from_utf8(buf).context("the completion script is not UTF-8")
}

/// Prints the script of `cli` (`--json`: `{shell, script}`).
pub fn run(g: &Global, a: &CompletionsArgs, cli: clap::Command) -> anyhow::Result<Verdict> {
    let text = script(cli, a.shell)?;
    if g.json {
        super::print_json(&serde_json::json!({
            "shell": a.shell.to_string(),
            "script": text,
        }))?;
    } else {
        crate::out::stdout_raw(&text);
    }
    Ok(Verdict::Pass)
}
