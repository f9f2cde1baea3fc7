//! `build-guests` and `repro`: every guest built to wasm with the build machine's paths
//! remapped, its imports checked against the runner policy, its digest printed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

use crate::prereq;
use crate::workspace::{Result, TARGET, cargo, default_target_dir, run, workspace_root};

/// One built guest.
pub(crate) struct Built {
    name: String,
    path: PathBuf,
    size: u64,
    sha256: String,
}

fn cargo_home() -> Result<PathBuf> {
    if let Some(h) = std::env::var_os("CARGO_HOME") {
        return Ok(PathBuf::from(h));
    }
    std::env::var_os("HOME")
        .map(|h| PathBuf::from(h).join(".cargo"))
        .ok_or_else(|| "neither CARGO_HOME nor HOME is set".to_owned())
}

/// Guest crates: `guests/<name>/` with a `Cargo.toml` and a `src/main.rs`, sorted by name.
fn guests(root: &Path) -> Result<Vec<String>> {
    let dir = root.join("guests");
    let mut names = Vec::new();
    let entries =
        std::fs::read_dir(&dir).map_err(|e| format!("cannot read `{}`: {e}", dir.display()))?;
    for entry in entries {
        let entry = entry.map_err(|e| format!("cannot read `{}`: {e}", dir.display()))?;
        let p = entry.path();
        if p.join("Cargo.toml").is_file()
            && p.join("src/main.rs").is_file()
            && let Some(name) = p.file_name().and_then(|n| n.to_str())
        {
            names.push(name.to_owned());
        }
    }
    names.sort();
    if names.is_empty() {
        return Err(format!("no guest crates under `{}`", dir.display()));
    }
    Ok(names)
}

fn remap(from: &Path, to: &str) -> String {
    format!("--remap-path-prefix={}={to}", from.display())
}

/// `cargo build --release --locked --target wasm32-wasip1` of every guest into `target_dir`.
fn build_into(root: &Path, target_dir: &Path) -> Result<Vec<Built>> {
    let names = guests(root)?;
    prereq::ensure_wasm_target(root)?;
    // rustc applies the last matching remapping: the target dir (which may lie inside the
    // workspace) goes last.
    let flags = [
        remap(&cargo_home()?, "/cargo"),
        remap(root, "/airlock"),
        remap(target_dir, "/target"),
    ];
    let mut cmd = Command::new(cargo());
    cmd.current_dir(root)
        .args([
            "build",
            "--release",
            "--locked",
            "--target",
            TARGET,
            "--target-dir",
        ])
        .arg(target_dir)
        .env("CARGO_ENCODED_RUSTFLAGS", flags.join("\u{1f}"))
        .env_remove("RUSTFLAGS");
    for n in &names {
        cmd.args(["-p", n]);
    }
    eprintln!(
        "xtask: building {} guests into {}",
        names.len(),
        target_dir.display()
    );
    run(&mut cmd)?;
    let allow = allowed_imports(root)?;
    let mut built = Vec::new();
    for name in names {
        let path = target_dir
            .join(TARGET)
            .join("release")
            .join(format!("{name}.wasm"));
        let bytes =
            std::fs::read(&path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
        let imports = wasm_imports(&bytes).map_err(|e| format!("`{name}.wasm`: {e}"))?;
        let forbidden: Vec<String> = imports
            .iter()
            .filter(|(m, f)| !(m == "wasi_snapshot_preview1" && allow.iter().any(|a| a == f)))
            .map(|(m, f)| format!("{m}::{f}"))
            .collect();
        if !forbidden.is_empty() {
            return Err(format!(
                "`{name}.wasm` imports what policies/runner.toml does not allow: {}",
                forbidden.join(", ")
            ));
        }
        built.push(Built {
            size: bytes.len() as u64,
            sha256: hex::encode(Sha256::digest(&bytes)),
            name,
            path,
        });
    }
    Ok(built)
}

fn allowed_imports(root: &Path) -> Result<Vec<String>> {
    let p = policy::Policies::load(&root.join("policies")).map_err(|e| format!("policies: {e}"))?;
    Ok(p.runner.imports.allowed().to_vec())
}

fn table(built: &[Built]) -> String {
    let w = built.iter().map(|b| b.name.len()).max().unwrap_or(4).max(5);
    let mut s = format!("{:<w$}  {:>9}  sha256\n", "guest", "bytes");
    for b in built {
        let _ = writeln!(s, "{:<w$}  {:>9}  {}", b.name, b.size, b.sha256);
    }
    s
}

pub(crate) fn build_guests() -> Result<Vec<Built>> {
    let root = workspace_root()?;
    let target_dir = default_target_dir(&root)?;
    let built = build_into(&root, &target_dir)?;
    let out = root.join("guests").join("wasm");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create `{}`: {e}", out.display()))?;
    for b in &built {
        let dest = out.join(format!("{}.wasm", b.name));
        std::fs::copy(&b.path, &dest)
            .map_err(|e| format!("cannot copy to `{}`: {e}", dest.display()))?;
    }
    print!("{}", table(&built));
    println!(
        "modules: {}/{TARGET}/release/<name>.wasm, copied to guests/wasm/<name>.wasm",
        target_dir.display()
    );
    Ok(built)
}

pub(crate) fn repro() -> Result<()> {
    let root = workspace_root()?;
    let base = std::env::temp_dir();
    let dirs: Vec<PathBuf> = (1..=2)
        .map(|i| base.join(format!("airlock-repro-{}-{i}", std::process::id())))
        .collect();
    let result = (|| {
        let mut builds = Vec::new();
        for d in &dirs {
            if d.exists() {
                std::fs::remove_dir_all(d)
                    .map_err(|e| format!("cannot clear `{}`: {e}", d.display()))?;
            }
            builds.push(build_into(&root, d)?);
        }
        Ok::<_, String>(builds)
    })();
    for d in &dirs {
        let _ = std::fs::remove_dir_all(d);
    }
    let builds = result?;
    let (a, b) = match builds.as_slice() {
        [a, b] => (a, b),
        _ => return Err("expected two builds".to_owned()),
    };
    let w = a.iter().map(|x| x.name.len()).max().unwrap_or(4).max(5);
    println!(
        "{:<w$}  {:>9}  {:<64}  same",
        "guest", "bytes", "sha256 (build 1)"
    );
    let mut differ = Vec::new();
    for (x, y) in a.iter().zip(b) {
        let same = x.name == y.name && x.sha256 == y.sha256;
        println!(
            "{:<w$}  {:>9}  {}  {}",
            x.name,
            x.size,
            x.sha256,
            if same { "yes" } else { "NO" }
        );
        if !same {
            println!("{:<w$}  {:>9}  {}  (build 2)", y.name, y.size, y.sha256);
            differ.push(x.name.clone());
        }
    }
    if a.len() != b.len() {
        return Err("the two builds produced different guest sets".to_owned());
    }
    if differ.is_empty() {
        println!(
            "repro: {} guests, two clean builds, identical digests",
            a.len()
        );
        Ok(())
    } else {
        Err(format!("not reproducible: {}", differ.join(", ")))
    }
}

/// The `(module, name)` of every import of a wasm module (just enough of the binary format).
fn wasm_imports(bytes: &[u8]) -> Result<Vec<(String, String)>> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(8)? != b"\0asm\x01\0\0\0" {
        return Err("not a wasm core module".to_owned());
    }
    let mut imports = Vec::new();
    while r.at < bytes.len() {
        let id = r.byte()?;
        let len = r.leb()? as usize;
        let body = r.take(len)?;
        if id != 2 {
            continue;
        }
        let mut s = Reader { bytes: body, at: 0 };
        for _ in 0..s.leb()? {
            let module = s.name()?;
            let field = s.name()?;
            match s.byte()? {
                0 => {
                    s.leb()?;
                }
                1 => {
                    s.byte()?;
                    s.limits()?;
                }
                2 => s.limits()?,
                3 => {
                    s.byte()?;
                    s.byte()?;
                }
                4 => {
                    s.byte()?;
                    s.leb()?;
                }
                k => return Err(format!("unknown import kind {k}")),
            }
            imports.push((module, field));
        }
    }
    Ok(imports)
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let s = self
            .bytes
            .get(self.at..self.at.saturating_add(n))
            .ok_or_else(|| "truncated module".to_owned())?;
        self.at += n;
        Ok(s)
    }

    fn byte(&mut self) -> Result<u8> {
        self.take(1).map(|b| b[0])
    }

    fn leb(&mut self) -> Result<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.byte()?;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("bad LEB128".to_owned())
    }

    fn name(&mut self) -> Result<String> {
        let n = self.leb()? as usize;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "non-UTF-8 name".to_owned())
    }

    fn limits(&mut self) -> Result<()> {
        let flags = self.byte()?;
        self.leb()?;
        if flags & 1 != 0 {
            self.leb()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_imports_of_a_hand_made_module() {
        // (module (import "wasi_snapshot_preview1" "fd_write" (func (type 0)))
        //         (import "env" "mem" (memory 1 2)))
        let mut m = b"\0asm\x01\0\0\0".to_vec();
        m.extend([1, 4, 1, 0x60, 0, 0]); // type section: one () -> ()
        let mut imp = vec![2];
        imp.push(22);
        imp.extend(b"wasi_snapshot_preview1");
        imp.push(8);
        imp.extend(b"fd_write");
        imp.extend([0, 0]);
        imp.push(3);
        imp.extend(b"env");
        imp.push(3);
        imp.extend(b"mem");
        imp.extend([2, 1, 1, 2]);
        m.extend([2, imp.len() as u8]);
        m.extend(imp);
        let got = wasm_imports(&m).unwrap();
        assert_eq!(
            got,
            vec![
                ("wasi_snapshot_preview1".to_owned(), "fd_write".to_owned()),
                ("env".to_owned(), "mem".to_owned())
            ]
        );
        assert!(wasm_imports(b"\0asm\x02\0\0\0").is_err());
        assert!(wasm_imports(&m[..m.len() - 3]).is_err());
    }
}
