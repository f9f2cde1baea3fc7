//! The manifests of a submission: self-containment (no path, workspace or inherited key
//! leaves the submitted directory) and the `[lints]` form of the unsafe rule.

use std::path::{Path, PathBuf};

use crate::receipt::GateFinding;

/// The manifest at `path` as TOML (a file of the private copy, already size-bounded).
pub(crate) fn read_manifest(path: &Path) -> Option<toml::Table> {
    std::fs::read_to_string(path).ok()?.parse().ok()
}

/// True when the manifest forbids `unsafe_code` through `[lints.rust]` (directly, or through
/// `[lints] workspace = true` and the submission root's `[workspace.lints.rust]`). Cargo passes
/// that as `--forbid unsafe_code`, which no attribute in the source can lower.
pub(crate) fn manifest_forbids_unsafe(
    manifest: &toml::Table,
    ws_root: Option<&toml::Table>,
) -> bool {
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
pub(crate) fn self_containment(root: &Path) -> Vec<GateFinding> {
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
