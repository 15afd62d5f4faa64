//! Inference for exported AAGC-LSTM models (`aagc export` files) with tract.
//!
//! - [`Model`]: loads a file, checks its metadata, op domain and shapes, builds a tract plan
//!   with the native `ai.aagc::AagcLstm` op ([`op`], kernel in [`kernel`]) or with the
//!   function bodies inlined ([`inline`], [`Kernel::Function`]), and runs whole sequences
//!   `imu [T, 15, 12] → pose [T, 15, 9]`.
//! - [`Session`]: stateful per-frame streaming with a fixed lookahead ([`session`]).
//! - [`project_so3`]: the network's 3×3 outputs to rotations.
//!
//! This crate does not depend on the trainer (`aagc-train`).

pub mod calibration;
pub mod error;
pub mod inline;
pub mod kernel;
pub mod model;
pub mod op;
pub mod resample;
pub mod session;

pub use aagc_model::packed::Precision;
pub use error::{Result, RuntimeError};
pub use model::Outputs;
pub use model::{Kernel, LoadOptions, Model, Optimization};
pub use session::{PoseFrame, RootMotion, SensorFrame, Session, push_sessions, run_frames};

/// Projects every row-major 3×3 of `pose [T, 15, 9]` onto SO(3) (nearest rotation, SVD), in
/// place.
pub fn project_so3(pose: &mut [f32]) {
    for m in pose.chunks_exact_mut(9) {
        let r = aagc_body::normalize::mat_from_row_major(m);
        let p = aagc_body::rotation::project_so3(&r);
        for i in 0..3 {
            for j in 0..3 {
                m[3 * i + j] = p[(i, j)] as f32;
            }
        }
    }
}
