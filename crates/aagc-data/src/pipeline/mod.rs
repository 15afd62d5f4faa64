//! The steps between a read file and the dataset on disk: joint maps and retargeting to the SMPL
//! skeleton (rest alignments from the motion for rigs without a standing zero pose:
//! [`auto_rest`]), the data quality gate on the retargeted motion ([`gate`]), resampling to 60 Hz, one sequence to network tensors ([`sequence`]), and the shard
//! format. Depends on the crate root and, in tests, on [`crate::formats`] for real files.

pub mod auto_rest;
pub mod gate;
pub mod jointmap;
pub mod resample;
pub mod retarget;
pub mod sequence;
pub mod shard;
