//! Motion data for AAGC-LSTM: readers for BVH (any joint naming), CMU ASF/AMC and SMPL-parameter
//! npz (AMASS, AIST++); retargeting to the SMPL skeleton; resampling to 60 Hz; a seeded
//! procedural motion generator; and the dataset shard format (safetensors + `manifest.json`).
//!
//! Everything leaves this crate as an [`aagc_body::Motion`] on the SMPL skeleton in SMPL axes
//! (+Y up, +Z front, +X left), metres, 60 Hz, or as prepared network tensors.
//!
//! # Layout and layering
//! Modules depend only on modules listed above them (test code included), so the module graph
//! has no cycle (`python3 tools/module_graph.py crates/aagc-data/src` checks it):
//! 1. the crate root: [`DataError`] ([`Result`]), [`source`] (what readers hand on:
//!    [`SourceMotion`], [`source::RawImu`]), [`TARGET_FPS`];
//! 2. [`formats`]: one reader per file format (BVH, ASF/AMC, npz, safe pickles, SMPL parameters,
//!    the SMPL model, IMU recordings);
//! 3. [`pipeline`]: joint maps, retargeting, the data quality gate ([`pipeline::gate`]),
//!    resampling, one sequence to network tensors ([`pipeline::sequence`]), the shard format;
//! 4. [`datasets`]: AMASS, DIP-IMU and DIP's files, TotalCapture, what they share
//!    ([`datasets::measured`]) and their built-in splits;
//! 5. [`prepare`]: the driver of `aagc prepare` (discovery, one file to its sequences).
//!
//! Beside them, [`procedural`] (the generator, on the crate root), [`stats`] (angle
//! statistics, on [`procedural`]'s joint limits only) and [`perturb`] (the real-sensor error
//! model of training augmentation and robustness tests, on `aagc_body` only); nothing in 1–4
//! uses them. Doc links may
//! point upwards (a reader saying where its output is resampled); code does not.

pub mod check;
pub mod datasets;
mod error;
pub mod formats;
pub mod limits;
pub mod perturb;
pub mod pipeline;
pub mod prepare;
pub mod procedural;
pub mod source;
pub mod stats;
#[cfg(test)]
mod test_data;

pub use error::{DataError, Result};
pub use source::{SourceMotion, SourceSkeleton, UpAxis};

/// The frame rate of everything the pipeline writes.
pub const TARGET_FPS: f64 = 60.0;
