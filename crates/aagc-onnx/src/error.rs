//! The error type of the ONNX crate.

use std::path::PathBuf;

/// Result of this crate.
pub type Result<T, E = OnnxError> = std::result::Result<T, E>;

/// Errors of export and of reading exported files. File errors name the file; metadata errors
/// name the key; graph errors name the node or tensor.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OnnxError {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not an ONNX model (truncated or not protobuf).
    #[error("{}: not a readable ONNX model (truncated or corrupt?): {msg}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The protobuf decoder's message.
        msg: String,
    },
    /// A `metadata_props` entry is missing or unusable.
    #[error("model metadata `{key}`: {msg}")]
    Metadata {
        /// The key, e.g. `aagc.config`.
        key: String,
        /// What is wrong.
        msg: String,
    },
    /// The graph is not one this crate wrote or can read (missing initializer, unknown node,
    /// wrong domain or version).
    #[error("model graph: {0}")]
    Graph(String),
    /// The parameters or configuration (from the model crate).
    #[error(transparent)]
    Model(#[from] aagc_model::ModelError),
}

impl OnnxError {
    /// A [`OnnxError::Metadata`].
    pub fn metadata(key: impl Into<String>, msg: impl Into<String>) -> Self {
        OnnxError::Metadata {
            key: key.into(),
            msg: msg.into(),
        }
    }
}
