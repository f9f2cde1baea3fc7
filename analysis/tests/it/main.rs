//! Static analysis: hostile modules (WAT) get the right findings; the bundled guests pass.

use analysis::{Code, Limits, RunnerOutcome, analyze, analyze_with};

fn policy() -> policy::RunnerPolicy {
    policy::Policies::builtin().unwrap().runner
}

fn wasm(wat_text: &str) -> Vec<u8> {
    wat::parse_str(wat_text).unwrap()
}

/// A minimal guest: one allowed import, `_start` and `memory` exported.
const GOOD: &str = r#"(module
  (import "wasi_snapshot_preview1" "fd_write" (func (param i32 i32 i32 i32) (result i32)))
  (memory (export "memory") 1)
  (func (export "_start")))"#;

fn codes(a: &analysis::Analysis) -> Vec<Code> {
    a.findings.iter().map(|f| f.code).collect()
}

#[test]
fn code_list_snapshot() {
    let list: Vec<String> = Code::ALL
        .iter()
        .map(|c| {
            format!(
                "{} -> {}: {}",
                c,
                c.runner_outcome().map_or("(runs)", |o| o.as_str()),
                c.description()
            )
        })
        .collect();
    let want = [
        "not-wasm -> invalid-module: the file is not a WebAssembly binary",
        "invalid-module -> invalid-module: the module does not validate, or needs a feature outside the supported set",
        "refused-feature -> invalid-module: the module uses a WebAssembly feature the policy refuses",
        "forbidden-import -> forbidden-import: the module imports something that is not on the allowlist",
        "missing-export -> missing-export: a required export (`_start` function or `memory`) is missing",
        "start-section -> (runs): the module has a start section that would run at instantiation",
        "memory-too-large -> memory-limit: a memory's initial size exceeds the memory limit",
        "table-too-large -> memory-limit: a table's initial size exceeds the table-elements limit",
        "module-too-large -> invalid-module: the module is larger than the module-size limit",
        "too-many-functions -> invalid-module: the module defines more functions than the limit",
        "function-too-large -> invalid-module: a function body is larger than the limit",
        "data-too-large -> invalid-module: the data segments add up to more than the limit",
    ];
    assert_eq!(list, want);
}

#[test]
fn minimal_guest_passes_and_facts_are_recorded() {
    let bytes = wasm(GOOD);
    let a = analyze(&bytes, &policy());
    assert!(a.passed(), "{:?}", a.findings);
    assert_eq!(a.facts.imports, ["wasi_snapshot_preview1::fd_write"]);
    assert_eq!(a.facts.exports, ["memory", "_start"]);
    assert_eq!(a.facts.imported_functions, 1);
    assert_eq!(a.facts.defined_functions, 1);
    assert_eq!(a.facts.memories.len(), 1);
    assert_eq!(a.facts.memories[0].initial_pages, 1);
    assert_eq!(a.facts.module_bytes, bytes.len() as u64);
    assert_eq!(a.facts.module_digest, policy::Digest::of(&bytes));
    assert_eq!(a.runner_outcome(), None);
}

#[test]
fn not_wasm_and_invalid_module() {
    let a = analyze(b"#!/bin/sh\necho hi\n", &policy());
    assert_eq!(codes(&a), [Code::NotWasm]);
    let mut bytes = wasm(GOOD);
    bytes.truncate(bytes.len() - 3);
    let a = analyze(&bytes, &policy());
    assert_eq!(codes(&a), [Code::InvalidModule]);
    assert_eq!(a.runner_outcome(), Some(RunnerOutcome::InvalidModule));
    let a = analyze(b"", &policy());
    assert_eq!(codes(&a), [Code::NotWasm]);
}

#[test]
fn forbidden_imports_are_named() {
    let a = analyze(
        &wasm(
            r#"(module
  (import "wasi_snapshot_preview1" "fd_write" (func (param i32 i32 i32 i32) (result i32)))
  (import "wasi_snapshot_preview1" "path_open" (func (param i32 i32 i32 i32 i32 i64 i64 i32 i32) (result i32)))
  (import "wasi_snapshot_preview1" "sock_accept" (func (param i32 i32 i32) (result i32)))
  (import "env" "robot_move" (func))
  (import "env" "g" (global i32))
  (memory (export "memory") 1)
  (func (export "_start")))"#,
        ),
        &policy(),
    );
    assert_eq!(codes(&a), [Code::ForbiddenImport; 4]);
    let msgs: Vec<&str> = a.findings.iter().map(|f| f.message.as_str()).collect();
    assert!(
        msgs[0].contains("`wasi_snapshot_preview1::path_open`"),
        "{msgs:?}"
    );
    assert!(
        msgs[1].contains("`wasi_snapshot_preview1::sock_accept`"),
        "{msgs:?}"
    );
    assert!(msgs[2].contains("`env::robot_move`"), "{msgs:?}");
    assert!(msgs[3].contains("`env::g` (global)"), "{msgs:?}");
    assert_eq!(a.runner_outcome(), Some(RunnerOutcome::ForbiddenImport));
}

#[test]
fn imported_memory_is_forbidden() {
    let a = analyze(
        &wasm(
            r#"(module
  (import "env" "memory" (memory 1))
  (export "memory" (memory 0))
  (func (export "_start")))"#,
        ),
        &policy(),
    );
    assert_eq!(codes(&a), [Code::ForbiddenImport]);
    assert!(a.facts.memories[0].imported);
}

#[test]
fn missing_and_wrong_kind_exports() {
    let a = analyze(&wasm("(module (func))"), &policy());
    assert_eq!(codes(&a), [Code::MissingExport, Code::MissingExport]);
    assert!(a.findings[0].message.contains("`_start`"));
    assert!(a.findings[1].message.contains("`memory`"));
    let a = analyze(
        &wasm(r#"(module (memory (export "_start") 1) (func (export "memory")))"#),
        &policy(),
    );
    assert_eq!(codes(&a), [Code::MissingExport, Code::MissingExport]);
    assert!(a.findings[0].message.contains("not a function"));
    assert_eq!(a.runner_outcome(), Some(RunnerOutcome::MissingExport));
}

#[test]
fn start_section() {
    let a = analyze(
        &wasm(
            r#"(module (memory (export "memory") 1) (func $s) (start $s) (func (export "_start")))"#,
        ),
        &policy(),
    );
    assert_eq!(codes(&a), [Code::StartSection]);
    assert_eq!(a.facts.start_function, Some(0));
    // The intake gate rejects it; the runner runs it (metered like `_start`).
    assert_eq!(a.runner_refusal(), None);
}

#[test]
fn the_runner_refuses_with_the_most_basic_finding() {
    // A forbidden import, a missing export and a memory past the limit: `memory-limit`.
    let a = analyze(
        &wasm(r#"(module (import "env" "f" (func)) (memory 4096) (func (export "_start")))"#),
        &policy(),
    );
    assert_eq!(
        codes(&a),
        [
            Code::ForbiddenImport,
            Code::MissingExport,
            Code::MemoryTooLarge
        ]
    );
    let (outcome, finding) = a.runner_refusal().unwrap();
    assert_eq!(outcome, RunnerOutcome::MemoryLimit);
    assert_eq!(finding.code, Code::MemoryTooLarge);
    // A refused feature beats a forbidden import.
    let a = analyze(
        &wasm(
            r#"(module (import "env" "f" (func)) (memory (export "memory") 1 1 shared) (func (export "_start")))"#,
        ),
        &policy(),
    );
    let (outcome, finding) = a.runner_refusal().unwrap();
    assert_eq!(outcome, RunnerOutcome::InvalidModule);
    assert_eq!(finding.code, Code::RefusedFeature);
    assert!(
        finding.message.contains("shared memory"),
        "{}",
        finding.message
    );
}

fn refused(wat_text: &str) -> Vec<String> {
    let a = analyze(&wasm(wat_text), &policy());
    assert!(
        a.findings.iter().all(|f| f.code == Code::RefusedFeature),
        "{:?}",
        a.findings
    );
    a.facts.refused_features_used
}

#[test]
fn refused_features_are_detected() {
    assert_eq!(
        refused(r#"(module (memory (export "memory") 1 1 shared) (func (export "_start")))"#),
        ["shared-memory"]
    );
    assert_eq!(
        refused(r#"(module (memory (export "memory") 1) (memory 1) (func (export "_start")))"#),
        ["multi-memory"]
    );
    assert_eq!(
        refused(r#"(module (memory (export "memory") i64 1) (func (export "_start")))"#),
        ["memory64"]
    );
    assert_eq!(
        refused(
            r#"(module (memory (export "memory") 1)
  (func (export "_start") (drop (i8x16.relaxed_swizzle (v128.const i64x2 0 0) (v128.const i64x2 0 0)))))"#
        ),
        ["relaxed-simd"]
    );
    assert_eq!(
        refused(
            r#"(module (memory (export "memory") 1) (tag $e)
  (func (export "_start") (throw $e)))"#
        ),
        ["exceptions"]
    );
    assert_eq!(
        refused(
            r#"(module (memory (export "memory") 1) (type $p (struct (field i32)))
  (func (export "_start") (drop (struct.new $p (i32.const 1)))))"#
        ),
        ["gc"]
    );
    assert_eq!(
        refused(
            r#"(module (memory (export "memory") 1 1)
  (func (export "_start") (drop (i32.atomic.load (i32.const 0)))))"#
        ),
        ["threads"]
    );
}

#[test]
fn features_the_policy_allows_pass() {
    // SIMD and tail calls are not refused by the built-in policy.
    let a = analyze(
        &wasm(
            r#"(module (memory (export "memory") 1)
  (func $f (return_call $g)) (func $g)
  (func (export "_start") (drop (i32x4.splat (i32.const 1)))))"#,
        ),
        &policy(),
    );
    assert!(a.passed(), "{:?}", a.findings);
}

#[test]
fn component_is_refused() {
    // The component-model binary header: magic, version 0x0d, layer 1.
    let a = analyze(b"\0asm\x0d\0\x01\0", &policy());
    assert_eq!(codes(&a), [Code::RefusedFeature]);
    assert_eq!(a.facts.refused_features_used, ["component-model"]);
}

#[test]
fn memory_and_table_limits() {
    // 64 MiB limit = 1024 pages.
    let a = analyze(
        &wasm(
            r#"(module (memory (export "memory") 1025) (table 100001 funcref) (func (export "_start")))"#,
        ),
        &policy(),
    );
    assert_eq!(codes(&a), [Code::MemoryTooLarge, Code::TableTooLarge]);
    assert!(a.findings[0].message.contains("1025 pages"));
    assert_eq!(a.facts.tables[0].initial, 100_001);
    assert_eq!(a.facts.tables[0].element_type, "funcref");
    // A memory that may grow past the limit is fine: growth traps at run time.
    let a = analyze(
        &wasm(r#"(module (memory (export "memory") 1 65536) (func (export "_start")))"#),
        &policy(),
    );
    assert!(a.passed(), "{:?}", a.findings);
}

#[test]
fn size_limits() {
    let p = policy();
    let bytes = wasm(
        r#"(module (memory (export "memory") 1)
  (data (i32.const 0) "0123456789")
  (data (i32.const 16) "0123456789")
  (func $a) (func $b)
  (func (export "_start") (call $a) (call $b) (call $a) (call $b)))"#,
    );
    let a = analyze(&bytes, &p);
    assert!(a.passed(), "{:?}", a.findings);
    assert_eq!(a.facts.data_segments, 2);
    assert_eq!(a.facts.data_bytes, 20);
    assert_eq!(a.facts.defined_functions, 3);
    let tight = Limits {
        module_bytes: 10,
        functions: 2,
        function_body_bytes: 5,
        data_bytes: 19,
        ..Limits::from_policy(&p)
    };
    let a = analyze_with(&bytes, &p, &tight);
    assert_eq!(
        codes(&a),
        [
            Code::ModuleTooLarge,
            Code::TooManyFunctions,
            Code::FunctionTooLarge,
            Code::DataTooLarge
        ]
    );
}

#[test]
fn producers_section_is_recorded() {
    let a = analyze(
        &wasm(
            r#"(module
  (@producers (language "Rust" "") (processed-by "rustc" "1.95.0 (abc 2026-01-01)"))
  (memory (export "memory") 1) (func (export "_start")))"#,
        ),
        &policy(),
    );
    assert!(a.passed(), "{:?}", a.findings);
    assert_eq!(a.facts.producers["language"], ["Rust"]);
    assert_eq!(
        a.facts.producers["processed-by"],
        ["rustc 1.95.0 (abc 2026-01-01)"]
    );
    assert!(a.facts.custom_sections.contains(&"producers".to_owned()));
}

#[test]
fn bundled_guests_pass() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../guests/wasm");
    let mut modules: Vec<_> = std::fs::read_dir(&dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "wasm"))
                .collect()
        })
        .unwrap_or_default();
    modules.sort();
    assert!(
        !modules.is_empty(),
        "no bundled guest modules in guests/wasm: run `cargo xtask build-guests` first"
    );
    let p = policy();
    for m in modules {
        let a = analyze(&std::fs::read(&m).unwrap(), &p);
        assert!(a.passed(), "{}: {:?}", m.display(), a.findings);
        assert!(
            a.facts.producers.contains_key("processed-by"),
            "{}: no producers section",
            m.display()
        );
    }
}
