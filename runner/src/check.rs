//! Static checks before anything is compiled: size, validity, refused features, imports,
//! exports (CONTRACT.md §1–3).

use wasmparser::{Encoding, ExternalKind, Parser, Payload, TypeRef, Validator, WasmFeatures};

use crate::{Outcome, Refusal};

/// What the static pass learned about an accepted module.
#[derive(Clone, Debug, Default)]
pub(crate) struct ModuleFacts {
    /// `module::name` of every import, in order.
    pub imports: Vec<String>,
    /// Initial size of the memory, bytes.
    pub initial_memory_bytes: u64,
    /// Initial elements of the table.
    pub initial_table_elements: u64,
}

/// The WebAssembly features a module may use under `refused` (policy feature names).
///
/// The baseline is what stable Rust emits for `wasm32-wasip1` (mutable globals, saturating
/// conversions, sign extension, reference types, multi-value, bulk memory, extended const).
pub(crate) fn allowed_features(refused: &[String]) -> WasmFeatures {
    let refuses = |name: &str| refused.iter().any(|r| r == name);
    let mut f = WasmFeatures::MUTABLE_GLOBAL
        | WasmFeatures::SATURATING_FLOAT_TO_INT
        | WasmFeatures::SIGN_EXTENSION
        | WasmFeatures::REFERENCE_TYPES
        | WasmFeatures::MULTI_VALUE
        | WasmFeatures::BULK_MEMORY
        | WasmFeatures::FLOATS
        | WasmFeatures::GC_TYPES
        | WasmFeatures::EXTENDED_CONST;
    let optional = [
        ("simd", WasmFeatures::SIMD),
        ("relaxed-simd", WasmFeatures::RELAXED_SIMD),
        ("threads", WasmFeatures::THREADS),
        ("tail-call", WasmFeatures::TAIL_CALL),
        ("multi-memory", WasmFeatures::MULTI_MEMORY),
        ("exceptions", WasmFeatures::EXCEPTIONS),
        ("memory64", WasmFeatures::MEMORY64),
        ("gc", WasmFeatures::GC | WasmFeatures::FUNCTION_REFERENCES),
        ("stack-switching", WasmFeatures::STACK_SWITCHING),
    ];
    for (name, bits) in optional {
        if !refuses(name) {
            f |= bits;
        }
    }
    // Relaxed SIMD needs SIMD; shared memories need threads.
    if refuses("simd") {
        f.remove(WasmFeatures::RELAXED_SIMD);
    }
    if refuses("shared-memory") {
        f.remove(WasmFeatures::THREADS);
    }
    f
}

const PAGE: u64 = 65_536;

fn invalid(detail: impl Into<String>) -> Refusal {
    Refusal::new(Outcome::InvalidModule, detail)
}

/// Runs every static check; the first failure wins, in this order: size, encoding, feature
/// refusals with a named reason (shared memory, memory64, multi-memory), full validation
/// (function bodies included) with only the allowed features, one memory / one table,
/// imports, exports.
pub(crate) fn inspect(wasm: &[u8], policy: &policy::RunnerPolicy) -> Result<ModuleFacts, Refusal> {
    let limit = policy.limits.module_bytes;
    let size = u64::try_from(wasm.len()).unwrap_or(u64::MAX);
    if size > limit {
        return Err(invalid(format!(
            "module is {size} bytes, the limit is {limit}"
        )));
    }
    let refused = &policy.refused_features;
    let refuses = |name: &str| refused.iter().any(|r| r == name);
    let mut facts = ModuleFacts::default();
    let mut forbidden: Vec<String> = Vec::new();
    let mut memories = 0usize;
    let mut tables = 0usize;
    let mut has_start = false;
    let mut has_memory = false;

    for payload in Parser::new(0).parse_all(wasm) {
        let payload = payload.map_err(|e| invalid(format!("not a valid wasm module: {e}")))?;
        match &payload {
            Payload::Version { encoding, .. } if *encoding == Encoding::Component => {
                return Err(invalid(
                    "a component, not a core module (component-model refused)",
                ));
            }
            Payload::ImportSection(reader) => {
                for import in reader.clone().into_imports() {
                    let import =
                        import.map_err(|e| invalid(format!("not a valid wasm module: {e}")))?;
                    let name = format!("{}::{}", import.module, import.name);
                    let is_func = matches!(import.ty, TypeRef::Func(_) | TypeRef::FuncExact(_));
                    match import.ty {
                        TypeRef::Memory(m) => {
                            memories += 1;
                            facts.initial_memory_bytes = m.initial.saturating_mul(PAGE);
                            if m.shared && (refuses("shared-memory") || refuses("threads")) {
                                return Err(invalid(format!(
                                    "imported memory `{name}` is shared (shared-memory refused)"
                                )));
                            }
                        }
                        TypeRef::Table(t) => {
                            tables += 1;
                            facts.initial_table_elements = t.initial;
                        }
                        _ => {}
                    }
                    if !(is_func && policy.imports.allows_import(import.module, import.name)) {
                        forbidden.push(name.clone());
                    }
                    facts.imports.push(name);
                }
            }
            Payload::MemorySection(reader) => {
                for m in reader.clone() {
                    let m = m.map_err(|e| invalid(format!("not a valid wasm module: {e}")))?;
                    memories += 1;
                    facts.initial_memory_bytes = m.initial.saturating_mul(PAGE);
                    if m.shared && (refuses("shared-memory") || refuses("threads")) {
                        return Err(invalid(
                            "module declares a shared memory (shared-memory refused)",
                        ));
                    }
                    if m.memory64 && refuses("memory64") {
                        return Err(invalid(
                            "module declares a 64-bit memory (memory64 refused)",
                        ));
                    }
                }
                if memories > 1 && refuses("multi-memory") {
                    return Err(invalid(format!(
                        "module declares {memories} memories (multi-memory refused)"
                    )));
                }
            }
            Payload::TableSection(reader) => {
                for t in reader.clone() {
                    let t = t.map_err(|e| invalid(format!("not a valid wasm module: {e}")))?;
                    tables += 1;
                    facts.initial_table_elements = t.ty.initial;
                }
            }
            Payload::ExportSection(reader) => {
                for export in reader.clone() {
                    let export =
                        export.map_err(|e| invalid(format!("not a valid wasm module: {e}")))?;
                    match (export.name, export.kind) {
                        ("_start", ExternalKind::Func) => has_start = true,
                        ("memory", ExternalKind::Memory) => has_memory = true,
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
    Validator::new_with_features(allowed_features(refused))
        .validate_all(wasm)
        .map_err(|e| invalid(format!("not a valid wasm module: {e}")))?;
    if memories > 1 {
        return Err(invalid(format!(
            "module declares {memories} memories (at most one)"
        )));
    }
    if tables > 1 {
        return Err(invalid(format!(
            "module declares {tables} tables (at most one)"
        )));
    }
    if facts.initial_memory_bytes > policy.limits.memory_bytes {
        return Err(Refusal::new(
            Outcome::MemoryLimit,
            format!(
                "memory growth from 0 to {} bytes refused (limit {} bytes): the declared initial memory",
                facts.initial_memory_bytes, policy.limits.memory_bytes
            ),
        ));
    }
    if facts.initial_table_elements > policy.limits.table_elements {
        return Err(Refusal::new(
            Outcome::MemoryLimit,
            format!(
                "table growth from 0 to {} elements refused (limit {}): the declared initial table",
                facts.initial_table_elements, policy.limits.table_elements
            ),
        ));
    }
    if let Some(first) = forbidden.first() {
        let more = match forbidden.len() {
            1 => String::new(),
            n => format!(
                " (and {} more: {})",
                n - 1,
                forbidden.get(1..).unwrap_or(&[]).join(", ")
            ),
        };
        return Err(Refusal::new(
            Outcome::ForbiddenImport,
            format!("import `{first}` is not on the allowlist{more}"),
        ));
    }
    match (has_start, has_memory) {
        (true, true) => Ok(facts),
        (false, true) => Err(Refusal::new(
            Outcome::MissingExport,
            "module exports no `_start` function",
        )),
        (true, false) => Err(Refusal::new(
            Outcome::MissingExport,
            "module exports no `memory`",
        )),
        (false, false) => Err(Refusal::new(
            Outcome::MissingExport,
            "module exports neither `_start` nor `memory`",
        )),
    }
}
