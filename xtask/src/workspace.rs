//! What every command shares: the guest target, running cargo and other commands, the
//! workspace root and its target directory.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The target every guest is built for.
pub(crate) const TARGET: &str = "wasm32-wasip1";

pub(crate) type Result<T, E = String> = std::result::Result<T, E>;

pub(crate) fn cargo() -> OsString {
    std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into())
}

pub(crate) fn run(cmd: &mut Command) -> Result<()> {
    let status = cmd
        .status()
        .map_err(|e| format!("cannot run `{:?}`: {e}", cmd.get_program()))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("`{}` failed ({status})", describe(cmd)))
    }
}

pub(crate) fn describe(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

pub(crate) fn output(cmd: &mut Command) -> Result<String> {
    let out = cmd
        .output()
        .map_err(|e| format!("cannot run `{}`: {e}", describe(cmd)))?;
    if !out.status.success() {
        return Err(format!(
            "`{}` failed: {}",
            describe(cmd),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    String::from_utf8(out.stdout).map_err(|_| format!("`{}` printed non-UTF-8", describe(cmd)))
}

/// The workspace root (the directory of the root `Cargo.toml`).
pub(crate) fn workspace_root() -> Result<PathBuf> {
    let manifest = output(Command::new(cargo()).args([
        "locate-project",
        "--workspace",
        "--message-format",
        "plain",
    ]))?;
    Path::new(manifest.trim())
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| format!("unexpected manifest path `{}`", manifest.trim()))
}

/// Cargo's configured target directory for this workspace.
pub(crate) fn default_target_dir(root: &Path) -> Result<PathBuf> {
    let meta = output(Command::new(cargo()).current_dir(root).args([
        "metadata",
        "--format-version",
        "1",
        "--no-deps",
        "--locked",
    ]))?;
    let v: serde_json::Value =
        serde_json::from_str(&meta).map_err(|e| format!("cargo metadata: {e}"))?;
    v.get("target_directory")
        .and_then(|t| t.as_str())
        .map(PathBuf::from)
        .ok_or_else(|| "cargo metadata has no `target_directory`".to_owned())
}
