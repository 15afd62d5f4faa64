use std::path::PathBuf;

/// Result of the trainer.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

/// Errors of the trainer; each names the file or option concerned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// From the network (shapes, parameter files).
    #[error(transparent)]
    Model(#[from] aagc_model::ModelError),
    /// From the data pipeline (datasets).
    #[error(transparent)]
    Data(#[from] aagc_data::DataError),
    /// A file of the run folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A run folder or checkpoint that cannot be used as asked.
    #[error("{}: {msg}", path.display())]
    Run {
        /// The run folder or file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// Bad training options.
    #[error("{0}")]
    Options(String),
}

impl From<aagc_body::atomic::AtomicWriteError> for TrainError {
    fn from(e: aagc_body::atomic::AtomicWriteError) -> Self {
        TrainError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

impl TrainError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        TrainError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn run(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        TrainError::Run {
            path: path.into(),
            msg: msg.into(),
        }
    }
}
