//! Motion data for AAGC-LSTM: readers for BVH (any joint naming), CMU ASF/AMC and SMPL-parameter
//! npz (AMASS, AIST++); retargeting to the SMPL skeleton; resampling to 60 Hz; a seeded
//! procedural motion generator; and the dataset shard format (safetensors + `manifest.json`).
//!
//! Everything leaves this crate as an [`aagc_body::Motion`] on the SMPL skeleton in SMPL axes
//! (+Y up, +Z front, +X left), metres, 60 Hz, or as prepared network tensors.

pub mod asf;
pub mod bvh;
mod error;
pub mod jointmap;
pub mod prepare;
pub mod procedural;
pub mod resample;
pub mod retarget;
pub mod shard;
pub mod smpl_npz;
pub mod source;
pub mod stats;
#[cfg(test)]
mod test_data;

pub use error::{DataError, Result};
pub use source::{SourceMotion, SourceSkeleton, UpAxis};

/// The frame rate of everything the pipeline writes.
pub const TARGET_FPS: f64 = 60.0;
