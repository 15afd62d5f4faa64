//! Body kinematics for AAGC-LSTM: SO(3) math, the SMPL skeleton, forward kinematics, the
//! 15-node graph, the six sensors, virtual IMU synthesis, pelvis normalisation, contralateral
//! mirroring and the paper's metrics.
//!
//! Conventions used everywhere in this crate (stated once, here):
//! - **World and model frame**: SMPL axes, +Y up, +Z the subject's front, +X the subject's left;
//!   metres, seconds; 60 Hz unless a function takes `fps`.
//! - **Rotations** are 3×3 matrices acting on column vectors (`v_world = R v_local`); a joint's
//!   *global* rotation maps its rest-pose frame to the world. Flattened matrices are row-major.
//! - **Quaternions** are **wxyz** (scalar first) wherever they enter or leave this crate.
//! - **Angles** are radians unless a name ends in `_deg`.
//!
//! This crate has no ML dependencies; it is shared by the data pipeline, the trainer and the
//! runtime.

pub mod atomic;
pub mod fk;
pub mod graph;
pub mod imu;
pub mod isolate;
pub mod metrics;
pub mod mirror;
pub mod motion;
pub mod normalize;
pub mod rotation;
pub mod sensors;
pub mod skeleton;
mod smpl_constants;
#[cfg(test)]
mod testutil;
pub mod translation;

pub use nalgebra;

/// A 3-vector in f64 (positions in metres, accelerations in m/s²).
pub type Vec3 = nalgebra::Vector3<f64>;
/// A 3×3 matrix in f64 (rotation matrices act on column vectors).
pub type Mat3 = nalgebra::Matrix3<f64>;

pub use motion::Motion;
pub use skeleton::{Body, Skeleton};
