//! Durable writes: a file is replaced atomically (a temp file beside it, fsync, rename, then the
//! directory synced), so a crash leaves the old file or the new one, never half of either. The
//! policy, checkpoints, metrics, goal snapshots and the binary's config and scripts are written
//! this way.

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` via a temp file in the same directory, fsync and rename. On failure
/// the temp file is removed (a full disk keeps no half-written copy) and `path` is unchanged.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let temporary = write_temporary(path, bytes)?;
    if let Err(error) = std::fs::rename(&temporary, path) {
        let _ = std::fs::remove_file(&temporary);
        return Err(error);
    }
    sync_directory(path);
    Ok(())
}

/// Writes and fsyncs `bytes` into `.<name>.tmp` beside `path`, returning its path; on failure
/// removes it.
pub fn write_temporary(path: &Path, bytes: &[u8]) -> std::io::Result<std::path::PathBuf> {
    write_temporary_with(path, |temporary| {
        std::fs::File::create(temporary)?.write_all(bytes)
    })
}

/// [`write_temporary`] with the file's contents written by `write`, which gets the temporary
/// path to create; the file is fsynced after it returns.
pub fn write_temporary_with(
    path: &Path,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> std::io::Result<std::path::PathBuf> {
    let directory = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file_name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("path has no file name"))?;
    let temporary = directory.join(format!(".{}.tmp", file_name.to_string_lossy()));
    let written = write(&temporary).and_then(|()| std::fs::File::open(&temporary)?.sync_all());
    match written {
        Ok(()) => Ok(temporary),
        Err(error) => {
            let _ = std::fs::remove_file(&temporary);
            Err(error)
        }
    }
}

/// Persists renames in `path`'s directory; not all filesystems allow fsync on a directory.
pub fn sync_directory(path: &Path) {
    let directory = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if let Ok(dir) = std::fs::File::open(directory) {
        let _ = dir.sync_all();
    }
}
