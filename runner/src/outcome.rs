//! What one invocation did: the closed set of outcome codes and the report.

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// How an invocation ended (CONTRACT.md §3). Exhaustive on purpose: a new outcome must break
/// every caller's `match`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Outcome {
    /// The guest exited 0 and wrote one valid `airlock.plan-output/v1` document.
    Completed,
    /// The guest used up its fuel budget.
    OutOfFuel,
    /// The guest ran past the wall deadline (epoch interruption).
    DeadlineExceeded,
    /// The guest tried to grow a memory or table past the limit (or declared one too big).
    MemoryLimit,
    /// The guest exceeded the wasm stack limit.
    StackOverflow,
    /// The guest trapped (unreachable, divide by zero, out-of-bounds access, …).
    Trap,
    /// The guest called `proc_exit` with a non-zero status.
    GuestExit,
    /// The guest wrote more than the stdout limit.
    OutputTooLarge,
    /// stdout is not one valid plan-output (not JSON, wrong schema, unknown field, non-finite number).
    InvalidOutput,
    /// The module imports something that is not on the allowlist.
    ForbiddenImport,
    /// The module is not valid wasm, is too large, or uses a feature the policy refuses.
    InvalidModule,
    /// The module does not export `_start` and `memory`.
    MissingExport,
}

impl Outcome {
    /// Every outcome, in contract order.
    pub const ALL: [Outcome; 12] = [
        Outcome::Completed,
        Outcome::OutOfFuel,
        Outcome::DeadlineExceeded,
        Outcome::MemoryLimit,
        Outcome::StackOverflow,
        Outcome::Trap,
        Outcome::GuestExit,
        Outcome::OutputTooLarge,
        Outcome::InvalidOutput,
        Outcome::ForbiddenImport,
        Outcome::InvalidModule,
        Outcome::MissingExport,
    ];

    /// The stable kebab-case code, e.g. `out-of-fuel`.
    pub fn code(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::OutOfFuel => "out-of-fuel",
            Outcome::DeadlineExceeded => "deadline-exceeded",
            Outcome::MemoryLimit => "memory-limit",
            Outcome::StackOverflow => "stack-overflow",
            Outcome::Trap => "trap",
            Outcome::GuestExit => "guest-exit",
            Outcome::OutputTooLarge => "output-too-large",
            Outcome::InvalidOutput => "invalid-output",
            Outcome::ForbiddenImport => "forbidden-import",
            Outcome::InvalidModule => "invalid-module",
            Outcome::MissingExport => "missing-export",
        }
    }

    /// One line saying what the code means.
    pub fn description(self) -> &'static str {
        match self {
            Outcome::Completed => "the guest exited 0 and wrote one valid plan-output document",
            Outcome::OutOfFuel => "the guest used up its fuel budget",
            Outcome::DeadlineExceeded => "the guest ran past the wall deadline",
            Outcome::MemoryLimit => "the guest tried to grow a memory or table past the limit",
            Outcome::StackOverflow => "the guest exceeded the wasm stack limit",
            Outcome::Trap => "the guest trapped",
            Outcome::GuestExit => "the guest exited with a non-zero status",
            Outcome::OutputTooLarge => "the guest wrote more than the stdout limit",
            Outcome::InvalidOutput => "stdout is not one valid plan-output document",
            Outcome::ForbiddenImport => "the module imports something not on the allowlist",
            Outcome::InvalidModule => {
                "the module is not valid, too large, or uses a refused feature"
            }
            Outcome::MissingExport => "the module does not export `_start` and `memory`",
        }
    }

    /// The outcome for `code`, if it is one.
    pub fn from_code(code: &str) -> Option<Outcome> {
        Outcome::ALL.into_iter().find(|o| o.code() == code)
    }

    /// True for the outcomes decided before any guest code runs.
    pub fn is_refusal(self) -> bool {
        matches!(
            self,
            Outcome::ForbiddenImport | Outcome::InvalidModule | Outcome::MissingExport
        )
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.code())
    }
}

impl Serialize for Outcome {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.code())
    }
}

impl<'de> Deserialize<'de> for Outcome {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let code = String::deserialize(deserializer)?;
        Outcome::from_code(&code).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown outcome code `{code}` (CONTRACT.md §3 lists them)"
            ))
        })
    }
}

/// Everything one invocation produced and measured (CONTRACT.md §6, `airlock run`).
///
/// `wall_us` is a measurement only; determinism means the same `stdout` bytes and the same
/// `fuel_used` for the same module, request and limits.
#[derive(Clone, Debug, PartialEq)]
pub struct RunReport {
    /// How the invocation ended.
    pub outcome: Outcome,
    /// Fuel consumed (deterministic).
    pub fuel_used: u64,
    /// Largest linear memory size the guest reached, bytes.
    pub peak_memory_bytes: u64,
    /// Wall time of the invocation in microseconds (measurement, not deterministic).
    pub wall_us: u64,
    /// The strictly parsed plan-output, present only when `outcome` is `completed`.
    pub output: Option<guest_sdk::PlanOutput>,
    /// Captured stdout bytes (at most the stdout limit).
    pub stdout: Vec<u8>,
    /// Captured stderr, lossily decoded, capped at the stderr limit.
    pub stderr: String,
    /// One line explaining a non-`completed` outcome (the JSON path for `invalid-output`).
    pub detail: String,
    /// `sha256:<hex>` of the module bytes.
    pub module_digest: policy::Digest,
    /// `sha256:<hex>` of the request bytes.
    pub request_digest: policy::Digest,
    /// The limits this invocation ran under.
    pub limits: policy::RunLimits,
    /// The guest's `proc_exit` status, when it called `proc_exit`.
    pub exit_code: Option<i32>,
    /// Content digest of the read-only snapshot directory, when one was granted.
    pub snapshot_digest: Option<policy::Digest>,
}

impl RunReport {
    /// The report as the `airlock run --json` document: `outcome, fuel_used,
    /// peak_memory_bytes, wall_us, output, stderr, detail, module_digest, limits` plus
    /// `request_digest, stdout_bytes, stdout_digest, exit_code, snapshot_digest`.
    pub fn to_json(&self) -> serde_json::Value {
        let output = match &self.output {
            Some(o) => serde_json::to_value(o).unwrap_or(serde_json::Value::Null),
            None => serde_json::Value::Null,
        };
        serde_json::json!({
            "outcome": self.outcome,
            "fuel_used": self.fuel_used,
            "peak_memory_bytes": self.peak_memory_bytes,
            "wall_us": self.wall_us,
            "output": output,
            "stderr": self.stderr,
            "detail": self.detail,
            "module_digest": self.module_digest,
            "limits": self.limits,
            "request_digest": self.request_digest,
            "stdout_bytes": self.stdout.len(),
            "stdout_digest": policy::Digest::of(&self.stdout),
            "exit_code": self.exit_code,
            "snapshot_digest": self.snapshot_digest,
        })
    }

    /// True when the outcome is `completed`.
    pub fn is_completed(&self) -> bool {
        self.outcome == Outcome::Completed
    }
}
