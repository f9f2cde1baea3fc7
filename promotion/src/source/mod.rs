//! Source intake: a guest crate directory is checked, then built twice, jailed and locked.
//!
//! Gates, in order (each writes a [`Receipt`]): `source-tree` (lockfile, symlinks, special
//! files, `.cargo` configuration, size, and self-containment: the root manifest is its own
//! workspace root and no path in any manifest leaves the submitted directory; the tree is copied
//! into a private temporary directory with bounded, non-following reads), `dependencies` (the
//! locked registry sources are vendored and `cargo metadata --locked --offline` runs, both in
//! the build jail: build scripts and proc-macros only from the audited lists of
//! `guest-deny.toml`, keyed by name, exact version and the registry checksum in Cargo.lock; one
//! binary), `forbid-unsafe` (every crate of the submission forbids `unsafe_code`, and no
//! first-party file holds an `unsafe` token, macro bodies included), `cargo-deny` (bans,
//! licences, sources against `policies/guest-deny.toml`; `not_measured` when cargo-deny is
//! absent) and, only when all of those pass, `reproducible-build`: two jailed builds from two
//! copies with the paths remapped and `unsafe_code` forbidden on the command line, under a time
//! limit, which must give the same module.
//!
//! A submission is self-contained: the crates it carries (the submitted crate and path crates
//! inside the directory) are first-party code, covered by the tree digest and the unsafe rule,
//! and may not have build scripts or be proc-macros; everything else comes from crates.io,
//! pinned by Cargo.lock.
//!
//! Every cargo run over a submission happens in the jail of [`build`] (bubblewrap): a fresh
//! mount namespace holding only the submission copy, the vendored locked sources, the pinned
//! toolchain and the system's `/usr`, read-only, and a size-capped private target directory; no
//! network, no `$HOME`, no host `CARGO_HOME`, no `/etc`, uid 65534, CPU/memory/file/process
//! limits. When the jail cannot be made the gates are `not_measured`, unless the policy allows
//! unjailed builds (`[airlock.jail] allow_unjailed = true`, for a trusted test machine).
//!
//! Modules: [`manifest`] (self-containment, the forbid rule), [`tree`] (the copy), [`metadata`]
//! (typed `cargo metadata`), [`deps`] (audited build-time code), [`deny`] (cargo-deny),
//! [`lex`] (the `unsafe` token scan), [`build`] (the jail and the builds), [`snapshot`]
//! (self-contained submissions from workspace crates, and the guest SDK they vendor).

pub mod build;
pub mod deny;
pub mod deps;
pub mod lex;
pub mod manifest;
pub mod metadata;
pub mod snapshot;
pub mod tree;

use std::path::Path;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::PromotionError;
use crate::receipt::{GateFinding, GateRun, Receipt, ReceiptSubject};
use policy::Digest;

pub use build::{Jail, JailPolicy, rustc_version};
pub use lex::{UnsafeToken, forbids_unsafe, unsafe_tokens};

/// Version of the source gates, recorded in their receipts.
pub const SOURCE_GATES_VERSION: &str = "2";

const BUILTIN_DENY: &str = include_str!("../../../policies/guest-deny.toml");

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
    #[serde(default)]
    jail: Option<build::RawJailPolicy>,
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
    /// The build jail: toolchain and limits (`[airlock.jail]`).
    pub jail: JailPolicy,
    /// Time limit for each build.
    pub build_timeout: Duration,
    /// Most files in a submitted crate.
    pub max_files: usize,
    /// Most bytes in a submitted crate.
    pub max_bytes: u64,
}

impl SourcePolicy {
    /// The built-in policy (`policies/guest-deny.toml`). Should the embedded file ever fail to
    /// validate (a test keeps it valid), the audited lists are empty (every build script and
    /// proc-macro is refused) and the jail has its default limits, never unjailed.
    pub fn builtin() -> Self {
        Self::from_toml(BUILTIN_DENY, "guest-deny.toml").unwrap_or_else(|_| Self {
            deny_toml: BUILTIN_DENY.to_owned(),
            build_scripts: Vec::new(),
            proc_macros: Vec::new(),
            jail: JailPolicy::default(),
            build_timeout: Duration::from_secs(600),
            max_files: 2_000,
            max_bytes: 16 * 1024 * 1024,
        })
    }

    /// Reads a guest policy from `text` (`origin` names it in errors): the `[airlock]` lists are
    /// validated (64-hex checksums, no crate listed twice) and so is `[airlock.jail]`;
    /// cargo-deny validates the rest.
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
        let jail = match file.airlock.jail {
            Some(raw) => raw
                .validate()
                .map_err(|m| bad(format!("`[airlock.jail]`: {m}")))?,
            None => JailPolicy::default(),
        };
        Ok(Self {
            deny_toml: text.to_owned(),
            build_scripts: file.airlock.build_script,
            proc_macros: file.airlock.proc_macro,
            build_timeout: Duration::from_secs(jail.build_timeout_s),
            jail,
            max_files: 2_000,
            max_bytes: 16 * 1024 * 1024,
        })
    }

    /// The built-in policy with `dir/guest-deny.toml` instead of the built-in one, when present
    /// (read bounded: at most 1 MiB).
    pub fn load(dir: &Path) -> Result<Self, PromotionError> {
        let path = dir.join("guest-deny.toml");
        if !path.exists() {
            return Ok(Self::builtin());
        }
        let bytes = tree::read_bounded(&path, 1024 * 1024).map_err(|e| PromotionError::Usage {
            message: format!("cannot read `{}`: {e}", path.display()),
        })?;
        let text = String::from_utf8(bytes).map_err(|_| PromotionError::Usage {
            message: format!("`{}` is not UTF-8", path.display()),
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }
}

/// A TOML error on one line: where (`line L, column C`) and what.
pub(crate) fn toml_error(e: &toml::de::Error) -> String {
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
    work: build::Work,
    receipts: Vec<Receipt>,
    /// Every check passed: the build may run.
    ok: bool,
    tree: Digest,
    /// `None` only when the crate has no `Cargo.lock` (then `ok` is false).
    lock_digest: Option<Digest>,
    meta: Option<metadata::Meta>,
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
    let mut g = GateRun::start(crate::Gate::ReproducibleBuild.name(), SOURCE_GATES_VERSION);
    g.input("source-tree", c.tree);
    if let Some(lock) = c.lock_digest {
        g.input("Cargo.lock", lock);
    }
    g.fact("timeout_s", policy.build_timeout.as_secs());
    g.fact("rustflags", build::RUSTFLAGS_SHOWN);
    if let Some(m) = &c.meta {
        g.fact(
            "dependencies",
            metadata::dependency_list(
                m,
                &c.work.copy_a(),
                &metadata::lock_checksums(&c.work.copy_a()),
            ),
        );
    }
    let jail = match Jail::new(&policy.jail) {
        Ok(j) => j,
        Err(why) => {
            g.finding(GateFinding::not_measured("jail-unavailable", why));
            c.receipts.push(g.finish(subject, actor));
            return Ok(SourceOutcome {
                receipts: c.receipts,
                module: None,
            });
        }
    };
    let build = crate::facts::BuildFacts {
        toolchain: Some(jail.toolchain.version.clone()),
    };
    g.fact("toolchain", &build.toolchain);
    g.fact("jail", jail.describe());
    let copy_b = c.work.copy_b();
    let mut scratch = GateRun::start(crate::Gate::SourceTree.name(), SOURCE_GATES_VERSION);
    let tree_b = tree::copy_tree(dir, &copy_b, policy, &mut scratch)?;
    let mut module = None;
    if tree_b.digest != c.tree {
        g.finding(GateFinding::reject(
            "source-changed",
            "the submitted directory changed while it was being taken in",
        ));
    } else {
        let first = jail.build(&c.work, &c.work.copy_a(), &c.bin, policy.build_timeout);
        let second = match &first {
            Ok(_) => Some(jail.build(&c.work, &copy_b, &c.bin, policy.build_timeout)),
            Err(_) => None,
        };
        match (first, second) {
            (Err(f), _) | (Ok(_), Some(Err(f))) => {
                g.finding(f);
            }
            (Ok(a), Some(Ok(b))) => {
                let (da, db) = (Digest::of(&a), Digest::of(&b));
                g.fact("build_digests", [&da, &db]);
                if da == db {
                    g.input("module", da);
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
    let work = build::Work::new()?;
    let mut receipts = Vec::new();
    let copy_a = work.copy_a();

    // source-tree
    let mut g = GateRun::start(crate::Gate::SourceTree.name(), SOURCE_GATES_VERSION);
    let tree = tree::copy_tree(dir, &copy_a, policy, &mut g)?;
    g.fact("files", tree.files).fact("bytes", tree.bytes);
    g.input("source-tree", tree.digest);
    let lock = copy_a.join("Cargo.lock");
    let lock_digest = std::fs::read(&lock).ok().map(|b| Digest::of(&b));
    match lock_digest {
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
    for f in manifest::self_containment(&copy_a) {
        g.finding(f);
    }
    let ok = g.clean();
    receipts.push(g.finish(subject, actor));
    if !ok {
        return Ok(Checked {
            work,
            receipts,
            ok: false,
            tree: tree.digest,
            lock_digest,
            meta: None,
            bin: String::new(),
        });
    }
    // dependencies: vendoring and `cargo metadata`, jailed.
    let mut g = GateRun::start(crate::Gate::Dependencies.name(), SOURCE_GATES_VERSION);
    if let Some(lock) = lock_digest {
        g.input("Cargo.lock", lock);
    }
    let mut local: Vec<metadata::LocalCrate> = Vec::new();
    let mut bin_name = None;
    let jail = Jail::new(&policy.jail);
    let meta = match &jail {
        Err(why) => {
            g.finding(GateFinding::not_measured("jail-unavailable", why.clone()));
            None
        }
        Ok(jail) => {
            g.fact("jail", jail.describe());
            match jail
                .vendor(&work, policy.build_timeout)
                .and_then(|()| jail.metadata(&work, policy.build_timeout))
            {
                Err(f) => {
                    g.finding(f);
                    None
                }
                Ok(m) => {
                    let checksums = metadata::lock_checksums(&copy_a);
                    deps::check_dependencies(
                        &m,
                        &copy_a,
                        &checksums,
                        policy,
                        &mut g,
                        &mut local,
                        &mut bin_name,
                    );
                    Some(m)
                }
            }
        }
    };
    let deps_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    // forbid-unsafe: the crate attribute or lint table, and no `unsafe` token anywhere.
    let mut g = GateRun::start(crate::Gate::ForbidUnsafe.name(), SOURCE_GATES_VERSION);
    lex::forbid_unsafe_gate(&copy_a, &tree.paths, &mut local, &mut g);
    let unsafe_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    // cargo-deny
    let mut g = GateRun::start(crate::Gate::CargoDeny.name(), SOURCE_GATES_VERSION);
    g.input("guest-deny.toml", Digest::of(policy.deny_toml.as_bytes()));
    if let Some(lock) = lock_digest {
        g.input("Cargo.lock", lock);
    }
    g.fact("checks", ["bans", "licenses", "sources"]);
    g.fact("not_measured", ["advisories"]);
    match (&meta, &jail) {
        (Some(m), Ok(jail)) => deny::cargo_deny(m, jail, &work, policy, &mut g),
        (_, Err(why)) => {
            g.finding(GateFinding::not_measured("jail-unavailable", why.clone()));
        }
        (None, Ok(_)) => {
            g.finding(GateFinding::not_measured(
                "metadata-failed",
                "no dependency graph to check",
            ));
        }
    }
    let deny_ok = g.clean();
    receipts.push(g.finish(subject, actor));

    Ok(Checked {
        work,
        receipts,
        ok: deps_ok && unsafe_ok && deny_ok,
        tree: tree.digest,
        lock_digest,
        meta,
        bin: bin_name.unwrap_or_default(),
    })
}
