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

use std::ffi::OsString;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use sha2::{Digest, Sha256};

#[cfg(test)]
mod doc_commands;
mod mutants;
mod prereq;

const TARGET: &str = "wasm32-wasip1";

type Result<T, E = String> = std::result::Result<T, E>;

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
        Task::BuildGuests => build_guests().map(|_| ()),
        Task::Repro => repro(),
        Task::Test(extra) => test(&extra),
        Task::Bench(extra) => bench(&extra),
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

/// One built guest.
struct Built {
    name: String,
    path: PathBuf,
    size: u64,
    sha256: String,
}

fn cargo() -> OsString {
    std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into())
}

fn run(cmd: &mut Command) -> Result<()> {
    let status = cmd
        .status()
        .map_err(|e| format!("cannot run `{:?}`: {e}", cmd.get_program()))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("`{}` failed ({status})", describe(cmd)))
    }
}

fn describe(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

fn output(cmd: &mut Command) -> Result<String> {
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
fn workspace_root() -> Result<PathBuf> {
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
fn default_target_dir(root: &Path) -> Result<PathBuf> {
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

fn cargo_home() -> Result<PathBuf> {
    if let Some(h) = std::env::var_os("CARGO_HOME") {
        return Ok(PathBuf::from(h));
    }
    std::env::var_os("HOME")
        .map(|h| PathBuf::from(h).join(".cargo"))
        .ok_or_else(|| "neither CARGO_HOME nor HOME is set".to_owned())
}

/// Guest crates: `guests/<name>/` with a `Cargo.toml` and a `src/main.rs`, sorted by name.
fn guests(root: &Path) -> Result<Vec<String>> {
    let dir = root.join("guests");
    let mut names = Vec::new();
    let entries =
        std::fs::read_dir(&dir).map_err(|e| format!("cannot read `{}`: {e}", dir.display()))?;
    for entry in entries {
        let entry = entry.map_err(|e| format!("cannot read `{}`: {e}", dir.display()))?;
        let p = entry.path();
        if p.join("Cargo.toml").is_file()
            && p.join("src/main.rs").is_file()
            && let Some(name) = p.file_name().and_then(|n| n.to_str())
        {
            names.push(name.to_owned());
        }
    }
    names.sort();
    if names.is_empty() {
        return Err(format!("no guest crates under `{}`", dir.display()));
    }
    Ok(names)
}

fn remap(from: &Path, to: &str) -> String {
    format!("--remap-path-prefix={}={to}", from.display())
}

/// `cargo build --release --locked --target wasm32-wasip1` of every guest into `target_dir`.
fn build_into(root: &Path, target_dir: &Path) -> Result<Vec<Built>> {
    let names = guests(root)?;
    prereq::ensure_wasm_target(root)?;
    // rustc applies the last matching remapping: the target dir (which may lie inside the
    // workspace) goes last.
    let flags = [
        remap(&cargo_home()?, "/cargo"),
        remap(root, "/airlock"),
        remap(target_dir, "/target"),
    ];
    let mut cmd = Command::new(cargo());
    cmd.current_dir(root)
        .args([
            "build",
            "--release",
            "--locked",
            "--target",
            TARGET,
            "--target-dir",
        ])
        .arg(target_dir)
        .env("CARGO_ENCODED_RUSTFLAGS", flags.join("\u{1f}"))
        .env_remove("RUSTFLAGS");
    for n in &names {
        cmd.args(["-p", n]);
    }
    eprintln!(
        "xtask: building {} guests into {}",
        names.len(),
        target_dir.display()
    );
    run(&mut cmd)?;
    let allow = allowed_imports(root)?;
    let mut built = Vec::new();
    for name in names {
        let path = target_dir
            .join(TARGET)
            .join("release")
            .join(format!("{name}.wasm"));
        let bytes =
            std::fs::read(&path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
        let imports = wasm_imports(&bytes).map_err(|e| format!("`{name}.wasm`: {e}"))?;
        let forbidden: Vec<String> = imports
            .iter()
            .filter(|(m, f)| !(m == "wasi_snapshot_preview1" && allow.iter().any(|a| a == f)))
            .map(|(m, f)| format!("{m}::{f}"))
            .collect();
        if !forbidden.is_empty() {
            return Err(format!(
                "`{name}.wasm` imports what policies/runner.toml does not allow: {}",
                forbidden.join(", ")
            ));
        }
        built.push(Built {
            size: bytes.len() as u64,
            sha256: hex::encode(Sha256::digest(&bytes)),
            name,
            path,
        });
    }
    Ok(built)
}

fn allowed_imports(root: &Path) -> Result<Vec<String>> {
    let p = policy::Policies::load(&root.join("policies")).map_err(|e| format!("policies: {e}"))?;
    Ok(p.runner.imports.allowed().to_vec())
}

fn table(built: &[Built]) -> String {
    let w = built.iter().map(|b| b.name.len()).max().unwrap_or(4).max(5);
    let mut s = format!("{:<w$}  {:>9}  sha256\n", "guest", "bytes");
    for b in built {
        let _ = writeln!(s, "{:<w$}  {:>9}  {}", b.name, b.size, b.sha256);
    }
    s
}

fn build_guests() -> Result<Vec<Built>> {
    let root = workspace_root()?;
    let target_dir = default_target_dir(&root)?;
    let built = build_into(&root, &target_dir)?;
    let out = root.join("guests").join("wasm");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    for b in &built {
        let dest = out.join(format!("{}.wasm", b.name));
        std::fs::copy(&b.path, &dest)
            .map_err(|e| format!("cannot copy to `{}`: {e}", dest.display()))?;
    }
    print!("{}", table(&built));
    println!(
        "modules: {}/{TARGET}/release/<name>.wasm, copied to guests/wasm/<name>.wasm",
        target_dir.display()
    );
    Ok(built)
}

fn repro() -> Result<()> {
    let root = workspace_root()?;
    let base = std::env::temp_dir();
    let dirs: Vec<PathBuf> = (1..=2)
        .map(|i| base.join(format!("airlock-repro-{}-{i}", std::process::id())))
        .collect();
    let result = (|| {
        let mut builds = Vec::new();
        for d in &dirs {
            if d.exists() {
                std::fs::remove_dir_all(d)
                    .map_err(|e| format!("cannot clear `{}`: {e}", d.display()))?;
            }
            builds.push(build_into(&root, d)?);
        }
        Ok::<_, String>(builds)
    })();
    for d in &dirs {
        let _ = std::fs::remove_dir_all(d);
    }
    let builds = result?;
    let (a, b) = match builds.as_slice() {
        [a, b] => (a, b),
        _ => return Err("expected two builds".to_owned()),
    };
    let w = a.iter().map(|x| x.name.len()).max().unwrap_or(4).max(5);
    println!(
        "{:<w$}  {:>9}  {:<64}  same",
        "guest", "bytes", "sha256 (build 1)"
    );
    let mut differ = Vec::new();
    for (x, y) in a.iter().zip(b) {
        let same = x.name == y.name && x.sha256 == y.sha256;
        println!(
            "{:<w$}  {:>9}  {}  {}",
            x.name,
            x.size,
            x.sha256,
            if same { "yes" } else { "NO" }
        );
        if !same {
            println!("{:<w$}  {:>9}  {}  (build 2)", y.name, y.size, y.sha256);
            differ.push(x.name.clone());
        }
    }
    if a.len() != b.len() {
        return Err("the two builds produced different guest sets".to_owned());
    }
    if differ.is_empty() {
        println!(
            "repro: {} guests, two clean builds, identical digests",
            a.len()
        );
        Ok(())
    } else {
        Err(format!("not reproducible: {}", differ.join(", ")))
    }
}

fn test(extra: &[String]) -> Result<()> {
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
fn bench(extra: &[String]) -> Result<()> {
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

/// The `(module, name)` of every import of a wasm module (just enough of the binary format).
fn wasm_imports(bytes: &[u8]) -> Result<Vec<(String, String)>> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(8)? != b"\0asm\x01\0\0\0" {
        return Err("not a wasm core module".to_owned());
    }
    let mut imports = Vec::new();
    while r.at < bytes.len() {
        let id = r.byte()?;
        let len = r.leb()? as usize;
        let body = r.take(len)?;
        if id != 2 {
            continue;
        }
        let mut s = Reader { bytes: body, at: 0 };
        for _ in 0..s.leb()? {
            let module = s.name()?;
            let field = s.name()?;
            match s.byte()? {
                0 => {
                    s.leb()?;
                }
                1 => {
                    s.byte()?;
                    s.limits()?;
                }
                2 => s.limits()?,
                3 => {
                    s.byte()?;
                    s.byte()?;
                }
                4 => {
                    s.byte()?;
                    s.leb()?;
                }
                k => return Err(format!("unknown import kind {k}")),
            }
            imports.push((module, field));
        }
    }
    Ok(imports)
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let s = self
            .bytes
            .get(self.at..self.at.saturating_add(n))
            .ok_or_else(|| "truncated module".to_owned())?;
        self.at += n;
        Ok(s)
    }

    fn byte(&mut self) -> Result<u8> {
        self.take(1).map(|b| b[0])
    }

    fn leb(&mut self) -> Result<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.byte()?;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("bad LEB128".to_owned())
    }

    fn name(&mut self) -> Result<String> {
        let n = self.leb()? as usize;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "non-UTF-8 name".to_owned())
    }

    fn limits(&mut self) -> Result<()> {
        let flags = self.byte()?;
        self.leb()?;
        if flags & 1 != 0 {
            self.leb()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_owned).collect()
    }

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

    #[test]
    fn reads_imports_of_a_hand_made_module() {
        // (module (import "wasi_snapshot_preview1" "fd_write" (func (type 0)))
        //         (import "env" "mem" (memory 1 2)))
        let mut m = b"\0asm\x01\0\0\0".to_vec();
        m.extend([1, 4, 1, 0x60, 0, 0]); // type section: one () -> ()
        let mut imp = vec![2];
        imp.push(22);
        imp.extend(b"wasi_snapshot_preview1");
        imp.push(8);
        imp.extend(b"fd_write");
        imp.extend([0, 0]);
        imp.push(3);
        imp.extend(b"env");
        imp.push(3);
        imp.extend(b"mem");
        imp.extend([2, 1, 1, 2]);
        m.extend([2, imp.len() as u8]);
        m.extend(imp);
        let got = wasm_imports(&m).unwrap();
        assert_eq!(
            got,
            vec![
                ("wasi_snapshot_preview1".to_owned(), "fd_write".to_owned()),
                ("env".to_owned(), "mem".to_owned())
            ]
        );
        assert!(wasm_imports(b"\0asm\x02\0\0\0").is_err());
        assert!(wasm_imports(&m[..m.len() - 3]).is_err());
    }
}
