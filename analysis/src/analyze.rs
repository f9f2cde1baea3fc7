//! The analysis itself: the header, validation, one walk over the sections, the features.

use policy::{Imports, RunnerPolicy};
use wasmparser::{
    Encoding, ExternalKind, KnownCustom, Parser, Payload, TypeRef, Validator, WasmFeatures,
};

use crate::file;
use crate::report::{Analysis, Code, Facts, Finding, Limits, MemoryFact, TableFact};

/// WebAssembly page size, bytes.
const PAGE_BYTES: u64 = 65_536;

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
