//! `airlock completions SHELL`: the shell completion script for every verb and flag, generated
//! from the same clap definition the binary parses with (clap_complete), on stdout.
//!
//! ```sh
//! airlock completions bash > ~/.local/share/bash-completion/completions/airlock
//! airlock completions zsh > "${fpath[1]}/_airlock"
//! airlock completions fish > ~/.config/fish/completions/airlock.fish
//! ```

use anyhow::Context;
use clap::{Args, CommandFactory};

use crate::{Global, Verdict};

/// Arguments of `airlock completions`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    #[arg(value_name = "SHELL", value_enum)]
    pub shell: clap_complete::Shell,
}

/// The completion script for `shell`.
pub fn script(shell: clap_complete::Shell) -> anyhow::Result<String> {
    let mut cmd = crate::Cli::command();
    let mut buf = Vec::new();
    clap_complete::generate(shell, &mut cmd, "airlock", &mut buf);
    String::from_utf8(buf).context("the completion script is not UTF-8")
}

/// Prints the script (`--json`: `{shell, script}`).
pub fn run(g: &Global, a: &CompletionsArgs) -> anyhow::Result<Verdict> {
    let text = script(a.shell)?;
    if g.json {
        super::print_json(&serde_json::json!({
            "shell": a.shell.to_string(),
            "script": text,
        }))?;
    } else {
        crate::stdout_raw(&text);
    }
    Ok(Verdict::Pass)
}
