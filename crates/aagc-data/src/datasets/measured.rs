//! Measured (real) IMU data and ground truth from SMPL parameters: what the DIP-IMU,
//! TotalCapture and DIP readers share.
//!
//! In real datasets the sensor orientations and accelerations are **measured**, not
//! synthesised: the network input comes from them (normalised to the pelvis sensor by
//! [`aagc_body::normalize::network_input`], the sensors already in DESIGN order), and the target
//! from the ground-truth pose (`gt`, SMPL axis-angle `[T, 72]`, local rotations, turned global by
//! FK). Both go into the same [`crate::pipeline::shard::SequenceData`] as synthetic data
//! ([`crate::pipeline::sequence::prepare_with_imu`]).
//!
//! # Decisions
//! - **World frame.** DIP-IMU and TotalCapture (as DIP distributes it) are calibrated into the
//!   SMPL world (+Y up) by their authors; orientations (sensor → world) and accelerations (world
//!   frame, m/s², gravity removed) are used as stored. No unit or axis conversion, no
//!   acceleration scale (DESIGN.md: none for the standalone model). For TotalCapture, DIP's
//!   `read_TC_data.py` rotates the sensor readings to the world and subtracts `[0, 9.8707, 0]`.
//!   For DIP-IMU the files do not say; TransPose feeds `imu_acc` unchanged to networks trained
//!   on gravity-free synthetic accelerations, which only works for free accelerations, so we
//!   take them as such (not verified on the real files here).
//! - **Translation.** These files have none: the pelvis stays at the skeleton's rest pelvis
//!   `J_0` (TransPose sets `tran` to zeros for DIP-IMU). The network's tensors do not depend on
//!   it.
//! - **Missing values (NaN).** A sensor's orientation (any of its 9 values non-finite) and its
//!   acceleration (any of 3) are filled separately, per sensor, over runs of missing frames:
//!   inside the sequence by interpolation between the last frame before and the first after the
//!   gap (acceleration linearly, orientation by slerp), at either end by holding the nearest
//!   valid frame. A gap longer than [`MAX_GAP_FRAMES`] (8, the largest gap TransPose's 4-pass
//!   nearest-neighbour fill closes) rejects the sequence, as TransPose discards sequences with
//!   NaN left over. The AAGC paper fills by quadratic interpolation of acceleration and
//!   axis-angle rotation; we interpolate linearly / by slerp instead (no overshoot, stays a
//!   rotation) — on gaps this short the difference is small, but it is not the paper's exact
//!   preprocessing.
//! - **Orientations are projected onto SO(3)** (SVD) after filling; a matrix further than
//!   [`ORTHONORMAL_TOL`](crate::source::ORTHONORMAL_TOL) from orthonormal (max `|RᵀR − I|`
//!   entry) is an error naming frame and sensor, not silently fixed.
//! - **Ground truth** must be finite (TransPose discards sequences with NaN in the pose); a
//!   non-finite value is an error naming the frame.

use crate::pipeline::sequence::{self, Prepared};
use crate::source::{RawImu, project_orientations};
use crate::{DataError, Result};
use aagc_body::fk::{Pose, identity_pose};
use aagc_body::imu::Imu;
use aagc_body::rotation::{axis_angle_to_matrix, project_so3, slerp};
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Body, Mat3, Motion, Skeleton, Vec3};
use std::path::Path;

/// Longest run of missing frames (per sensor) that is filled; longer rejects the sequence.
pub const MAX_GAP_FRAMES: usize = 8;
/// Frame rate of DIP-IMU and of TotalCapture as DIP distributes it, Hz.
pub const REAL_FPS: f64 = 60.0;

/// A sequence read from a real-data file, before gap filling: ground-truth motion (60 Hz,
/// SMPL skeleton) and the measured IMUs of the same frames.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasuredSequence {
    /// Ground truth.
    pub motion: Motion,
    /// Measured IMU data, sensor order; may hold missing values.
    pub raw: RawImu,
    /// What the reader did (trimming, truncation), for the manifest.
    pub notes: Vec<String>,
    /// The file's frame number of frame 0 here (frames trimmed at the start), for messages.
    pub first_frame: usize,
}

/// What [`fill_gaps`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GapReport {
    /// Frames whose orientation was filled, per sensor.
    pub ori_filled: [usize; NUM_SENSORS],
    /// Frames whose acceleration was filled, per sensor.
    pub acc_filled: [usize; NUM_SENSORS],
}

impl GapReport {
    /// Total filled frame-values.
    pub fn total(&self) -> usize {
        self.ori_filled.iter().chain(&self.acc_filled).sum()
    }
}

/// Runs of `true` in `missing`: `(start, end)` half-open.
fn runs(missing: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut t = 0;
    while t < missing.len() {
        if missing[t] {
            let s = t;
            while t < missing.len() && missing[t] {
                t += 1;
            }
            out.push((s, t));
        } else {
            t += 1;
        }
    }
    out
}

/// Fills missing values in place (see the module doc); `Err` names the sensor, the quantity
/// and the frames of the first gap that is too long (frame numbers of `raw` plus
/// `first_frame`, i.e. the file's frame numbers when `raw` was trimmed).
pub fn fill_gaps(
    raw: &mut RawImu,
    max_gap: usize,
    first_frame: usize,
) -> std::result::Result<GapReport, String> {
    let t_len = raw.frames();
    let mut report = GapReport::default();
    for k in 0..NUM_SENSORS {
        for what in ["orientation", "acceleration"] {
            let missing: Vec<bool> = (0..t_len)
                .map(|t| match what {
                    "orientation" => !raw.ori[t][k].iter().all(|v| v.is_finite()),
                    _ => !raw.acc[t][k].iter().all(|v| v.is_finite()),
                })
                .collect();
            for (a, b) in runs(&missing) {
                let len = b - a;
                if a == 0 && b == t_len {
                    return Err(format!(
                        "sensor {k} ({}) {what}: no valid frame at all",
                        SENSOR_NAMES[k]
                    ));
                }
                if len > max_gap {
                    return Err(format!(
                        "sensor {k} ({}) {what}: frames {}..{} ({len} frames) are missing, more than {max_gap}",
                        SENSOR_NAMES[k],
                        a + first_frame,
                        b - 1 + first_frame
                    ));
                }
                for t in a..b {
                    if what == "orientation" {
                        raw.ori[t][k] = if a == 0 {
                            raw.ori[b][k]
                        } else if b == t_len {
                            raw.ori[a - 1][k]
                        } else {
                            let s = (t + 1 - a) as f64 / (len + 1) as f64;
                            slerp(
                                &project_so3(&raw.ori[a - 1][k]),
                                &project_so3(&raw.ori[b][k]),
                                s,
                            )
                        };
                        report.ori_filled[k] += 1;
                    } else {
                        raw.acc[t][k] = if a == 0 {
                            raw.acc[b][k]
                        } else if b == t_len {
                            raw.acc[a - 1][k]
                        } else {
                            let s = (t + 1 - a) as f64 / (len + 1) as f64;
                            raw.acc[a - 1][k] * (1.0 - s) + raw.acc[b][k] * s
                        };
                        report.acc_filled[k] += 1;
                    }
                }
            }
        }
    }
    Ok(report)
}

/// A `[T, 72]` SMPL axis-angle pose (local rotations, radians, joint 0 the root in the world)
/// as a motion on `skeleton` with the pelvis at the rest pelvis (no translation).
pub fn motion_from_axis_angle(
    path: &Path,
    key: &str,
    gt: &[f64],
    frames: usize,
    skeleton: Skeleton,
    fps: f64,
) -> Result<Motion> {
    let mut local: Vec<Pose> = Vec::with_capacity(frames);
    for t in 0..frames {
        let row = &gt[t * 3 * NUM_JOINTS..(t + 1) * 3 * NUM_JOINTS];
        if let Some(i) = row.iter().position(|v| !v.is_finite()) {
            return Err(DataError::Frame {
                path: path.to_path_buf(),
                frame: t,
                msg: format!("`{key}` value {i} is not finite"),
            });
        }
        let mut pose = identity_pose();
        for (j, r) in pose.iter_mut().enumerate() {
            *r = axis_angle_to_matrix(Vec3::new(row[3 * j], row[3 * j + 1], row[3 * j + 2]));
        }
        local.push(pose);
    }
    let j0 = skeleton.rest_joints[0];
    Ok(Motion::from_local(fps, skeleton, vec![j0; frames], &local))
}

/// Fills, checks and projects the sequence's IMU data, then prepares its motion with these
/// measured IMUs. Notes what was filled.
pub fn prepare_measured(
    name: &str,
    path: &Path,
    format: &str,
    body: Body,
    seq: MeasuredSequence,
) -> Result<Prepared> {
    let MeasuredSequence {
        motion,
        mut raw,
        mut notes,
        first_frame,
    } = seq;
    let report = fill_gaps(&mut raw, MAX_GAP_FRAMES, first_frame).map_err(|m| {
        DataError::invalid(
            path,
            format!("too many missing values (NaN): {m}; sequence discarded"),
        )
    })?;
    if report.total() > 0 {
        notes.push(format!(
            "missing IMU values filled (frames per sensor: orientation {:?}, acceleration {:?})",
            report.ori_filled, report.acc_filled
        ));
    }
    project_orientations(&mut raw).map_err(|m| DataError::invalid(path, m))?;
    notes.push("measured IMU data (not synthesised)".into());
    let imu = Imu {
        fps: motion.fps,
        ori: raw.ori,
        acc: raw.acc,
    };
    sequence::prepare_with_imu(name, path, format, motion.fps, body, motion, imu, notes)
}

/// A numeric value of a pickled dict with its shape checked against `want` (`None` = any
/// size); `Err` is a key error naming the file, the key and both shapes.
pub(crate) fn pkl_array(
    path: &Path,
    dict: &crate::formats::pickle::PyValue,
    key: &str,
    want: &[Option<usize>],
) -> Result<(Vec<usize>, Vec<f64>)> {
    let v = dict.get(key).ok_or_else(|| DataError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: format!("missing (keys: [{}])", dict.keys().join(", ")),
    })?;
    let (shape, data) = v.to_f64_nested().map_err(|m| DataError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: m,
    })?;
    check_shape(path, key, &shape, want)?;
    Ok((shape, data))
}

/// A shape check with a key error naming both shapes.
pub(crate) fn check_shape(
    path: &Path,
    key: &str,
    shape: &[usize],
    want: &[Option<usize>],
) -> Result<()> {
    let ok = shape.len() == want.len()
        && shape
            .iter()
            .zip(want)
            .all(|(s, w)| w.is_none_or(|w| *s == w));
    if ok {
        return Ok(());
    }
    let shown: Vec<String> = want
        .iter()
        .enumerate()
        .map(|(i, d)| {
            d.map_or(if i == 0 { "T".into() } else { "*".into() }, |d| {
                d.to_string()
            })
        })
        .collect();
    Err(DataError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: format!("shape {shape:?}: expected [{}]", shown.join(", ")),
    })
}

/// `[T, n, 3, 3]` values (row-major) as matrices, choosing columns `cols`.
pub(crate) fn mats(
    data: &[f64],
    frames: usize,
    n: usize,
    cols: &[usize; NUM_SENSORS],
) -> Vec<[Mat3; NUM_SENSORS]> {
    (0..frames)
        .map(|t| {
            std::array::from_fn(|k| {
                let b = (t * n + cols[k]) * 9;
                Mat3::from_row_slice(&data[b..b + 9])
            })
        })
        .collect()
}

/// `[T, n, 3]` values as vectors, choosing columns `cols`.
pub(crate) fn vecs(
    data: &[f64],
    frames: usize,
    n: usize,
    cols: &[usize; NUM_SENSORS],
) -> Vec<[Vec3; NUM_SENSORS]> {
    (0..frames)
        .map(|t| {
            std::array::from_fn(|k| {
                let b = (t * n + cols[k]) * 3;
                Vec3::new(data[b], data[b + 1], data[b + 2])
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{Axis, axis_rotation, geodesic_angle};

    /// Named tolerance for the exact-arithmetic checks below.
    const TOL: f64 = 1e-12;

    fn raw(frames: usize) -> RawImu {
        RawImu {
            ori: (0..frames)
                .map(|t| [axis_rotation(Axis::Y, 0.1 * t as f64); NUM_SENSORS])
                .collect(),
            acc: (0..frames)
                .map(|t| [Vec3::new(t as f64, 2.0 * t as f64, -1.0); NUM_SENSORS])
                .collect(),
        }
    }

    fn knock_out(r: &mut RawImu, k: usize, frames: std::ops::Range<usize>, ori: bool, acc: bool) {
        for t in frames {
            if ori {
                r.ori[t][k][(1, 2)] = f64::NAN;
            }
            if acc {
                r.acc[t][k].y = f64::INFINITY;
            }
        }
    }

    /// Interior gaps are interpolated (linear acceleration is exact for a linear track, slerp
    /// of a constant-rate rotation is exact); end gaps hold the nearest frame; long gaps are
    /// rejected naming sensor, quantity and frames; other sensors are untouched.
    #[test]
    fn gaps_are_filled_or_rejected() {
        let mut r = raw(20);
        knock_out(&mut r, 0, 5..8, true, true);
        knock_out(&mut r, 3, 0..2, false, true);
        knock_out(&mut r, 4, 17..20, true, false);
        let clean = raw(20);
        let rep = fill_gaps(&mut r, MAX_GAP_FRAMES, 0).unwrap();
        assert_eq!(rep.ori_filled, [3, 0, 0, 0, 3, 0]);
        assert_eq!(rep.acc_filled, [3, 0, 0, 2, 0, 0]);
        for t in 0..20 {
            assert!(
                geodesic_angle(&r.ori[t][0], &clean.ori[t][0]) < 1e-9,
                "t={t}"
            );
            assert!((r.acc[t][0] - clean.acc[t][0]).amax() < TOL);
            assert!((r.ori[t][1] - clean.ori[t][1]).amax() < TOL);
        }
        assert!((r.acc[0][3] - clean.acc[2][3]).amax() < TOL, "start held");
        assert!((r.ori[19][4] - clean.ori[16][4]).amax() < TOL, "end held");

        let mut long = raw(30);
        knock_out(&mut long, 2, 10..19, true, true);
        let err = fill_gaps(&mut long, MAX_GAP_FRAMES, 0).unwrap_err();
        assert!(
            err.contains("sensor 2") && err.contains("left_shank") && err.contains("frames 10..18"),
            "{err}"
        );
        let mut all = raw(5);
        knock_out(&mut all, 5, 0..5, false, true);
        assert!(
            fill_gaps(&mut all, MAX_GAP_FRAMES, 0)
                .unwrap_err()
                .contains("no valid frame")
        );
        // Exactly MAX_GAP_FRAMES is still filled.
        let mut edge = raw(30);
        knock_out(&mut edge, 1, 10..10 + MAX_GAP_FRAMES, true, false);
        assert!(fill_gaps(&mut edge, MAX_GAP_FRAMES, 0).is_ok());
    }

    #[test]
    fn non_rotations_are_rejected_near_rotations_projected() {
        let mut r = raw(3);
        r.ori[1][2] *= 1.01;
        project_orientations(&mut r).unwrap();
        assert!(aagc_body::rotation::is_rotation(&r.ori[1][2], 1e-12));
        let mut bad = raw(3);
        bad.ori[2][4] = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0));
        let err = project_orientations(&mut bad).unwrap_err();
        assert!(err.contains("frame 2, sensor 4"), "{err}");
    }

    #[test]
    fn trimming() {
        let mut r = raw(20);
        r.trim(6, 6);
        assert_eq!(r.frames(), 8);
        assert!((r.acc[0][0].x - 6.0).abs() < TOL);
        let mut short = raw(5);
        short.trim(6, 6);
        assert_eq!(short.frames(), 0);
    }
}
