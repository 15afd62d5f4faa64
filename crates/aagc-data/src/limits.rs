//! The limits of the input readers: every size, rate and magnitude that a file decides is
//! checked against one of these before anything of that size is allocated, so a hostile or
//! broken file gives an error naming the file and the limit instead of exhausting memory or
//! time. Each limit is far above what real capture needs (the largest file of the shared
//! corpus is 2.2 MB, its longest sequence 8 minutes, its deepest hierarchy 10 joints).
//!
//! A user whose real data exceeds a limit splits the file (frames) or, for the byte limits,
//! raises it with the environment variable the message names.

use crate::{DataError, Result};
use std::io::Read;
use std::path::Path;

/// Largest motion file read (bytes on disk, and after gzip decompression); raise with
/// `AAGC_MAX_INPUT_BYTES`.
pub const MAX_INPUT_FILE_BYTES: u64 = 1 << 30;
/// Largest npz entry (uncompressed bytes); raise with `AAGC_MAX_INPUT_BYTES` too.
pub const MAX_NPZ_ENTRY_BYTES: u64 = 1 << 30;
/// Lowest source frame rate accepted (Hz): a BVH `Frame Time` above 1 s, an npz rate below
/// 1 Hz, is refused.
pub const MIN_SOURCE_FPS: f64 = 1.0;
/// Highest source frame rate accepted (Hz): a BVH `Frame Time` below 0.1 ms is refused.
pub const MAX_SOURCE_FPS: f64 = 10_000.0;
/// Most frames of one sequence at the pipeline's 60 Hz (one hour); longer takes are split.
pub const MAX_SEQUENCE_FRAMES: usize = 60 * 60 * 60;
/// Most source frames × source joints of one sequence (the memory budget of a source motion,
/// about 1.5 GB of rotations; a 31-joint CMU take of 10 minutes at 120 Hz is 2.2 million).
pub const MAX_SOURCE_JOINT_FRAMES: usize = 20_000_000;
/// Most joints of one source skeleton (BVH, ASF); the largest real rigs have a few hundred
/// with fingers and face.
pub const MAX_JOINTS: usize = 1_000;
/// Deepest joint hierarchy (BVH, ASF): root to the deepest joint.
pub const MAX_DEPTH: usize = 256;
/// Largest root or joint position accepted, metres from the origin (after unit scaling): 10 km.
pub const MAX_POSITION_M: f64 = 1e4;
/// Smallest and largest AIST++ `smpl_scaling` (a body scaled by 1000 or by 1/1000 is not a body).
pub const SCALING_RANGE: (f64, f64) = (1e-3, 1e3);

/// The byte limit in force: `default`, or `AAGC_MAX_INPUT_BYTES` when set to a number.
pub fn byte_limit(default: u64) -> u64 {
    std::env::var("AAGC_MAX_INPUT_BYTES")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(default)
}

/// The error for a byte limit: names the limit and how to raise it.
pub fn too_large(path: &Path, what: &str, limit: u64) -> DataError {
    DataError::invalid(
        path,
        format!(
            "{what} is larger than the limit of {limit} bytes (aagc_data::limits; set \
             AAGC_MAX_INPUT_BYTES to raise it)"
        ),
    )
}

/// Opens `path` for reading if it is a regular file (after following links): a FIFO, socket or
/// device would block or never end, and is refused.
pub fn open_regular(path: &Path) -> Result<std::fs::File> {
    let meta = std::fs::metadata(path).map_err(|e| DataError::io(path, e))?;
    if !meta.is_file() {
        return Err(DataError::invalid(
            path,
            "not a regular file (a FIFO, socket or device is not read)",
        ));
    }
    std::fs::File::open(path).map_err(|e| DataError::io(path, e))
}

/// Reads at most `limit` bytes of `reader` (`limit` + 1 read means too large).
pub fn read_capped(path: &Path, reader: impl Read, what: &str, limit: u64) -> Result<Vec<u8>> {
    let limit = byte_limit(limit);
    let mut buf = Vec::new();
    reader
        .take(limit.saturating_add(1))
        .read_to_end(&mut buf)
        .map_err(|e| DataError::io(path, e))?;
    if buf.len() as u64 > limit {
        return Err(too_large(path, what, limit));
    }
    Ok(buf)
}

/// Reads a whole regular file of at most `limit` bytes ([`open_regular`], [`read_capped`]).
pub fn read_file(path: &Path, limit: u64) -> Result<Vec<u8>> {
    let f = open_regular(path)?;
    read_capped(path, f, "the file", limit)
}

/// Checks a source frame rate against [`MIN_SOURCE_FPS`]..=[`MAX_SOURCE_FPS`]; `what` says where
/// it came from (`Frame Time 100 s`).
pub fn check_fps(fps: f64, what: &str) -> std::result::Result<(), String> {
    if fps.is_finite() && (MIN_SOURCE_FPS..=MAX_SOURCE_FPS).contains(&fps) {
        Ok(())
    } else {
        Err(format!(
            "{what} gives a frame rate of {fps} Hz, outside the accepted {MIN_SOURCE_FPS}–\
             {MAX_SOURCE_FPS} Hz (aagc_data::limits::MIN_SOURCE_FPS / MAX_SOURCE_FPS)"
        ))
    }
}

/// Checks a source motion's size (`frames` × `joints`) against [`MAX_SOURCE_JOINT_FRAMES`] and
/// the frames it gives at 60 Hz against [`MAX_SEQUENCE_FRAMES`].
pub fn check_source_size(
    frames: usize,
    joints: usize,
    fps: f64,
) -> std::result::Result<(), String> {
    let cells = frames.saturating_mul(joints.max(1));
    if cells > MAX_SOURCE_JOINT_FRAMES {
        return Err(format!(
            "{frames} frames × {joints} joints exceed the memory budget of \
             {MAX_SOURCE_JOINT_FRAMES} joint-frames per sequence \
             (aagc_data::limits::MAX_SOURCE_JOINT_FRAMES); split the take"
        ));
    }
    let out = (frames as f64) * crate::TARGET_FPS / fps;
    if out.is_nan() || out > MAX_SEQUENCE_FRAMES as f64 {
        return Err(format!(
            "{frames} frames at {fps} Hz are {out:.0} frames at 60 Hz, more than \
             {MAX_SEQUENCE_FRAMES} (one hour, aagc_data::limits::MAX_SEQUENCE_FRAMES); split the take"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_outside_the_range_are_refused_with_the_limit_named() {
        assert!(check_fps(60.0, "x").is_ok());
        assert!(check_fps(MIN_SOURCE_FPS, "x").is_ok());
        assert!(check_fps(MAX_SOURCE_FPS, "x").is_ok());
        for bad in [0.01, 0.0, -5.0, f64::INFINITY, f64::NAN, 1e300, 2e4] {
            let e = check_fps(bad, "Frame Time").unwrap_err();
            assert!(
                e.contains("MIN_SOURCE_FPS") && e.contains("Frame Time"),
                "{e}"
            );
        }
    }

    #[test]
    fn sizes_beyond_the_budget_are_refused() {
        assert!(check_source_size(10_000, 31, 120.0).is_ok());
        let e = check_source_size(10_000_000, 31, 120.0).unwrap_err();
        assert!(e.contains("MAX_SOURCE_JOINT_FRAMES"), "{e}");
        // One source frame per second is 60 output frames each.
        let e = check_source_size(4_000, 1, 1.0).unwrap_err();
        assert!(e.contains("MAX_SEQUENCE_FRAMES"), "{e}");
        assert!(check_source_size(3_600, 1, 1.0).is_ok());
    }

    #[test]
    fn capped_reads_refuse_one_byte_more_and_fifos() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.bin");
        std::fs::write(&p, [7u8; 100]).unwrap();
        assert_eq!(read_file(&p, 100).unwrap().len(), 100);
        let e = read_file(&p, 99).unwrap_err().to_string();
        assert!(
            e.contains("f.bin") && e.contains("AAGC_MAX_INPUT_BYTES"),
            "{e}"
        );
        let e = read_file(dir.path(), 100).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let fifo = dir.path().join("x.bvh");
            let ok = std::process::Command::new("mkfifo")
                .arg(&fifo)
                .status()
                .is_ok_and(|s| s.success());
            assert!(ok, "mkfifo");
            let e = read_file(&fifo, 100).unwrap_err().to_string();
            assert!(e.contains("x.bvh") && e.contains("FIFO"), "{e}");
        }
    }
}
