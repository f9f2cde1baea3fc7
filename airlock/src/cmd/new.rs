//! `airlock new NAME [--lang rust|c] [--dir DIR]`: a new planner guest that passes intake as it
//! stands.
//!
//! Rust: a self-contained crate (its own `[workspace]`, a `Cargo.lock` pinning what the
//! repository pins, the guest SDK this binary was built with vendored in `vendor/guest_sdk`,
//! `#![forbid(unsafe_code)]`, a planner that hands every step to a human and its native test).
//! C: `planner.c` (the same hand-off, with a small scanner for the two fields it reads), an
//! `airlock_abi.h` of the ABI's constants and limits from the policies in force, and
//! `build.sh`, the clang + wasi-libc build line. Both carry the contract's example request.
//!
//! Every file comes from templates built into the binary (`airlock/templates/`), so `airlock
//! new` needs neither the repository nor cargo nor a network. It writes into a directory that
//! does not exist or is empty, and never replaces a file.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use serde_json::json;

use crate::verb::{Global, Verdict};

/// Arguments of `airlock new`.
#[derive(Debug, Args)]
#[command(after_help = "\
Examples:
  airlock new my-planner                     # a Rust crate in ./my-planner
  (cd my-planner && cargo test && cargo build --release --target wasm32-wasip1)
  airlock submit my-planner --skill my-planner@0.1.0 --key SUBMITTER.key
  airlock new my-planner --lang c --dir planners/c   # planner.c, airlock_abi.h, build.sh

The planner both scaffolds start with hands every step to a human (`request_human`, no calls): \
it passes intake and the broker, and the gates after intake refuse it until it plans better. \
The Rust crate is self-contained (its own [workspace], a Cargo.lock, the guest SDK of this \
airlock vendored in vendor/guest_sdk), the only form intake takes. Nothing is fetched and no \
file is replaced: DIR must be new or empty. With --json: {name, lang, dir, files, guest_sdk, \
next}. The ABI and what to write next: guest_sdk/ABI.md, section 9.")]
pub struct NewArgs {
    /// The planner's name: lowercase ASCII letters and digits joined by single `-` or `_`,
    /// starting with a letter, at most 64. It names the crate, the module (`NAME.wasm`) and
    /// the skill the next steps submit (`NAME@0.1.0`).
    pub name: String,
    /// The guest's language.
    #[arg(long, value_enum, default_value_t = Lang::Rust)]
    pub lang: Lang,
    /// Where to write it (default `./NAME`): a directory that does not exist yet or is empty.
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

/// The language of a new guest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Lang {
    /// A Rust crate on the vendored guest SDK, submitted as source (`airlock submit DIR`).
    Rust,
    /// A C source file for clang + wasi-libc, submitted as the built `.wasm`.
    C,
}

impl Lang {
    fn as_str(self) -> &'static str {
        match self {
            Lang::Rust => "rust",
            Lang::C => "c",
        }
    }
}

const RUST_MANIFEST: &str = include_str!("../../templates/rust/Cargo.toml.in");
const RUST_LOCK: &str = include_str!("../../templates/rust/Cargo.lock.in");
const RUST_MAIN: &str = include_str!("../../templates/rust/src/main.rs.in");
const RUST_LIB: &str = include_str!("../../templates/rust/src/lib.rs.in");
const RUST_README: &str = include_str!("../../templates/rust/README.md.in");
const RUST_GITIGNORE: &str = include_str!("../../templates/rust/gitignore.in");
const C_PLANNER: &str = include_str!("../../templates/c/planner.c.in");
const C_HEADER: &str = include_str!("../../templates/c/airlock_abi.h.in");
const C_BUILD: &str = include_str!("../../templates/c/build.sh.in");
const C_README: &str = include_str!("../../templates/c/README.md.in");
/// The contract's example request (CONTRACT.md §4).
const REQUEST: &str = include_str!("../../../guest_sdk/tests/examples/plan-request.json");

/// Why a name with a doubled or trailing separator is refused.
const SEPARATORS: &str =
    "`-` and `_` must each stand alone between letters or digits (the name is also the skill's)";

/// The version of the scaffolded crate (and of the skill the next steps submit).
const CRATE_VERSION: &str = "0.1.0";

/// One file of a scaffold.
#[derive(Debug)]
struct File {
    path: String,
    content: Vec<u8>,
    executable: bool,
}

impl File {
    fn text(path: &str, content: String) -> Self {
        Self {
            path: path.to_owned(),
            content: content.into_bytes(),
            executable: false,
        }
    }
}

/// Writes the scaffold; exit 0, or 2 for a bad name, a non-empty directory or a write error.
pub fn run(g: &Global, a: &NewArgs) -> anyhow::Result<Verdict> {
    validate_name(&a.name).map_err(|why| anyhow::anyhow!("invalid name `{}`: {why}", a.name))?;
    let dir = a.dir.clone().unwrap_or_else(|| PathBuf::from(&a.name));
    let sdk = promotion::source::snapshot::guest_sdk()
        .map_err(|e| anyhow::anyhow!("the built-in guest SDK is unusable: {e}"))?;
    let files = match a.lang {
        Lang::Rust => rust_files(&a.name, &sdk),
        Lang::C => c_files(&a.name, &super::load_policies(g)?),
    };
    prepare_dir(&dir)?;
    write_files(&dir, &files)?;

    let shown = dir.display().to_string();
    let next: Vec<String> = match a.lang {
        Lang::Rust => vec![
            format!("cd {shown}"),
            "cargo test".to_owned(),
            "cargo build --release --target wasm32-wasip1".to_owned(),
            format!(
                "airlock run target/wasm32-wasip1/release/{}.wasm --request request.json",
                a.name
            ),
            format!(
                "airlock submit . --skill {}@{CRATE_VERSION} --key SUBMITTER.key",
                a.name
            ),
        ],
        Lang::C => vec![
            format!("cd {shown}"),
            "./build.sh".to_owned(),
            format!("airlock run {}.wasm --request request.json", a.name),
            format!(
                "airlock submit {}.wasm --skill {}@{CRATE_VERSION} --key SUBMITTER.key",
                a.name, a.name
            ),
        ],
    };
    let paths: Vec<&str> = files.iter().map(|f| f.path.as_str()).collect();
    if g.json {
        super::print_json(&json!({
            "name": a.name,
            "lang": a.lang.as_str(),
            "dir": shown,
            "files": paths,
            "guest_sdk": (a.lang == Lang::Rust).then(|| json!({
                "path": sdk.dir(),
                "version": sdk.version,
                "digest": sdk.digest(),
            })),
            "next": next,
        }))?;
    } else {
        outln!(
            "wrote {} guest `{}` in {shown} ({} files):",
            a.lang.as_str(),
            a.name,
            paths.len()
        );
        for p in &paths {
            outln!("  {p}");
        }
        if a.lang == Lang::Rust {
            outln!(
                "guest_sdk {} vendored in {} ({})",
                sdk.version,
                sdk.dir(),
                sdk.digest()
            );
        }
        outln!("next:");
        for n in &next {
            outln!("  {n}");
        }
    }
    Ok(Verdict::Pass)
}

/// A name that is a crate name and a skill name at once: lowercase ASCII letters and digits
/// joined by single `-` or `_`, starting with a letter, at most 64; not a Rust keyword, a name
/// cargo reserves, or a crate the scaffold already depends on.
fn validate_name(name: &str) -> Result<(), String> {
    const KEYWORDS: [&str; 52] = [
        "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn",
        "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
        "return", "self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use",
        "where", "while", "async", "await", "dyn", "abstract", "become", "box", "do", "final",
        "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen",
        "union",
    ];
    const RESERVED: [&str; 11] = [
        "test",
        "core",
        "std",
        "alloc",
        "proc_macro",
        "build",
        "deps",
        "examples",
        "incremental",
        "con",
        "nul",
    ];
    let Some(first) = name.chars().next() else {
        return Err("it is empty".to_owned());
    };
    if !first.is_ascii_lowercase() {
        return Err("it must start with a lowercase ASCII letter".to_owned());
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '-' || *c == '_'))
    {
        return Err(format!(
            "`{c}` is not allowed (lowercase ASCII letters, digits, `-` and `_` only)"
        ));
    }
    let sep = |c: char| c == '-' || c == '_';
    if name.ends_with(sep) || ["--", "__", "-_", "_-"].iter().any(|d| name.contains(d)) {
        return Err(SEPARATORS.to_owned());
    }
    if name.len() > 64 {
        return Err(format!("it is {} characters long, over 64", name.len()));
    }
    let normal = name.to_ascii_lowercase().replace('-', "_");
    if KEYWORDS.contains(&normal.as_str()) {
        return Err("it is a Rust keyword".to_owned());
    }
    if RESERVED.contains(&normal.as_str()) || is_windows_device(&normal) {
        return Err("cargo reserves it".to_owned());
    }
    if lock_names(RUST_LOCK).any(|n| n.replace('-', "_") == normal) {
        return Err("a crate of that name is already in the scaffold's dependencies".to_owned());
    }
    // The next steps submit it as `NAME@0.1.0`: the skill rule must agree.
    promotion::SkillId::parse(&format!("{name}@{CRATE_VERSION}"))
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// `aux`, `prn`, `com1` … `lpt9`: names no file may have on Windows (cargo refuses them).
fn is_windows_device(n: &str) -> bool {
    matches!(n, "aux" | "prn")
        || ((n.starts_with("com") || n.starts_with("lpt"))
            && n.len() == 4
            && n.ends_with(|c: char| c.is_ascii_digit() && c != '0'))
}

/// The package names of a Cargo.lock text.
fn lock_names(lock: &str) -> impl Iterator<Item = &str> {
    lock.lines()
        .filter_map(|l| l.strip_prefix("name = \"")?.strip_suffix('"'))
}

/// `template` with each `{{key}}` replaced by its value.
fn render(template: &str, vars: &[(&str, &str)]) -> String {
    let mut out = template.to_owned();
    for (k, v) in vars {
        out = out.replace(&format!("{{{{{k}}}}}"), v);
    }
    out
}

/// The Cargo.lock of the scaffold: the template's packages (the guest SDK's locked graph) with
/// the new crate's entry where cargo puts it (packages sorted by name), so `cargo build
/// --locked` finds nothing to change.
fn lock_with_root(template: &str, name: &str) -> String {
    let mut blocks: Vec<&str> = template.trim_end().split("\n\n").collect();
    let root = format!(
        "[[package]]\nname = \"{name}\"\nversion = \"{CRATE_VERSION}\"\ndependencies = [\n \"guest_sdk\",\n]"
    );
    // Block 0 is the header; the rest are `[[package]]` entries sorted by name.
    let at = blocks
        .iter()
        .enumerate()
        .skip(1)
        .find(|(_, b)| lock_names(b).next().is_some_and(|n| n > name))
        .map_or(blocks.len(), |(i, _)| i);
    blocks.insert(at, &root);
    let mut out = blocks.join("\n\n");
    out.push('\n');
    out
}

fn rust_files(name: &str, sdk: &promotion::source::snapshot::VendoredCrate) -> Vec<File> {
    let krate = name.replace('-', "_");
    let digest = sdk.digest().to_string();
    let vars = [
        ("name", name),
        ("crate", krate.as_str()),
        ("airlock_version", env!("CARGO_PKG_VERSION")),
        ("sdk_version", sdk.version.as_str()),
        ("sdk_digest", digest.as_str()),
    ];
    let mut files = vec![
        File::text(".gitignore", render(RUST_GITIGNORE, &vars)),
        File::text("Cargo.lock", lock_with_root(RUST_LOCK, name)),
        File::text("Cargo.toml", render(RUST_MANIFEST, &vars)),
        File::text("README.md", render(RUST_README, &vars)),
        File::text("request.json", REQUEST.to_owned()),
        File::text("src/lib.rs", render(RUST_LIB, &vars)),
        File::text("src/main.rs", render(RUST_MAIN, &vars)),
    ];
    let base = sdk.dir();
    files.extend(sdk.files.iter().map(|(p, c)| File {
        path: format!("{base}/{p}"),
        content: c.clone(),
        executable: false,
    }));
    files
}

fn c_files(name: &str, p: &policy::Policies) -> Vec<File> {
    let l = &p.runner.limits;
    let decisions = guest_sdk::Decision::ALL
        .iter()
        .map(|d| {
            format!(
                "#define AIRLOCK_DECISION_{} \"{}\"",
                d.as_str().to_ascii_uppercase(),
                d.as_str()
            )
        })
        .collect::<Vec<_>>()
        .join("\n");
    let imports = p.runner.imports.allowed().join(" ");
    let n = |v: u64| v.to_string();
    let numbers = [
        ("fuel", n(l.fuel)),
        ("memory_bytes", n(l.memory_bytes)),
        ("deadline_ms", n(l.deadline_ms)),
        ("stack_bytes", n(l.stack_bytes)),
        ("stdout_bytes", n(l.stdout_bytes)),
        ("stderr_bytes", n(l.stderr_bytes)),
        ("request_bytes", n(l.request_bytes)),
        ("module_bytes", n(l.module_bytes)),
        ("max_validity_ms", n(p.cell.plan.max_validity_ms)),
    ];
    let mut vars: Vec<(&str, &str)> = vec![
        ("name", name),
        ("airlock_version", env!("CARGO_PKG_VERSION")),
        ("decisions", decisions.as_str()),
        ("imports", imports.as_str()),
    ];
    vars.extend(numbers.iter().map(|(k, v)| (*k, v.as_str())));
    vec![
        File::text("README.md", render(C_README, &vars)),
        File::text("airlock_abi.h", render(C_HEADER, &vars)),
        File {
            path: "build.sh".to_owned(),
            content: render(C_BUILD, &vars).into_bytes(),
            executable: true,
        },
        File::text("planner.c", render(C_PLANNER, &vars)),
        File::text("request.json", REQUEST.to_owned()),
    ]
}

/// Creates `dir` (and its parents), or accepts it when it is an empty directory.
fn prepare_dir(dir: &Path) -> anyhow::Result<()> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => {
            let mut entries = std::fs::read_dir(dir)
                .with_context(|| format!("cannot read `{}`", dir.display()))?;
            if entries.next().is_some() {
                bail!(
                    "`{}` exists and is not empty: `airlock new` writes only into a new or empty directory",
                    dir.display()
                );
            }
            Ok(())
        }
        Ok(_) => bail!("`{}` exists and is not a directory", dir.display()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create `{}`", dir.display())),
        Err(e) => Err(e).with_context(|| format!("cannot read `{}`", dir.display())),
    }
}

/// Writes every file under `dir`, each created new (a file that appeared meanwhile is never
/// replaced).
fn write_files(dir: &Path, files: &[File]) -> anyhow::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    for f in files {
        let path = dir.join(&f.path);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create `{}`", parent.display()))?;
        }
        let mut out = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(if f.executable { 0o755 } else { 0o644 })
            .open(&path)
            .with_context(|| format!("cannot create `{}`", path.display()))?;
        out.write_all(&f.content)
            .with_context(|| format!("cannot write `{}`", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_cargo_and_refuse_what_would_collide() {
        for ok in ["planner", "my-planner", "p_2", "tabletop-v2_fsm"] {
            assert_eq!(validate_name(ok), Ok(()), "{ok}");
        }
        for (bad, why) in [
            ("", "it is empty"),
            ("2fast", "it must start with a lowercase ASCII letter"),
            ("_x", "it must start with a lowercase ASCII letter"),
            ("Tabletop", "it must start with a lowercase ASCII letter"),
            (
                "myPlanner",
                "`P` is not allowed (lowercase ASCII letters, digits, `-` and `_` only)",
            ),
            ("a--b", SEPARATORS),
            ("a_", SEPARATORS),
            (
                "a b",
                "` ` is not allowed (lowercase ASCII letters, digits, `-` and `_` only)",
            ),
            ("../x", "it must start with a lowercase ASCII letter"),
            (
                "x/y",
                "`/` is not allowed (lowercase ASCII letters, digits, `-` and `_` only)",
            ),
            ("fn", "it is a Rust keyword"),
            ("test", "cargo reserves it"),
            ("lpt1", "cargo reserves it"),
            (
                "serde",
                "a crate of that name is already in the scaffold's dependencies",
            ),
            (
                "guest-sdk",
                "a crate of that name is already in the scaffold's dependencies",
            ),
        ] {
            assert_eq!(validate_name(bad), Err(why.to_owned()), "{bad}");
        }
        assert!(validate_name(&"a".repeat(65)).is_err());
        assert!(validate_name(&"a".repeat(64)).is_ok());
    }

    #[test]
    fn the_root_entry_goes_where_cargo_sorts_it() {
        for (name, after, before) in [
            ("aaa", None, Some("deranged")),
            ("my-planner", Some("memchr"), Some("num-conv")),
            ("zzz", Some("zmij"), None),
        ] {
            let lock = lock_with_root(RUST_LOCK, name);
            let names: Vec<&str> = lock_names(&lock).collect();
            let i = names.iter().position(|n| *n == name).unwrap();
            assert_eq!(after, i.checked_sub(1).map(|j| names[j]), "{name}");
            assert_eq!(before, names.get(i + 1).copied(), "{name}");
            let mut sorted = names.clone();
            sorted.sort();
            assert_eq!(names, sorted);
            assert!(lock.ends_with("]\n") || lock.ends_with("\"\n"), "{lock}");
            assert!(!lock.contains("\n\n\n"));
        }
    }

    #[test]
    fn templates_leave_no_placeholder() {
        let sdk = promotion::source::snapshot::guest_sdk().unwrap();
        let p = policy::Policies::builtin().unwrap();
        for f in rust_files("probe", &sdk)
            .iter()
            .chain(c_files("probe", &p).iter())
        {
            let text = String::from_utf8_lossy(&f.content);
            assert!(!text.contains("{{"), "{}: {text}", f.path);
        }
        let header = c_files("probe", &p)
            .into_iter()
            .find(|f| f.path == "airlock_abi.h")
            .unwrap();
        let header = String::from_utf8(header.content).unwrap();
        assert!(header.contains("#define AIRLOCK_DECISION_REQUEST_HUMAN \"request_human\""));
        assert!(header.contains(&format!("#define AIRLOCK_FUEL {}ULL", p.runner.limits.fuel)));
        assert!(header.contains(" fd_read "), "{header}");
    }
}
