//! Static analysis of a guest module against the sandbox policy, before anything runs it.
//!
//! [`analyze`] reads a WebAssembly binary with `wasmparser` and returns an [`Analysis`]: one
//! [`Finding`] per problem, each with a stable kebab-case [`Code`], and the [`Facts`] measured
//! (sizes, counts, imports, exports, memories, tables, the `producers` section). Nothing is
//! compiled or instantiated here.
//!
//! ```
//! let policy = policy::Policies::builtin().unwrap().runner;
//! let a = analysis::analyze(b"not wasm", &policy);
//! assert_eq!(a.findings[0].code, analysis::Code::NotWasm);
//! assert_eq!(a.findings[0].code.runner_outcome(), Some(analysis::RunnerOutcome::InvalidModule));
//! assert!(!a.passed());
//! ```
//!
//! Each finding maps to the runner outcome it implies ([`Code::runner_outcome`]), so the runner
//! refuses a module before instantiation with the same reasons the intake gate records
//! ([`Analysis::runner_refusal`] picks the finding it refuses with). One code is not a refusal
//! for the runner: a start section is rejected by the intake gate but, when the runner is asked
//! to run such a module, its start function runs under the same fuel and deadline as `_start`.
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

use std::collections::BTreeMap;

mod file;

pub use file::{ModuleFile, read_module, read_module_with};

use policy::{Imports, RunnerPolicy};
use serde::{Deserialize, Serialize};
use wasmparser::{
    Encoding, ExternalKind, KnownCustom, Parser, Payload, TypeRef, Validator, WasmFeatures,
};

/// The version of this analysis, recorded in every receipt of the static-analysis gate.
pub const ANALYSIS_VERSION: &str = "1";

/// WebAssembly page size, bytes.
const PAGE_BYTES: u64 = 65_536;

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
    fn new(code: Code, message: impl Into<String>) -> Self {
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

/// The result of [`analyze`].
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

/// Analyzes `wasm` against `policy` with [`Limits::from_policy`].
pub fn analyze(wasm: &[u8], policy: &RunnerPolicy) -> Analysis {
    analyze_with(wasm, policy, &Limits::from_policy(policy))
}

/// Analyzes `wasm` against `policy` and explicit `limits`.
pub fn analyze_with(wasm: &[u8], policy: &RunnerPolicy, limits: &Limits) -> Analysis {
    let mut a = Analysis {
        findings: Vec::new(),
        facts: Facts::new(policy::Digest::of(wasm), wasm.len() as u64),
        limits: *limits,
    };
    if a.facts.module_bytes > limits.module_bytes {
        a.findings.push(Finding::new(
            Code::ModuleTooLarge,
            file::size_message(a.facts.module_bytes, limits.module_bytes),
        ));
    }
    match header(wasm) {
        Header::NotWasm => {
            a.findings.push(Finding::new(
                Code::NotWasm,
                "not a WebAssembly module: no `\\0asm` magic number and version 1",
            ));
            return a;
        }
        Header::Component => {
            let refused = policy
                .refused_features
                .iter()
                .any(|f| f == "component-model");
            if refused {
                a.facts
                    .refused_features_used
                    .push("component-model".to_owned());
                a.findings.push(Finding::new(
                    Code::RefusedFeature,
                    "`component-model`: a component, not a core module",
                ));
            } else {
                a.findings.push(Finding::new(
                    Code::InvalidModule,
                    "a component, not a core module",
                ));
            }
            return a;
        }
        Header::Core => {}
    }
    if let Err(e) = Validator::new_with_features(WasmFeatures::all()).validate_all(wasm) {
        a.findings.push(Finding::new(
            Code::InvalidModule,
            format!("{} (at byte {})", e.message(), e.offset()),
        ));
        return a;
    }
    walk(wasm, policy, limits, &mut a);
    features(wasm, policy, &mut a);
    a
}

enum Header {
    NotWasm,
    Core,
    Component,
}

fn header(wasm: &[u8]) -> Header {
    let Some(head) = wasm.get(..8) else {
        return Header::NotWasm;
    };
    if head.get(..4) != Some(b"\0asm".as_slice()) {
        return Header::NotWasm;
    }
    match Parser::new(0).parse(head, false) {
        Ok(wasmparser::Chunk::Parsed {
            payload: Payload::Version { encoding, .. },
            ..
        }) => match encoding {
            Encoding::Module => Header::Core,
            Encoding::Component => Header::Component,
        },
        _ => Header::NotWasm,
    }
}

/// The wasmparser feature flags behind each refusable feature name (`None`: checked otherwise).
fn feature_flags(name: &str) -> Option<WasmFeatures> {
    Some(match name {
        "threads" => WasmFeatures::THREADS | WasmFeatures::SHARED_EVERYTHING_THREADS,
        "multi-memory" => WasmFeatures::MULTI_MEMORY,
        "relaxed-simd" => WasmFeatures::RELAXED_SIMD,
        "memory64" => WasmFeatures::MEMORY64,
        "exceptions" => WasmFeatures::EXCEPTIONS | WasmFeatures::LEGACY_EXCEPTIONS,
        "gc" => WasmFeatures::GC,
        "stack-switching" => WasmFeatures::STACK_SWITCHING,
        "simd" => WasmFeatures::SIMD | WasmFeatures::RELAXED_SIMD,
        "tail-call" => WasmFeatures::TAIL_CALL,
        _ => return None,
    })
}

/// Refused features: a module valid with every feature that fails with one switched off uses it.
/// Shared memories are found by inspecting the memories; `threads` is then only reported when
/// no shared memory explains it (one finding per problem).
fn features(wasm: &[u8], policy: &RunnerPolicy, a: &mut Analysis) {
    let refused = |n: &str| policy.refused_features.iter().any(|f| f == n);
    let mut found: Vec<(&str, String)> = Vec::new();
    let shared = a.facts.memories.iter().filter(|m| m.shared).count();
    if refused("shared-memory") && shared > 0 {
        found.push(("shared-memory", format!("{shared} shared memory")));
    }
    if refused("multi-memory") && a.facts.memories.len() > 1 {
        found.push((
            "multi-memory",
            format!("{} memories", a.facts.memories.len()),
        ));
    }
    let wide = a.facts.memories.iter().filter(|m| m.memory64).count();
    if refused("memory64") && wide > 0 {
        found.push(("memory64", format!("{wide} 64-bit memory")));
    }
    // The usual case first: valid with the supported set minus every refused feature means
    // no refused feature is used and nothing outside the set is needed (validation only
    // accepts more modules as features are added), so one validation settles it.
    let allowed = policy
        .refused_features
        .iter()
        .filter_map(|n| feature_flags(n))
        .fold(WasmFeatures::default(), |f, flags| f.difference(flags));
    if found.is_empty()
        && Validator::new_with_features(allowed)
            .validate_all(wasm)
            .is_ok()
    {
        return;
    }
    for name in &policy.refused_features {
        let name = name.as_str();
        if found.iter().any(|(n, _)| *n == name) {
            continue;
        }
        if name == "threads" && shared > 0 && refused("shared-memory") {
            continue;
        }
        let Some(flags) = feature_flags(name) else {
            continue;
        };
        let without = WasmFeatures::all().difference(flags);
        if let Err(e) = Validator::new_with_features(without).validate_all(wasm) {
            found.push((name, format!("{} (at byte {})", e.message(), e.offset())));
        }
    }
    if found.is_empty() {
        // Outside the supported set without naming a refused feature: still not runnable.
        if let Err(e) = Validator::new_with_features(WasmFeatures::default()).validate_all(wasm) {
            a.findings.push(Finding::new(
                Code::InvalidModule,
                format!(
                    "needs a feature outside the supported set: {} (at byte {})",
                    e.message(),
                    e.offset()
                ),
            ));
        }
    }
    for (name, why) in found {
        a.facts.refused_features_used.push(name.to_owned());
        a.findings.push(Finding::new(
            Code::RefusedFeature,
            format!("`{name}`: {why}"),
        ));
    }
}

/// Walks the (already validated) module, recording facts and checking imports, exports,
/// memories, tables, the start section and sizes.
fn walk(wasm: &[u8], policy: &RunnerPolicy, limits: &Limits, a: &mut Analysis) {
    let mut exports: Vec<(String, ExternalKind)> = Vec::new();
    for payload in Parser::new(0).parse_all(wasm) {
        let Ok(payload) = payload else {
            // Validation passed, so this is unreachable in practice; never a panic.
            break;
        };
        match payload {
            Payload::ImportSection(r) => {
                for import in r.into_imports() {
                    let Ok(i) = import else { break };
                    import_fact(&i, policy, a);
                }
            }
            Payload::FunctionSection(r) => {
                a.facts.defined_functions = u64::from(r.count());
            }
            Payload::MemorySection(r) => {
                for m in r.into_iter().flatten() {
                    a.facts.memories.push(memory_fact(&m, false));
                }
            }
            Payload::TableSection(r) => {
                for t in r.into_iter().flatten() {
                    a.facts.tables.push(table_fact(&t.ty, false));
                }
            }
            Payload::ExportSection(r) => {
                for e in r.into_iter().flatten() {
                    a.facts.exports.push(e.name.to_owned());
                    exports.push((e.name.to_owned(), e.kind));
                }
            }
            Payload::StartSection { func, .. } => {
                a.facts.start_function = Some(func);
            }
            Payload::DataSection(r) => {
                for d in r.into_iter().flatten() {
                    a.facts.data_segments += 1;
                    a.facts.data_bytes += d.data.len() as u64;
                }
            }
            Payload::CodeSectionEntry(body) => {
                let len = body.range().len() as u64;
                a.facts.largest_function_body_bytes = a.facts.largest_function_body_bytes.max(len);
            }
            Payload::CustomSection(r) => {
                a.facts.custom_sections.push(r.name().to_owned());
                if let KnownCustom::Producers(p) = r.as_known() {
                    for field in p.into_iter().flatten() {
                        let values = field
                            .values
                            .into_iter()
                            .flatten()
                            .map(|v| {
                                if v.version.is_empty() {
                                    v.name.to_owned()
                                } else {
                                    format!("{} {}", v.name, v.version)
                                }
                            })
                            .collect::<Vec<_>>();
                        a.facts
                            .producers
                            .entry(field.name.to_owned())
                            .or_default()
                            .extend(values);
                    }
                }
            }
            _ => {}
        }
    }
    exports_check(&exports, a);
    if let Some(func) = a.facts.start_function {
        a.findings.push(Finding::new(
            Code::StartSection,
            format!("start section calls function {func}"),
        ));
    }
    let memory_pages_limit = limits.memory_bytes / PAGE_BYTES;
    let memories = a.facts.memories.clone();
    for (i, m) in memories.iter().enumerate() {
        if m.initial_pages > memory_pages_limit {
            a.findings.push(Finding::new(
                Code::MemoryTooLarge,
                format!(
                    "memory {i} starts at {} pages ({} bytes), limit {} bytes",
                    m.initial_pages,
                    m.initial_pages.saturating_mul(PAGE_BYTES),
                    limits.memory_bytes
                ),
            ));
        }
    }
    let tables = a.facts.tables.clone();
    for (i, t) in tables.iter().enumerate() {
        if t.initial > limits.table_elements {
            a.findings.push(Finding::new(
                Code::TableTooLarge,
                format!(
                    "table {i} starts at {} elements, limit {}",
                    t.initial, limits.table_elements
                ),
            ));
        }
    }
    let functions = a.facts.imported_functions + a.facts.defined_functions;
    if functions > limits.functions {
        a.findings.push(Finding::new(
            Code::TooManyFunctions,
            format!("{functions} functions, limit {}", limits.functions),
        ));
    }
    if a.facts.largest_function_body_bytes > limits.function_body_bytes {
        a.findings.push(Finding::new(
            Code::FunctionTooLarge,
            format!(
                "largest function body is {} bytes, limit {}",
                a.facts.largest_function_body_bytes, limits.function_body_bytes
            ),
        ));
    }
    if a.facts.data_bytes > limits.data_bytes {
        a.findings.push(Finding::new(
            Code::DataTooLarge,
            format!(
                "data segments hold {} bytes, limit {}",
                a.facts.data_bytes, limits.data_bytes
            ),
        ));
    }
}

fn import_fact(i: &wasmparser::Import<'_>, policy: &RunnerPolicy, a: &mut Analysis) {
    let full = format!("{}::{}", i.module, i.name);
    a.facts.imports.push(full.clone());
    let kind = match i.ty {
        TypeRef::Func(_) | TypeRef::FuncExact(_) => {
            a.facts.imported_functions += 1;
            "function"
        }
        TypeRef::Memory(m) => {
            a.facts.memories.push(memory_fact(&m, true));
            "memory"
        }
        TypeRef::Table(t) => {
            a.facts.tables.push(table_fact(&t, true));
            "table"
        }
        TypeRef::Global(_) => "global",
        TypeRef::Tag(_) => "tag",
    };
    let is_func = kind == "function";
    if !(is_func && policy.imports.allows_import(i.module, i.name)) {
        let why = if i.module != Imports::MODULE {
            format!("only `{}` may be imported from", Imports::MODULE)
        } else if !is_func {
            "only functions may be imported".to_owned()
        } else {
            "not on the allowlist".to_owned()
        };
        a.findings.push(Finding::new(
            Code::ForbiddenImport,
            format!("`{full}` ({kind}): {why}"),
        ));
    }
}

fn exports_check(exports: &[(String, ExternalKind)], a: &mut Analysis) {
    for (name, want, what) in [
        ("_start", ExternalKind::Func, "function"),
        ("memory", ExternalKind::Memory, "memory"),
    ] {
        match exports.iter().find(|(n, _)| n == name) {
            None => a.findings.push(Finding::new(
                Code::MissingExport,
                format!("no `{name}` export ({what})"),
            )),
            Some((_, kind)) if *kind != want => a.findings.push(Finding::new(
                Code::MissingExport,
                format!("`{name}` is exported but is not a {what}"),
            )),
            Some(_) => {}
        }
    }
}

fn memory_fact(m: &wasmparser::MemoryType, imported: bool) -> MemoryFact {
    MemoryFact {
        initial_pages: m.initial,
        maximum_pages: m.maximum,
        shared: m.shared,
        memory64: m.memory64,
        imported,
    }
}

fn table_fact(t: &wasmparser::TableType, imported: bool) -> TableFact {
    TableFact {
        element_type: t.element_type.to_string(),
        initial: t.initial,
        maximum: t.maximum,
        imported,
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
