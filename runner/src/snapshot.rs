//! An optional read-only snapshot directory and its content digest.

use std::path::{Path, PathBuf};

use cap_std::ambient_authority;
use cap_std::fs::Dir;
use sha2::{Digest, Sha256};

use crate::RunnerError;

/// A directory granted to the guest read-only at `/snapshot`, with the digest of its content.
///
/// The digest covers every entry's relative path, kind and (for files) bytes, in name order;
/// it is computed once, by [`Snapshot::open`], and recorded in every report that used it.
/// What a guest can still do: list and read it, if the policy allows the WASI functions; it
/// can never create, write, rename or delete anything in it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Snapshot {
    path: PathBuf,
    digest: policy::Digest,
}

impl Snapshot {
    /// Opens `path` and computes its content digest.
    pub fn open(path: &Path) -> Result<Snapshot, RunnerError> {
        let err = |e: std::io::Error| RunnerError::Snapshot {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let dir = Dir::open_ambient_dir(path, ambient_authority()).map_err(err)?;
        let mut h = Sha256::new();
        h.update(b"airlock-snapshot/v1\n");
        walk(&dir, "", &mut h).map_err(err)?;
        Ok(Snapshot {
            path: path.to_owned(),
            digest: policy::Digest::finish(h),
        })
    }

    /// `sha256:<hex>` of the content.
    pub fn digest(&self) -> policy::Digest {
        self.digest
    }

    /// The host directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn walk(dir: &Dir, prefix: &str, h: &mut Sha256) -> std::io::Result<()> {
    let mut names = Vec::new();
    for entry in dir.entries()? {
        let entry = entry?;
        names.push((
            entry.file_name().to_string_lossy().into_owned(),
            entry.file_type()?,
        ));
    }
    names.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, ty) in names {
        let rel = format!("{prefix}{name}");
        if ty.is_dir() {
            h.update(format!("D {rel}\n").as_bytes());
            let sub = dir.open_dir(&name)?;
            walk(&sub, &format!("{rel}/"), h)?;
        } else if ty.is_file() {
            let bytes = dir.read(&name)?;
            h.update(format!("F {rel} {}\n", bytes.len()).as_bytes());
            h.update(&bytes);
        } else {
            h.update(format!("O {rel}\n").as_bytes());
        }
    }
    Ok(())
}
