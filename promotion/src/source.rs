//! Source intake: a guest crate directory is checked, then built twice, isolated and locked.
//!
//! Gates, in order (each writes a [`Receipt`]): `source-tree` (lockfile, symlinks, `.cargo`
//! configuration, size, and self-containment: the root manifest is its own workspace root and
//! no path in any manifest leaves the submitted directory; the tree is copied into a private
//! temporary directory), `dependencies` (`cargo metadata --locked --offline`: build scripts and
//! proc-macros only from the audited lists of `guest-deny.toml`, keyed by name, exact version
//! and the registry checksum in Cargo.lock; one binary), `forbid-unsafe` (every crate of the
//! submission), `cargo-deny` (bans, licences, sources against `policies/guest-deny.toml`;
//! `not_measured` when cargo-deny is absent) and, only when all of those pass,
//! `reproducible-build`: two builds from two copies with the paths remapped and `unsafe_code`
//! forbidden on the command line, under a time limit, which must give the same module.
//!
//! A submission is self-contained: the crates it carries (the submitted crate and path crates
//! inside the directory) are first-party code, covered by the tree digest and the unsafe rule,
//! and may not have build scripts or be proc-macros; everything else comes from crates.io,
//! pinned by Cargo.lock.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::PromotionError;
use crate::receipt::{GateFinding, GateRun, Receipt, ReceiptSubject};
use crate::store::sha256;

/// Version of the source gates, recorded in their receipts.
pub const SOURCE_GATES_VERSION: &str = "1";

const BUILTIN_DENY: &str = include_str!("../../policies/guest-deny.toml");

/// One published crate whose build-time code (a build script or a proc-macro) was reviewed,
/// pinned to the exact bytes reviewed: name, version and the registry checksum of Cargo.lock.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AuditedCrate {
    /// The crate name.
    #[serde(rename = "crate")]
    pub name: String,
    /// The exact version.
    pub version: String,
    /// The `checksum` Cargo.lock records for it (sha256 of the `.crate` file, hex).
    pub checksum: String,
    /// What the reviewer found it does.
    pub reviewed: String,
}

/// The `[airlock]` table of `guest-deny.toml` (cargo-deny never sees it).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
struct AirlockRules {
    #[serde(default)]
    build_script: Vec<AuditedCrate>,
    #[serde(default)]
    proc_macro: Vec<AuditedCrate>,
}

/// `guest-deny.toml`: cargo-deny's keys (not read here) and `[airlock]`.
#[derive(Debug, Deserialize)]
struct GuestDenyFile {
    #[serde(default)]
    airlock: AirlockRules,
}

/// What the source gates allow.
#[derive(Clone, Debug, PartialEq)]
pub struct SourcePolicy {
    /// The guest policy file (`guest-deny.toml`): cargo-deny's configuration plus the
    /// `[airlock]` table, which is removed before cargo-deny reads it.
    pub deny_toml: String,
    /// Registry crates whose build script may run (`[[airlock.build-script]]`).
    pub build_scripts: Vec<AuditedCrate>,
    /// Registry proc-macro crates allowed in the dependency tree (`[[airlock.proc-macro]]`).
    pub proc_macros: Vec<AuditedCrate>,
    /// Time limit for each build.
    pub build_timeout: Duration,
    /// Most files in a submitted crate.
    pub max_files: usize,
    /// Most bytes in a submitted crate.
    pub max_bytes: u64,
}

impl SourcePolicy {
    /// The built-in policy (`policies/guest-deny.toml`). Should the embedded file ever fail to
    /// validate (a test keeps it valid), the audited lists are empty: every build script and
    /// proc-macro is refused.
    pub fn builtin() -> Self {
        Self::from_toml(BUILTIN_DENY, "guest-deny.toml").unwrap_or_else(|_| Self {
            deny_toml: BUILTIN_DENY.to_owned(),
            build_scripts: Vec::new(),
            proc_macros: Vec::new(),
            build_timeout: Duration::from_secs(600),
            max_files: 2_000,
            max_bytes: 16 * 1024 * 1024,
        })
    }

    /// Reads a guest policy from `text` (`origin` names it in errors): the `[airlock]` lists are
    /// validated (64-hex checksums, no crate listed twice); cargo-deny validates the rest.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, PromotionError> {
        let bad = |message: String| PromotionError::Usage {
            message: format!("invalid `{origin}`: {message}"),
        };
        let file: GuestDenyFile =
            toml::from_str(text).map_err(|e: toml::de::Error| bad(toml_error(&e)))?;
        for (table, list) in [
            ("airlock.build-script", &file.airlock.build_script),
            ("airlock.proc-macro", &file.airlock.proc_macro),
        ] {
            let mut seen = Vec::new();
            for c in list {
                let id = format!("{} {}", c.name, c.version);
                if c.name.is_empty() || c.version.is_empty() {
                    return Err(bad(format!("`[[{table}]]` needs `crate` and `version`")));
                }
                if c.checksum.len() != 64
                    || !c
                        .checksum
                        .bytes()
                        .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
                {
                    return Err(bad(format!(
                        "`[[{table}]]` `{id}`: `checksum` must be 64 lowercase hex digits"
                    )));
                }
                if seen.contains(&id) {
                    return Err(bad(format!("`[[{table}]]` lists `{id}` twice")));
                }
                seen.push(id);
            }
        }
        Ok(Self {
            deny_toml: text.to_owned(),
            build_scripts: file.airlock.build_script,
            proc_macros: file.airlock.proc_macro,
            build_timeout: Duration::from_secs(600),
            max_files: 2_000,
            max_bytes: 16 * 1024 * 1024,
        })
    }

    /// The built-in policy with `dir/guest-deny.toml` instead of the built-in one, when present.
    pub fn load(dir: &Path) -> Result<Self, PromotionError> {
        let path = dir.join("guest-deny.toml");
        if !path.exists() {
            return Ok(Self::builtin());
        }
        let text = std::fs::read_to_string(&path).map_err(|source| PromotionError::Io {
            what: format!("cannot read `{}`", path.display()),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }
}

/// A TOML error on one line: where (`line L, column C`) and what.
fn toml_error(e: &toml::de::Error) -> String {
    let text = e.to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let first = lines.first().copied().unwrap_or("invalid TOML").to_owned();
    match lines.get(1..).and_then(|rest| rest.last()) {
        Some(last) if *last != first => format!("{first}: {last}"),
        _ => first,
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

/// The state between the checks and the build.
struct Checked {
    tmp: tempfile::TempDir,
    receipts: Vec<Receipt>,
    /// Every check passed: the build may run.
    ok: bool,
    tree: String,
    lock_digest: String,
    meta: Option<serde_json::Value>,
    bin: String,
}

/// Runs every source gate but the build on the crate at `dir`: `source-tree`, `dependencies`,
/// `forbid-unsafe`, `cargo-deny`. The outcome never has a module (nothing was built); the
/// receipts are those [`intake_crate`] writes before its `reproducible-build` gate.
pub fn check_crate(
    dir: &Path,
    subject: &ReceiptSubject,
    policy: &SourcePolicy,
    actor: &str,
) -> Result<SourceOutcome, PromotionError> {
    let c = checks(dir, subject, policy, actor)?;
    Ok(SourceOutcome {
        receipts: c.receipts,
        module: None,
    })
}

/// Runs the source gates on the crate at `dir`: the checks of [`check_crate`], then, when they
/// all pass, the `reproducible-build` gate.
pub fn intake_crate(
    dir: &Path,
    subject: &ReceiptSubject,
    policy: &SourcePolicy,
    actor: &str,
) -> Result<SourceOutcome, PromotionError> {
    let mut c = checks(dir, subject, policy, actor)?;
    if !c.ok {
        return Ok(SourceOutcome {
            receipts: c.receipts,
            module: None,
        });
    }
    let copy_a = c.tmp.path().join("a").join("src");
    let mut g = GateRun::start("reproducible-build", SOURCE_GATES_VERSION);
    g.input("source-tree", &c.tree)
        .input("Cargo.lock", &c.lock_digest);
    g.fact("toolchain", rustc_version());
    g.fact("timeout_s", policy.build_timeout.as_secs());
    g.fact(
        "rustflags",
        [
            "--remap-path-prefix=<copy>=/airlock/guest",
            "--remap-path-prefix=<copy>/../target=/airlock/target",
            "--remap-path-prefix=<CARGO_HOME>=/cargo",
            "--forbid=unsafe_code",
        ],
    );
    if let Some(m) = &c.meta {
        g.fact(
            "dependencies",
            dependency_list(m, &copy_a, &lock_checksums(&copy_a)),
        );
    }
    let copy_b = c.tmp.path().join("b").join("src");
    let mut scratch = GateRun::start("source-tree", SOURCE_GATES_VERSION);
    let tree_b = copy_tree(dir, &copy_b, policy, &mut scratch)?;
    let mut module = None;
    if tree_b.digest != c.tree {
        g.finding(GateFinding::reject(
            "source-changed",
            "the submitted directory changed while it was being taken in",
        ));
    } else {
        let first = build(&copy_a, &c.bin, policy.build_timeout);
        let second = match &first {
            Ok(_) => Some(build(&copy_b, &c.bin, policy.build_timeout)),
            Err(_) => None,
        };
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
    }
    c.receipts.push(g.finish(subject, actor));
    Ok(SourceOutcome {
        receipts: c.receipts,
        module,
    })
}

/// The gates before the build.
fn checks(
    dir: &Path,
    subject: &ReceiptSubject,
    policy: &SourcePolicy,
    actor: &str,
) -> Result<Checked, PromotionError> {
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
    for f in self_containment(&copy_a) {
        g.finding(f);
    }
    let ok = g.clean();
    receipts.push(g.finish(subject, actor));
    if !ok {
        return Ok(Checked {
            tmp,
            receipts,
            ok: false,
            tree: tree.digest,
            lock_digest: lock_digest.unwrap_or_default(),
            meta: None,
            bin: String::new(),
        });
    }
    let lock_digest = lock_digest.unwrap_or_default();

    // dependencies
    let mut g = GateRun::start("dependencies", SOURCE_GATES_VERSION);
    g.input("Cargo.lock", &lock_digest);
    let metadata_path = tmp.path().join("metadata.json");
    let meta = cargo_metadata(&copy_a, &metadata_path);
    let mut local: Vec<LocalCrate> = Vec::new();
    let mut bin_name = None;
    match &meta {
        Err(why) => {
            g.finding(GateFinding::reject("metadata-failed", why.clone()));
        }
        Ok(m) => {
            let checksums = lock_checksums(&copy_a);
            check_dependencies(
                m,
                &copy_a,
                &checksums,
                policy,
                &mut g,
                &mut local,
                &mut bin_name,
            );
        }
    }
    let deps_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    // forbid-unsafe
    let mut g = GateRun::start("forbid-unsafe", SOURCE_GATES_VERSION);
    if local.is_empty() {
        local.push(LocalCrate {
            name: "(root)".to_owned(),
            manifest: copy_a.join("Cargo.toml"),
            roots: vec![copy_a.join("src/main.rs")],
        });
    }
    let ws_root = read_manifest(&copy_a.join("Cargo.toml"));
    let mut checked = Vec::new();
    for c in &local {
        let manifest = read_manifest(&c.manifest);
        let by_manifest = manifest
            .as_ref()
            .is_some_and(|m| manifest_forbids_unsafe(m, ws_root.as_ref()));
        for src in &c.roots {
            let rel = src
                .strip_prefix(&copy_a)
                .unwrap_or(src)
                .display()
                .to_string();
            let text = std::fs::read_to_string(src).unwrap_or_default();
            if by_manifest || forbids_unsafe(&text) {
                checked.push(rel);
            } else {
                g.finding(GateFinding::reject(
                    "unsafe-not-forbidden",
                    format!(
                        "`{rel}` (crate `{}`) lacks `#![forbid(unsafe_code)]` (or `unsafe_code = \"forbid\"` in its `[lints.rust]`)",
                        c.name
                    ),
                ));
            }
        }
    }
    g.fact("crate_roots", &checked);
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

    Ok(Checked {
        tmp,
        receipts,
        ok: deps_ok && unsafe_ok && deny_ok,
        tree: tree.digest,
        lock_digest,
        meta: meta.ok(),
        bin: bin_name.unwrap_or_default(),
    })
}

/// A crate of the submission (the submitted crate or a path crate inside the directory).
struct LocalCrate {
    name: String,
    manifest: PathBuf,
    /// Its `lib`/`bin`/`proc-macro` crate roots.
    roots: Vec<PathBuf>,
}

fn read_manifest(path: &Path) -> Option<toml::Table> {
    std::fs::read_to_string(path).ok()?.parse().ok()
}

/// True when the manifest forbids `unsafe_code` through `[lints.rust]` (directly, or through
/// `[lints] workspace = true` and the submission root's `[workspace.lints.rust]`). Cargo passes
/// that as `--forbid unsafe_code`, which no attribute in the source can lower.
fn manifest_forbids_unsafe(manifest: &toml::Table, ws_root: Option<&toml::Table>) -> bool {
    let forbids = |lints: Option<&toml::Value>| {
        let level = lints
            .and_then(|l| l.get("rust"))
            .and_then(|r| r.get("unsafe_code"));
        match level {
            Some(toml::Value::String(s)) => s == "forbid",
            Some(toml::Value::Table(t)) => {
                t.get("level").and_then(|l| l.as_str()) == Some("forbid")
            }
            _ => false,
        }
    };
    let lints = manifest.get("lints");
    if lints
        .and_then(|l| l.get("workspace"))
        .and_then(|w| w.as_bool())
        == Some(true)
    {
        return forbids(
            ws_root
                .and_then(|r| r.get("workspace"))
                .and_then(|w| w.get("lints")),
        );
    }
    forbids(lints)
}

/// `path` joined to `base` without touching the filesystem (`.` and `..` folded); `None` when it
/// is absolute or climbs above the root.
fn lexical_join(base: &Path, path: &str) -> Option<PathBuf> {
    let p = Path::new(path);
    if p.is_absolute() {
        return None;
    }
    let mut out: Vec<std::ffi::OsString> = base.iter().map(|c| c.to_os_string()).collect();
    for c in p.components() {
        match c {
            std::path::Component::Normal(x) => out.push(x.to_os_string()),
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                out.pop()?;
            }
            _ => return None,
        }
    }
    Some(out.iter().collect())
}

/// Self-containment of the copied tree at `root`: the root manifest must be its own workspace
/// root (`[workspace]`), so cargo never looks in the directories above the submission; no
/// manifest cargo reads (the root's and those of path crates inside the tree) may name a path
/// outside the tree or inherit from a workspace outside it.
fn self_containment(root: &Path) -> Vec<GateFinding> {
    let mut findings = Vec::new();
    let Some(root_manifest) = read_manifest(&root.join("Cargo.toml")) else {
        findings.push(GateFinding::reject(
            "invalid-manifest",
            "`Cargo.toml` is not valid TOML",
        ));
        return findings;
    };
    let has_workspace = root_manifest.get("workspace").is_some_and(|w| w.is_table());
    let mut queue = vec![PathBuf::new()];
    let mut seen: Vec<PathBuf> = Vec::new();
    while let Some(rel_dir) = queue.pop() {
        if seen.contains(&rel_dir) {
            continue;
        }
        seen.push(rel_dir.clone());
        let shown = rel_dir.join("Cargo.toml").display().to_string();
        let manifest = if rel_dir.as_os_str().is_empty() {
            Some(root_manifest.clone())
        } else {
            read_manifest(&root.join(&rel_dir).join("Cargo.toml"))
        };
        let Some(manifest) = manifest else {
            findings.push(GateFinding::reject(
                "invalid-manifest",
                format!("`{shown}` is missing or not valid TOML"),
            ));
            continue;
        };
        let mut inherited = Vec::new();
        for (what, path, is_dep) in manifest_paths(&manifest, &mut inherited) {
            match lexical_join(&rel_dir, &path) {
                Some(inside) => {
                    if is_dep && root.join(&inside).join("Cargo.toml").is_file() {
                        queue.push(inside);
                    }
                }
                None => findings.push(GateFinding::reject(
                    "path-outside-submission",
                    format!(
                        "{what} in `{shown}` has path `{path}`, outside the submitted directory"
                    ),
                )),
            }
        }
        if !has_workspace {
            let what = if inherited.is_empty() {
                String::new()
            } else {
                format!(
                    " and inherits {} from it",
                    inherited
                        .iter()
                        .map(|k| format!("`{k}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            };
            if rel_dir.as_os_str().is_empty() || !inherited.is_empty() {
                findings.push(GateFinding::reject(
                    "workspace-outside-submission",
                    format!(
                        "`{shown}` has no `[workspace]` root in the submitted directory, so cargo would look for one above it{what}"
                    ),
                ));
            }
        }
    }
    findings
}

/// Every path a manifest names (`(what, path, is a dependency)`), and in `inherited` the keys
/// it takes from a workspace (`version.workspace = true` …).
fn manifest_paths(m: &toml::Table, inherited: &mut Vec<String>) -> Vec<(String, String, bool)> {
    let mut out = Vec::new();
    let deps = |t: Option<&toml::Value>,
                table: &str,
                out: &mut Vec<(String, String, bool)>,
                inherited: &mut Vec<String>| {
        let Some(t) = t.and_then(|t| t.as_table()) else {
            return;
        };
        for (name, spec) in t {
            if let Some(p) = spec.get("path").and_then(|p| p.as_str()) {
                out.push((format!("dependency `{name}`"), p.to_owned(), true));
            }
            if spec.get("workspace").and_then(|w| w.as_bool()) == Some(true) {
                inherited.push(format!("{table}.{name}"));
            }
        }
    };
    for table in ["dependencies", "dev-dependencies", "build-dependencies"] {
        deps(m.get(table), table, &mut out, inherited);
    }
    if let Some(targets) = m.get("target").and_then(|t| t.as_table()) {
        for (cfg, t) in targets {
            for table in ["dependencies", "dev-dependencies", "build-dependencies"] {
                deps(
                    t.get(table),
                    &format!("target.{cfg}.{table}"),
                    &mut out,
                    inherited,
                );
            }
        }
    }
    if let Some(ws) = m.get("workspace") {
        deps(
            ws.get("dependencies"),
            "workspace.dependencies",
            &mut out,
            &mut Vec::new(),
        );
        for key in ["members", "exclude", "default-members"] {
            for v in ws.get(key).and_then(|v| v.as_array()).into_iter().flatten() {
                if let Some(p) = v.as_str() {
                    out.push((format!("workspace `{key}`"), p.to_owned(), false));
                }
            }
        }
    }
    if let Some(patch) = m.get("patch").and_then(|p| p.as_table()) {
        for (src, t) in patch {
            deps(Some(t), &format!("patch.{src}"), &mut out, &mut Vec::new());
        }
    }
    deps(m.get("replace"), "replace", &mut out, &mut Vec::new());
    if let Some(pkg) = m.get("package").and_then(|p| p.as_table()) {
        for (key, v) in pkg {
            match (key.as_str(), v) {
                ("build" | "workspace" | "readme" | "license-file", toml::Value::String(p)) => {
                    out.push((format!("`package.{key}`"), p.clone(), false));
                }
                (_, toml::Value::Table(t))
                    if t.get("workspace").and_then(|w| w.as_bool()) == Some(true) =>
                {
                    inherited.push(format!("package.{key}"));
                }
                _ => {}
            }
        }
    }
    if m.get("lints")
        .and_then(|l| l.get("workspace"))
        .and_then(|w| w.as_bool())
        == Some(true)
    {
        inherited.push("lints".to_owned());
    }
    let one = |v: &toml::Value, kind: &str, out: &mut Vec<(String, String, bool)>| {
        if let Some(p) = v.get("path").and_then(|p| p.as_str()) {
            out.push((format!("target `{kind}`"), p.to_owned(), false));
        }
    };
    if let Some(lib) = m.get("lib") {
        one(lib, "lib", &mut out);
    }
    for kind in ["bin", "example", "test", "bench"] {
        for t in m.get(kind).and_then(|v| v.as_array()).into_iter().flatten() {
            one(t, kind, &mut out);
        }
    }
    out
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
    /// The registry source, or `path:DIR` (relative to the submission) for a crate it carries.
    source: String,
    /// The Cargo.lock checksum (registry crates).
    #[serde(skip_serializing_if = "Option::is_none")]
    checksum: Option<String>,
}

/// `(name, version) → checksum` from the Cargo.lock at `dir`.
fn lock_checksums(dir: &Path) -> BTreeMap<(String, String), String> {
    let mut out = BTreeMap::new();
    let Some(lock) = read_manifest(&dir.join("Cargo.lock")) else {
        return out;
    };
    for p in lock
        .get("package")
        .and_then(|p| p.as_array())
        .into_iter()
        .flatten()
    {
        let field = |k: &str| p.get(k).and_then(|v| v.as_str()).unwrap_or_default();
        if !field("checksum").is_empty() {
            out.insert(
                (field("name").to_owned(), field("version").to_owned()),
                field("checksum").to_owned(),
            );
        }
    }
    out
}

/// True when package `p` is a crate of the submission (no registry source).
fn is_local(p: &serde_json::Value) -> bool {
    p.get("source").is_none_or(|s| s.is_null())
}

/// Where package `p`'s manifest directory is, relative to `root`; `None` when outside.
fn local_dir(p: &serde_json::Value, root: &Path) -> Option<PathBuf> {
    Path::new(str_of(p, "manifest_path"))
        .parent()?
        .strip_prefix(root)
        .ok()
        .map(Path::to_path_buf)
}

fn dependency_list(
    m: &serde_json::Value,
    root: &Path,
    checksums: &BTreeMap<(String, String), String>,
) -> Vec<Dep> {
    let root_id = root_package(m).map(|p| str_of(p, "id")).unwrap_or_default();
    let mut deps: Vec<Dep> = resolved_packages(m)
        .into_iter()
        .filter(|p| str_of(p, "id") != root_id)
        .map(|p| {
            let (name, version) = (
                str_of(p, "name").to_owned(),
                str_of(p, "version").to_owned(),
            );
            let source = if is_local(p) {
                format!("path:{}", local_dir(p, root).unwrap_or_default().display())
            } else {
                str_of(p, "source").to_owned()
            };
            let checksum = checksums.get(&(name.clone(), version.clone())).cloned();
            Dep {
                name,
                version,
                source,
                checksum,
            }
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

/// Whether build-time code of registry crate `name version` (checksum from Cargo.lock) is on
/// `audited`; `Err` says why not.
fn audited(
    list: &[AuditedCrate],
    table: &str,
    name: &str,
    version: &str,
    checksum: Option<&str>,
) -> Result<(), String> {
    let same_name: Vec<&AuditedCrate> = list.iter().filter(|a| a.name == name).collect();
    let Some(entry) = same_name.iter().find(|a| a.version == version) else {
        return Err(if same_name.is_empty() {
            format!("`{name}` is not on `[[{table}]]` in guest-deny.toml")
        } else {
            format!(
                "`[[{table}]]` in guest-deny.toml audits `{name}` {} only",
                same_name
                    .iter()
                    .map(|a| a.version.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        });
    };
    match checksum {
        Some(c) if c == entry.checksum => Ok(()),
        Some(c) => Err(format!(
            "its Cargo.lock checksum `{c}` differs from the audited `{}`",
            entry.checksum
        )),
        None => Err("Cargo.lock records no checksum for it".to_owned()),
    }
}

fn check_dependencies(
    m: &serde_json::Value,
    root: &Path,
    checksums: &BTreeMap<(String, String), String>,
    policy: &SourcePolicy,
    g: &mut GateRun,
    local: &mut Vec<LocalCrate>,
    bin_name: &mut Option<String>,
) {
    let root_id = root_package(m).map(|p| str_of(p, "id")).unwrap_or_default();
    g.fact("dependencies", dependency_list(m, root, checksums));
    let mut audited_used = Vec::new();
    for p in resolved_packages(m) {
        let (name, version) = (str_of(p, "name"), str_of(p, "version"));
        let is_root = str_of(p, "id") == root_id;
        let own = is_local(p);
        if own && local_dir(p, root).is_none() {
            g.finding(GateFinding::reject(
                "path-outside-submission",
                format!("`{name} {version}` is a path crate outside the submitted directory"),
            ));
        }
        let checksum = checksums
            .get(&(name.to_owned(), version.to_owned()))
            .map(String::as_str);
        let targets = p
            .get("targets")
            .and_then(|t| t.as_array())
            .cloned()
            .unwrap_or_default();
        for t in &targets {
            let k = kinds(t);
            let checks = [
                (
                    "custom-build",
                    "build-script",
                    "airlock.build-script",
                    &policy.build_scripts,
                    "has a build script",
                ),
                (
                    "proc-macro",
                    "proc-macro",
                    "airlock.proc-macro",
                    &policy.proc_macros,
                    "is a proc-macro crate",
                ),
            ];
            for (kind, code, table, list, what) in checks {
                if !k.contains(&kind) {
                    continue;
                }
                let verdict = if own {
                    Err(
                        "a crate of the submission may not: only audited registry crates may"
                            .to_owned(),
                    )
                } else {
                    audited(list, table, name, version, checksum)
                };
                match verdict {
                    Ok(()) => audited_used.push(format!("{code} {name} {version}")),
                    Err(why) => {
                        g.finding(GateFinding::reject(
                            code,
                            format!("`{name} {version}` {what}: {why}"),
                        ));
                    }
                }
            }
        }
        if own {
            let roots = targets
                .iter()
                .filter(|t| {
                    let k = kinds(t);
                    k.iter().any(|k| {
                        matches!(
                            *k,
                            "bin" | "lib" | "rlib" | "cdylib" | "dylib" | "staticlib"
                        )
                    }) && (is_root || !k.contains(&"bin"))
                })
                .map(|t| PathBuf::from(str_of(t, "src_path")))
                .collect();
            local.push(LocalCrate {
                name: name.to_owned(),
                manifest: PathBuf::from(str_of(p, "manifest_path")),
                roots,
            });
        }
        if is_root {
            let bins: Vec<&serde_json::Value> = targets
                .iter()
                .filter(|t| kinds(t).contains(&"bin"))
                .collect();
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
    audited_used.sort();
    g.fact("audited_build_time_code", audited_used);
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

/// The cargo-deny configuration: `guest-deny.toml` without its `[airlock]` table, with the
/// crates of the submission (`name@version`: the submitted crate and its path crates) added to
/// `bans.allow`.
fn with_root_allowed(deny_toml: &str, m: &serde_json::Value) -> Result<String, String> {
    let mut t: toml::Table = deny_toml
        .parse()
        .map_err(|e: toml::de::Error| toml_error(&e))?;
    t.remove("airlock");
    if root_package(m).is_none() {
        return Err("no root package".to_owned());
    }
    let ids: Vec<String> = resolved_packages(m)
        .into_iter()
        .filter(|p| is_local(p))
        .map(|p| format!("{}@{}", str_of(p, "name"), str_of(p, "version")))
        .collect();
    let bans = t
        .entry("bans")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let allow = bans
        .as_table_mut()
        .ok_or("`bans` is not a table")?
        .entry("allow")
        .or_insert_with(|| toml::Value::Array(Vec::new()));
    let allow = allow.as_array_mut().ok_or("`bans.allow` is not a list")?;
    allow.extend(ids.into_iter().map(toml::Value::String));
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

/// The rustc flags of a build of the copy at `src`: its paths (and cargo's) remapped, and
/// `unsafe_code` forbidden. Registry crates are built with `--cap-lints allow`, so the lint
/// binds exactly the crates of the submission, whatever their sources say.
fn build_flags(src: &Path) -> Vec<String> {
    let target = src.parent().unwrap_or(src).join("target");
    let mut flags = vec![
        format!("--remap-path-prefix={}=/airlock/guest", src.display()),
        format!("--remap-path-prefix={}=/airlock/target", target.display()),
    ];
    if let Some(home) = cargo_home() {
        flags.push(format!("--remap-path-prefix={}=/cargo", home.display()));
    }
    flags.push("--forbid=unsafe_code".to_owned());
    flags
}

/// One isolated release build of `src` (a copy), paths remapped, under `timeout`.
fn build(src: &Path, bin: &str, timeout: Duration) -> Result<Vec<u8>, GateFinding> {
    let base = src.parent().unwrap_or(src);
    let target = base.join("target");
    let log = base.join("build.log");
    let flags = build_flags(src);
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
