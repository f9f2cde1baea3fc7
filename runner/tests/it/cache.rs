//! The compiled-module cache: a hit does no compilation; a tampered artifact is never loaded.

use runner::{CodeSource, Outcome, Runner};

use crate::support::{self, hostile};

#[test]
fn a_cache_hit_does_no_compilation_and_a_tampered_file_is_recompiled() {
    let dir = tempfile::tempdir().expect("tempdir");
    let wasm = hostile("healthy");
    let first = Runner::new(&support::policy())
        .expect("runner")
        .with_cache_dir(dir.path().to_owned());
    let m = first.prepare(&wasm).expect("prepare");
    assert_eq!(m.source(), CodeSource::Compiled);
    assert_eq!(
        first.prepare(&wasm).expect("prepare").source(),
        CodeSource::MemoryCache
    );

    let files: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").path())
        .collect();
    assert_eq!(files.len(), 2, "{files:?}");
    let artifact = files
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "cwasm"))
        .expect("artifact");

    // A new runner (new engine, same settings) loads it without compiling.
    let second = Runner::new(&support::policy())
        .expect("runner")
        .with_cache_dir(dir.path().to_owned());
    let m2 = second.prepare(&wasm).expect("prepare");
    assert_eq!(m2.source(), CodeSource::DiskCache);
    let rep = second.run(&m2, &support::request()).expect("run");
    assert_eq!(rep.outcome, Outcome::Completed, "{}", rep.detail);

    // Tamper with the artifact: the digest check fails, so it is recompiled, not loaded.
    let mut bytes = std::fs::read(artifact).expect("read");
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(artifact, &bytes).expect("write");
    let third = Runner::new(&support::policy())
        .expect("runner")
        .with_cache_dir(dir.path().to_owned());
    let m3 = third.prepare(&wasm).expect("prepare");
    assert_eq!(m3.source(), CodeSource::Compiled);
    assert_eq!(
        third.run(&m3, &support::request()).expect("run").outcome,
        Outcome::Completed
    );

    // Other limits ⇒ other engine settings ⇒ another key: no hit.
    let mut p = support::policy();
    p.limits.stack_bytes = 512 * 1024;
    let fourth = Runner::new(&p)
        .expect("runner")
        .with_cache_dir(dir.path().to_owned());
    assert_eq!(
        fourth.prepare(&wasm).expect("prepare").source(),
        CodeSource::Compiled
    );
}

#[test]
fn a_refused_module_is_never_compiled_or_cached() {
    let dir = tempfile::tempdir().expect("tempdir");
    let r = Runner::new(&support::policy())
        .expect("runner")
        .with_cache_dir(dir.path().join("cache"));
    let refusal = r.prepare(&hostile("import_env")).unwrap_err();
    assert_eq!(refusal.outcome(), Outcome::ForbiddenImport);
    assert!(!dir.path().join("cache").exists());
}
