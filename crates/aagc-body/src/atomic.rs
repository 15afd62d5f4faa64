//! Atomic file writes: a temporary file in the same folder, fsynced, then renamed over the
//! target, so a reader never sees a half-written file and a crash leaves the old file or the
//! new one. Used for parameters, configs, checkpoints, pictures and every other output.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A failed atomic write: the file that could not be written or renamed, and why.
#[derive(Debug)]
pub struct AtomicWriteError {
    /// The temporary file (write failed) or the target (rename failed).
    pub path: PathBuf,
    /// The I/O error.
    pub source: std::io::Error,
}

impl std::fmt::Display for AtomicWriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.source)
    }
}

impl std::error::Error for AtomicWriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// Writes `bytes` to `path` atomically ([`write_atomic_with`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), AtomicWriteError> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// The prefix of the temporary files [`write_atomic_with`] makes for `path`:
/// `.<name>.<pid>.`; the full name adds six random characters and `.tmp`.
fn temporary_prefix(name: &str, pid: u32) -> String {
    format!(".{name}.{pid}.")
}

/// The process that made a temporary file of ours for a target named `name`
/// (`.<name>.<pid>.<random>.tmp`), or `None` if `file` is not one.
pub fn temporary_owner(file: &str, name: &str) -> Option<u32> {
    let rest = file
        .strip_prefix('.')?
        .strip_prefix(name)?
        .strip_prefix('.')?;
    let rest = rest.strip_suffix(".tmp")?;
    let (pid, random) = rest.split_once('.')?;
    if random.is_empty() || random.contains('.') || pid.is_empty() {
        return None;
    }
    if !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

/// Whether process `pid` is running (Linux: `/proc/<pid>` exists). Elsewhere every process
/// counts as running, so nothing of another process is removed.
pub fn process_is_running(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return true;
    }
    proc.join(pid.to_string()).exists()
}

/// Removes the temporary files that a killed writer of `path` left beside it: names
/// `.<name>.<pid>.<random>.tmp` whose process no longer runs. Returns how many were removed.
/// Files of running processes, and every other file, are left alone.
pub fn remove_stale_temporaries(path: &Path) -> usize {
    let (Some(dir), Some(name)) = (Some(parent_dir(path)), path.file_name()) else {
        return 0;
    };
    let name = name.to_string_lossy();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = temporary_owner(&file.to_string_lossy(), &name) else {
            continue;
        };
        let is_file = e.file_type().is_ok_and(|t| t.is_file());
        if is_file && !process_is_running(pid) && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `path` atomically: `write` fills a new temporary file in the same folder (which must
/// exist), which is then fsynced and renamed over `path`, and the folder is fsynced so that the
/// rename is durable. On any error the temporary file is removed and `path` is untouched. The
/// one atomic writer of the workspace (parameters, configs, checkpoints, dataset shards and
/// manifests, ONNX files, pictures).
///
/// The temporary file (`.<name>.<pid>.<random>.tmp`) is created new (`O_EXCL`, by the
/// `tempfile` crate), so a file or symbolic link planted at a predictable name cannot redirect
/// the write. Temporaries that a killed writer of the same target left behind are removed
/// first ([`remove_stale_temporaries`]). The new file gets the permissions of the file it
/// replaces, else `rw-r--r--`.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), AtomicWriteError> {
    let Some(name) = path.file_name() else {
        return Err(AtomicWriteError {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path"),
        });
    };
    let dir = parent_dir(path);
    remove_stale_temporaries(path);
    let prefix = temporary_prefix(&name.to_string_lossy(), std::process::id());
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .rand_bytes(6)
        .tempfile_in(&dir)
        .map_err(|source| AtomicWriteError {
            path: dir.join(format!("{prefix}XXXXXX.tmp")),
            source,
        })?;
    let fill = |tmp: &mut tempfile::NamedTempFile| -> std::io::Result<()> {
        write(tmp.as_file_mut())?;
        tmp.as_file_mut().flush()?;
        let permissions = match std::fs::metadata(path) {
            Ok(m) if m.is_file() => Some(m.permissions()),
            _ => default_permissions(),
        };
        if let Some(p) = permissions {
            tmp.as_file().set_permissions(p)?;
        }
        tmp.as_file().sync_all()
    };
    if let Err(source) = fill(&mut tmp) {
        // Dropping `tmp` removes the temporary file.
        return Err(AtomicWriteError {
            path: tmp.path().to_path_buf(),
            source,
        });
    }
    tmp.persist(path).map_err(|e| AtomicWriteError {
        path: path.to_path_buf(),
        source: e.error,
    })?;
    sync_dir(&dir)
}

/// `rw-r--r--` where permissions have modes; elsewhere the temporary file's own.
fn default_permissions() -> Option<std::fs::Permissions> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        Some(std::fs::Permissions::from_mode(0o644))
    }
    #[cfg(not(unix))]
    None
}

/// Fsyncs a folder so that a rename in it is durable (a no-op where folders cannot be opened).
fn sync_dir(dir: &Path) -> Result<(), AtomicWriteError> {
    #[cfg(unix)]
    std::fs::File::open(dir)
        .and_then(|f| f.sync_all())
        .map_err(|source| AtomicWriteError {
            path: dir.to_path_buf(),
            source,
        })?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("aagc-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("out.bin");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["out.bin".to_string()]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failing_writer_leaves_the_old_file_and_no_temporary() {
        let dir = std::env::temp_dir().join(format!("aagc-atomic-fail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("out.bin");
        write_atomic(&p, b"old").unwrap();
        let e = write_atomic_with(&p, |f| {
            f.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_the_file() {
        let p = std::env::temp_dir().join("aagc-no-such-folder-xyz/out.bin");
        let e = write_atomic(&p, b"x").unwrap_err();
        assert!(e.to_string().contains("aagc-no-such-folder-xyz"), "{e}");
    }

    #[test]
    fn temporary_names_are_recognised_exactly() {
        assert_eq!(
            temporary_owner(".m.onnx.123.aB3xYz.tmp", "m.onnx"),
            Some(123)
        );
        for other in [
            ".m.onnx.123.tmp",
            ".m.onnx.12a.xyz.tmp",
            ".m.onnx..xyz.tmp",
            ".n.onnx.123.xyz.tmp",
            "m.onnx.123.xyz.tmp",
            ".m.onnx.123.xyz.tmp.bak",
        ] {
            assert_eq!(temporary_owner(other, "m.onnx"), None, "{other}");
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_planted_link_is_not_followed_and_a_dead_writers_temporary_is_removed() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, b"precious").unwrap();
        let p = dir.path().join("out.bin");
        // Links at the names the old writer used (`.<name>.<pid>.tmp`) and at one of the new
        // shape, owned by this (running) process.
        let pid = std::process::id();
        for planted in [
            format!(".out.bin.{pid}.tmp"),
            format!(".out.bin.{pid}.AAAAAA.tmp"),
        ] {
            std::os::unix::fs::symlink(&victim, dir.path().join(planted)).unwrap();
        }
        // Left by a killed writer: a pid above the kernel's pid_max cannot run.
        let stale = dir.path().join(".out.bin.4194999999.q1w2e3.tmp");
        std::fs::write(&stale, b"half").unwrap();
        // Another tool's temporary file, and one of a running process (pid 1).
        let other = dir.path().join(".out.bin.tmp");
        std::fs::write(&other, b"theirs").unwrap();
        let running = dir.path().join(".out.bin.1.z9y8x7.tmp");
        std::fs::write(&running, b"busy").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        assert!(!stale.exists(), "the dead writer's temporary is removed");
        assert!(other.exists() && running.exists());
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644);
        // A replaced file keeps its permissions.
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        write_atomic(&p, b"newer").unwrap();
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }
}
