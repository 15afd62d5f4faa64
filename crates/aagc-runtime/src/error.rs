//! The error type of the runtime.

use std::path::PathBuf;

/// Result of this crate.
pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;

/// Errors of loading and running a model. Load errors name the file; input errors name the
/// argument and the expected shape.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// The file is not a model this runtime reads (unreadable, truncated, wrong domain or
    /// version, missing or bad metadata).
    #[error("{}", named(path, source))]
    Load {
        /// The model file (`<memory>` for bytes).
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: aagc_onnx::OnnxError,
    },
    /// tract could not analyse, optimise or run the graph.
    #[error("{}: tract: {msg}", path.display())]
    Tract {
        /// The model file.
        path: PathBuf,
        /// tract's error chain.
        msg: String,
    },
    /// An input has the wrong length or shape, or holds a non-finite value.
    #[error("input `{what}`: {msg}")]
    Input {
        /// The argument.
        what: String,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// The call is not allowed in the object's current state (a push after the stream was
    /// flushed, a calibration attached after frames were pushed, a calibration that is not
    /// finished or already finished, frames missing for a heading method).
    #[error("{msg}")]
    State {
        /// What is wrong and what to call first.
        msg: String,
    },
    /// A recording is full (a calibration recording holds at most
    /// [`crate::calibration::MAX_CALIBRATION_FRAMES`] frames).
    #[error("{what}: {msg}")]
    Capacity {
        /// The recording.
        what: String,
        /// How much it holds.
        msg: String,
    },
    /// An error of the model crate (kernel argument checks).
    #[error(transparent)]
    Model(#[from] aagc_model::ModelError),
}

/// `path: source`, or `source` alone when it names the path already (an I/O or decoding
/// error of the file does), so that the file is named once.
fn named(path: &std::path::Path, source: &aagc_onnx::OnnxError) -> String {
    let (p, s) = (path.display().to_string(), source.to_string());
    if s.starts_with(&p) {
        s
    } else {
        format!("{p}: {s}")
    }
}

impl RuntimeError {
    /// A [`RuntimeError::Input`].
    pub fn input(what: impl Into<String>, msg: impl Into<String>) -> Self {
        RuntimeError::Input {
            what: what.into(),
            msg: msg.into(),
        }
    }

    /// A [`RuntimeError::State`].
    pub fn state(msg: impl Into<String>) -> Self {
        RuntimeError::State { msg: msg.into() }
    }

    /// The error of session `k` of a batched push (`crate::session::push_sessions`): input
    /// and state errors name the session first; others are unchanged.
    pub fn in_session(self, k: usize) -> Self {
        match self {
            RuntimeError::Input { what, msg } => RuntimeError::Input {
                what: format!("session {k}: {what}"),
                msg,
            },
            RuntimeError::State { msg } => RuntimeError::State {
                msg: format!("session {k}: {msg}"),
            },
            other => other,
        }
    }
}
