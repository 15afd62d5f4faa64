//! Evaluation of AAGC-LSTM models, out of the `aagc` binary: what `aagc eval`, `aagc demo`,
//! `aagc render`, `aagc experiment` and `aagc bench` compute, as a library.
//!
//! - [`predict`]: [`Predictor`] — an ONNX file (tract runtime) or a run folder / `.safetensors`
//!   (the trainer's fast forward), offline or streamed with a lookahead through a session;
//!   [`predict::sensor_frames`], [`predict::stream`].
//! - [`score`]: per-sequence scores in the paper's form (DIP, Ang, Pos, Jerk Err) and the
//!   TransPose/PIP form, the summary mean ± std over sequences, the tables.
//! - [`evaluate`](mod@evaluate): sequences from prepared datasets, recordings and in-memory test motion;
//!   [`evaluate::evaluate`] predicts and scores them over `threads` workers.
//! - [`experiment`]: the variants (AAGC-LSTM, baselines, ablations), seeds, the resumable run
//!   queue, results as JSON and Markdown; progress through [`experiment::Progress`].
//! - [`bench`](mod@bench): the one timing harness (timed repeats, percentiles, peak memory from `/proc`,
//!   onnxruntime beside our runtime) and its suites: streaming, offline, training, memory.
//!
//! Errors are [`EvalError`], naming the file, dataset, sequence, frame, run or bench row.
//! Predictions and targets are `[T, 15, 9]` row-major node rotations relative to the pelvis
//! (sensor) frame; inputs `[T, 15, 12]`; sequences are 60 Hz.

pub mod bench;
pub mod error;
pub mod evaluate;
pub mod experiment;
pub mod predict;
pub mod root;
pub mod score;

pub use error::{EvalError, Result};
pub use evaluate::{EvalSeq, evaluate};
pub use predict::{Predictor, SensorFrame};
pub use score::{SeqScores, Summary};
