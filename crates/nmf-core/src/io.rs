//! Writing files so that a killed run never leaves a half file that looks whole.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Writes `path` through `write`: the bytes go to a temporary file beside it, which is
/// renamed over `path` only once everything was written and flushed. On error the
/// temporary file is removed and `path` is untouched.
pub fn write_atomically<F>(path: &Path, write: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let io_err = |source| Error::Io {
        path: path.to_path_buf(),
        error: source,
    };
    let tmp = temporary_name(path);
    let result = (|| {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io_err)
}

/// The name of the lock file [`lock_dir`] holds in an output directory.
pub const LOCK: &str = ".nmf.lock";

/// Locks on an output directory, held while one run writes into it; they are released
/// when dropped or when the process ends, however it ends.
#[derive(Debug)]
pub struct DirLock {
    _files: Vec<File>,
}

/// Locks `dir` (created if needed) for one writer: a second run into the same directory
/// gets [`Error::Busy`] at once instead of interleaving its files with the first's.
pub fn lock_dir(dir: &Path) -> Result<DirLock> {
    Ok(DirLock {
        _files: vec![lock_file(dir, LOCK, false)?],
    })
}

/// Locks one part of `dir` (a shard of a run): `dir` shared with the other parts, the
/// part (lock file `.nmf.{part}.lock`) for this writer alone; a [`lock_dir`] writer
/// excludes them all.
pub fn lock_dir_part(dir: &Path, part: &str) -> Result<DirLock> {
    Ok(DirLock {
        _files: vec![
            lock_file(dir, LOCK, true)?,
            lock_file(dir, &format!(".nmf.{part}.lock"), false)?,
        ],
    })
}

fn lock_file(dir: &Path, name: &str, shared: bool) -> Result<File> {
    let path = dir.join(name);
    let io_err = |error| Error::Io {
        path: path.clone(),
        error,
    };
    std::fs::create_dir_all(dir).map_err(|error| Error::Io {
        path: dir.to_path_buf(),
        error,
    })?;
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(io_err)?;
    let locked = if shared {
        file.try_lock_shared()
    } else {
        file.try_lock()
    };
    match locked {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(Error::Busy {
            path: dir.to_path_buf(),
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(e)),
    }
}

fn temporary_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_locked_directory_is_busy_until_released() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let held = lock_dir(&out).unwrap();
        let err = lock_dir(&out).unwrap_err();
        assert!(matches!(err, Error::Busy { .. }), "{err}");
        assert!(err.to_string().contains("another"), "{err}");
        drop(held);
        // Parts (shards) lock beside each other, not beside the whole or themselves.
        let a = lock_dir_part(&out, "shard-0-of-2").unwrap();
        let _b = lock_dir_part(&out, "shard-1-of-2").unwrap();
        assert!(matches!(
            lock_dir_part(&out, "shard-0-of-2"),
            Err(Error::Busy { .. })
        ));
        assert!(matches!(lock_dir(&out), Err(Error::Busy { .. })));
        drop(a);
        drop(_b);
        lock_dir(&out).unwrap();
    }

    #[test]
    fn failed_write_leaves_target_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        std::fs::write(&path, b"old").unwrap();
        let r = write_atomically(&path, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_atomically(&path, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
    }
}
