//! Reading a module file with memory bounded by the module-size limit.
//!
//! Every door that takes a module path (`run`, `replay`, `submit`, `counterexample`) reads it
//! through [`read_module`]: a file within the limit comes back whole; a larger one is never
//! held in memory. It is streamed once through SHA-256 so that the refusal still names the
//! module by its real digest and length, and its [`Analysis`] is the one `module-too-large`
//! finding (nothing past the size gate is looked at: that is the point of the gate).

use std::io::{self, Read};
use std::path::Path;

use policy::RunnerPolicy;
use sha2::{Digest, Sha256};

use crate::report::{Analysis, Code, Facts, Finding, Limits};

/// A module file, read by [`read_module`].
#[derive(Debug)]
pub enum ModuleFile {
    /// The whole file: at most the module-size limit.
    Bytes(Vec<u8>),
    /// Larger than the limit: not kept. The analysis holds its real length and digest and the
    /// `module-too-large` finding.
    TooLarge(Box<Analysis>),
}

/// Chunk size for streaming the digest of an oversized file.
const CHUNK: usize = 1 << 16;

/// Reads the module at `path` against the size limit of `policy` ([`Limits::from_policy`]).
/// Memory stays within the limit plus one chunk whatever the file's size. `Err` only when the
/// file cannot be read.
pub fn read_module(path: &Path, policy: &RunnerPolicy) -> io::Result<ModuleFile> {
    read_module_with(path, &Limits::from_policy(policy))
}

/// [`read_module`] with explicit `limits`.
pub fn read_module_with(path: &Path, limits: &Limits) -> io::Result<ModuleFile> {
    let file = std::fs::File::open(path)?;
    let max = limits.module_bytes;
    let mut bytes = Vec::new();
    // One byte past the limit tells "exactly the limit" from "over it".
    (&file)
        .take(max.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 <= max {
        return Ok(ModuleFile::Bytes(bytes));
    }
    let mut hasher = Sha256::new();
    hasher.update(&bytes);
    let mut len = bytes.len() as u64;
    drop(bytes);
    let mut buf = vec![0u8; CHUNK];
    let mut rest = &file;
    loop {
        let n = match rest.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        hasher.update(buf.get(..n).unwrap_or_default());
        len += n as u64;
    }
    Ok(ModuleFile::TooLarge(Box::new(too_large(
        policy::Digest::finish(hasher),
        len,
        limits,
    ))))
}

/// The analysis of a module of `len` bytes over the limit: the size finding alone.
fn too_large(module_digest: policy::Digest, len: u64, limits: &Limits) -> Analysis {
    Analysis {
        findings: vec![Finding::new(
            Code::ModuleTooLarge,
            size_message(len, limits.module_bytes),
        )],
        facts: Facts::new(module_digest, len),
        limits: *limits,
    }
}

/// The message of a `module-too-large` finding (the same for bytes in memory and a file).
pub(crate) fn size_message(len: u64, limit: u64) -> String {
    format!("module is {len} bytes, limit {limit}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(module_bytes: u64) -> Limits {
        let policy = policy::Policies::builtin().unwrap().runner;
        Limits {
            module_bytes,
            ..Limits::from_policy(&policy)
        }
    }

    #[test]
    fn within_the_limit_is_read_whole_and_over_it_is_digested_not_kept() {
        let dir = std::env::temp_dir().join(format!("analysis-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.wasm");
        let content: Vec<u8> = (0..200_000u32).map(|i| (i % 251) as u8).collect();
        std::fs::write(&path, &content).unwrap();

        match read_module_with(&path, &limits(200_000)).unwrap() {
            ModuleFile::Bytes(b) => assert_eq!(b, content),
            other => panic!("exactly the limit is read: {other:?}"),
        }
        match read_module_with(&path, &limits(199_999)).unwrap() {
            ModuleFile::TooLarge(a) => {
                assert_eq!(a.facts.module_bytes, 200_000);
                assert_eq!(a.facts.module_digest, policy::Digest::of(&content));
                assert_eq!(a.findings.len(), 1);
                assert_eq!(a.findings[0].code, Code::ModuleTooLarge);
                assert_eq!(
                    a.findings[0].message,
                    "module is 200000 bytes, limit 199999"
                );
                // The same finding as analysing the bytes in memory.
                let policy = policy::Policies::builtin().unwrap().runner;
                let whole = crate::analyze_with(&content, &policy, &limits(199_999));
                assert_eq!(whole.findings[0], a.findings[0]);
                assert_eq!(whole.facts.module_digest, a.facts.module_digest);
            }
            other => panic!("one byte over is too large: {other:?}"),
        }
        assert!(read_module_with(&dir.join("absent.wasm"), &limits(10)).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
