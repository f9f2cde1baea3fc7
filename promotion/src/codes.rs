//! Stable finding codes of the intake gates (kebab-case). Static-analysis findings use the
//! codes of [`analysis::Code`]; the codes below are the other gates'.

/// Every intake gate finding code with its description, gate by gate.
pub const CODES: [(&str, &str); 29] = [
    // source-tree
    (
        "missing-lockfile",
        "the crate has no Cargo.lock: its dependencies are not pinned",
    ),
    (
        "symlink-outside-crate",
        "a symlink in the crate points outside it (or nowhere)",
    ),
    (
        "symlinked-directory",
        "a symlink in the crate points to a directory",
    ),
    (
        "cargo-config",
        "the crate carries a `.cargo` configuration that could change how it is built",
    ),
    (
        "toolchain-override",
        "the crate carries a `rust-toolchain` file that would choose the compiler",
    ),
    (
        "special-file",
        "the crate holds a FIFO, socket or device (or a symlink to one): only regular files and directories are taken in",
    ),
    (
        "source-too-large",
        "the crate has more files or bytes than the intake accepts",
    ),
    (
        "invalid-manifest",
        "a manifest cargo would read is missing or not valid TOML",
    ),
    (
        "path-outside-submission",
        "a manifest names a path (a dependency, target, build script) outside the submitted directory: a submission must carry its path crates",
    ),
    (
        "workspace-outside-submission",
        "the root manifest has no `[workspace]`, so cargo would take a workspace (and inherited keys) from the directories above the submission",
    ),
    // dependencies (and every later source gate)
    (
        "jail-unavailable",
        "the build jail (bubblewrap, uid 65534, no network, only the submission, its locked sources and the toolchain) cannot be made here: nothing of the submission was run, so the gate is not measured",
    ),
    (
        "metadata-failed",
        "`cargo metadata --locked --offline` failed: the lock is stale or a dependency is not available offline",
    ),
    (
        "build-script",
        "a crate in the dependency tree has a build script (code run on the host at build time) that is not on the audited list (name, version, Cargo.lock checksum)",
    ),
    (
        "proc-macro",
        "a proc-macro crate in the dependency tree is not on the audited list (name, version, Cargo.lock checksum)",
    ),
    (
        "no-single-binary",
        "the crate must have exactly one binary target (the guest module)",
    ),
    // forbid-unsafe
    (
        "unsafe-not-forbidden",
        "the crate root does not have `#![forbid(unsafe_code)]`",
    ),
    (
        "unsafe-token",
        "a first-party file holds an `unsafe` token (macro bodies included), named by file and line",
    ),
    (
        "unlexable-source",
        "a first-party `.rs` file is not Rust tokens (or not UTF-8), so it cannot be checked for `unsafe`",
    ),
    // cargo-deny
    (
        "cargo-deny-missing",
        "cargo-deny is not installed: the dependency policy was not measured",
    ),
    (
        "denied-crate",
        "a dependency is not on the guest allowlist (or is banned)",
    ),
    (
        "duplicate-crate",
        "two versions of one crate are in the dependency tree",
    ),
    ("denied-licence", "a dependency's licence is not allowed"),
    (
        "denied-source",
        "a dependency comes from a source other than crates.io",
    ),
    (
        "deny-failed",
        "cargo-deny failed without a finding it could name",
    ),
    // reproducible-build
    (
        "build-failed",
        "the crate does not build `--locked --offline` for wasm32-wasip1",
    ),
    (
        "path-outside-jail",
        "the build reads a path outside the submission (`include_str!`, `include_bytes!`, `#[path]` …): it does not exist in the build jail",
    ),
    (
        "source-changed",
        "the submitted directory changed between the two copies taken for the builds",
    ),
    (
        "build-timeout",
        "the build did not finish within the time limit",
    ),
    (
        "non-reproducible-build",
        "two isolated builds of the same source gave different modules",
    ),
];

/// The description of an intake code (gate codes and static-analysis codes).
pub fn description(code: &str) -> Option<&'static str> {
    CODES
        .iter()
        .find(|(c, _)| *c == code)
        .map(|(_, d)| *d)
        .or_else(|| {
            analysis::Code::ALL
                .iter()
                .find(|c| c.as_str() == code)
                .map(|c| c.description())
        })
}

#[cfg(test)]
mod tests {
    use super::CODES;

    #[test]
    fn codes_are_unique_kebab_case_and_described() {
        let mut seen = Vec::new();
        for (code, description) in CODES {
            assert!(!seen.contains(&code), "`{code}` twice");
            seen.push(code);
            assert!(
                code.bytes().all(|b| b.is_ascii_lowercase() || b == b'-'),
                "{code}"
            );
            assert!(!description.is_empty(), "{code}");
        }
        for code in [
            "special-file",
            "jail-unavailable",
            "unsafe-token",
            "unlexable-source",
            "path-outside-jail",
        ] {
            assert!(super::description(code).is_some(), "{code}");
        }
    }
}
