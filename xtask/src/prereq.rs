//! What `cargo xtask test` and `cargo xtask build-guests` need on the machine, checked before
//! anything is built, so a first run on a fresh clone either works or says in one place what
//! to install.
//!
//! - the `wasm32-wasip1` standard library for the pinned toolchain: added with
//!   `rustup target add` when missing (without rustup: the one command that installs it);
//! - `cargo-deny` (the intake's dependency gate; several tests expect it): installed with
//!   `cargo install --locked cargo-deny@VERSION` when missing;
//! - system tools the tests call ([`TOOLS`]): named with the `apt-get install` line that adds
//!   them. One the tests fail without stops the run before the build (for the whole suite; a
//!   filtered run, `cargo xtask test ARGS`, only warns); an optional one is named and the run
//!   goes on.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::workspace::{Result, TARGET, cargo, describe, output, run};

/// The cargo-deny release installed when none is found (the one `.ci/run` installs).
pub const CARGO_DENY_VERSION: &str = "0.20.2";

/// When the tests need a tool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    /// Tests fail without it.
    Always,
    /// Tests skip without it, except under CI (`CI` set), where they fail.
    InCi,
    /// No `cargo test` uses it (a CI script does).
    Optional,
}

/// One system tool.
#[derive(Debug)]
pub struct Tool {
    /// The command (or absolute path) probed with `--version`.
    pub command: &'static str,
    /// The Debian package that has it.
    pub package: &'static str,
    /// What uses it.
    pub used_by: &'static str,
    pub need: Need,
}

/// The system tools of the tests (`.ci/run`'s `APT_REQUIRED`).
pub const TOOLS: &[Tool] = &[
    Tool {
        command: "/usr/bin/time",
        package: "time",
        used_by: "the reliability tests' peak-RSS measurements (tests/reliability/bad_input.rs)",
        need: Need::Always,
    },
    Tool {
        command: "unshare",
        package: "util-linux",
        used_by: "the read-only and full-disk store tests (tests/reliability/crash.rs)",
        need: Need::Always,
    },
    Tool {
        command: "prlimit",
        package: "util-linux",
        used_by: "the build jail's resource limits",
        need: Need::Always,
    },
    Tool {
        command: "bwrap",
        package: "bubblewrap",
        used_by: "the build jail of every source submission (promotion and reliability tests)",
        need: Need::Always,
    },
    Tool {
        command: "skopeo",
        package: "skopeo",
        used_by: "the OCI store round trip (promotion/tests/it/intake_skopeo.rs; skipped outside CI)",
        need: Need::InCi,
    },
    Tool {
        command: "chromium",
        package: "chromium",
        used_by: "the review card in a browser (.ci/review_card_browser.sh, not cargo test)",
        need: Need::Optional,
    },
];

/// A missing tool and whether the run stops for it.
#[derive(Debug, PartialEq, Eq)]
pub struct Missing {
    pub command: &'static str,
    pub package: &'static str,
    pub used_by: &'static str,
    /// The tests need it (for this environment: `InCi` only under CI).
    pub needed: bool,
    /// The run stops for it.
    pub fatal: bool,
}

/// Which of `tools` are missing (`present` probes one) and which of those stop the run:
/// a tool the tests fail without, for the whole suite (`filtered` false).
pub fn missing(
    tools: &[Tool],
    present: impl Fn(&Tool) -> bool,
    ci: bool,
    filtered: bool,
) -> Vec<Missing> {
    tools
        .iter()
        .filter(|t| !present(t))
        .map(|t| {
            let needed = match t.need {
                Need::Always => true,
                Need::InCi => ci,
                Need::Optional => false,
            };
            Missing {
                command: t.command,
                package: t.package,
                used_by: t.used_by,
                needed,
                fatal: needed && !filtered,
            }
        })
        .collect()
}

/// The report on missing tools: one line each, then the `apt-get` line that installs them
/// all. `Err` when one of them is fatal.
pub fn report(missing: &[Missing], root_user: bool) -> Result<String, String> {
    if missing.is_empty() {
        return Ok(String::new());
    }
    let mut packages: Vec<&str> = Vec::new();
    let mut text = String::new();
    for m in missing {
        if !packages.contains(&m.package) {
            packages.push(m.package);
        }
        text.push_str(&format!(
            "  {} ({}): {}{}\n",
            m.command,
            m.package,
            m.used_by,
            match (m.fatal, m.needed) {
                (true, _) => "",
                (false, true) => " [the whole suite needs it; a filtered run may not]",
                (false, false) => " [optional here]",
            }
        ));
    }
    let sudo = if root_user { "" } else { "sudo " };
    text.push_str(&format!(
        "install with: {sudo}apt-get install -y {}\n",
        packages.join(" ")
    ));
    if missing.iter().any(|m| m.fatal) {
        Err(format!(
            "the tests need tools this machine lacks:\n{text}(AIRLOCK_XTASK_NO_PREREQS=1 runs anyway)"
        ))
    } else {
        Ok(format!("tools missing (the run goes on):\n{text}"))
    }
}

/// True when `command --version` runs and succeeds.
fn runs(command: &str) -> bool {
    Command::new(command)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn present(t: &Tool) -> bool {
    if t.command == "chromium" {
        return runs("chromium") || runs("chromium-browser");
    }
    if t.command.starts_with('/') {
        // GNU time has no `--version` on every build; the tests call this exact path.
        return Path::new(t.command).is_file();
    }
    runs(t.command)
}

fn is_root() -> bool {
    use std::os::unix::fs::MetadataExt as _;
    std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
}

/// Checks (and where it can, installs) what `cargo xtask test` needs. `filtered`: the run has
/// extra arguments, so a missing tool may not matter; it is named, not fatal.
pub fn test_prerequisites(filtered: bool) -> Result<()> {
    if std::env::var_os("AIRLOCK_XTASK_NO_PREREQS").is_some() {
        eprintln!("xtask: AIRLOCK_XTASK_NO_PREREQS is set: not checking the test prerequisites");
        return Ok(());
    }
    ensure_cargo_deny()?;
    let ci = std::env::var_os("CI").is_some();
    let gaps = missing(TOOLS, present, ci, filtered);
    let note = report(&gaps, is_root())?;
    if !note.is_empty() {
        eprint!("xtask: {note}");
    }
    Ok(())
}

/// `cargo install --locked cargo-deny@VERSION` when `cargo-deny` is not on the PATH.
fn ensure_cargo_deny() -> Result<()> {
    if runs("cargo-deny") {
        return Ok(());
    }
    eprintln!(
        "xtask: cargo-deny is not installed (the intake's dependency gate needs it); running \
         `cargo install --locked cargo-deny@{CARGO_DENY_VERSION}` (a few minutes, once)"
    );
    // From `/`, so the install never reads this workspace's Cargo.lock or config.
    run(Command::new(cargo())
        .current_dir("/")
        .args(["install", "--locked"])
        .arg(format!("cargo-deny@{CARGO_DENY_VERSION}")))
    .map_err(|e| {
        format!(
            "{e}: install it by hand with `cargo install --locked cargo-deny@{CARGO_DENY_VERSION}`"
        )
    })
}

/// What to do about the wasm target.
#[derive(Debug, PartialEq, Eq)]
pub enum TargetPlan {
    /// The standard library is there.
    Present,
    /// `rustup target add`, run in the workspace root: rustup resolves the toolchain the way
    /// it does for the cargo running xtask (`RUSTUP_TOOLCHAIN`, else rust-toolchain.toml), so
    /// the target lands where the guests are built. (A name read from the sysroot path would
    /// be wrong when the pinned toolchain is a link to another one, as `1.95.0` → `stable`.)
    Add,
    /// No rustup: the message naming the one command that fixes it.
    Fail(String),
}

/// Decides from what the toolchain has: `sysroot` (rustc's), whether its `lib/rustlib/<TARGET>`
/// exists, and whether rustup runs.
pub fn target_plan(sysroot: &Path, has_target: bool, rustup: bool) -> TargetPlan {
    if has_target {
        return TargetPlan::Present;
    }
    if rustup {
        return TargetPlan::Add;
    }
    TargetPlan::Fail(format!(
        "the Rust toolchain at `{}` has no `{TARGET}` standard library, and rustup is not \
         installed to add it. Install rustup, which then installs the toolchain \
         rust-toolchain.toml pins together with `{TARGET}`: \
         `curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs | sh`",
        sysroot.display()
    ))
}

/// The rustc beside the cargo that runs xtask (the pinned toolchain's), else `rustc`.
fn rustc() -> PathBuf {
    let beside = PathBuf::from(cargo()).with_file_name("rustc");
    if beside.is_file() {
        beside
    } else {
        PathBuf::from("rustc")
    }
}

/// Adds the wasm target when the toolchain lacks it (see [`target_plan`]).
pub fn ensure_wasm_target(root: &Path) -> Result<()> {
    let sysroot = output(
        Command::new(rustc())
            .current_dir(root)
            .args(["--print", "sysroot"]),
    )?;
    let sysroot = PathBuf::from(sysroot.trim());
    let has = sysroot
        .join("lib/rustlib")
        .join(TARGET)
        .join("lib")
        .is_dir();
    let plan = target_plan(&sysroot, has, !has && runs("rustup"));
    match plan {
        TargetPlan::Present => Ok(()),
        TargetPlan::Fail(message) => Err(message),
        TargetPlan::Add => {
            let mut cmd = Command::new("rustup");
            cmd.current_dir(root).args(["target", "add", TARGET]);
            eprintln!(
                "xtask: the toolchain at `{}` has no `{TARGET}` standard library: running `{}`",
                sysroot.display(),
                describe(&cmd)
            );
            run(&mut cmd)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tool_the_tests_fail_without_stops_the_whole_suite_only() {
        let none = |_: &Tool| false;
        let all = missing(TOOLS, none, false, false);
        assert_eq!(all.len(), TOOLS.len());
        let fatal: Vec<&str> = all.iter().filter(|m| m.fatal).map(|m| m.command).collect();
        assert_eq!(fatal, ["/usr/bin/time", "unshare", "prlimit", "bwrap"]);
        // Under CI skopeo's test fails instead of skipping.
        let ci = missing(TOOLS, none, true, false);
        assert!(ci.iter().any(|m| m.command == "skopeo" && m.fatal));
        assert!(ci.iter().any(|m| m.command == "chromium" && !m.fatal));
        // A filtered run only names them.
        assert!(missing(TOOLS, none, true, true).iter().all(|m| !m.fatal));
        assert!(missing(TOOLS, |_| true, true, false).is_empty());
    }

    #[test]
    fn the_report_names_each_tool_and_one_apt_get_line() {
        let gaps = missing(TOOLS, |t| t.package != "util-linux", false, false);
        let e = report(&gaps, false).unwrap_err();
        assert!(e.contains("unshare (util-linux)"), "{e}");
        assert!(e.contains("prlimit (util-linux)"), "{e}");
        assert!(
            e.contains("install with: sudo apt-get install -y util-linux\n"),
            "{e}"
        );
        let gaps = missing(TOOLS, |t| t.command != "chromium", false, false);
        let note = report(&gaps, true).unwrap();
        assert!(
            note.contains("install with: apt-get install -y chromium"),
            "{note}"
        );
        assert_eq!(report(&[], true).unwrap(), "");
    }

    #[test]
    fn a_missing_wasm_target_is_added_with_rustup_or_named() {
        let rustup_home = Path::new("/home/u/.rustup/toolchains/1.95.0-x86_64-unknown-linux-gnu");
        assert_eq!(target_plan(rustup_home, true, true), TargetPlan::Present);
        assert_eq!(target_plan(rustup_home, false, true), TargetPlan::Add);
        assert_eq!(target_plan(Path::new("/usr"), false, true), TargetPlan::Add);
        match target_plan(Path::new("/usr"), false, false) {
            TargetPlan::Fail(m) => {
                assert!(m.contains("sh.rustup.rs"), "{m}");
                assert!(m.contains("`/usr`"), "{m}");
            }
            other => panic!("{other:?}"),
        }
    }
}
