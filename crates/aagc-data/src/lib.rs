//! Motion data for AAGC-LSTM: readers for BVH (any joint naming), CMU ASF/AMC and SMPL-parameter
//! npz (AMASS, AIST++); retargeting to the SMPL skeleton; resampling to 60 Hz; a seeded
//! procedural motion generator; and the dataset shard format (safetensors + `manifest.json`).
//!
//! Everything leaves this crate as an [`aagc_body::Motion`] on the SMPL skeleton in SMPL axes
//! (+Y up, +Z front, +X left), metres, 60 Hz, or as prepared network tensors.

pub mod amass;
pub mod asf;
pub mod bvh;
pub mod dip;
mod error;
pub mod jointmap;
pub mod measured;
pub mod npz;
pub mod pickle;
pub mod prepare;
pub mod procedural;
pub mod recording;
pub mod resample;
pub mod retarget;
pub mod shard;
pub mod smpl_model;
pub mod smpl_npz;
pub mod source;
pub mod splits;
pub mod stats;
#[cfg(test)]
mod test_data;
pub mod totalcapture;

pub use error::{DataError, Result};
pub use source::{SourceMotion, SourceSkeleton, UpAxis};

/// The frame rate of everything the pipeline writes.
pub const TARGET_FPS: f64 = 60.0;
