//! The error type of evaluation, experiments and benchmarks.
//!
//! Every variant names what it concerns (model file, dataset folder, sequence, frame, run
//! folder, bench row). Wrapping variants ([`EvalError::Sequence`], [`EvalError::Frame`],
//! [`EvalError::Run`], [`EvalError::Bench`]) display only their own context and expose the
//! cause as [`std::error::Error::source`], so that a chain printer (`anyhow`'s `{:#}`) shows
//! `sequence 131_03: frame 17: input …`.

use std::path::PathBuf;

/// Result of this crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;

/// Errors of loading models and data, predicting, scoring, the experiment and the bench.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The model path does not exist.
    #[error(
        "{}: no such model (give an .onnx file, a run folder or a .safetensors file)",
        path.display()
    )]
    NoModel {
        /// The path given.
        path: PathBuf,
    },
    /// A run folder or `.safetensors` file could not be loaded.
    #[error("loading the model {}", path.display())]
    LoadRun {
        /// The run folder or parameter file.
        path: PathBuf,
        /// Why.
        #[source]
        source: aagc_train::TrainError,
    },
    /// The network cannot be streamed (only AAGC-LSTM cells have an ONNX form, and streaming
    /// runs through the runtime).
    #[error(
        "--lookahead streams through the runtime, which `{config}` (cell {cell}) cannot enter: \
         {reason}; evaluate it offline (leave out --lookahead)"
    )]
    NoStreaming {
        /// The configuration name.
        config: String,
        /// Its recurrent cell.
        cell: String,
        /// Why the in-memory export or load failed.
        reason: String,
    },
    /// A sequence of a prepared dataset could not be read.
    #[error("{}: sequence {name}", dataset.display())]
    LoadSequence {
        /// The dataset folder.
        dataset: PathBuf,
        /// The sequence name.
        name: String,
        /// Why.
        #[source]
        source: aagc_data::DataError,
    },
    /// Input that cannot be evaluated as asked (a missing sequence, a folder that is neither a
    /// dataset nor a recording, a file that could not be prepared).
    #[error("{}: {msg}", path.display())]
    Input {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong (and what is available).
        msg: String,
    },
    /// A dataset holds several sequences and none was picked.
    #[error(
        "{} holds {count} sequences: pick one with --sequence NAME (available: {available})",
        path.display()
    )]
    Ambiguous {
        /// The dataset folder.
        path: PathBuf,
        /// Its number of sequences.
        count: usize,
        /// Their names, comma-separated.
        available: String,
    },
    /// A sequence name was given for a recording folder, which holds one unnamed sequence.
    #[error(
        "{} is a recording folder (ori.npy + acc.npy): it has no sequences, drop --sequence \
         {sequence}",
        path.display()
    )]
    RecordingHasNoSequences {
        /// The recording folder.
        path: PathBuf,
        /// The name given.
        sequence: String,
    },
    /// A motion file could not be prepared.
    #[error("preparing {}", path.display())]
    Prepare {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: aagc_data::DataError,
    },
    /// Predicting or scoring one sequence failed.
    #[error("sequence {name}")]
    Sequence {
        /// The sequence name.
        name: String,
        /// Why.
        #[source]
        source: Box<EvalError>,
    },
    /// A streaming session refused a frame.
    #[error("frame {frame}")]
    Frame {
        /// The frame index (0-based) in the sequence.
        frame: usize,
        /// Why.
        #[source]
        source: aagc_runtime::RuntimeError,
    },
    /// Training one run of the experiment failed.
    #[error("training {}", dir.display())]
    Training {
        /// The run folder.
        dir: PathBuf,
        /// Why.
        #[source]
        source: aagc_train::TrainError,
    },
    /// One run (variant × seed) of the experiment failed.
    #[error("variant {variant} seed {seed}")]
    Run {
        /// The variant key.
        variant: String,
        /// The seed.
        seed: u64,
        /// Why.
        #[source]
        source: Box<EvalError>,
    },
    /// A bench row failed.
    #[error("{what}")]
    Bench {
        /// The row or step (`streaming small with lookahead 5`, `reading M.onnx`).
        what: String,
        /// Why.
        #[source]
        source: Box<EvalError>,
    },
    /// Two implementations the bench compares disagree on the same input (the figures would
    /// compare different computations), or a session emitted no pose.
    #[error("{0}")]
    Check(String),
    /// A peer the bench runs in a child Python process (onnxruntime, PyTorch) failed or
    /// printed no usable result.
    #[error("{peer} ({}) {msg}", python.display())]
    Peer {
        /// `onnxruntime` or `PyTorch`.
        peer: &'static str,
        /// The Python program.
        python: PathBuf,
        /// What went wrong.
        msg: String,
    },
    /// Bad options (no seeds, an unknown variant).
    #[error("{0}")]
    Options(String),
    /// A file could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// From the runtime (loading or running a model).
    #[error(transparent)]
    Runtime(#[from] aagc_runtime::RuntimeError),
    /// From the ONNX exporter.
    #[error(transparent)]
    Onnx(#[from] aagc_onnx::OnnxError),
    /// From the network (configurations, parameters, shapes).
    #[error(transparent)]
    Model(#[from] aagc_model::ModelError),
    /// From the data pipeline (datasets, recordings).
    #[error(transparent)]
    Data(#[from] aagc_data::DataError),
    /// From the trainer (training sets).
    #[error(transparent)]
    Train(#[from] aagc_train::TrainError),
    /// Results JSON.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

impl From<aagc_body::atomic::AtomicWriteError> for EvalError {
    fn from(e: aagc_body::atomic::AtomicWriteError) -> Self {
        EvalError::Io {
            path: e.path,
            error: e.source,
        }
    }
}

impl EvalError {
    /// An [`EvalError::Input`].
    pub fn input(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        EvalError::Input {
            path: path.into(),
            msg: msg.into(),
        }
    }

    /// `self` as the cause of a failed bench step `what` ([`EvalError::Bench`]).
    pub fn in_bench(self, what: impl Into<String>) -> Self {
        EvalError::Bench {
            what: what.into(),
            source: Box::new(self),
        }
    }

    /// `self` as the cause of a failed sequence ([`EvalError::Sequence`]).
    pub fn in_sequence(self, name: impl Into<String>) -> Self {
        EvalError::Sequence {
            name: name.into(),
            source: Box::new(self),
        }
    }
}
