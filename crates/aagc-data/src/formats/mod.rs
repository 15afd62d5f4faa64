//! File formats: each reader turns one kind of file into a [`crate::SourceMotion`] (source
//! skeleton, units and axes), an [`aagc_body::Motion`] on the SMPL skeleton, raw arrays or, for
//! an IMU recording, sensor data ([`crate::source::RawImu`]). Readers know nothing of datasets,
//! splits or network tensors; they depend only on the crate root ([`crate::DataError`],
//! [`crate::source`]) and on each other (`npz` and `smpl_model` read pickled entries with
//! `pickle`).

pub mod asf;
pub mod bvh;
pub mod npz;
pub mod pickle;
pub mod recording;
pub mod smpl_model;
pub mod smpl_npz;
pub mod stream_file;
