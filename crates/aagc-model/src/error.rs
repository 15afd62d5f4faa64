//! The error type of the model crate.

use std::path::{Path, PathBuf};

/// Result of this crate.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;

/// Errors of the model crate: configuration, parameter files and bad network inputs. File
/// errors name the file; tensor errors name the tensor.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The configuration is unusable (unknown preset, zero hidden size, …).
    #[error("model config: {0}")]
    Config(String),
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A tensor of a parameter file (or of a set of named tensors) is missing, misshapen,
    /// of the wrong dtype, not finite, or not expected.
    #[error("{}: tensor `{tensor}`: {msg}", path.display())]
    Tensor {
        /// The file (`<memory>` for tensors not read from a file).
        path: PathBuf,
        /// The tensor name, e.g. `l1f.W`.
        tensor: String,
        /// What is wrong.
        msg: String,
    },
    /// A file is unusable for another reason (bad header, bad JSON).
    #[error("{}: {msg}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A network input (sequence tensor, lengths, dropout masks, targets) does not fit the
    /// parameters or the stated batch shape.
    #[error("bad network input `{what}`: {msg}")]
    Input {
        /// Which argument, e.g. `x`, `lengths`, `dropout.l1f.x`.
        what: String,
        /// What is wrong.
        msg: String,
    },
}

impl From<aagc_body::atomic::AtomicWriteError> for ModelError {
    fn from(e: aagc_body::atomic::AtomicWriteError) -> Self {
        ModelError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

impl ModelError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        ModelError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn invalid(path: &Path, msg: impl Into<String>) -> Self {
        ModelError::Invalid {
            path: path.to_path_buf(),
            msg: msg.into(),
        }
    }

    pub(crate) fn tensor(path: &Path, tensor: &str, msg: impl Into<String>) -> Self {
        ModelError::Tensor {
            path: path.to_path_buf(),
            tensor: tensor.to_string(),
            msg: msg.into(),
        }
    }

    /// A bad network input `what`.
    pub fn input(what: impl Into<String>, msg: impl Into<String>) -> Self {
        ModelError::Input {
            what: what.into(),
            msg: msg.into(),
        }
    }
}
