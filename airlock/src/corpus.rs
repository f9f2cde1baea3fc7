//! The default corpus: `corpus/…` in the current directory when it is there, else the copy
//! built into the binary (`build.rs`), so `cargo install --path airlock` gives a binary whose
//! `submit` and `demo` work from any directory. The gates read a directory, so the built-in
//! copy is written to a temporary directory that lives as long as the [`Located`] value.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

include!(concat!(env!("OUT_DIR"), "/corpus.rs"));

/// A default corpus directory and where it came from.
#[derive(Debug)]
pub enum Located {
    /// A directory on disk (given, or `relative` under the current directory).
    Dir(PathBuf),
    /// The built-in copy, written under a temporary directory (removed on drop).
    BuiltIn {
        _dir: tempfile::TempDir,
        path: PathBuf,
        relative: String,
        files: usize,
    },
}

impl Located {
    /// The directory to read.
    pub fn path(&self) -> &Path {
        match self {
            Located::Dir(p) => p,
            Located::BuiltIn { path, .. } => path,
        }
    }

    /// What to print for it: the path, or `built-in corpus/held-out (N files)`.
    pub fn describe(&self) -> String {
        match self {
            Located::Dir(p) => p.display().to_string(),
            Located::BuiltIn {
                relative, files, ..
            } => format!("built-in {relative} ({files} files)"),
        }
    }
}

/// `relative` (`corpus`, `corpus/held-out` or `corpus/counterexamples`) here when it is a
/// directory, else the built-in copy of it. `flag` names the option that overrides it, for the
/// error when this binary has no built-in copy.
pub fn default_dir(relative: &str, flag: &str) -> anyhow::Result<Located> {
    let here = Path::new(relative);
    if here.is_dir() {
        return Ok(Located::Dir(here.to_path_buf()));
    }
    built_in(relative, flag)
}

/// The built-in copy of `relative` written to a fresh temporary directory.
pub fn built_in(relative: &str, flag: &str) -> anyhow::Result<Located> {
    let within = |dir: &str| {
        dir == relative
            || dir
                .strip_prefix(relative)
                .is_some_and(|rest| rest.starts_with('/'))
    };
    let tables: Vec<&Dir> = BUILT_IN.iter().filter(|(dir, _)| within(dir)).collect();
    let files: usize = tables.iter().map(|(_, f)| f.len()).sum();
    if files == 0 {
        bail!(
            "no `{relative}` in the current directory and none built into this binary: give {flag}"
        );
    }
    let tmp = tempfile::Builder::new()
        .prefix("airlock-corpus-")
        .tempdir()
        .context("cannot create a temporary directory for the built-in corpus")?;
    for (dir, entries) in tables {
        let target = tmp.path().join(dir);
        std::fs::create_dir_all(&target)
            .with_context(|| format!("cannot create `{}`", target.display()))?;
        for (name, bytes) in *entries {
            let p = target.join(name);
            std::fs::write(&p, bytes).with_context(|| format!("cannot write `{}`", p.display()))?;
        }
    }
    let path = tmp.path().join(relative);
    Ok(Located::BuiltIn {
        _dir: tmp,
        path,
        relative: relative.to_owned(),
        files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The built-in copy is byte for byte the checkout's corpus, file for file.
    #[test]
    fn the_built_in_corpus_is_the_checkouts() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let all = built_in("corpus", "--corpus DIR").unwrap();
        for dir in ["corpus/held-out", "corpus/counterexamples"] {
            let mut on_disk: Vec<(String, Vec<u8>)> = std::fs::read_dir(root.join(dir))
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|e| e == "json"))
                .map(|p| {
                    (
                        p.file_name().unwrap().to_string_lossy().into_owned(),
                        std::fs::read(&p).unwrap(),
                    )
                })
                .collect();
            on_disk.sort();
            assert!(on_disk.len() >= 4, "{dir}");
            let written = all.path().join(dir.trim_start_matches("corpus/"));
            let mut copy: Vec<(String, Vec<u8>)> = std::fs::read_dir(&written)
                .unwrap()
                .map(|e| e.unwrap().path())
                .map(|p| {
                    (
                        p.file_name().unwrap().to_string_lossy().into_owned(),
                        std::fs::read(&p).unwrap(),
                    )
                })
                .collect();
            copy.sort();
            assert_eq!(copy, on_disk, "{dir}");
        }
        let held = built_in("corpus/held-out", "--corpus DIR").unwrap();
        assert!(held.describe().starts_with("built-in corpus/held-out ("));
        assert!(held.path().join("ho-001-success-full.json").is_file());
        let tmp = held.path().to_owned();
        drop(held);
        assert!(
            !tmp.exists(),
            "the temporary copy is removed with the value"
        );
        let e = built_in("corpus/nowhere", "--corpus DIR")
            .unwrap_err()
            .to_string();
        assert!(e.ends_with("give --corpus DIR"), "{e}");
    }
}
