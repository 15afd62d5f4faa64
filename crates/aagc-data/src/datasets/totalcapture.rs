//! TotalCapture (Trumble et al. 2017, <https://cvssp.org/data/totalcapture/>) as DIP distributes
//! it (`TotalCapture_Real_60FPS/sN_<motion>.pkl`, Python 2 pickles written by DIP's
//! `read_TC_data.py`): `ori` `[T, 6, 3, 3]`, `acc` `[T, 6, 3]` (calibrated to the SMPL world,
//! +Y up; gravity `[0, 9.8707, 0]` subtracted), `gt` `[T', 72]` (SMPL axis-angle, 60 Hz).
//!
//! # Decisions
//! - Sensor columns [`TOTALCAPTURE_COLUMNS`] (`[2, 3, 0, 1, 4, 5]`, TransPose) turn the file's
//!   order (left shank, right shank, left forearm, right forearm, head, pelvis) into DESIGN
//!   order.
//! - IMU and `gt` lengths differ in the real files; both are truncated to the shorter, as
//!   TransPose does (noted in the manifest).
//! - Missing values are handled as in [`super::measured`] (TransPose does no filling here; the
//!   files are not known to hold NaN). No frames are trimmed.
//! - **Not done:** TransPose removes a constant per-axis acceleration bias using synthetic
//!   accelerations from the official TotalCapture positions (`gt_skel_gbl_pos.txt`); the AAGC
//!   paper does not mention it, and those files are not read here.

use crate::Result;
use crate::datasets::measured::{self, MeasuredSequence, mats, pkl_array, vecs};
use crate::formats::pickle::PyValue;
use crate::source::RawImu;
use aagc_body::Skeleton;
use aagc_body::sensors::NUM_SENSORS;
use std::path::Path;

/// File columns giving the six sensors in DESIGN order.
pub const TOTALCAPTURE_COLUMNS: [usize; NUM_SENSORS] = [2, 3, 0, 1, 4, 5];

/// Reads one TotalCapture sequence (a pickled dict, see the module doc) on `skeleton`.
pub fn read_totalcapture(
    path: &Path,
    dict: &PyValue,
    skeleton: &Skeleton,
) -> Result<MeasuredSequence> {
    let (so, ori) = pkl_array(
        path,
        dict,
        "ori",
        &[None, Some(NUM_SENSORS), Some(3), Some(3)],
    )?;
    let (sa, acc) = pkl_array(path, dict, "acc", &[None, Some(NUM_SENSORS), Some(3)])?;
    let (sg, gt) = pkl_array(path, dict, "gt", &[None, Some(72)])?;
    let mut notes = vec![];
    let frames = so[0].min(sa[0]).min(sg[0]);
    if so[0] != sg[0] || sa[0] != sg[0] {
        notes.push(format!(
            "IMU {} / {} frames, gt {} frames: truncated to {frames}",
            so[0], sa[0], sg[0]
        ));
    }
    let raw = RawImu {
        ori: mats(&ori, frames, NUM_SENSORS, &TOTALCAPTURE_COLUMNS),
        acc: vecs(&acc, frames, NUM_SENSORS, &TOTALCAPTURE_COLUMNS),
    };
    let motion = measured::motion_from_axis_angle(
        path,
        "gt",
        &gt[..frames * 72],
        frames,
        skeleton.clone(),
        measured::REAL_FPS,
    )?;
    notes.push(format!(
        "TotalCapture (DIP) columns {TOTALCAPTURE_COLUMNS:?}"
    ));
    Ok(MeasuredSequence {
        motion,
        raw,
        notes,
        first_frame: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::pickle;
    use aagc_body::sensors::SENSOR_JOINTS;

    /// Float32 storage.
    const F32_ROT_TOL: f64 = 2e-6;

    /// The fixture's file columns hold numpy-FK global rotations of joints [4, 5, 18, 19, 15, 0];
    /// after the reorder each sensor equals the Rust-FK global rotation of its DESIGN joint.
    /// The gt is two frames longer: truncated, noted.
    #[test]
    fn reorder_matches_ground_truth_and_lengths_are_truncated() {
        let path = std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/datasets/totalcapture/s1_walking1.pkl"
        ));
        let dict = pickle::load_file(&path, &[]).unwrap();
        let seq = read_totalcapture(&path, &dict, &Skeleton::default()).unwrap();
        assert_eq!(seq.motion.frames(), 24);
        assert!(
            seq.notes.iter().any(|n| n.contains("gt 26 frames")),
            "{:?}",
            seq.notes
        );
        for t in 0..24 {
            for k in 0..NUM_SENSORS {
                let g = seq.motion.global[t][SENSOR_JOINTS[k]];
                assert!((g - seq.raw.ori[t][k]).amax() < F32_ROT_TOL, "t={t} k={k}");
            }
        }
    }
}
