use serde::Deserialize;
use toml::Spanned;

use crate::error::PolicyError;
use crate::toml_util::{line_of, read_toml};

/// Imports that no policy may allow: they would give a guest authority it must never have.
pub const NEVER_ALLOWED: [&str; 7] = [
    "sock_accept",
    "sock_recv",
    "sock_send",
    "sock_shutdown",
    "path_open",
    "fd_pwrite",
    "path_create_directory",
];

/// The sandbox policy: limits per invocation, import allowlist, refused features.
#[derive(Clone, Debug, PartialEq)]
pub struct RunnerPolicy {
    /// Limits applied to every invocation.
    pub limits: RunLimits,
    /// The `wasi_snapshot_preview1` allowlist.
    pub imports: Imports,
    /// WebAssembly features refused before instantiation (`invalid-module`).
    pub refused_features: Vec<String>,
}

/// Limits per invocation (every run's report records the values used).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RunLimits {
    /// Fuel units per invocation.
    pub fuel: u64,
    /// Linear memory ceiling, bytes.
    pub memory_bytes: u64,
    /// Wall deadline, milliseconds.
    pub deadline_ms: u64,
    /// Maximum wasm stack, bytes.
    pub stack_bytes: u64,
    /// Captured stdout ceiling, bytes.
    pub stdout_bytes: u64,
    /// Captured stderr ceiling, bytes.
    pub stderr_bytes: u64,
    /// Largest request, bytes.
    pub request_bytes: u64,
    /// Largest module, bytes.
    pub module_bytes: u64,
    /// Table elements ceiling.
    pub table_elements: u64,
}

/// The import allowlist (functions of `wasi_snapshot_preview1`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Imports {
    allow: Vec<String>,
}

impl Imports {
    /// The WASI module every allowed import must come from.
    pub const MODULE: &'static str = "wasi_snapshot_preview1";

    /// True when `wasi_snapshot_preview1::name` is allowed.
    pub fn allows(&self, name: &str) -> bool {
        self.allow.iter().any(|a| a == name)
    }

    /// True when `module::name` is allowed.
    pub fn allows_import(&self, module: &str, name: &str) -> bool {
        module == Self::MODULE && self.allows(name)
    }

    /// The allowed function names, sorted.
    pub fn allowed(&self) -> &[String] {
        &self.allow
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRunner {
    limits: RawLimits,
    imports: RawImports,
    features: RawFeatures,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    fuel: Spanned<i64>,
    memory_bytes: Spanned<i64>,
    deadline_ms: Spanned<i64>,
    stack_bytes: Spanned<i64>,
    stdout_bytes: Spanned<i64>,
    stderr_bytes: Spanned<i64>,
    request_bytes: Spanned<i64>,
    module_bytes: Spanned<i64>,
    table_elements: Spanned<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawImports {
    allow: Vec<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFeatures {
    refuse: Vec<Spanned<String>>,
}

/// Feature names a policy may refuse.
pub const KNOWN_FEATURES: [&str; 11] = [
    "threads",
    "shared-memory",
    "multi-memory",
    "relaxed-simd",
    "memory64",
    "exceptions",
    "gc",
    "stack-switching",
    "component-model",
    "simd",
    "tail-call",
];

pub(crate) fn parse(file: &str, text: &str) -> Result<RunnerPolicy, PolicyError> {
    let raw: RawRunner = read_toml(file, text)?;
    let pos = |v: &Spanned<i64>, field: &str| -> Result<u64, PolicyError> {
        let x = *v.get_ref();
        u64::try_from(x).ok().filter(|x| *x > 0).ok_or_else(|| {
            PolicyError::field(
                file,
                line_of(text, v.span().start),
                field,
                "must be a positive integer",
            )
        })
    };
    let l = &raw.limits;
    let limits = RunLimits {
        fuel: pos(&l.fuel, "limits.fuel")?,
        memory_bytes: pos(&l.memory_bytes, "limits.memory_bytes")?,
        deadline_ms: pos(&l.deadline_ms, "limits.deadline_ms")?,
        stack_bytes: pos(&l.stack_bytes, "limits.stack_bytes")?,
        stdout_bytes: pos(&l.stdout_bytes, "limits.stdout_bytes")?,
        stderr_bytes: pos(&l.stderr_bytes, "limits.stderr_bytes")?,
        request_bytes: pos(&l.request_bytes, "limits.request_bytes")?,
        module_bytes: pos(&l.module_bytes, "limits.module_bytes")?,
        table_elements: pos(&l.table_elements, "limits.table_elements")?,
    };
    // What the runner and wasmtime accept, checked here so `airlock policies` refuses what
    // would only fail at run time: 32-bit memories; a wasm stack the runner can give its
    // threads (`max_wasm_stack`, plus 1 MiB of host stack); a table the pooling allocator can
    // reserve for every slot (8 bytes an element); a deadline an `Instant` can hold; byte
    // limits the host can buffer.
    let ceilings: [(&str, u64, &Spanned<i64>, u64, &str); 7] = [
        (
            "limits.memory_bytes",
            limits.memory_bytes,
            &l.memory_bytes,
            4 << 30,
            "4 GiB (32-bit memories only)",
        ),
        (
            "limits.stack_bytes",
            limits.stack_bytes,
            &l.stack_bytes,
            256 << 20,
            "256 MiB (the runner's thread stack holds it)",
        ),
        (
            "limits.table_elements",
            limits.table_elements,
            &l.table_elements,
            10_000_000,
            "10,000,000 (the pooling allocator reserves 8 bytes an element in every slot)",
        ),
        (
            "limits.deadline_ms",
            limits.deadline_ms,
            &l.deadline_ms,
            3_600_000,
            "one hour",
        ),
        (
            "limits.stdout_bytes",
            limits.stdout_bytes,
            &l.stdout_bytes,
            1 << 30,
            "1 GiB",
        ),
        (
            "limits.stderr_bytes",
            limits.stderr_bytes,
            &l.stderr_bytes,
            1 << 30,
            "1 GiB",
        ),
        (
            "limits.request_bytes",
            limits.request_bytes,
            &l.request_bytes,
            1 << 30,
            "1 GiB",
        ),
    ];
    for (field, value, spanned, max, what) in ceilings {
        if value > max {
            return Err(PolicyError::field(
                file,
                line_of(text, spanned.span().start),
                field,
                format!("{value} is more than the runner accepts: at most {what}"),
            ));
        }
    }
    if limits.module_bytes > 1 << 30 {
        return Err(PolicyError::field(
            file,
            line_of(text, l.module_bytes.span().start),
            "limits.module_bytes",
            format!(
                "{} is more than the runner accepts: at most 1 GiB",
                limits.module_bytes
            ),
        ));
    }
    if limits.stack_bytes < 64 * 1024 {
        return Err(PolicyError::field(
            file,
            line_of(text, l.stack_bytes.span().start),
            "limits.stack_bytes",
            "must be at least 64 KiB (a guest's first frames need it)",
        ));
    }
    let mut allow: Vec<String> = Vec::new();
    for (i, a) in raw.imports.allow.iter().enumerate() {
        let name = a.get_ref();
        let line = line_of(text, a.span().start);
        if NEVER_ALLOWED.contains(&name.as_str()) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("imports.allow[{i}]"),
                format!("`{name}` grants authority no guest may have"),
            ));
        }
        if allow.contains(name) {
            return Err(PolicyError::field(
                file,
                line,
                &format!("imports.allow[{i}]"),
                format!("`{name}` listed twice"),
            ));
        }
        allow.push(name.clone());
    }
    allow.sort();
    let mut refused = Vec::new();
    for (i, f) in raw.features.refuse.iter().enumerate() {
        let name = f.get_ref();
        if !KNOWN_FEATURES.contains(&name.as_str()) {
            return Err(PolicyError::field(
                file,
                line_of(text, f.span().start),
                &format!("features.refuse[{i}]"),
                format!(
                    "unknown feature `{name}` (known: {})",
                    KNOWN_FEATURES.join(", ")
                ),
            ));
        }
        refused.push(name.clone());
    }
    Ok(RunnerPolicy {
        limits,
        imports: Imports { allow },
        refused_features: refused,
    })
}

#[cfg(test)]
mod tests {
    use crate::Policies;

    fn with_runner(edit: &str, to: &str) -> Result<Policies, crate::PolicyError> {
        Policies::builtin_edited("runner.toml", |t| {
            assert!(t.contains(edit), "runner.toml changed: {edit}");
            t.replace(edit, to)
        })
    }

    #[test]
    fn limits_beyond_what_the_runner_accepts_are_refused_naming_the_field() {
        for (edit, to, field) in [
            (
                "stack_bytes = 1_048_576",
                "stack_bytes = 9_223_372_036_854_775_807",
                "limits.stack_bytes",
            ),
            (
                "stack_bytes = 1_048_576",
                "stack_bytes = 4096",
                "limits.stack_bytes",
            ),
            (
                "table_elements = 100_000",
                "table_elements = 9_223_372_036_854_775_807",
                "limits.table_elements",
            ),
            (
                "deadline_ms = 2_000",
                "deadline_ms = 9_223_372_036_854_775_807",
                "limits.deadline_ms",
            ),
            (
                "module_bytes = 16_777_216",
                "module_bytes = 9_223_372_036_854_775_807",
                "limits.module_bytes",
            ),
            (
                "stdout_bytes = 1_048_576",
                "stdout_bytes = 9_223_372_036_854_775_807",
                "limits.stdout_bytes",
            ),
        ] {
            let e = with_runner(edit, to).unwrap_err().to_string();
            assert!(e.contains("runner.toml:") && e.contains(field), "{to}: {e}");
        }
        // At the ceilings they load.
        with_runner("stack_bytes = 1_048_576", "stack_bytes = 268_435_456").unwrap();
        with_runner("table_elements = 100_000", "table_elements = 10_000_000").unwrap();
    }
}
