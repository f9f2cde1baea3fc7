//! `test` and `bench`: the workspace's tests and the benchmark suite, each after
//! `build-guests`.

use std::path::PathBuf;
use std::process::Command;

use crate::guests::build_guests;
use crate::prereq;
use crate::workspace::{Result, TARGET, cargo, output, run, workspace_root};

pub(crate) fn test(extra: &[String]) -> Result<()> {
    prereq::test_prerequisites(!extra.is_empty())?;
    build_guests()?;
    let root = workspace_root()?;
    run(Command::new(cargo())
        .current_dir(root)
        .args(test_args(extra)))
}

/// `cargo test --workspace --locked EXTRA`, without `--workspace` when EXTRA names packages
/// (`-p X` / `--package X`): cargo would otherwise test the whole workspace and ignore them.
fn test_args(extra: &[String]) -> Vec<String> {
    let names_package = extra.iter().take_while(|a| *a != "--").any(|a| {
        a == "-p"
            || a == "--package"
            || a.starts_with("--package=")
            || (a.starts_with("-p") && a.len() > 2)
    });
    let mut v = vec!["test".to_owned()];
    if !names_package {
        v.push("--workspace".to_owned());
    }
    v.push("--locked".to_owned());
    v.extend(extra.iter().cloned());
    v
}

/// `build-guests`, the Extism plugin (`bench/extism_echo`, wasm32-wasip1) copied to
/// `bench/wasm/extism_echo.wasm`, then the benchmark binary with `extra` arguments.
pub(crate) fn bench(extra: &[String]) -> Result<()> {
    build_guests()?;
    let root = workspace_root()?;
    let manifest = root.join("bench").join("Cargo.toml");
    run(Command::new(cargo())
        .current_dir(&root)
        .args(["build", "--release", "--locked", "--manifest-path"])
        .arg(&manifest)
        .args(["--package", "extism_echo", "--target", TARGET]))?;
    let meta = output(
        Command::new(cargo())
            .current_dir(&root)
            .args(["metadata", "--format-version", "1", "--no-deps", "--locked"])
            .arg("--manifest-path")
            .arg(&manifest),
    )?;
    let v: serde_json::Value =
        serde_json::from_str(&meta).map_err(|e| format!("cargo metadata: {e}"))?;
    let target_dir = v
        .get("target_directory")
        .and_then(|t| t.as_str())
        .map(PathBuf::from)
        .ok_or_else(|| "cargo metadata has no `target_directory`".to_owned())?;
    let plugin = target_dir
        .join(TARGET)
        .join("release")
        .join("extism_echo.wasm");
    let out = root.join("bench").join("wasm");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    let dest = out.join("extism_echo.wasm");
    std::fs::copy(&plugin, &dest).map_err(|e| {
        format!(
            "cannot copy `{}` to `{}`: {e}",
            plugin.display(),
            dest.display()
        )
    })?;
    run(Command::new(cargo())
        .current_dir(&root)
        .args(["run", "--release", "--locked", "--manifest-path"])
        .arg(&manifest)
        .args(["--package", "airlock-bench", "--"])
        .args(extra))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_names_packages_without_the_whole_workspace() {
        let a = |s: &str| s.split_whitespace().map(str::to_owned).collect::<Vec<_>>();
        assert_eq!(test_args(&[]), a("test --workspace --locked"));
        assert_eq!(
            test_args(&a("--no-fail-fast")),
            a("test --workspace --locked --no-fail-fast")
        );
        assert_eq!(test_args(&a("-p xtask")), a("test --locked -p xtask"));
        assert_eq!(
            test_args(&a("--package=broker")),
            a("test --locked --package=broker")
        );
        // After `--` the arguments are the test binary's, not cargo's.
        assert_eq!(test_args(&a("-- -p")), a("test --workspace --locked -- -p"));
    }
}
