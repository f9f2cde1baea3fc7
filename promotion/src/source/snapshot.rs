//! Self-contained submissions made from workspace crates, and the guest SDK they vendor.
//!
//! A crate of this repository is a workspace member: it inherits keys from the root manifest
//! (`version.workspace = true`, `guest_sdk = { workspace = true }`, `[lints] workspace = true`)
//! and reaches its path crates through `../`. Intake refuses both (`workspace-outside-submission`,
//! `path-outside-submission`). [`standalone_manifest`] resolves a member's manifest against its
//! workspace into one that stands alone: every inherited key written out, dev-dependencies and
//! optional dependencies (and the features naming them) dropped, path dependencies pointed at
//! the vendored copies (`vendor/<name>`).
//!
//! [`guest_sdk`] is the guest SDK this airlock was built with, as a submission vendors it
//! (`vendor/guest_sdk`: a standalone manifest and the sources, embedded at build time), with
//! the digest the `dependencies` gate recognises it by ([`VendoredCrate::digest`]). `airlock new`
//! writes it into every Rust scaffold; the tests' snapshots of the bundled guests vendor the same.

use std::path::Path;

use policy::Digest;

/// Where a submission keeps the crates it carries.
pub const VENDOR_DIR: &str = "vendor";

/// The guest SDK's sources, embedded at build time (`guest_sdk/src`; a test keeps this list
/// equal to the directory).
const GUEST_SDK_SOURCES: [(&str, &str); 10] = [
    ("src/doc.rs", include_str!("../../../guest_sdk/src/doc.rs")),
    (
        "src/glue.rs",
        include_str!("../../../guest_sdk/src/glue.rs"),
    ),
    ("src/lib.rs", include_str!("../../../guest_sdk/src/lib.rs")),
    (
        "src/output.rs",
        include_str!("../../../guest_sdk/src/output.rs"),
    ),
    (
        "src/request.rs",
        include_str!("../../../guest_sdk/src/request.rs"),
    ),
    (
        "src/result.rs",
        include_str!("../../../guest_sdk/src/result.rs"),
    ),
    (
        "src/schema.rs",
        include_str!("../../../guest_sdk/src/schema.rs"),
    ),
    (
        "src/schema_id.rs",
        include_str!("../../../guest_sdk/src/schema_id.rs"),
    ),
    (
        "src/time.rs",
        include_str!("../../../guest_sdk/src/time.rs"),
    ),
    (
        "src/verdict.rs",
        include_str!("../../../guest_sdk/src/verdict.rs"),
    ),
];

/// The guest SDK's manifest (a workspace member's) and the workspace root it inherits from.
const GUEST_SDK_MANIFEST: &str = include_str!("../../../guest_sdk/Cargo.toml");
const WORKSPACE_MANIFEST: &str = include_str!("../../../Cargo.toml");

/// A crate as a submission carries it: its files, relative to its directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VendoredCrate {
    /// The crate name.
    pub name: String,
    /// Its version (`package.version`).
    pub version: String,
    /// Every file (relative path, content), sorted by path.
    pub files: Vec<(String, Vec<u8>)>,
}

impl VendoredCrate {
    /// The digest of its files, in the form of the `source-tree` digest: sha256 over each
    /// relative path, a NUL, the `sha256:` digest of the content and a newline, sorted by path.
    pub fn digest(&self) -> Digest {
        files_digest(self.files.iter().map(|(p, c)| (p.as_str(), c.as_slice())))
    }

    /// The directory a submission keeps it in, relative to the submission
    /// (`vendor/<name>`).
    pub fn dir(&self) -> String {
        format!("{VENDOR_DIR}/{}", self.name)
    }

    /// Writes every file under `dir` (created as needed; an existing file is replaced).
    pub fn write_to(&self, dir: &Path) -> std::io::Result<()> {
        for (rel, content) in &self.files {
            let path = dir.join(rel);
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent)?;
            }
            std::fs::write(&path, content)?;
        }
        Ok(())
    }
}

/// The digest of a crate's files (see [`VendoredCrate::digest`]); `files` in any order.
pub fn files_digest<'a>(files: impl IntoIterator<Item = (&'a str, &'a [u8])>) -> Digest {
    let mut sorted: Vec<(&str, &[u8])> = files.into_iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(b.0));
    let mut h = Vec::new();
    for (rel, content) in sorted {
        h.extend_from_slice(rel.as_bytes());
        h.push(0);
        h.extend_from_slice(Digest::of(content).to_string().as_bytes());
        h.push(b'\n');
    }
    Digest::of(&h)
}

/// Every regular file under `dir` (relative path, content), sorted by path; `target/` at its
/// top is skipped, as the `source-tree` copy skips it.
pub fn dir_files(dir: &Path) -> std::io::Result<Vec<(String, Vec<u8>)>> {
    fn walk(root: &Path, rel: &Path, out: &mut Vec<(String, Vec<u8>)>) -> std::io::Result<()> {
        for e in std::fs::read_dir(root.join(rel))? {
            let e = e?;
            let r = rel.join(e.file_name());
            let ft = e.file_type()?;
            if ft.is_dir() {
                if !(rel.as_os_str().is_empty() && e.file_name() == "target") {
                    walk(root, &r, out)?;
                }
            } else if ft.is_file() {
                out.push((r.to_string_lossy().into_owned(), std::fs::read(e.path())?));
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(dir, Path::new(""), &mut out)?;
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

/// What the `dependencies` gate records about a submission's vendored `guest_sdk` (the crate
/// of the submission at `rel`, under the copy `root`): its path, version and digest, and
/// whether it is byte for byte the guest SDK this airlock was built with (`recognised`).
pub fn guest_sdk_fact(root: &Path, rel: &Path, version: &str) -> serde_json::Value {
    let digest = dir_files(&root.join(rel))
        .ok()
        .map(|files| files_digest(files.iter().map(|(p, c)| (p.as_str(), c.as_slice()))));
    let ours = guest_sdk().ok();
    let recognised = match (&digest, &ours) {
        (Some(d), Some(o)) => *d == o.digest() && version == o.version,
        _ => false,
    };
    serde_json::json!({
        "path": rel.display().to_string(),
        "version": version,
        "digest": digest,
        "recognised": recognised,
        "airlock_guest_sdk": ours.map(|o| serde_json::json!({
            "version": o.version,
            "digest": o.digest(),
        })),
    })
}

/// The guest SDK this airlock was built with, as a submission vendors it: a standalone
/// manifest ([`standalone_manifest`] of `guest_sdk/Cargo.toml`; the host-only `schema`
/// feature and its optional dependency dropped) and the sources, byte for byte.
///
/// `Err` only when the embedded manifests do not resolve (a test keeps them resolving).
pub fn guest_sdk() -> Result<VendoredCrate, String> {
    let parse = |text: &str, what: &str| {
        text.parse::<toml::Table>()
            .map_err(|e| format!("the embedded `{what}` is not TOML: {e}"))
    };
    let root = parse(WORKSPACE_MANIFEST, "Cargo.toml")?;
    let member = parse(GUEST_SDK_MANIFEST, "guest_sdk/Cargo.toml")?;
    let manifest = standalone_manifest(&member, &root, &[], "")?;
    let field = |key: &str| {
        manifest
            .get("package")
            .and_then(|p| p.get(key))
            .and_then(|v| v.as_str())
            .map(str::to_owned)
            .ok_or_else(|| format!("the guest SDK manifest has no `package.{key}`"))
    };
    // `[package]` first, as a person writes a manifest (a table's keys are sorted).
    let mut rest = manifest.clone();
    let mut head = toml::Table::new();
    if let Some(pkg) = rest.remove("package") {
        head.insert("package".to_owned(), pkg);
    }
    let write = |t: &toml::Table| {
        toml::to_string(t).map_err(|e| format!("cannot write the guest SDK manifest: {e}"))
    };
    let text = format!("{}\n{}", write(&head)?, write(&rest)?);
    let mut files = vec![("Cargo.toml".to_owned(), text.into_bytes())];
    files.extend(
        GUEST_SDK_SOURCES
            .iter()
            .map(|(p, c)| ((*p).to_owned(), c.as_bytes().to_vec())),
    );
    files.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(VendoredCrate {
        name: field("name")?,
        version: field("version")?,
        files,
    })
}

/// The dependency tables of a manifest that a build reads (dev-dependencies are dropped).
const DEP_TABLES: [&str; 2] = ["dependencies", "build-dependencies"];

/// `member` (a workspace member's manifest) made to stand alone, resolved against `root`
/// (the workspace root manifest):
///
/// - every `package.KEY.workspace = true` is `[workspace.package] KEY`; `[lints] workspace =
///   true` is `[workspace.lints]`;
/// - a `{ workspace = true, … }` dependency is `[workspace.dependencies]`'s entry with the
///   member's `features` added;
/// - dev-dependencies are dropped, and so is every optional dependency with the features that
///   name it (the feature names stay known to `unexpected_cfgs`, so `#[cfg(feature = …)]` code
///   for them builds without a warning);
/// - a path dependency on a crate of `vendored` points at `{prefix}{name}`; any other path
///   dependency is an error (it would leave the submission).
pub fn standalone_manifest(
    member: &toml::Table,
    root: &toml::Table,
    vendored: &[String],
    prefix: &str,
) -> Result<toml::Table, String> {
    let ws = root.get("workspace").and_then(|w| w.as_table());
    let ws_table = |key: &str| ws.and_then(|w| w.get(key)).and_then(|t| t.as_table());
    let mut m = member.clone();
    m.remove("dev-dependencies");

    // [package]: inherited keys.
    if let Some(pkg) = m.get_mut("package").and_then(|p| p.as_table_mut()) {
        for (key, value) in pkg.iter_mut() {
            if is_inherited(value) {
                *value = ws_table("package")
                    .and_then(|p| p.get(key.as_str()))
                    .cloned()
                    .ok_or_else(|| {
                        format!("`package.{key}` is inherited but the workspace has no `workspace.package.{key}`")
                    })?;
            }
        }
    }

    // Dependencies (and target-specific ones).
    let mut dropped: Vec<String> = Vec::new();
    let ws_deps = ws_table("dependencies");
    resolve_deps(&mut m, ws_deps, vendored, prefix, &mut dropped)?;
    if let Some(targets) = m.get_mut("target").and_then(|t| t.as_table_mut()) {
        for (_, t) in targets.iter_mut() {
            if let Some(t) = t.as_table_mut() {
                t.remove("dev-dependencies");
                resolve_deps(t, ws_deps, vendored, prefix, &mut dropped)?;
            }
        }
    }

    // Features naming a dropped dependency go with it.
    let mut dropped_features: Vec<String> = Vec::new();
    if let Some(features) = m.get_mut("features").and_then(|f| f.as_table_mut()) {
        features.retain(|name, v| {
            let names_dropped = v.as_array().into_iter().flatten().any(|x| {
                let x = x.as_str().unwrap_or_default();
                dropped.iter().any(|d| {
                    x == format!("dep:{d}") || x == d.as_str() || x.starts_with(&format!("{d}/"))
                })
            });
            if names_dropped {
                dropped_features.push(name.to_string());
            }
            !names_dropped
        });
    }

    // [lints]
    if m.get("lints").is_some_and(is_inherited) {
        let lints = ws_table("lints")
            .cloned()
            .ok_or("`[lints]` is inherited but the workspace has no `[workspace.lints]`")?;
        m.insert("lints".to_owned(), toml::Value::Table(lints));
    }
    if !dropped_features.is_empty() {
        let values = dropped_features
            .iter()
            .map(|f| format!("{f:?}"))
            .collect::<Vec<_>>()
            .join(", ");
        let mut check = toml::Table::new();
        check.insert("level".to_owned(), toml::Value::String("warn".to_owned()));
        check.insert(
            "check-cfg".to_owned(),
            toml::Value::Array(vec![toml::Value::String(format!(
                "cfg(feature, values({values}))"
            ))]),
        );
        let lints = m
            .entry("lints")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let rust = lints
            .as_table_mut()
            .ok_or("`lints` is not a table")?
            .entry("rust")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        rust.as_table_mut()
            .ok_or("`lints.rust` is not a table")?
            .insert("unexpected_cfgs".to_owned(), toml::Value::Table(check));
    }
    Ok(m)
}

/// `{ workspace = true }` (a value that inherits).
fn is_inherited(v: &toml::Value) -> bool {
    v.get("workspace").and_then(|w| w.as_bool()) == Some(true)
}

/// Resolves the dependency tables of `t` (a manifest or a `[target.CFG]` table).
fn resolve_deps(
    t: &mut toml::Table,
    ws_deps: Option<&toml::Table>,
    vendored: &[String],
    prefix: &str,
    dropped: &mut Vec<String>,
) -> Result<(), String> {
    for table in DEP_TABLES {
        let Some(deps) = t.get_mut(table).and_then(|d| d.as_table_mut()) else {
            continue;
        };
        deps.retain(|name, spec| {
            let optional = spec.get("optional").and_then(|o| o.as_bool()) == Some(true);
            if optional {
                dropped.push(name.to_string());
            }
            !optional
        });
        for (name, spec) in deps.iter_mut() {
            if is_inherited(spec) {
                let base = ws_deps.and_then(|d| d.get(name.as_str())).ok_or_else(|| {
                    format!("`{table}.{name}` is inherited but the workspace has no `workspace.dependencies.{name}`")
                })?;
                let mut resolved = match base {
                    toml::Value::String(v) => {
                        let mut t = toml::Table::new();
                        t.insert("version".to_owned(), toml::Value::String(v.clone()));
                        t
                    }
                    toml::Value::Table(t) => t.clone(),
                    _ => return Err(format!("`workspace.dependencies.{name}` is not a table")),
                };
                let extra: Vec<toml::Value> = spec
                    .get("features")
                    .and_then(|f| f.as_array())
                    .cloned()
                    .unwrap_or_default();
                if !extra.is_empty() {
                    let features = resolved
                        .entry("features")
                        .or_insert_with(|| toml::Value::Array(Vec::new()));
                    if let Some(list) = features.as_array_mut() {
                        for f in extra {
                            if !list.contains(&f) {
                                list.push(f);
                            }
                        }
                    }
                }
                *spec = toml::Value::Table(resolved);
            }
            if let Some(s) = spec.as_table_mut()
                && s.contains_key("path")
            {
                if !vendored.contains(name) {
                    return Err(format!(
                        "`{table}.{name}` is a path dependency that is not vendored"
                    ));
                }
                s.insert(
                    "path".to_owned(),
                    toml::Value::String(format!("{prefix}{name}")),
                );
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    #[test]
    fn the_embedded_sources_are_every_file_of_guest_sdk_src() {
        let dir = repo().join("guest_sdk/src");
        let mut on_disk: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                assert!(e.file_type().unwrap().is_file(), "{:?}", e.path());
                (
                    format!("src/{}", e.file_name().to_str().unwrap()),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        on_disk.sort();
        let embedded: Vec<(String, Vec<u8>)> = GUEST_SDK_SOURCES
            .iter()
            .map(|(p, c)| ((*p).to_owned(), c.as_bytes().to_vec()))
            .collect();
        let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
        assert_eq!(
            names(&embedded),
            names(&on_disk),
            "GUEST_SDK_SOURCES must list every file of guest_sdk/src"
        );
        assert_eq!(embedded, on_disk);
    }

    #[test]
    fn the_vendored_sdk_stands_alone() {
        let sdk = guest_sdk().unwrap();
        assert_eq!(sdk.name, "guest_sdk");
        assert_eq!(sdk.version, env!("CARGO_PKG_VERSION"));
        assert_eq!(sdk.dir(), "vendor/guest_sdk");
        let manifest: toml::Table = std::str::from_utf8(&sdk.files[0].1)
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(sdk.files[0].0, "Cargo.toml");
        let text = toml::to_string(&manifest).unwrap();
        assert!(!text.contains("workspace"), "{text}");
        assert!(!text.contains("schemars"), "{text}");
        assert!(manifest.get("dev-dependencies").is_none());
        assert_eq!(manifest["package"]["edition"].as_str(), Some("2024"));
        assert_eq!(
            manifest["lints"]["rust"]["unsafe_code"].as_str(),
            Some("forbid")
        );
        assert_eq!(
            manifest["lints"]["rust"]["unexpected_cfgs"]["check-cfg"][0].as_str(),
            Some("cfg(feature, values(\"schema\"))")
        );
        let deps = manifest["dependencies"].as_table().unwrap();
        let names: Vec<&str> = deps.keys().map(String::as_str).collect();
        assert_eq!(
            names,
            ["serde", "serde_json", "serde_path_to_error", "time"]
        );
        assert_eq!(deps["serde"]["features"][0].as_str(), Some("derive"));
        assert!(manifest["features"].get("schema").is_none());
        assert!(manifest["features"].get("glue").is_some());
        // Same inputs, same digest; a byte changed, another one.
        assert_eq!(sdk.digest(), guest_sdk().unwrap().digest());
        let mut other = sdk.clone();
        other.files[1].1.push(b'\n');
        assert_ne!(other.digest(), sdk.digest());
    }

    #[test]
    fn inherited_keys_resolve_and_paths_must_be_vendored() {
        let root: toml::Table = r#"
            [workspace.package]
            version = "1.2.3"
            [workspace.dependencies]
            a = { path = "a", default-features = false }
            b = "1"
            [workspace.lints.rust]
            unsafe_code = "forbid"
        "#
        .parse()
        .unwrap();
        let member: toml::Table = r#"
            [package]
            name = "m"
            version.workspace = true
            [dependencies]
            a = { workspace = true, features = ["x"] }
            b.workspace = true
            c = { version = "1", optional = true }
            [dev-dependencies]
            d = "1"
            [features]
            extra = ["dep:c"]
            [lints]
            workspace = true
        "#
        .parse()
        .unwrap();
        let m = standalone_manifest(&member, &root, &["a".to_owned()], "vendor/").unwrap();
        assert_eq!(m["package"]["version"].as_str(), Some("1.2.3"));
        assert_eq!(m["dependencies"]["a"]["path"].as_str(), Some("vendor/a"));
        assert_eq!(m["dependencies"]["a"]["features"][0].as_str(), Some("x"));
        assert_eq!(
            m["dependencies"]["a"]["default-features"].as_bool(),
            Some(false)
        );
        assert_eq!(m["dependencies"]["b"]["version"].as_str(), Some("1"));
        assert!(m["dependencies"].get("c").is_none());
        assert!(m.get("dev-dependencies").is_none());
        assert!(m["features"].get("extra").is_none());
        assert_eq!(m["lints"]["rust"]["unsafe_code"].as_str(), Some("forbid"));
        let e = standalone_manifest(&member, &root, &[], "vendor/").unwrap_err();
        assert_eq!(
            e,
            "`dependencies.a` is a path dependency that is not vendored"
        );
        let e = standalone_manifest(&member, &toml::Table::new(), &[], "").unwrap_err();
        assert!(e.starts_with("`package.version` is inherited"), "{e}");
    }
}
