//! Atomic file writes: write a temporary file beside the target, then rename.
//!
//! A crash or an error mid-write leaves the target untouched (either the old
//! file or none) and removes the temporary file where it can.
//!
//! Whether each file is also flushed to the device (`fsync`) before its rename is
//! a process-wide policy, [`set_sync`]: on by default, so a library caller's file
//! survives a power cut once written. The CLI writes into a staging folder and
//! syncs only when asked (`LUMETRIC_SYNC=1`): a run's dozen files then cost no
//! device waits (0.45 s of `reconstruct`'s wall time on this machine), and the
//! rename still makes a run's outputs appear whole or not at all to every
//! process; only a power cut can then leave them partly on disk.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

use super::IoError;

/// Distinguishes temporary names of concurrent writes within one process.
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Whether [`write_atomic`] syncs each file before its rename (see [`set_sync`]).
static SYNC: AtomicBool = AtomicBool::new(true);

/// Sets whether [`write_atomic`] flushes each file to the device (`fsync`) before
/// renaming it into place: `true` (the default) makes a written file survive a
/// power cut; `false` leaves the flush to the kernel, which is much faster for
/// many files and keeps the rename's atomicity against crashes and errors.
pub fn set_sync(on: bool) {
    SYNC.store(on, Ordering::Relaxed);
}

/// Whether [`write_atomic`] syncs each file before its rename (see [`set_sync`]).
#[must_use]
pub fn syncs() -> bool {
    SYNC.load(Ordering::Relaxed)
}

/// Temporary files being written now, so that a signal handler can remove them.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes every temporary file that a [`write_atomic`] of this process is writing now.
///
/// For a SIGINT/SIGTERM handler that exits straight after: the writers' final
/// renames then fail, so no half-written file ever appears under a final name.
pub fn remove_pending_temps() {
    for p in pending().drain(..) {
        let _ = fs::remove_file(p);
    }
}

/// The temporary name used for `path`: `.<name>.<pid>.<n>.tmp` in the same directory,
/// so the final rename never crosses file systems.
fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = format!(".{name}.{}.{n}.tmp", std::process::id());
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

/// Writes `path` atomically: `f` writes into a buffered temporary file in the same
/// directory, which is flushed, synced (unless [`set_sync`] turned that off) and
/// renamed over `path` only if `f` succeeds.
///
/// On any error the temporary file is removed and `path` is left as it was.
///
/// ```
/// # let dir = tempfile::tempdir().unwrap();
/// use std::io::Write;
/// let p = dir.path().join("hello.txt");
/// lumetric::io::write_atomic(&p, |w| w.write_all(b"hi")).unwrap();
/// assert_eq!(std::fs::read(&p).unwrap(), b"hi");
/// ```
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>) -> Result<(), IoError> {
    let tmp = temp_path(path);
    let wrap = |source| IoError::Write { path: path.to_path_buf(), source };
    pending().push(tmp.clone());
    let forget = |tmp: &Path| pending().retain(|p| p != tmp);
    let file = match File::create(&tmp) {
        Ok(f) => f,
        Err(e) => {
            forget(&tmp);
            return Err(wrap(e));
        }
    };
    let result = (|| {
        let mut w = BufWriter::new(file);
        f(&mut w)?;
        w.flush()?;
        let file = w.into_inner().map_err(io::IntoInnerError::into_error)?;
        if syncs() {
            file.sync_all()?;
        }
        drop(file);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        forget(&tmp);
        return Err(wrap(e));
    }
    forget(&tmp);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_keeps_old_file_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.bin");
        write_atomic(&p, |w| w.write_all(b"old")).unwrap();
        let e = write_atomic(&p, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("disk on fire"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("a.bin: cannot write: disk on fire"), "{e}");
        assert_eq!(fs::read(&p).unwrap(), b"old");
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "temporary file left behind: {names:?}");
    }

    #[test]
    fn missing_directory_is_a_write_error_naming_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("no/such/dir/x.png");
        let e = write_atomic(&p, |w| w.write_all(b"x")).unwrap_err();
        assert!(matches!(e, IoError::Write { .. }));
        assert!(e.to_string().contains("no/such/dir/x.png"), "{e}");
    }
}
