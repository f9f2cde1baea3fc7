//! The dependency graph of a submission: `cargo metadata` output read into the typed
//! [`cargo_metadata::Metadata`] (a missing key is an error, never "no build scripts"), and the
//! Cargo.lock checksums.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cargo_metadata::{Metadata, Package, TargetKind};
use serde::Serialize;

/// Typed `cargo metadata` output with a resolved graph, and where its JSON is kept (cargo-deny
/// reads the same bytes).
#[derive(Debug)]
pub struct Meta {
    /// The metadata.
    pub m: Metadata,
    /// The root package's id.
    root: String,
    /// The ids of the resolved graph (for the target platform).
    resolved: Vec<String>,
    /// The JSON file it was read from.
    pub path: PathBuf,
}

impl Meta {
    /// Parses `bytes` (kept at `path`): refused when not metadata, without a resolved graph or
    /// without a root package.
    pub fn parse(bytes: &[u8], path: PathBuf) -> Result<Self, String> {
        let m: Metadata =
            serde_json::from_slice(bytes).map_err(|e| format!("unreadable metadata: {e}"))?;
        let resolve = m
            .resolve
            .as_ref()
            .ok_or("the metadata has no resolved dependency graph")?;
        let root = resolve
            .root
            .as_ref()
            .ok_or("the metadata names no root package")?
            .repr
            .clone();
        if !m.packages.iter().any(|p| p.id.repr == root) {
            return Err(format!("the root package `{root}` is not in the metadata"));
        }
        let resolved = resolve.nodes.iter().map(|n| n.id.repr.clone()).collect();
        Ok(Self {
            m,
            root,
            resolved,
            path,
        })
    }

    /// The submitted crate.
    pub fn root_package(&self) -> Option<&Package> {
        self.m.packages.iter().find(|p| p.id.repr == self.root)
    }

    /// True when `p` is the submitted crate.
    pub fn is_root(&self, p: &Package) -> bool {
        p.id.repr == self.root
    }

    /// Packages in the resolved graph (for the target platform).
    pub fn resolved_packages(&self) -> impl Iterator<Item = &Package> {
        self.m
            .packages
            .iter()
            .filter(|p| self.resolved.contains(&p.id.repr))
    }
}

/// A crate of the submission (the submitted crate or a path crate inside the directory).
#[derive(Debug)]
pub struct LocalCrate {
    /// Its name.
    pub name: String,
    /// Its manifest.
    pub manifest: PathBuf,
    /// Its `lib`/`bin` crate roots.
    pub roots: Vec<PathBuf>,
}

/// True when package `p` is a crate of the submission (no registry source).
pub fn is_local(p: &Package) -> bool {
    p.source.is_none()
}

/// Where package `p`'s manifest directory is, relative to `root`; `None` when outside.
pub fn local_dir(p: &Package, root: &Path) -> Option<PathBuf> {
    Path::new(p.manifest_path.as_str())
        .parent()?
        .strip_prefix(root)
        .ok()
        .map(Path::to_path_buf)
}

/// The kind names of a target (`bin`, `lib`, `custom-build`, `proc-macro` …).
pub fn kinds(kinds: &[TargetKind]) -> Vec<String> {
    kinds.iter().map(|k| k.to_string()).collect()
}

/// `(name, version) → checksum` from the Cargo.lock at `dir`.
pub fn lock_checksums(dir: &Path) -> BTreeMap<(String, String), String> {
    let mut out = BTreeMap::new();
    let Some(lock) = super::manifest::read_manifest(&dir.join("Cargo.lock")) else {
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

/// One dependency as the receipts list it.
#[derive(Debug, Serialize)]
pub struct Dep {
    name: String,
    version: String,
    /// The registry source, or `path:DIR` (relative to the submission) for a crate it carries.
    source: String,
    /// The Cargo.lock checksum (registry crates).
    #[serde(skip_serializing_if = "Option::is_none")]
    checksum: Option<String>,
}

/// Every resolved package but the root, sorted by name and version.
pub fn dependency_list(
    m: &Meta,
    root: &Path,
    checksums: &BTreeMap<(String, String), String>,
) -> Vec<Dep> {
    let mut deps: Vec<Dep> = m
        .resolved_packages()
        .filter(|p| !m.is_root(p))
        .map(|p| {
            let (name, version) = (p.name.to_string(), p.version.to_string());
            let source = match &p.source {
                None => format!("path:{}", local_dir(p, root).unwrap_or_default().display()),
                Some(s) => s.repr.clone(),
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
