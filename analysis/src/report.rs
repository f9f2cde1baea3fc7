//! What an analysis reports: the finding codes, the facts measured and the limits checked.

use std::collections::BTreeMap;

use policy::RunnerPolicy;
use serde::{Deserialize, Serialize};

/// The version of this analysis, recorded in every receipt of the static-analysis gate.
pub const ANALYSIS_VERSION: &str = "1";

/// A stable finding code (kebab-case). Renaming one is a contract change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Code {
    /// Not a WebAssembly binary at all.
    NotWasm,
    /// The binary does not validate, or needs a feature outside the supported set.
    InvalidModule,
    /// The module uses a WebAssembly feature the policy refuses.
    RefusedFeature,
    /// An import that is not on the allowlist.
    ForbiddenImport,
    /// A required export (`_start` function, `memory`) is absent or of the wrong kind.
    MissingExport,
    /// The module has a start section (code that runs at instantiation).
    StartSection,
    /// A memory whose initial size exceeds the memory limit.
    MemoryTooLarge,
    /// A table whose initial size exceeds the table-elements limit.
    TableTooLarge,
    /// The module is larger than the module-size limit.
    ModuleTooLarge,
    /// More functions than the limit.
    TooManyFunctions,
    /// A function body larger than the limit.
    FunctionTooLarge,
    /// The data segments add up to more than the limit.
    DataTooLarge,
}

impl Code {
    /// Every code, in declaration order (the snapshot test lists these).
    pub const ALL: [Code; 12] = [
        Code::NotWasm,
        Code::InvalidModule,
        Code::RefusedFeature,
        Code::ForbiddenImport,
        Code::MissingExport,
        Code::StartSection,
        Code::MemoryTooLarge,
        Code::TableTooLarge,
        Code::ModuleTooLarge,
        Code::TooManyFunctions,
        Code::FunctionTooLarge,
        Code::DataTooLarge,
    ];

    /// The kebab-case code.
    pub fn as_str(self) -> &'static str {
        match self {
            Code::NotWasm => "not-wasm",
            Code::InvalidModule => "invalid-module",
            Code::RefusedFeature => "refused-feature",
            Code::ForbiddenImport => "forbidden-import",
            Code::MissingExport => "missing-export",
            Code::StartSection => "start-section",
            Code::MemoryTooLarge => "memory-too-large",
            Code::TableTooLarge => "table-too-large",
            Code::ModuleTooLarge => "module-too-large",
            Code::TooManyFunctions => "too-many-functions",
            Code::FunctionTooLarge => "function-too-large",
            Code::DataTooLarge => "data-too-large",
        }
    }

    /// What the code means, in one sentence.
    pub fn description(self) -> &'static str {
        match self {
            Code::NotWasm => "the file is not a WebAssembly binary",
            Code::InvalidModule => {
                "the module does not validate, or needs a feature outside the supported set"
            }
            Code::RefusedFeature => "the module uses a WebAssembly feature the policy refuses",
            Code::ForbiddenImport => "the module imports something that is not on the allowlist",
            Code::MissingExport => "a required export (`_start` function or `memory`) is missing",
            Code::StartSection => "the module has a start section that would run at instantiation",
            Code::MemoryTooLarge => "a memory's initial size exceeds the memory limit",
            Code::TableTooLarge => "a table's initial size exceeds the table-elements limit",
            Code::ModuleTooLarge => "the module is larger than the module-size limit",
            Code::TooManyFunctions => "the module defines more functions than the limit",
            Code::FunctionTooLarge => "a function body is larger than the limit",
            Code::DataTooLarge => "the data segments add up to more than the limit",
        }
    }

    /// The runner outcome this finding implies when the runner refuses the module, or `None`
    /// when the runner does not refuse it (a start section runs, metered like `_start`).
    /// A memory or table declared past the limit is `memory-limit`: it is the growth at
    /// instantiation that the limit refuses.
    pub fn runner_outcome(self) -> Option<RunnerOutcome> {
        Some(match self {
            Code::ForbiddenImport => RunnerOutcome::ForbiddenImport,
            Code::MissingExport => RunnerOutcome::MissingExport,
            Code::MemoryTooLarge | Code::TableTooLarge => RunnerOutcome::MemoryLimit,
            Code::StartSection => return None,
            Code::NotWasm
            | Code::InvalidModule
            | Code::RefusedFeature
            | Code::ModuleTooLarge
            | Code::TooManyFunctions
            | Code::FunctionTooLarge
            | Code::DataTooLarge => RunnerOutcome::InvalidModule,
        })
    }
}

impl std::fmt::Display for Code {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The run outcomes (CONTRACT.md §3) a refused module maps to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunnerOutcome {
    /// `forbidden-import`
    ForbiddenImport,
    /// `invalid-module`
    InvalidModule,
    /// `missing-export`
    MissingExport,
    /// `memory-limit` (a memory or table declared past the limit)
    MemoryLimit,
}

impl RunnerOutcome {
    /// The outcome code.
    pub fn as_str(self) -> &'static str {
        match self {
            RunnerOutcome::ForbiddenImport => "forbidden-import",
            RunnerOutcome::InvalidModule => "invalid-module",
            RunnerOutcome::MissingExport => "missing-export",
            RunnerOutcome::MemoryLimit => "memory-limit",
        }
    }

    /// Which refusal wins when a module has several: the module must be valid and use only
    /// allowed features before its sizes mean anything, its sizes before its imports, its
    /// imports before its exports.
    fn rank(self) -> u8 {
        match self {
            RunnerOutcome::InvalidModule => 0,
            RunnerOutcome::MemoryLimit => 1,
            RunnerOutcome::ForbiddenImport => 2,
            RunnerOutcome::MissingExport => 3,
        }
    }
}

/// One problem found in the module.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Finding {
    /// Stable code.
    pub code: Code,
    /// What exactly: names the import (`module::name`), export, feature or size.
    pub message: String,
}

impl Finding {
    pub(crate) fn new(code: Code, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

/// One memory as declared (or imported).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MemoryFact {
    /// Initial size, pages.
    pub initial_pages: u64,
    /// Maximum size, pages, when declared.
    pub maximum_pages: Option<u64>,
    /// Shared (threads) memory.
    pub shared: bool,
    /// 64-bit addressing.
    pub memory64: bool,
    /// Imported rather than defined.
    pub imported: bool,
}

/// One table as declared (or imported).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TableFact {
    /// Element type, e.g. `funcref`.
    pub element_type: String,
    /// Initial size, elements.
    pub initial: u64,
    /// Maximum size, elements, when declared.
    pub maximum: Option<u64>,
    /// Imported rather than defined.
    pub imported: bool,
}

/// What the analysis measured. Values are what the module declares, not what it would use.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Facts {
    /// `sha256:` of the module bytes.
    pub module_digest: policy::Digest,
    /// Module size, bytes.
    pub module_bytes: u64,
    /// Imports as `module::name`, in order.
    pub imports: Vec<String>,
    /// Export names, in order.
    pub exports: Vec<String>,
    /// Functions imported.
    pub imported_functions: u64,
    /// Functions defined (code section entries).
    pub defined_functions: u64,
    /// Largest function body, bytes.
    pub largest_function_body_bytes: u64,
    /// Memories, imported first.
    pub memories: Vec<MemoryFact>,
    /// Tables, imported first.
    pub tables: Vec<TableFact>,
    /// Data segments.
    pub data_segments: u64,
    /// Data segment bytes, all segments.
    pub data_bytes: u64,
    /// Index of the start function, when there is a start section.
    pub start_function: Option<u32>,
    /// Names of custom sections, in order.
    pub custom_sections: Vec<String>,
    /// The `producers` section: field (`language`, `processed-by`, `sdk`) → `name version`.
    pub producers: BTreeMap<String, Vec<String>>,
    /// Refused features the module was found to use.
    pub refused_features_used: Vec<String>,
}

impl Facts {
    /// The facts of a module not read yet: its digest and size, nothing else found.
    pub fn new(module_digest: policy::Digest, module_bytes: u64) -> Facts {
        Facts {
            module_digest,
            module_bytes,
            imports: Vec::new(),
            exports: Vec::new(),
            imported_functions: 0,
            defined_functions: 0,
            largest_function_body_bytes: 0,
            memories: Vec::new(),
            tables: Vec::new(),
            data_segments: 0,
            data_bytes: 0,
            start_function: None,
            custom_sections: Vec::new(),
            producers: BTreeMap::new(),
            refused_features_used: Vec::new(),
        }
    }
}

/// Limits checked by the analysis. [`Limits::from_policy`] takes the runner policy's values and
/// adds ceilings the policy does not (yet) name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Limits {
    /// Largest module, bytes (policy `module_bytes`).
    pub module_bytes: u64,
    /// Largest initial linear memory, bytes (policy `memory_bytes`).
    pub memory_bytes: u64,
    /// Largest initial table, elements (policy `table_elements`).
    pub table_elements: u64,
    /// Most functions (imported and defined).
    pub functions: u64,
    /// Largest function body, bytes.
    pub function_body_bytes: u64,
    /// Largest total of data segments, bytes (policy `memory_bytes`: data must fit the memory).
    pub data_bytes: u64,
}

impl Limits {
    /// Default ceiling on the number of functions.
    pub const DEFAULT_FUNCTIONS: u64 = 50_000;
    /// Default ceiling on one function body, bytes.
    pub const DEFAULT_FUNCTION_BODY_BYTES: u64 = 1_048_576;

    /// The limits a policy implies.
    pub fn from_policy(policy: &RunnerPolicy) -> Self {
        let l = &policy.limits;
        Self {
            module_bytes: l.module_bytes,
            memory_bytes: l.memory_bytes,
            table_elements: l.table_elements,
            functions: Self::DEFAULT_FUNCTIONS,
            function_body_bytes: Self::DEFAULT_FUNCTION_BODY_BYTES,
            data_bytes: l.memory_bytes,
        }
    }
}

/// The result of [`analyze`](crate::analyze).
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Analysis {
    /// One finding per problem; empty when the module passes.
    pub findings: Vec<Finding>,
    /// What was measured.
    pub facts: Facts,
    /// The limits checked.
    pub limits: Limits,
}

impl Analysis {
    /// True when there is no finding.
    pub fn passed(&self) -> bool {
        self.findings.is_empty()
    }

    /// The finding the runner refuses the module with, and its outcome: among the findings the
    /// runner refuses on, the first one of the most basic kind (invalid module or refused
    /// feature, then a memory or table past the limit, then a forbidden import, then a missing
    /// export). `None` when the runner would run the module.
    pub fn runner_refusal(&self) -> Option<(RunnerOutcome, &Finding)> {
        self.findings
            .iter()
            .filter_map(|f| f.code.runner_outcome().map(|o| (o, f)))
            .min_by_key(|(o, _)| o.rank())
    }

    /// What the runner would refuse the module with ([`Analysis::runner_refusal`]).
    pub fn runner_outcome(&self) -> Option<RunnerOutcome> {
        self.runner_refusal().map(|(o, _)| o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_has_a_distinct_name_and_description() {
        let mut names: Vec<&str> = Code::ALL.iter().map(|c| c.as_str()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Code::ALL.len());
        for c in Code::ALL {
            assert!(!c.description().is_empty());
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.as_str()));
        }
    }
}
