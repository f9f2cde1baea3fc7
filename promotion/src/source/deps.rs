//! Dependencies of a submission: build-time code (build scripts, proc-macros) only from the
//! audited lists, matched by name, exact version and Cargo.lock checksum; the crates of the
//! submission itself never have any; exactly one binary. A vendored `guest_sdk` is recorded
//! with its digest and whether it is the one this airlock was built with (`guest_sdk` fact).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::receipt::{GateFinding, GateRun};

use super::metadata::{LocalCrate, Meta, is_local, kinds, local_dir};
use super::{AuditedCrate, SourcePolicy};

/// Whether build-time code of registry crate `name version` (checksum from Cargo.lock) is on
/// `audited`; `Err` says why not.
pub(crate) fn audited(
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

/// Checks the resolved graph `m` of the copy at `root`, recording findings and facts in `g`;
/// fills `local` with the crates of the submission and `bin_name` with the one binary.
pub(crate) fn check_dependencies(
    m: &Meta,
    root: &Path,
    checksums: &BTreeMap<(String, String), String>,
    policy: &SourcePolicy,
    g: &mut GateRun,
    local: &mut Vec<LocalCrate>,
    bin_name: &mut Option<String>,
) {
    g.fact(
        "dependencies",
        super::metadata::dependency_list(m, root, checksums),
    );
    let mut audited_used = Vec::new();
    for p in m.resolved_packages() {
        let (name, version) = (p.name.to_string(), p.version.to_string());
        let is_root = m.is_root(p);
        let own = is_local(p);
        if own && local_dir(p, root).is_none() {
            g.finding(GateFinding::reject(
                "path-outside-submission",
                format!("`{name} {version}` is a path crate outside the submitted directory"),
            ));
        }
        let checksum = checksums
            .get(&(name.clone(), version.clone()))
            .map(String::as_str);
        for t in &p.targets {
            let k = kinds(&t.kind);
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
                if !k.iter().any(|x| x == kind) {
                    continue;
                }
                let verdict = if own {
                    Err(
                        "a crate of the submission may not: only audited registry crates may"
                            .to_owned(),
                    )
                } else {
                    audited(list, table, &name, &version, checksum)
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
        if own
            && name == "guest_sdk"
            && let Some(rel) = local_dir(p, root)
        {
            g.fact(
                "guest_sdk",
                super::snapshot::guest_sdk_fact(root, &rel, &version),
            );
        }
        if own {
            let roots = p
                .targets
                .iter()
                .filter(|t| {
                    let k = kinds(&t.kind);
                    k.iter().any(|k| {
                        matches!(
                            k.as_str(),
                            "bin" | "lib" | "rlib" | "cdylib" | "dylib" | "staticlib"
                        )
                    }) && (is_root || !k.iter().any(|x| x == "bin"))
                })
                .map(|t| PathBuf::from(t.src_path.as_str()))
                .collect();
            local.push(LocalCrate {
                name: name.clone(),
                manifest: PathBuf::from(p.manifest_path.as_str()),
                roots,
            });
        }
        if is_root {
            let bins: Vec<&cargo_metadata::Target> = p
                .targets
                .iter()
                .filter(|t| kinds(&t.kind).iter().any(|x| x == "bin"))
                .collect();
            match bins.as_slice() {
                [one] => *bin_name = Some(one.name.clone()),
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
