//! The one timing harness behind `aagc bench` and `cargo bench -p aagc-eval`: the library's
//! performance figures, all measured in this run, as one table (and JSON).
//!
//! Rows, in order (every figure is timed now; nothing is read from a file or hard-coded):
//! 1. **streaming**: wall time of one [`Session::push`](aagc_runtime::Session::push) for
//!    lookahead L = 0 and L = 5 (mean, median, 99th percentile, ms), the frames per second one
//!    core sustains (`1000 / mean`) and the mean as a fraction of the 60 Hz frame budget
//!    ([`FRAME_BUDGET_MS`]);
//! 2. **offline**: frames per second of [`Model::run`](aagc_runtime::Model::run) (tract,
//!    native kernel) on one 600-frame sequence, beside onnxruntime on the same ONNX bytes and
//!    the same input (child Python process, [`ort::ORT_SCRIPT`]) with the ratio ours /
//!    onnxruntime and the largest absolute difference of the two outputs;
//! 3. **training**: frames per second of `aagc_train::fast_grad::loss_and_grad` (forward +
//!    backward, all gradients) on a random batch, 1 thread and [`BenchOptions::threads`], the
//!    speed-up over 1 thread, and the plain reference (`aagc_train::grad::loss_and_grad`) on a
//!    reduced batch for a "× reference" ratio (its row says which batch);
//! 4. **memory**: the peak resident set (VmHWM) per phase.
//!
//! With [`BenchOptions::detail`] (`cargo bench -p aagc-eval`) the finer-grained rows are
//! added: offline with the function bodies in tract's own ops (`Kernel::Function`) and
//! onnxruntime with graph optimisation disabled; training with the loop mixing kernel beside
//! the default GEMM one, and the inference forward alone (`aagc_model::fast::forward`).
//!
//! The models are `small` and `paper` with untrained parameters (seed 1; timing does not depend
//! on the values), exported in memory (`aagc_onnx::export::export`) and loaded with
//! `Model::from_proto`, or the files of [`BenchOptions::models`]. The sensor stream and the
//! offline input are one procedural motion clip (seed 1) with its virtual IMUs
//! (`aagc_data::procedural::generate_clip`, `aagc_body::imu::synthesize`,
//! `aagc_body::normalize::network_input`), so the network sees realistic values.
//!
//! # Decisions
//! - **Throughput is a mean rate**: frames × timed runs / their total wall time, after one
//!   untimed warm-up run ([`harness::repeat_timed`]; the reference has no warm-up, it is too
//!   slow to run twice). Not best-of: the figure should be what a user gets on a shared
//!   machine.
//! - **Percentiles are nearest-rank** ([`harness::percentile`]) over the timed pushes; a
//!   session is first fed [`STREAM_WARMUP_FRAMES`] frames so that every timed push emits a
//!   pose.
//! - **The reference is the f32 instantiation** of the generic plain implementation
//!   (`aagc_model::reference` + `aagc_train::grad`): the ratio compares algorithms, not float
//!   widths. Its loss on the reduced batch is checked against the fast path's on the same
//!   batch, and so is the input gradient `∂L/∂x` ([`LOSS_REL_TOL`], [`GRAD_REL_TOL`]), before
//!   any ratio is shown; the loop mixing kernel's loss is checked against the GEMM one's.
//! - **Peak memory**: `/proc/self/clear_refs` ← `5` resets VmHWM to the current resident set
//!   before every row ([`harness::reset_peak`]); a row's peak is VmHWM after it, a phase's
//!   peak the largest of its rows (model export and loading is its own phase, `load`). Where
//!   the reset is refused the figures are the process-wide peak since start and the table says
//!   so. onnxruntime runs in a child process: its own VmHWM is in the JSON
//!   (`onnxruntime.peak_mb`), not in our column.
//! - **onnxruntime**: see [`ort`].
//! - Streaming and offline run on the calling thread (1 thread); [`BenchOptions::threads`]
//!   (default: the cores available) applies to the training rows only.

pub mod harness;
pub mod ort;
pub mod soak;
pub mod suites;
pub mod table;
pub mod torch;

pub use suites::{
    BenchItem, BenchOptions, BenchReport, FRAME_BUDGET_MS, GRAD_REL_TOL, LOOKAHEADS, LOSS_REL_TOL,
    OUTPUT_AGREE_TOL, STREAM_CLIP_FRAMES, STREAM_WARMUP_FRAMES, run,
};
pub use table::{Row, format_table, ratio_x};
