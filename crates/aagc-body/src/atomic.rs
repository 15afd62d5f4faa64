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
    write_atomic_with(path, |tmp| {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes)
    })
}

/// The temporary file [`write_atomic_with`] uses for `path`: `.<name>.<pid>.tmp` beside it.
pub fn temporary_path(path: &Path) -> Result<PathBuf, AtomicWriteError> {
    let Some(name) = path.file_name() else {
        return Err(AtomicWriteError {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path"),
        });
    };
    Ok(parent_dir(path).join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    )))
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `path` atomically: `write` creates and fills the temporary file
/// ([`temporary_path`], in the same folder, which must exist), which is then fsynced and renamed
/// over `path`, and the folder is fsynced so that the rename is durable. On any error the
/// temporary file is removed and `path` is untouched. The one atomic writer of the workspace
/// (parameters, configs, checkpoints, dataset shards and manifests, ONNX files, pictures).
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<(), AtomicWriteError> {
    let tmp = temporary_path(path)?;
    let fill = || -> std::io::Result<()> {
        write(&tmp)?;
        std::fs::OpenOptions::new()
            .write(true)
            .open(&tmp)?
            .sync_all()
    };
    if let Err(source) = fill() {
        let _ = std::fs::remove_file(&tmp);
        return Err(AtomicWriteError { path: tmp, source });
    }
    if let Err(source) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(AtomicWriteError {
            path: path.to_path_buf(),
            source,
        });
    }
    sync_dir(&parent_dir(path))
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
        let e = write_atomic_with(&p, |tmp| {
            std::fs::write(tmp, b"half")?;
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
}
