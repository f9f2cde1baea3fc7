//! Source intake: a guest crate directory is checked, then built twice, isolated and locked.
//!
//! Gates, in order (each writes a [`Receipt`]): `source-tree` (lockfile, symlinks, `.cargo`
//! configuration, size; the crate is copied into a private temporary directory), `dependencies`
//! (`cargo metadata --locked --offline`: no build script anywhere, proc-macros only from the
//! allowlist, no path dependency, one binary), `forbid-unsafe`, `cargo-deny` (bans, licences,
//! sources against `policies/guest-deny.toml`; `not_measured` when cargo-deny is absent) and,
//! only when all of those pass, `reproducible-build`: two builds from two copies with the paths
//! remapped, under a time limit, which must give the same module.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::PromotionError;
use crate::receipt::{GateFinding, GateRun, Receipt, ReceiptSubject};
use crate::store::sha256;

/// Version of the source gates, recorded in their receipts.
pub const SOURCE_GATES_VERSION: &str = "1";

const BUILTIN_DENY: &str = include_str!("../../policies/guest-deny.toml");

/// What the source gates allow.
#[derive(Clone, Debug, PartialEq)]
pub struct SourcePolicy {
    /// The cargo-deny configuration (`guest-deny.toml`).
    pub deny_toml: String,
    /// Proc-macro crates allowed in the dependency tree.
    pub proc_macro_allow: Vec<String>,
    /// Time limit for each build.
    pub build_timeout: Duration,
    /// Most files in a submitted crate.
    pub max_files: usize,
    /// Most bytes in a submitted crate.
    pub max_bytes: u64,
}

impl SourcePolicy {
    /// The built-in policy (`policies/guest-deny.toml`, `serde_derive` the only proc-macro).
    pub fn builtin() -> Self {
        Self {
            deny_toml: BUILTIN_DENY.to_owned(),
            proc_macro_allow: vec!["serde_derive".to_owned()],
            build_timeout: Duration::from_secs(600),
            max_files: 2_000,
            max_bytes: 16 * 1024 * 1024,
        }
    }

    /// The built-in policy with `dir/guest-deny.toml` instead of the built-in one, when present.
    pub fn load(dir: &Path) -> Result<Self, PromotionError> {
        let path = dir.join("guest-deny.toml");
        let mut p = Self::builtin();
        if path.exists() {
            p.deny_toml = std::fs::read_to_string(&path).map_err(|source| PromotionError::Io {
                what: format!("cannot read `{}`", path.display()),
                source,
            })?;
        }
        Ok(p)
    }
}

/// What the source gates produced.
#[derive(Debug)]
pub struct SourceOutcome {
    /// One receipt per gate that ran, in order.
    pub receipts: Vec<Receipt>,
    /// The built module, when every gate passed.
    pub module: Option<Vec<u8>>,
}

/// Runs the source gates on the crate at `dir`.
pub fn intake_crate(
    dir: &Path,
    subject: &ReceiptSubject,
    policy: &SourcePolicy,
    actor: &str,
) -> Result<SourceOutcome, PromotionError> {
    let tmp = tempfile::Builder::new()
        .prefix("airlock-intake-")
        .tempdir()
        .map_err(|source| PromotionError::Io {
            what: "cannot create a temporary directory".to_owned(),
            source,
        })?;
    let mut receipts = Vec::new();
    let copy_a = tmp.path().join("a").join("src");

    // source-tree
    let mut g = GateRun::start("source-tree", SOURCE_GATES_VERSION);
    let tree = copy_tree(dir, &copy_a, policy, &mut g)?;
    g.fact("files", tree.files).fact("bytes", tree.bytes);
    g.input("source-tree", &tree.digest);
    let lock = copy_a.join("Cargo.lock");
    let lock_digest = std::fs::read(&lock).ok().map(|b| sha256(&b));
    match &lock_digest {
        Some(d) => {
            g.input("Cargo.lock", d);
        }
        None => {
            g.finding(GateFinding::reject(
                "missing-lockfile",
                "no `Cargo.lock` next to `Cargo.toml`",
            ));
        }
    }
    let ok = g.clean();
    receipts.push(g.finish(subject, actor));
    if !ok {
        return Ok(SourceOutcome {
            receipts,
            module: None,
        });
    }
    let lock_digest = lock_digest.unwrap_or_default();

    // dependencies
    let mut g = GateRun::start("dependencies", SOURCE_GATES_VERSION);
    g.input("Cargo.lock", &lock_digest);
    let metadata_path = tmp.path().join("metadata.json");
    let meta = cargo_metadata(&copy_a, &metadata_path);
    let mut root_sources: Vec<PathBuf> = Vec::new();
    let mut bin_name = None;
    match &meta {
        Err(why) => {
            g.finding(GateFinding::reject("metadata-failed", why.clone()));
        }
        Ok(m) => {
            check_dependencies(m, policy, &mut g, &mut root_sources, &mut bin_name);
        }
    }
    let deps_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    // forbid-unsafe
    let mut g = GateRun::start("forbid-unsafe", SOURCE_GATES_VERSION);
    if root_sources.is_empty() {
        root_sources.push(copy_a.join("src/main.rs"));
    }
    for src in &root_sources {
        let rel = src
            .strip_prefix(&copy_a)
            .unwrap_or(src)
            .display()
            .to_string();
        let text = std::fs::read_to_string(src).unwrap_or_default();
        if !forbids_unsafe(&text) {
            g.finding(GateFinding::reject(
                "unsafe-not-forbidden",
                format!("`{rel}` lacks `#![forbid(unsafe_code)]`"),
            ));
        }
    }
    let unsafe_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    // cargo-deny
    let mut g = GateRun::start("cargo-deny", SOURCE_GATES_VERSION);
    g.input("guest-deny.toml", &sha256(policy.deny_toml.as_bytes()));
    g.input("Cargo.lock", &lock_digest);
    g.fact("checks", ["bans", "licenses", "sources"]);
    g.fact("not_measured", ["advisories"]);
    match &meta {
        Ok(m) => cargo_deny(m, &metadata_path, tmp.path(), &copy_a, policy, &mut g),
        Err(_) => {
            g.finding(GateFinding::not_measured(
                "metadata-failed",
                "no dependency graph to check",
            ));
        }
    }
    let deny_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    if !(deps_ok && unsafe_ok && deny_ok) {
        return Ok(SourceOutcome {
            receipts,
            module: None,
        });
    }

    // reproducible-build
    let mut g = GateRun::start("reproducible-build", SOURCE_GATES_VERSION);
    g.input("source-tree", &tree.digest)
        .input("Cargo.lock", &lock_digest);
    g.fact("toolchain", rustc_version());
    g.fact("timeout_s", policy.build_timeout.as_secs());
    if let Ok(m) = &meta {
        g.fact("dependencies", dependency_list(m));
    }
    let copy_b = tmp.path().join("b").join("src");
    let mut scratch = GateRun::start("source-tree", SOURCE_GATES_VERSION);
    copy_tree(dir, &copy_b, policy, &mut scratch)?;
    let bin = bin_name.unwrap_or_default();
    let first = build(&copy_a, &bin, policy.build_timeout);
    let second = match &first {
        Ok(_) => Some(build(&copy_b, &bin, policy.build_timeout)),
        Err(_) => None,
    };
    let mut module = None;
    match (first, second) {
        (Err(f), _) | (Ok(_), Some(Err(f))) => {
            g.finding(f);
        }
        (Ok(a), Some(Ok(b))) => {
            let (da, db) = (sha256(&a), sha256(&b));
            g.fact("build_digests", [&da, &db]);
            if da == db {
                g.input("module", &da);
                module = Some(a);
            } else {
                g.finding(GateFinding::reject(
                    "non-reproducible-build",
                    format!("first build `{da}`, second build `{db}`"),
                ));
            }
        }
        (Ok(_), None) => {}
    }
    receipts.push(g.finish(subject, actor));
    Ok(SourceOutcome { receipts, module })
}

struct Tree {
    files: u64,
    bytes: u64,
    digest: String,
}

/// Copies the crate at `from` into `to` (regular files only, `target/` and `.git/` skipped),
/// recording refusals in `g`. The digest covers every relative path and file content.
fn copy_tree(
    from: &Path,
    to: &Path,
    policy: &SourcePolicy,
    g: &mut GateRun,
) -> Result<Tree, PromotionError> {
    let host = |what: String| move |source| PromotionError::Io { what, source };
    let root = from
        .canonicalize()
        .map_err(host(format!("cannot read `{}`", from.display())))?;
    let mut entries: Vec<(String, Vec<u8>)> = Vec::new();
    let mut stack = vec![PathBuf::new()];
    let mut bytes = 0u64;
    let mut too_large = false;
    while let Some(rel) = stack.pop() {
        let dir = root.join(&rel);
        let mut list: Vec<_> = std::fs::read_dir(&dir)
            .map_err(host(format!("cannot read `{}`", dir.display())))?
            .flatten()
            .collect();
        list.sort_by_key(|e| e.file_name());
        for e in list {
            let name = e.file_name();
            let rel_path = rel.join(&name);
            let shown = rel_path.display().to_string();
            let Ok(ft) = e.file_type() else { continue };
            if rel.as_os_str().is_empty() && (name == "target" || name == ".git") {
                continue;
            }
            if rel.as_os_str().is_empty() && name == ".cargo" {
                g.finding(GateFinding::reject(
                    "cargo-config",
                    format!("`{shown}` would configure cargo for this build"),
                ));
                continue;
            }
            if rel.as_os_str().is_empty()
                && (name == "rust-toolchain" || name == "rust-toolchain.toml")
            {
                g.finding(GateFinding::reject(
                    "toolchain-override",
                    format!("`{shown}` would choose the toolchain"),
                ));
                continue;
            }
            let path = root.join(&rel_path);
            if ft.is_symlink() {
                match path.canonicalize() {
                    Ok(t) if t.starts_with(&root) => {
                        if t.is_dir() {
                            g.finding(GateFinding::reject(
                                "symlinked-directory",
                                format!("`{shown}` points to a directory"),
                            ));
                            continue;
                        }
                    }
                    _ => {
                        g.finding(GateFinding::reject(
                            "symlink-outside-crate",
                            format!("`{shown}` points outside the crate"),
                        ));
                        continue;
                    }
                }
            } else if ft.is_dir() {
                stack.push(rel_path);
                continue;
            } else if !ft.is_file() {
                continue;
            }
            let content = std::fs::read(&path).map_err(host(format!("cannot read `{shown}`")))?;
            bytes += content.len() as u64;
            if bytes > policy.max_bytes || entries.len() >= policy.max_files {
                too_large = true;
                break;
            }
            entries.push((rel_path.to_string_lossy().into_owned(), content));
        }
        if too_large {
            break;
        }
    }
    if too_large {
        g.finding(GateFinding::reject(
            "source-too-large",
            format!(
                "more than {} files or {} bytes",
                policy.max_files, policy.max_bytes
            ),
        ));
    }
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    let mut h = Vec::new();
    for (rel, content) in &entries {
        let target = to.join(rel);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent)
                .map_err(host(format!("cannot create `{}`", parent.display())))?;
        }
        std::fs::write(&target, content)
            .map_err(host(format!("cannot write `{}`", target.display())))?;
        h.extend_from_slice(rel.as_bytes());
        h.push(0);
        h.extend_from_slice(sha256(content).as_bytes());
        h.push(b'\n');
    }
    std::fs::create_dir_all(to).map_err(host(format!("cannot create `{}`", to.display())))?;
    Ok(Tree {
        files: entries.len() as u64,
        bytes,
        digest: sha256(&h),
    })
}

/// A command with a clean environment: only what cargo and rustup need.
fn clean_command(program: &str) -> Command {
    let mut c = Command::new(program);
    c.env_clear();
    for var in [
        "PATH",
        "HOME",
        "CARGO_HOME",
        "RUSTUP_HOME",
        "RUSTUP_TOOLCHAIN",
    ] {
        if let Some(v) = std::env::var_os(var) {
            c.env(var, v);
        }
    }
    c.env("CARGO_TERM_COLOR", "never");
    c
}

fn cargo_metadata(dir: &Path, out: &Path) -> Result<serde_json::Value, String> {
    let output = clean_command("cargo")
        .args([
            "metadata",
            "--locked",
            "--offline",
            "--format-version",
            "1",
            "--filter-platform",
            "wasm32-wasip1",
            "--manifest-path",
        ])
        .arg(dir.join("Cargo.toml"))
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !output.status.success() {
        let err = String::from_utf8_lossy(&output.stderr);
        let line = err
            .lines()
            .find(|l| l.starts_with("error"))
            .unwrap_or("cargo metadata failed");
        return Err(line.trim().to_owned());
    }
    std::fs::write(out, &output.stdout).map_err(|e| format!("cannot keep metadata: {e}"))?;
    serde_json::from_slice(&output.stdout).map_err(|e| format!("unreadable metadata: {e}"))
}

fn str_of<'a>(v: &'a serde_json::Value, key: &str) -> &'a str {
    v.get(key).and_then(|x| x.as_str()).unwrap_or_default()
}

fn root_package(m: &serde_json::Value) -> Option<&serde_json::Value> {
    let root = m.get("resolve")?.get("root")?.as_str()?;
    m.get("packages")?
        .as_array()?
        .iter()
        .find(|p| str_of(p, "id") == root)
}

/// Packages in the resolved graph (for the target platform).
fn resolved_packages(m: &serde_json::Value) -> Vec<&serde_json::Value> {
    let ids: Vec<&str> = m
        .get("resolve")
        .and_then(|r| r.get("nodes"))
        .and_then(|n| n.as_array())
        .map(|nodes| nodes.iter().map(|n| str_of(n, "id")).collect())
        .unwrap_or_default();
    m.get("packages")
        .and_then(|p| p.as_array())
        .map(|ps| {
            ps.iter()
                .filter(|p| ids.contains(&str_of(p, "id")))
                .collect()
        })
        .unwrap_or_default()
}

#[derive(Serialize)]
struct Dep {
    name: String,
    version: String,
    source: String,
}

fn dependency_list(m: &serde_json::Value) -> Vec<Dep> {
    let root = root_package(m).map(|p| str_of(p, "id")).unwrap_or_default();
    let mut deps: Vec<Dep> = resolved_packages(m)
        .into_iter()
        .filter(|p| str_of(p, "id") != root)
        .map(|p| Dep {
            name: str_of(p, "name").to_owned(),
            version: str_of(p, "version").to_owned(),
            source: str_of(p, "source").to_owned(),
        })
        .collect();
    deps.sort_by(|a, b| (&a.name, &a.version).cmp(&(&b.name, &b.version)));
    deps
}

fn kinds(t: &serde_json::Value) -> Vec<&str> {
    t.get("kind")
        .and_then(|k| k.as_array())
        .map(|k| k.iter().filter_map(|x| x.as_str()).collect())
        .unwrap_or_default()
}

fn check_dependencies(
    m: &serde_json::Value,
    policy: &SourcePolicy,
    g: &mut GateRun,
    root_sources: &mut Vec<PathBuf>,
    bin_name: &mut Option<String>,
) {
    let root_id = root_package(m).map(|p| str_of(p, "id")).unwrap_or_default();
    g.fact("dependencies", dependency_list(m));
    for p in resolved_packages(m) {
        let (name, version) = (str_of(p, "name"), str_of(p, "version"));
        let is_root = str_of(p, "id") == root_id;
        if !is_root && p.get("source").is_none_or(|s| s.is_null()) {
            g.finding(GateFinding::reject(
                "path-dependency",
                format!("`{name} {version}` is a path dependency"),
            ));
        }
        let targets = p
            .get("targets")
            .and_then(|t| t.as_array())
            .cloned()
            .unwrap_or_default();
        for t in &targets {
            let k = kinds(t);
            if k.contains(&"custom-build") {
                g.finding(GateFinding::reject(
                    "build-script",
                    format!("`{name} {version}` has a build script"),
                ));
            }
            if k.contains(&"proc-macro") && !policy.proc_macro_allow.iter().any(|a| a == name) {
                g.finding(GateFinding::reject(
                    "proc-macro",
                    format!("`{name} {version}` is a proc-macro crate"),
                ));
            }
        }
        if is_root {
            let bins: Vec<&serde_json::Value> = targets
                .iter()
                .filter(|t| kinds(t).contains(&"bin"))
                .collect();
            for t in &targets {
                let k = kinds(t);
                if k.contains(&"bin") || k.contains(&"lib") {
                    root_sources.push(PathBuf::from(str_of(t, "src_path")));
                }
            }
            match bins.as_slice() {
                [one] => *bin_name = Some(str_of(one, "name").to_owned()),
                _ => {
                    g.finding(GateFinding::reject(
                        "no-single-binary",
                        format!("{} binary targets", bins.len()),
                    ));
                }
            }
        }
    }
}

/// True when `text` (a crate root) has `#![forbid(unsafe_code)]` outside comments.
pub fn forbids_unsafe(text: &str) -> bool {
    let mut code = String::with_capacity(text.len());
    let mut rest = text;
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("//") {
            rest = r.find('\n').and_then(|i| r.get(i..)).unwrap_or("");
        } else if let Some(r) = rest.strip_prefix("/*") {
            rest = r.find("*/").and_then(|i| r.get(i + 2..)).unwrap_or("");
        } else {
            let mut chars = rest.chars();
            if let Some(c) = chars.next().filter(|c| !c.is_whitespace()) {
                code.push(c);
            }
            rest = chars.as_str();
        }
    }
    let mut search = code.as_str();
    while let Some(i) = search.find("#![forbid(") {
        let after = search.get(i + 10..).unwrap_or("");
        let args = after.split(')').next().unwrap_or("");
        if args.split(',').any(|a| a == "unsafe_code") {
            return true;
        }
        search = after;
    }
    false
}

fn cargo_deny(
    m: &serde_json::Value,
    metadata_path: &Path,
    tmp: &Path,
    crate_dir: &Path,
    policy: &SourcePolicy,
    g: &mut GateRun,
) {
    let version = clean_command("cargo-deny")
        .arg("--version")
        .stdin(Stdio::null())
        .output();
    let version = match version {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).trim().to_owned(),
        _ => {
            g.finding(GateFinding::not_measured(
                "cargo-deny-missing",
                "cargo-deny is not installed (`cargo install --locked cargo-deny`)",
            ));
            return;
        }
    };
    g.fact("cargo_deny", &version);
    // The submitted crate itself is allowed; everything else must be on the list.
    let config = match with_root_allowed(&policy.deny_toml, m) {
        Ok(c) => c,
        Err(e) => {
            g.finding(GateFinding::reject(
                "deny-failed",
                format!("invalid guest-deny.toml: {e}"),
            ));
            return;
        }
    };
    let config_path = tmp.join("guest-deny.toml");
    if let Err(e) = std::fs::write(&config_path, config) {
        g.finding(GateFinding::not_measured(
            "deny-failed",
            format!("cannot write the policy: {e}"),
        ));
        return;
    }
    let out = clean_command("cargo-deny")
        .args(["--offline", "--format", "json", "--color", "never"])
        .arg("--metadata-path")
        .arg(metadata_path)
        .arg("--manifest-path")
        .arg(crate_dir.join("Cargo.toml"))
        .arg("--config")
        .arg(&config_path)
        .arg("check")
        .args(["bans", "licenses", "sources"])
        .current_dir(crate_dir)
        .stdin(Stdio::null())
        .output();
    let out = match out {
        Ok(o) => o,
        Err(e) => {
            g.finding(GateFinding::not_measured(
                "cargo-deny-missing",
                format!("cannot run cargo-deny: {e}"),
            ));
            return;
        }
    };
    let mut found = 0;
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let f = v.get("fields").cloned().unwrap_or_default();
        if str_of(&v, "type") != "diagnostic" || str_of(&f, "severity") != "error" {
            continue;
        }
        let code = match str_of(&f, "code") {
            "not-allowed" | "banned" | "denied" => "denied-crate",
            "duplicate" => "duplicate-crate",
            "rejected" | "unlicensed" | "no-license-field" => "denied-licence",
            c if c.starts_with("source") || c.contains("git") || c.contains("registry") => {
                "denied-source"
            }
            _ => "deny-failed",
        };
        found += 1;
        g.finding(GateFinding::reject(code, str_of(&f, "message").to_owned()));
    }
    if !out.status.success() && found == 0 {
        let first = text.lines().next().unwrap_or("no output").to_owned();
        g.finding(GateFinding::reject(
            "deny-failed",
            format!("cargo-deny exited with {}: {first}", out.status),
        ));
    }
}

/// The deny configuration with the submitted crate (`name@version`) added to `bans.allow`.
fn with_root_allowed(deny_toml: &str, m: &serde_json::Value) -> Result<String, String> {
    let mut t: toml::Table = deny_toml
        .parse()
        .map_err(|e: toml::de::Error| e.to_string())?;
    let root = root_package(m).ok_or("no root package")?;
    let id = format!("{}@{}", str_of(root, "name"), str_of(root, "version"));
    let bans = t
        .entry("bans")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let allow = bans
        .as_table_mut()
        .ok_or("`bans` is not a table")?
        .entry("allow")
        .or_insert_with(|| toml::Value::Array(Vec::new()));
    allow
        .as_array_mut()
        .ok_or("`bans.allow` is not a list")?
        .push(toml::Value::String(id));
    toml::to_string(&t).map_err(|e| e.to_string())
}

/// `rustc -vV`, as the build would see it.
pub fn rustc_version() -> BTreeMap<String, String> {
    let out = clean_command("rustc")
        .arg("-vV")
        .stdin(Stdio::null())
        .output();
    let mut m = BTreeMap::new();
    if let Ok(o) = out {
        for line in String::from_utf8_lossy(&o.stdout).lines() {
            if let Some((k, v)) = line.split_once(": ") {
                m.insert(k.trim().to_owned(), v.trim().to_owned());
            } else if !line.trim().is_empty() {
                m.insert("version".to_owned(), line.trim().to_owned());
            }
        }
    }
    m
}

/// One isolated release build of `src` (a copy), paths remapped, under `timeout`.
fn build(src: &Path, bin: &str, timeout: Duration) -> Result<Vec<u8>, GateFinding> {
    let base = src.parent().unwrap_or(src);
    let target = base.join("target");
    let log = base.join("build.log");
    let mut flags = vec![
        format!("--remap-path-prefix={}=/airlock/guest", src.display()),
        format!("--remap-path-prefix={}=/airlock/target", target.display()),
    ];
    if let Some(home) = cargo_home() {
        flags.push(format!("--remap-path-prefix={}=/cargo", home.display()));
    }
    let log_file = std::fs::File::create(&log)
        .map_err(|e| GateFinding::not_measured("build-failed", format!("cannot log: {e}")))?;
    let mut cmd = clean_command("cargo");
    cmd.args([
        "build",
        "--locked",
        "--offline",
        "--release",
        "--target",
        "wasm32-wasip1",
        "--bin",
        bin,
        "--manifest-path",
    ])
    .arg(src.join("Cargo.toml"))
    .env("CARGO_TARGET_DIR", &target)
    .env("CARGO_ENCODED_RUSTFLAGS", flags.join("\u{1f}"))
    .env("CARGO_INCREMENTAL", "0")
    .current_dir(src)
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(Stdio::from(log_file));
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    let mut child = cmd
        .spawn()
        .map_err(|e| GateFinding::not_measured("build-failed", format!("cannot run cargo: {e}")))?;
    let deadline = Instant::now() + timeout;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break s,
            Ok(None) if Instant::now() >= deadline => {
                // The build runs in its own process group: end all of it.
                let _ = Command::new("kill")
                    .arg("-KILL")
                    .arg(format!("-{}", child.id()))
                    .status();
                let _ = child.kill();
                let _ = child.wait();
                return Err(GateFinding::reject(
                    "build-timeout",
                    format!("the build took longer than {} s", timeout.as_secs()),
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(100)),
            Err(e) => {
                return Err(GateFinding::not_measured(
                    "build-failed",
                    format!("cannot wait for cargo: {e}"),
                ));
            }
        }
    };
    if !status.success() {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let first = text
            .lines()
            .find(|l| l.starts_with("error"))
            .unwrap_or("cargo build failed")
            .trim()
            .to_owned();
        return Err(GateFinding::reject("build-failed", first));
    }
    let module = target.join(format!("wasm32-wasip1/release/{bin}.wasm"));
    std::fs::read(&module).map_err(|e| {
        GateFinding::reject("build-failed", format!("no module `{bin}.wasm` built: {e}"))
    })
}

fn cargo_home() -> Option<PathBuf> {
    std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
}

#[cfg(test)]
mod tests {
    use super::forbids_unsafe;

    #[test]
    fn forbid_unsafe_is_found_outside_comments_only() {
        assert!(forbids_unsafe(
            "//! doc\n#![forbid(unsafe_code)]\nfn main() {}"
        ));
        assert!(forbids_unsafe("#![ forbid ( missing_docs, unsafe_code ) ]"));
        assert!(!forbids_unsafe("// #![forbid(unsafe_code)]\nfn main() {}"));
        assert!(!forbids_unsafe(
            "/* #![forbid(unsafe_code)] */ fn main() {}"
        ));
        assert!(!forbids_unsafe("#![deny(unsafe_code)]"));
        assert!(!forbids_unsafe("#![forbid(unsafe_op_in_unsafe_fn)]"));
    }
}
