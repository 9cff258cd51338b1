//! Files on disk: written whole or not at all, and the advisory lock of a run.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

/// The folder a file sits in (`.` for a bare name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn file_name(path: &Path) -> io::Result<String> {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{}: not a file path", path.display()),
            )
        })
}

/// `.{name}.` + 6 random characters + `.tmp`: the temporary files of `name`.
const TMP_RANDOM_CHARS: usize = 6;
const TMP_SUFFIX: &str = ".tmp";

/// `bytes` into a temporary file beside `path`, synced, renamed over `path`, then the
/// folder synced: readers (and a machine that loses power) see the old file or the new
/// one, never part of one. On any error the temporary file is removed and `path` is
/// as it was. Missing folders on the way are made first (`--out runs/ac/policy.json`
/// on a fresh clone).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomically_with(path, |f| f.write_all(bytes))
}

/// [`write_atomically`] with the contents written by `write`.
pub fn write_atomically_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> io::Result<()>,
) -> io::Result<()> {
    let dir = folder_of(path);
    std::fs::create_dir_all(&dir)?;
    let prefix = format!(".{}.", file_name(path)?);
    let mut builder = tempfile::Builder::new();
    builder
        .prefix(&prefix)
        .suffix(TMP_SUFFIX)
        .rand_bytes(TMP_RANDOM_CHARS);
    // tempfile's default is 0600; a policy is as readable as any file the user makes
    // (0666 less the umask, as File::create gives).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut tmp = builder.tempfile_in(&dir)?;
    write(tmp.as_file_mut())?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    sync_folder(&dir);
    Ok(())
}

/// Makes the rename itself durable. Best effort: some filesystems refuse to sync a
/// folder, and the file is complete either way.
fn sync_folder(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

/// Removes the temporary files [`write_atomically`] left for `target` when a process
/// was killed mid-write. Only for a caller that holds the lock on `target`'s run: no
/// other writer of `target` can be mid-write then.
pub fn remove_stale_temporaries(target: &Path) -> io::Result<usize> {
    let prefix = format!(".{}.", file_name(target)?);
    let mut removed = 0;
    for entry in std::fs::read_dir(folder_of(target))? {
        let entry = entry?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let is_ours = name
            .strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(TMP_SUFFIX))
            .is_some_and(|r| {
                r.len() == TMP_RANDOM_CHARS && r.bytes().all(|b| b.is_ascii_alphanumeric())
            });
        if is_ours && entry.file_type()?.is_file() {
            std::fs::remove_file(entry.path())?;
            removed += 1;
        }
    }
    Ok(removed)
}

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "{}: another training run{} writes this --out (wait for it, or pick another --out)",
        path.display(),
        holder.map_or(String::new(), |pid| format!(" (process {pid})"))
    )]
    Held { path: PathBuf, holder: Option<u32> },
    #[error("cannot lock {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
}

/// An exclusive advisory lock (`flock` on Unix, `LockFileEx` on Windows) on a lock
/// file, held until dropped; the operating system drops it with the process, however
/// the process ends, so a crash never leaves a run locked. The file stays (removing it
/// would let a third process lock a new file while a second still holds the old one)
/// and holds the holder's process id, for the message of a run that finds it held.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    _file: File,
}

impl RunLock {
    /// Takes the lock or fails at once ([`LockError::Held`]): a second run on the same
    /// files is a mistake to report, not to wait for.
    pub fn acquire(path: &Path) -> Result<RunLock, LockError> {
        let io_error = |source| LockError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io_error)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut text = String::new();
                let holder = file
                    .read_to_string(&mut text)
                    .ok()
                    .and_then(|_| text.trim().parse().ok());
                return Err(LockError::Held {
                    path: path.to_path_buf(),
                    holder,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_error(e)),
        }
        // The holder's id is for the message of a run that finds the lock held, no
        // more: on a full disk it cannot be written, and the lock holds all the same.
        let _ = file
            .set_len(0)
            .and_then(|()| writeln!(file, "{}", std::process::id()));
        Ok(RunLock {
            path: path.to_path_buf(),
            _file: file,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.json");
        write_atomically(&path, b"old").unwrap();
        let e = write_atomically_with(&path, |f| {
            f.write_all(b"half of the n")?;
            Err(io::Error::from_raw_os_error(28)) // ENOSPC
        })
        .unwrap_err();
        assert_eq!(e.raw_os_error(), Some(28));
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["p.json"]);
    }

    #[cfg(unix)]
    #[test]
    fn the_file_is_as_readable_as_file_create_makes_it() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let (ours, theirs) = (dir.path().join("a"), dir.path().join("b"));
        write_atomically(&ours, b"x").unwrap();
        File::create(&theirs).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode();
        assert_eq!(mode(&ours), mode(&theirs));
    }

    #[test]
    fn stale_temporaries_of_the_target_only_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("p.json");
        for name in [
            ".p.json.aB3xY9.tmp",
            ".p.json.ckpt.aB3xY9.tmp",
            ".p.json.x.tmp",
            "p.json",
        ] {
            std::fs::write(dir.path().join(name), "").unwrap();
        }
        assert_eq!(remove_stale_temporaries(&target).unwrap(), 1);
        let mut left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        assert_eq!(left, [".p.json.ckpt.aB3xY9.tmp", ".p.json.x.tmp", "p.json"]);
    }

    #[test]
    fn a_held_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.json.lock");
        let lock = RunLock::acquire(&path).unwrap();
        match RunLock::acquire(&path) {
            Err(LockError::Held { holder, .. }) => assert_eq!(holder, Some(std::process::id())),
            other => panic!("expected Held, got {other:?}"),
        }
        drop(lock);
        RunLock::acquire(&path).unwrap();
    }
}
