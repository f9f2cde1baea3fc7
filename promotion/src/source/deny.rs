//! The `cargo-deny` gate: bans, licences and sources of the locked graph against
//! `policies/guest-deny.toml` (its `[airlock]` table removed, the submission's own crates
//! allowed), run in the build jail over the jailed metadata.

use std::ffi::OsString;

use crate::receipt::{GateFinding, GateRun};

use super::build::{Jail, Work};
use super::metadata::{Meta, is_local};
use super::{SourcePolicy, toml_error};

pub(crate) fn cargo_deny(
    m: &Meta,
    jail: &Jail,
    work: &Work,
    policy: &SourcePolicy,
    g: &mut GateRun,
) {
    let Some(deny) = which_deny() else {
        g.finding(GateFinding::not_measured(
            "cargo-deny-missing",
            "cargo-deny is not installed (`cargo install --locked cargo-deny`)",
        ));
        return;
    };
    let version = std::process::Command::new(&deny)
        .arg("--version")
        .env_clear()
        .current_dir("/")
        .stdin(std::process::Stdio::null())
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
    let config_path = work.meta_dir().join("guest-deny.toml");
    if let Err(e) = std::fs::write(&config_path, config) {
        g.finding(GateFinding::not_measured(
            "deny-failed",
            format!("cannot write the policy: {e}"),
        ));
        return;
    }
    let crate_dir = work.copy_a();
    let mut args: Vec<OsString> = ["--offline", "--format", "json", "--color", "never"]
        .iter()
        .map(OsString::from)
        .collect();
    args.push("--metadata-path".into());
    args.push(m.path.clone().into());
    args.push("--manifest-path".into());
    args.push(crate_dir.join("Cargo.toml").into());
    args.push("--config".into());
    args.push(config_path.into());
    for a in ["check", "bans", "licenses", "sources"] {
        args.push(a.into());
    }
    let (success, text) = match jail.cargo_deny(work, &deny, args, policy.build_timeout) {
        Ok(r) => r,
        Err(f) => {
            g.finding(f);
            return;
        }
    };
    let mut found = 0;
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
    if !success && found == 0 {
        let first = text.lines().next().unwrap_or("no output").to_owned();
        g.finding(GateFinding::reject(
            "deny-failed",
            format!("cargo-deny failed: {first}"),
        ));
    }
}

/// cargo-deny on `PATH` (canonical: the jail binds that file).
fn which_deny() -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("cargo-deny"))
        .find(|p| p.is_file())
        .and_then(|p| p.canonicalize().ok())
}

fn str_of<'a>(v: &'a serde_json::Value, key: &str) -> &'a str {
    v.get(key).and_then(|x| x.as_str()).unwrap_or_default()
}

/// The cargo-deny configuration: `guest-deny.toml` without its `[airlock]` table, with the
/// crates of the submission (`name@version`: the submitted crate and its path crates) added to
/// `bans.allow`.
fn with_root_allowed(deny_toml: &str, m: &Meta) -> Result<String, String> {
    let mut t: toml::Table = deny_toml
        .parse()
        .map_err(|e: toml::de::Error| toml_error(&e))?;
    t.remove("airlock");
    if m.root_package().is_none() {
        return Err("no root package".to_owned());
    }
    let ids: Vec<String> = m
        .resolved_packages()
        .filter(|p| is_local(p))
        .map(|p| format!("{}@{}", p.name, p.version))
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
