//! The one atomic file write of the store (blobs, `index.json`, keys, the registry): a
//! temporary name, fsync, rename into place, fsync of the directory. A leaf: it depends only
//! on [`crate::PromotionError`].

use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};

use cap_std::fs::{Dir, OpenOptions, OpenOptionsExt};

use crate::{PromotionError, io_err};

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `name` (a fixed name under `root`, `dir/file` at most one level down) atomically
/// with `mode`: a crash leaves the old file or the new one, never a part.
pub(crate) fn write_atomic(
    root: &Dir,
    name: &str,
    bytes: &[u8],
    mode: u32,
) -> Result<(), PromotionError> {
    let (dir_name, file_name) = name.rsplit_once('/').unwrap_or((".", name));
    let dir = root
        .open_dir(dir_name)
        .map_err(io_err(format!("cannot open `{dir_name}`")))?;
    let tmp = format!(
        ".tmp-{}-{}-{file_name}",
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    );
    let mut opts = OpenOptions::new();
    opts.write(true).create_new(true).mode(mode);
    let result = (|| {
        let mut f = dir.open_with(&tmp, &opts)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        dir.rename(&tmp, &dir, file_name)?;
        // The directory entry itself must reach the disk: fsync the directory.
        dir.open(".")?.sync_all()
    })();
    if result.is_err() {
        let _ = dir.remove_file(&tmp);
    }
    result.map_err(io_err(format!("cannot write `{name}`")))
}
