//! The compiled-module cache: `<dir>/<key>.cwasm` plus `<dir>/<key>.cwasm.sha256`.
//!
//! The key is sha256 over the module digest, this runner's engine settings, wasmtime's own
//! compatibility hash (which covers the wasmtime version, target and compiler flags) and the
//! runner version. Files are written by this host only (temporary name, then rename) and a
//! cached artifact is loaded only when its bytes match the digest file written beside it.

use std::hash::Hasher;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use wasmtime::{Engine, Module};

use crate::RunnerError;

/// Feeds `Hash` output into sha256 (stable across processes, unlike `DefaultHasher` seeds).
struct ShaHasher(Sha256);

impl Hasher for ShaHasher {
    fn finish(&self) -> u64 {
        0
    }
    fn write(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }
}

/// The cache key for `module_digest` under `engine` and `settings`.
pub(crate) fn key(engine: &Engine, settings: &str, module_digest: &policy::Digest) -> String {
    use std::hash::Hash;
    let mut h = ShaHasher(Sha256::new());
    h.write(b"airlock-compiled-module/v1\n");
    h.write(module_digest.to_string().as_bytes());
    h.write(b"\n");
    h.write(settings.as_bytes());
    h.write(b"\nrunner ");
    h.write(env!("CARGO_PKG_VERSION").as_bytes());
    h.write(b"\n");
    engine.precompile_compatibility_hash().hash(&mut h);
    hex::encode(h.0.finalize())
}

fn paths(dir: &Path, key: &str) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{key}.cwasm")),
        dir.join(format!("{key}.cwasm.sha256")),
    )
}

fn cache_err(path: &Path, e: impl std::fmt::Display) -> RunnerError {
    RunnerError::Cache {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Loads a cached module, or `None` when absent, unreadable or not matching its digest file
/// (the caller then compiles and overwrites it).
pub(crate) fn load(engine: &Engine, dir: &Path, key: &str) -> Option<Module> {
    let (art, sum) = paths(dir, key);
    let bytes = std::fs::read(&art).ok()?;
    let expected = std::fs::read_to_string(&sum).ok()?;
    if hex::encode(Sha256::digest(&bytes)) != expected.trim() {
        return None;
    }
    deserialize_verified(engine, &bytes).ok()
}

/// Deserializes bytes this host wrote and whose digest was just checked.
#[allow(unsafe_code)]
fn deserialize_verified(engine: &Engine, bytes: &[u8]) -> wasmtime::Result<Module> {
    // SAFETY: `Module::deserialize` trusts its input to be machine code that wasmtime itself
    // produced; it is unsafe only for bytes of unknown origin. These bytes are:
    // (1) read from the cache directory, which lives in the host's store and is written only
    //     by `store` below with `Module::serialize` output (guests have no write access to
    //     any directory: no preopens, and a snapshot directory is read-only);
    // (2) checked against the sha256 the host wrote beside them, so a truncated, partially
    //     written or corrupted file is never loaded;
    // (3) held in memory from the check to the load (no re-read, no mmap of a file that could
    //     change after the check);
    // (4) looked up by a key that includes wasmtime's compatibility hash, and wasmtime still
    //     checks its own header (version, target, flags) and refuses a mismatch.
    // Someone able to write both files in the store could equally replace the binary, so the
    // store directory is inside the trusted base by the same argument as the host itself.
    unsafe { Module::deserialize(engine, bytes) }
}

/// Writes the compiled `module` and its digest file (temporary names, then rename).
pub(crate) fn store(dir: &Path, key: &str, module: &Module) -> Result<(), RunnerError> {
    std::fs::create_dir_all(dir).map_err(|e| cache_err(dir, e))?;
    let bytes = module.serialize().map_err(|e| cache_err(dir, e))?;
    let (art, sum) = paths(dir, key);
    let nonce = format!("{}.{:?}", std::process::id(), std::thread::current().id());
    let tmp_art = art.with_extension(format!("cwasm.tmp-{nonce}"));
    let tmp_sum = sum.with_extension(format!("sha256.tmp-{nonce}"));
    std::fs::write(&tmp_art, &bytes).map_err(|e| cache_err(&tmp_art, e))?;
    std::fs::write(&tmp_sum, hex::encode(Sha256::digest(&bytes)))
        .map_err(|e| cache_err(&tmp_sum, e))?;
    std::fs::rename(&tmp_art, &art).map_err(|e| cache_err(&art, e))?;
    std::fs::rename(&tmp_sum, &sum).map_err(|e| cache_err(&sum, e))?;
    Ok(())
}
