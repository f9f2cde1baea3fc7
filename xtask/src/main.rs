//! `cargo xtask <command>`: workspace automation.
//!
//! - `build-guests`: builds every guest crate under `guests/` (a crate with `src/main.rs`) with
//!   `--release --locked --target wasm32-wasip1` into cargo's target directory, with the build
//!   machine's paths remapped (`<workspace>` → `/airlock`, `<cargo home>` → `/cargo`,
//!   `<target dir>` → `/target`) so the bytes do not depend on where the checkout lives; checks
//!   each module's imports against `policies/runner.toml`; copies `<name>.wasm` to
//!   `guests/wasm/`; prints name, size and sha256.
//! - `repro`: two clean builds in two fresh temporary target directories; fails unless every
//!   guest's digest is identical.
//!   Adds the `wasm32-wasip1` target with rustup when the toolchain lacks it.
//! - `test [ARGS…]`: checks the tools the tests need (see [`prereq`]: cargo-deny is installed
//!   when missing, a missing system tool is named with the `apt-get` line that installs it),
//!   `build-guests`, then `cargo test --workspace --locked ARGS…`.
//! - `bench [-- ARGS…]`: `build-guests`, builds the Extism echo plugin of the separate `bench/`
//!   workspace for wasm32-wasip1 into `bench/wasm/`, then
//!   `cargo run --release --locked --manifest-path bench/Cargo.toml -- ARGS…` (see
//!   BENCHMARKS.md). A leading `--` is accepted and dropped.
//! - `mutants [--sample N] [--seed S] [--only TEXT]... [--fail-on-gap] [--json FILE]`: the airlock's mutation score on the
//!   bundled candidate planner (see the `mutants` module).

use std::process::ExitCode;

#[cfg(test)]
mod doc_commands;
mod guests;
mod mutants;
mod prereq;
mod suites;
mod workspace;

use workspace::Result;

/// One `cargo xtask` command line, parsed.
#[derive(Debug, PartialEq)]
enum Task {
    BuildGuests,
    Repro,
    /// Arguments for `cargo test --workspace --locked` (a `--` in them stays: it separates
    /// cargo's arguments from the test binaries').
    Test(Vec<String>),
    /// Arguments for the benchmark binary.
    Bench(Vec<String>),
    Mutants(mutants::Options),
    Help,
}

/// Parses the arguments after `cargo xtask`. A `--` right after the command is accepted and
/// dropped where the command's arguments are its own (`bench -- --json FILE`, the form
/// BENCHMARKS.md gives, passes `--json FILE` to the benchmark binary, not `-- --json FILE`).
fn parse(args: &[String]) -> Result<Task> {
    let Some((cmd, rest)) = args.split_first() else {
        return Err(format!("missing command\n\n{USAGE}"));
    };
    let own = match rest.split_first() {
        Some((dash, tail)) if dash == "--" => tail,
        _ => rest,
    };
    let no_args = |task: Task| {
        if own.is_empty() {
            Ok(task)
        } else {
            Err(format!(
                "`{cmd}` takes no arguments (got `{}`)\n\n{USAGE}",
                own.join(" ")
            ))
        }
    };
    match cmd.as_str() {
        "build-guests" => no_args(Task::BuildGuests),
        "repro" => no_args(Task::Repro),
        "test" => Ok(Task::Test(rest.to_vec())),
        "bench" => Ok(Task::Bench(own.to_vec())),
        "mutants" => mutants::parse(own).map(Task::Mutants),
        "help" | "--help" | "-h" => no_args(Task::Help),
        other => Err(format!("unknown command `{other}`\n\n{USAGE}")),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = parse(&args).and_then(|task| match task {
        Task::BuildGuests => guests::build_guests().map(|_| ()),
        Task::Repro => guests::repro(),
        Task::Test(extra) => suites::test(&extra),
        Task::Bench(extra) => suites::bench(&extra),
        Task::Mutants(o) => mutants::mutants(o),
        Task::Help => {
            print!("{USAGE}");
            Ok(())
        }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}

const USAGE: &str = "usage: cargo xtask <command>

commands:
  build-guests   build every guest (release, locked, wasm32-wasip1, remapped paths), copy
                 them to guests/wasm/ and print name, size and sha256
  repro          two clean builds in fresh temporary target dirs; fail unless the digests agree
  test [ARGS]    check the tests' prerequisites (installs cargo-deny, names missing system
                 tools), build-guests, then `cargo test --workspace --locked ARGS`
  bench [-- ARGS]
                 build-guests and the Extism echo plugin, then run the benchmark suite
                 (`bench/`, its own workspace) with ARGS, e.g. `-- --json bench.json`
  mutants [--sample N] [--seed S] [--only TEXT]... [--fail-on-gap] [--json FILE]
                 mutants of guests/candidate_planner (cargo-mutants, installed when missing)
                 built to wasm and submitted with the default gates; prints the score
";

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_owned).collect()
    }

    #[test]
    fn a_leading_double_dash_is_dropped_where_the_arguments_are_the_commands_own() {
        // BENCHMARKS.md's form: the bench binary gets `--json FILE`, not `-- --json FILE`.
        assert_eq!(
            parse(&args("bench -- --json bench.json")),
            Ok(Task::Bench(args("--json bench.json")))
        );
        assert_eq!(
            parse(&args("bench --json bench.json")),
            Ok(Task::Bench(args("--json bench.json")))
        );
        assert!(matches!(
            parse(&args("mutants -- --sample 8 --seed 3")),
            Ok(Task::Mutants(_))
        ));
        assert_eq!(parse(&args("build-guests --")), Ok(Task::BuildGuests));
        // `cargo test` needs its own `--` (it separates the test binaries' arguments).
        assert_eq!(
            parse(&args("test -- --nocapture")),
            Ok(Task::Test(args("-- --nocapture")))
        );
        let e = parse(&args("build-guests --release")).unwrap_err();
        assert!(
            e.starts_with("`build-guests` takes no arguments (got `--release`)"),
            "{e}"
        );
        let e = parse(&args("bild-guests")).unwrap_err();
        assert!(e.starts_with("unknown command `bild-guests`"), "{e}");
        assert!(parse(&[]).unwrap_err().starts_with("missing command"));
        assert!(parse(&args("mutants --sample x")).is_err());
    }

    /// Every `cargo xtask …` command of README.md, BENCHMARKS.md, RELIABILITY.md and
    /// fuzz/README.md parses with the parser `main` uses.
    #[test]
    fn every_cargo_xtask_command_the_docs_give_parses() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        let found: Vec<doc_commands::DocCommand> = doc_commands::commands(root)
            .into_iter()
            .filter(|c| c.program == doc_commands::Program::Xtask)
            .collect();
        let mut bad = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for c in &found {
            for form in c.forms() {
                seen.insert(form.first().cloned().unwrap_or_default());
                if let Err(e) = parse(&form) {
                    let first = e.lines().next().unwrap_or_default().to_owned();
                    bad.push(format!("{}: `{}`: {first}", c.at, c.text));
                }
            }
        }
        assert!(
            bad.is_empty(),
            "commands in the docs that xtask refuses:\n{}",
            bad.join("\n")
        );
        // The docs give these (a doc losing one would lose its check too).
        for cmd in ["build-guests", "test", "bench", "mutants", "repro"] {
            assert!(
                seen.contains(cmd),
                "no `cargo xtask {cmd}` found in the docs: {seen:?}"
            );
        }
    }
}
