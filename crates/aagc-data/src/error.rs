use std::path::PathBuf;

/// Result of this crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;

/// Errors of the data pipeline. Every variant names the file; parse errors name the line,
/// frame or key as well.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A text format is malformed at a line.
    #[error("{}:{line}: {msg}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// A frame holds a bad value.
    #[error("{}: frame {frame}: {msg}", path.display())]
    Frame {
        /// The file.
        path: PathBuf,
        /// 0-based frame index in the file.
        frame: usize,
        /// What is wrong.
        msg: String,
    },
    /// A key (npz array, JSON field, safetensors tensor) is missing or malformed.
    #[error("{}: `{key}`: {msg}", path.display())]
    Key {
        /// The file.
        path: PathBuf,
        /// The key or field.
        key: String,
        /// What is wrong.
        msg: String,
    },
    /// The data quality gate ([`crate::pipeline::gate`]) refused a sequence of the file.
    #[error("{}: refused by the quality gate: {msg}", path.display())]
    Refused {
        /// The file.
        path: PathBuf,
        /// Which rule, with the values and frames that broke it.
        msg: String,
    },
    /// Anything else about a file that makes it unusable.
    #[error("{}: {msg}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
}

impl From<aagc_body::atomic::AtomicWriteError> for DataError {
    fn from(e: aagc_body::atomic::AtomicWriteError) -> Self {
        DataError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

impl DataError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DataError::Io {
            path: path.into(),
            source,
        }
    }

    /// A file-level error on `path`.
    pub fn invalid(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        DataError::Invalid {
            path: path.into(),
            msg: msg.into(),
        }
    }
}
