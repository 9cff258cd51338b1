//! Files on disk: written whole or not at all, and the advisory lock of a run.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use tempfile::NamedTempFile;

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

/// Temporary files are `.{name}.{random}.tmp`, the random part 6 characters here and 8
/// from Python's `tempfile.mkstemp` (the scripts' writer, `f8stall._atomic`).
const TMP_RANDOM_CHARS: usize = 6;
const TMP_SUFFIX: &str = ".tmp";
/// The longest file name most filesystems take (NAME_MAX), bytes.
pub const MAX_NAME_BYTES: usize = 255;
/// A temporary file of ours untouched this long belongs to a writer that was killed.
pub const STALE_AFTER: Duration = Duration::from_secs(15 * 60);

/// Whether `name` is one of our temporary files (of any target).
fn is_our_temporary(name: &str) -> bool {
    let Some(rest) = name
        .strip_prefix('.')
        .and_then(|r| r.strip_suffix(TMP_SUFFIX))
    else {
        return false;
    };
    match rest.rsplit_once('.') {
        Some((target, random)) => {
            !target.is_empty()
                && (6..=8).contains(&random.len())
                && random
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_')
        }
        None => false,
    }
}

/// `.{name}.`, the name cut (at a character boundary) so that the whole temporary name
/// fits in [`MAX_NAME_BYTES`]: a target of 250 characters is still writable.
fn temp_prefix(name: &str) -> String {
    let room = MAX_NAME_BYTES - 2 - 8 - TMP_SUFFIX.len();
    let mut end = name.len().min(room);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!(".{}.", &name[..end])
}

/// A new temporary file in `dir`, created exclusively (`O_EXCL`: a file or symlink
/// planted at the name is never opened, another random name is tried) and as readable
/// as `File::create` would make it.
fn create_temp(dir: &Path, name: &str, random_chars: usize) -> io::Result<NamedTempFile> {
    let prefix = temp_prefix(name);
    let mut builder = tempfile::Builder::new();
    builder
        .prefix(&prefix)
        .suffix(TMP_SUFFIX)
        .rand_bytes(random_chars);
    // tempfile's default is 0600; a policy is as readable as any file the user makes
    // (0666 less the umask).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    builder.tempfile_in(dir)
}

/// Refuses a target that exists and is not a regular file: renaming over a symlink, a
/// device node (`--out /dev/full`) or a folder would replace it, not write to it.
pub fn check_target(path: &Path) -> io::Result<()> {
    let kind = match std::fs::symlink_metadata(path) {
        // Not there (a file on the way: making the folder names it).
        Err(e)
            if matches!(
                e.kind(),
                io::ErrorKind::NotFound | io::ErrorKind::NotADirectory
            ) =>
        {
            return Ok(())
        }
        Err(e) => return Err(e),
        Ok(m) if m.file_type().is_file() => return Ok(()),
        Ok(m) if m.file_type().is_symlink() => "a symbolic link",
        Ok(m) if m.is_dir() => "a folder",
        Ok(_) => "a device, socket or pipe",
    };
    Err(io::Error::new(
        io::ErrorKind::AlreadyExists,
        format!(
            "{} exists and is {kind}, not a regular file: not replaced",
            path.display()
        ),
    ))
}

/// `bytes` into a temporary file beside `path`, synced, renamed over `path`, then the
/// folder synced: readers (and a machine that loses power) see the old file or the new
/// one, never part of one. On any error the temporary file is removed and `path` is
/// as it was. Missing folders on the way are made first (`--out runs/ac/policy.json`
/// on a fresh clone); temporary files of killed writers in the folder are removed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomically_with(path, |f| f.write_all(bytes))
}

/// [`write_atomically`] with the contents written by `write`.
pub fn write_atomically_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> io::Result<()>,
) -> io::Result<()> {
    let dir = folder_of(path);
    let name = file_name(path)?;
    make_folder(&dir)?;
    check_target(path)?;
    // Best effort: a leftover that cannot be removed does not stop this write.
    let _ = remove_stale_temporaries(&dir, STALE_AFTER);
    let mut tmp = create_temp(&dir, &name, TMP_RANDOM_CHARS)?;
    write(tmp.as_file_mut())?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    sync_folder(&dir);
    Ok(())
}

/// `create_dir_all`, with a file on the way named as such (its own message is "File
/// exists").
pub fn make_folder(dir: &Path) -> io::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| {
        let blocker = dir
            .ancestors()
            .find(|a| std::fs::symlink_metadata(a).is_ok_and(|m| !m.is_dir() && !a.is_dir()));
        match blocker {
            Some(file) => io::Error::new(
                e.kind(),
                format!(
                    "cannot make the folder {}: {} is a file",
                    dir.display(),
                    file.display()
                ),
            ),
            None => e,
        }
    })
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

/// Removes our temporary files in `dir` untouched for `min_age` or longer: a writer
/// that leaves one that long was killed.
pub fn remove_stale_temporaries(dir: &Path, min_age: Duration) -> io::Result<usize> {
    remove_temporaries_where(dir, |_, age| age >= min_age)
}

/// Removes every temporary file of `targets` (one folder) whatever its age: for a
/// caller that holds the lock on them, so no writer of theirs can be mid-write.
pub fn remove_temporaries_of(targets: &[&Path]) -> io::Result<usize> {
    let Some(first) = targets.first() else {
        return Ok(0);
    };
    let prefixes = targets
        .iter()
        .map(|t| file_name(t).map(|n| temp_prefix(&n)))
        .collect::<io::Result<Vec<_>>>()?;
    remove_temporaries_where(&folder_of(first), |name, _| {
        prefixes.iter().any(|p| {
            name.strip_prefix(p.as_str())
                .is_some_and(|rest| !rest.trim_end_matches(TMP_SUFFIX).contains('.'))
        })
    })
}

/// Our temporary files in `dir` that `remove(name, age)` picks, removed; one that its
/// writer renames or removes meanwhile is not an error.
fn remove_temporaries_where(
    dir: &Path,
    remove: impl Fn(&str, Duration) -> bool,
) -> io::Result<usize> {
    let now = SystemTime::now();
    let mut removed = 0;
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if !is_our_temporary(name) {
            continue;
        }
        let meta = match entry.metadata() {
            Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
            other => other?,
        };
        let age = meta
            .modified()
            .ok()
            .and_then(|m| now.duration_since(m).ok())
            .unwrap_or(Duration::ZERO);
        if meta.is_file() && remove(name, age) {
            match std::fs::remove_file(entry.path()) {
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                other => {
                    other?;
                    removed += 1;
                }
            }
        }
    }
    Ok(removed)
}

/// The text of `path`, refused past `max` bytes.
pub fn read_to_string_bounded(path: &Path, max: u64) -> io::Result<String> {
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(max + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > max {
        return Err(io::Error::new(
            io::ErrorKind::FileTooLarge,
            format!("larger than {max} bytes: not a file of ours"),
        ));
    }
    Ok(text)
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
    fn temporaries_are_removed_by_target_or_by_age() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("p.json");
        let planted = [
            ".p.json.aB3xY9.tmp",
            ".p.json.ckpt.aB3xY9.tmp",
            ".q.csv.ab3_y9z1.tmp",
            ".p.json.x.tmp",
            "p.json",
        ];
        for name in planted {
            std::fs::write(dir.path().join(name), "").unwrap();
        }
        assert_eq!(remove_temporaries_of(&[&target]).unwrap(), 1);
        // Fresh files of other targets stay: their writers may be mid-write.
        assert_eq!(
            remove_stale_temporaries(dir.path(), STALE_AFTER).unwrap(),
            0
        );
        let old = SystemTime::now() - 2 * STALE_AFTER;
        for name in [".q.csv.ab3_y9z1.tmp", ".p.json.x.tmp"] {
            let f = File::options()
                .write(true)
                .open(dir.path().join(name))
                .unwrap();
            f.set_modified(old).unwrap();
        }
        assert_eq!(
            remove_stale_temporaries(dir.path(), STALE_AFTER).unwrap(),
            1
        );
        let exists = |name: &str| dir.path().join(name).exists();
        assert!(!exists(".p.json.aB3xY9.tmp") && !exists(".q.csv.ab3_y9z1.tmp"));
        assert!(exists(".p.json.ckpt.aB3xY9.tmp") && exists(".p.json.x.tmp") && exists("p.json"));
    }

    /// A folder with a file an attacker would have us overwrite.
    fn with_victim() -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim");
        std::fs::write(&victim, "precious").unwrap();
        (dir, victim)
    }

    #[cfg(unix)]
    #[test]
    fn a_planted_symlink_at_a_temporary_name_is_never_followed() {
        let (dir, victim) = with_victim();
        let target = dir.path().join("p.csv");
        // The name the old writer used (its pid is predictable).
        let old_name = dir
            .path()
            .join(format!(".p.csv.tmp-{}", std::process::id()));
        std::os::unix::fs::symlink(&victim, &old_name).unwrap();
        write_atomically(&target, b"ours").unwrap();
        // With no random part the one name is taken: creation fails, nothing followed.
        let planted = dir.path().join(".p.csv..tmp");
        std::os::unix::fs::symlink(&victim, &planted).unwrap();
        let e = create_temp(dir.path(), "p.csv", 0).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::AlreadyExists, "{e}");
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        assert_eq!(std::fs::read(&target).unwrap(), b"ours");
    }

    #[cfg(unix)]
    #[test]
    fn a_target_that_is_not_a_regular_file_is_refused_by_name() {
        let (dir, victim) = with_victim();
        let link = dir.path().join("link.json");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let e = write_atomically(&link, b"ours").unwrap_err();
        assert!(
            e.to_string()
                .contains("link.json exists and is a symbolic link"),
            "{e}"
        );
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        let e = write_atomically(Path::new("/dev/full"), b"ours").unwrap_err();
        assert!(
            e.to_string().contains("/dev/full exists and is a device"),
            "{e}"
        );
        let e = write_atomically(dir.path(), b"ours").unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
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
