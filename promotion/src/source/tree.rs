//! The private copy of a submitted crate: regular files only, opened without following a final
//! symlink and without blocking (a FIFO or device is refused, never opened for a read that
//! waits), read with a bound before any size limit, digested path by path.

use std::io::Read;
use std::path::{Path, PathBuf};

use cap_std::ambient_authority;
use cap_std::fs::{Dir, OpenOptions, OpenOptionsExt};

use crate::PromotionError;
use crate::receipt::{GateFinding, GateRun};
use policy::Digest;

use super::SourcePolicy;

/// What [`copy_tree`] copied.
pub(crate) struct Tree {
    pub files: u64,
    pub bytes: u64,
    /// sha256 over every relative path and file content.
    pub digest: Digest,
    /// Every copied file, relative to the copy, sorted.
    pub paths: Vec<String>,
}

fn flags(follow: bool) -> i32 {
    let mut f = rustix::fs::OFlags::NONBLOCK;
    if !follow {
        f |= rustix::fs::OFlags::NOFOLLOW;
    }
    // The flag bits fit an `i32` (the `open(2)` flags argument).
    i32::try_from(f.bits()).unwrap_or(0)
}

/// Reads the file at `path` (an ambient path, symlinks followed): it must be a regular file,
/// opened without blocking, and is read to at most `limit` bytes (an error past that). Used for
/// every file a user names (policies, keys) so a FIFO, a device or a sparse giant costs nothing.
pub fn read_bounded(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(flags(true))
        .open(path)?;
    let meta = f.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::other("not a regular file"));
    }
    read_capped(f, limit)
}

/// At most `limit` bytes of `f`; an error when it holds more.
fn read_capped(f: impl Read, limit: u64) -> std::io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    f.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::other(format!("larger than {limit} bytes")));
    }
    Ok(bytes)
}

/// Copies the crate at `from` into `to` (regular files only, `target/` and `.git/` skipped),
/// recording refusals in `g`. The digest covers every relative path and file content.
pub(crate) fn copy_tree(
    from: &Path,
    to: &Path,
    policy: &SourcePolicy,
    g: &mut GateRun,
) -> Result<Tree, PromotionError> {
    let host = |what: String| move |source| PromotionError::Io { what, source };
    let root_path = from
        .canonicalize()
        .map_err(host(format!("cannot read `{}`", from.display())))?;
    let root = Dir::open_ambient_dir(&root_path, ambient_authority())
        .map_err(host(format!("cannot read `{}`", from.display())))?;
    let mut no_follow = OpenOptions::new();
    no_follow.read(true).custom_flags(flags(false));
    let mut follow = OpenOptions::new();
    follow.read(true).custom_flags(flags(true));
    let mut entries: Vec<(String, Vec<u8>)> = Vec::new();
    let mut stack = vec![PathBuf::new()];
    let mut bytes = 0u64;
    let mut too_large = false;
    while let Some(rel) = stack.pop() {
        let shown_dir = if rel.as_os_str().is_empty() {
            ".".to_owned()
        } else {
            rel.display().to_string()
        };
        let mut list: Vec<_> = root
            .read_dir(if rel.as_os_str().is_empty() {
                Path::new(".")
            } else {
                &rel
            })
            .map_err(host(format!("cannot read `{shown_dir}`")))?
            .flatten()
            .collect();
        list.sort_by_key(|e| e.file_name());
        for e in list {
            let name = e.file_name();
            let rel_path = rel.join(&name);
            let shown = rel_path.display().to_string();
            let Ok(ft) = e.file_type() else { continue };
            let top = rel.as_os_str().is_empty();
            if top && (name == "target" || name == ".git") {
                continue;
            }
            if top && name == ".cargo" {
                g.finding(GateFinding::reject(
                    "cargo-config",
                    format!("`{shown}` would configure cargo for this build"),
                ));
                continue;
            }
            if top && (name == "rust-toolchain" || name == "rust-toolchain.toml") {
                g.finding(GateFinding::reject(
                    "toolchain-override",
                    format!("`{shown}` would choose the toolchain"),
                ));
                continue;
            }
            let opened = if ft.is_symlink() {
                match root_path.join(&rel_path).canonicalize() {
                    Ok(t) if t.starts_with(&root_path) => {
                        if t.is_dir() {
                            g.finding(GateFinding::reject(
                                "symlinked-directory",
                                format!("`{shown}` points to a directory"),
                            ));
                            continue;
                        }
                    }
                    _ => {
                        g.finding(GateFinding::reject(
                            "symlink-outside-crate",
                            format!("`{shown}` points outside the crate"),
                        ));
                        continue;
                    }
                }
                // Followed inside the crate only (cap-std refuses a path that leaves it).
                root.open_with(&rel_path, &follow)
            } else if ft.is_dir() {
                stack.push(rel_path);
                continue;
            } else if ft.is_file() {
                root.open_with(&rel_path, &no_follow)
            } else {
                g.finding(GateFinding::reject(
                    "special-file",
                    format!("`{shown}` is not a regular file (a FIFO, socket or device)"),
                ));
                continue;
            };
            let f = match opened {
                Ok(f) => f,
                Err(e) => {
                    g.finding(GateFinding::reject(
                        "symlink-outside-crate",
                        format!("`{shown}` cannot be opened inside the crate: {e}"),
                    ));
                    continue;
                }
            };
            let is_file = f
                .metadata()
                .map_err(host(format!("cannot read `{shown}`")))?
                .is_file();
            if !is_file {
                g.finding(GateFinding::reject(
                    "special-file",
                    format!("`{shown}` is not a regular file (a FIFO, socket or device)"),
                ));
                continue;
            }
            let room = policy.max_bytes.saturating_sub(bytes);
            let mut content = Vec::new();
            f.take(room.saturating_add(1))
                .read_to_end(&mut content)
                .map_err(host(format!("cannot read `{shown}`")))?;
            bytes += content.len() as u64;
            if bytes > policy.max_bytes || entries.len() >= policy.max_files {
                too_large = true;
                break;
            }
            entries.push((rel_path.to_string_lossy().into_owned(), content));
        }
        if too_large {
            break;
        }
    }
    if too_large {
        g.finding(GateFinding::reject(
            "source-too-large",
            format!(
                "more than {} files or {} bytes",
                policy.max_files, policy.max_bytes
            ),
        ));
    }
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    let mut h = Vec::new();
    for (rel, content) in &entries {
        let target = to.join(rel);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent)
                .map_err(host(format!("cannot create `{}`", parent.display())))?;
        }
        std::fs::write(&target, content)
            .map_err(host(format!("cannot write `{}`", target.display())))?;
        h.extend_from_slice(rel.as_bytes());
        h.push(0);
        h.extend_from_slice(Digest::of(content).to_string().as_bytes());
        h.push(b'\n');
    }
    std::fs::create_dir_all(to).map_err(host(format!("cannot create `{}`", to.display())))?;
    Ok(Tree {
        files: entries.len() as u64,
        bytes: bytes.min(policy.max_bytes.saturating_add(1)),
        digest: Digest::of(&h),
        paths: entries.into_iter().map(|(rel, _)| rel).collect(),
    })
}
