//! DIP data (Huang et al., "Deep Inertial Poser", 2018; <https://dip.is.tue.mpg.de>): the raw
//! DIP-IMU recordings, DIP's network files and DIP's synthetic set.
//!
//! | format | file | keys (shapes) |
//! |---|---|---|
//! | DIP-IMU raw ([`read_dip_imu`]) | `DIP_IMU/s_NN/MM.pkl`, Python 2 pickle | `imu_ori` `[T, 17, 3, 3]`, `imu_acc` `[T, 17, 3]`, `gt` `[T, 72]` |
//! | DIP network files ([`read_dip_nn`]) | `DIP_IMU_nn/imu_own_{training,validation,test}.npz` (and DIP's synthetic sets in the same form) | `orientation`, `acceleration`, `smpl_pose`: object arrays of per-sequence `[T, 45]`, `[T, 15]`, `[T, 135]`; optional `data_id`, `file_id` |
//! | DIP synthetic ([`read_dip_synthetic`]) | `Synthetic_60FPS/<set>/<clip>.pkl`, Python 2 pickle (`genSynData.py`) | `ori` `[T, 6, 3, 3]`, `acc` `[T, 6, 3]`, `poses` `[T, 135]` (or `[T, 72]`); arrays or per-frame lists; `betas`, `gender` |
//!
//! All are 60 Hz, SMPL world axes (+Y up), metres, m/s² (gravity removed).
//!
//! # Decisions
//! - **DIP-IMU** columns [`DIP_IMU_COLUMNS`] (`[7, 8, 11, 12, 0, 2]`, TransPose) give the six
//!   sensors in DESIGN order. The first and last [`DIP_IMU_TRIM_FRAMES`] (6) frames are dropped,
//!   as TransPose's `preprocess.py` does (`[6:-6]`), then missing values are filled as
//!   [`super::measured`] says (gaps ≤ 8 frames; longer discards the sequence). `gt` gives the
//!   target by FK; no translation. Different lengths of the three arrays are truncated to the
//!   shortest (noted).
//! - **DIP network files** hold the inputs already normalised to the root sensor (DIP paper:
//!   `R_root⁻¹ R_k`, `R_root⁻¹ (a_k − a_root)`, no further scaling as far as we know; DIP's
//!   `--norm_acc` zero-mean normalisation happens at training time from `statistics`, not in the
//!   stored values) for the five sensors in DESIGN order, row-major 3×3. `smpl_pose` holds the
//!   **local** rotations (row-major 3×3, `cv2.Rodrigues` of the SMPL pose, as `genSynData.py`
//!   writes them) of DIP's 15 "major" joints [`DIP_POSE_JOINTS`], which are exactly our graph
//!   nodes; the root and the other joints are identity. We are fairly but not fully sure the
//!   released `imu_own_*.npz` use the same local convention as `genSynData.py`; a global
//!   convention would show as large errors on the knees and elbows. Stored with the pelvis
//!   sensor at identity orientation and zero acceleration, so the prepared `x` equals the file's
//!   values exactly. One sequence per element, named `<file>/<index:03>`.
//! - **DIP synthetic**: `ori` / `acc` are used as given (DIP's synthetic IMUs; these are what
//!   the paper trained on), sensors in DESIGN order (`genSynData.py`: left arm 18, right arm 19,
//!   left leg 4, right leg 5, head 15, root 0). With 135 pose values the root's global rotation
//!   is the pelvis sensor's orientation (it is the root joint's global rotation there); note
//!   that `genSynData.py` synthesised accelerations without the root translation.
//! - Python 2 `str` keys and array data are read as latin1 (as `pickle.load(f,
//!   encoding='latin1')`), through the safe reader: nothing is executed.

use crate::datasets::measured::{self, MeasuredSequence, mats, pkl_array, vecs};
use crate::formats::npz::Npz;
use crate::formats::pickle::{NdArray, PyValue};
use crate::source::RawImu;
use crate::{DataError, Result};
use aagc_body::fk::{Pose, identity_pose};
use aagc_body::rotation::project_so3;
use aagc_body::sensors::{NUM_SENSORS, PELVIS_SENSOR};
use aagc_body::{Mat3, Motion, Skeleton, Vec3};
use std::path::Path;

/// DIP-IMU raw columns (of 17) giving the six sensors in DESIGN order.
pub const DIP_IMU_COLUMNS: [usize; NUM_SENSORS] = aagc_body::sensors::DIP_IMU_COLUMNS;
/// Sensors in a DIP-IMU raw file.
pub const DIP_IMU_SENSORS: usize = 17;
/// Frames dropped at each end of a DIP-IMU sequence (TransPose `preprocess.py`).
pub const DIP_IMU_TRIM_FRAMES: usize = 6;
/// DIP's 15 "major" SMPL joints, the order of `smpl_pose` in DIP's files (`SMPL_IDS` of
/// `genSynData.py`); equal to [`aagc_body::graph::NODE_JOINTS`].
pub const DIP_POSE_JOINTS: [usize; 15] = [1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19];

const IDENTITY_COLS: [usize; NUM_SENSORS] = [0, 1, 2, 3, 4, 5];

fn frames_note(notes: &mut Vec<String>, what: &[(&str, usize)]) -> usize {
    let n = what.iter().map(|w| w.1).min().unwrap_or(0);
    if what.iter().any(|w| w.1 != n) {
        let list: Vec<String> = what.iter().map(|(k, t)| format!("{k} {t}")).collect();
        notes.push(format!(
            "lengths differ ({}); truncated to {n} frames",
            list.join(", ")
        ));
    }
    n
}

/// Reads a DIP-IMU raw recording (a pickled dict, see the module doc) on `skeleton`.
pub fn read_dip_imu(path: &Path, dict: &PyValue, skeleton: &Skeleton) -> Result<MeasuredSequence> {
    let n = DIP_IMU_SENSORS;
    let (so, ori) = pkl_array(path, dict, "imu_ori", &[None, Some(n), Some(3), Some(3)])?;
    let (sa, acc) = pkl_array(path, dict, "imu_acc", &[None, Some(n), Some(3)])?;
    let (sg, gt) = pkl_array(path, dict, "gt", &[None, Some(72)])?;
    let mut notes = vec![];
    let frames = frames_note(
        &mut notes,
        &[("imu_ori", so[0]), ("imu_acc", sa[0]), ("gt", sg[0])],
    );
    let trim = DIP_IMU_TRIM_FRAMES;
    if frames <= 2 * trim {
        return Err(DataError::invalid(
            path,
            format!(
                "{frames} frames: fewer than the {} trimmed at the ends",
                2 * trim
            ),
        ));
    }
    let mut raw = RawImu {
        ori: mats(&ori, frames, n, &DIP_IMU_COLUMNS),
        acc: vecs(&acc, frames, n, &DIP_IMU_COLUMNS),
    };
    raw.trim(trim, trim);
    let kept = frames - 2 * trim;
    let motion = measured::motion_from_axis_angle(
        path,
        "gt",
        &gt[trim * 72..(trim + kept) * 72],
        kept,
        skeleton.clone(),
        measured::REAL_FPS,
    )
    .map_err(|e| match e {
        // Report the file's frame number.
        DataError::Frame { path, frame, msg } => DataError::Frame {
            path,
            frame: frame + trim,
            msg,
        },
        other => other,
    })?;
    notes.push(format!(
        "DIP-IMU columns {DIP_IMU_COLUMNS:?}; first and last {trim} frames dropped"
    ));
    Ok(MeasuredSequence {
        motion,
        raw,
        notes,
        first_frame: trim,
    })
}

/// Reads a sequence of DIP's synthetic set (a pickled dict, see the module doc).
pub fn read_dip_synthetic(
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
    let (sp, poses) = pkl_array(path, dict, "poses", &[None, None])?;
    if sp[1] != 135 && sp[1] != 72 {
        return Err(DataError::Key {
            path: path.to_path_buf(),
            key: "poses".into(),
            msg: format!(
                "shape {sp:?}: expected [T, 135] (15 rotation matrices) or [T, 72] (axis-angle)"
            ),
        });
    }
    let mut notes = vec![];
    let frames = frames_note(
        &mut notes,
        &[("ori", so[0]), ("acc", sa[0]), ("poses", sp[0])],
    );
    let raw = RawImu {
        ori: mats(&ori, frames, NUM_SENSORS, &IDENTITY_COLS),
        acc: vecs(&acc, frames, NUM_SENSORS, &IDENTITY_COLS),
    };
    let motion = if sp[1] == 72 {
        measured::motion_from_axis_angle(
            path,
            "poses",
            &poses[..frames * 72],
            frames,
            skeleton.clone(),
            measured::REAL_FPS,
        )?
    } else {
        let roots: Vec<Mat3> = raw.ori.iter().map(|o| o[PELVIS_SENSOR]).collect();
        major_joint_motion(path, "poses", &poses, frames, &roots, skeleton)?
    };
    notes.push("DIP synthetic IMUs (as given)".into());
    Ok(MeasuredSequence {
        motion,
        raw,
        notes,
        first_frame: 0,
    })
}

/// A motion from `[T, 135]` local rotations of [`DIP_POSE_JOINTS`], root global rotations
/// `roots[t]` (projected onto SO(3)), other joints identity, pelvis at rest.
fn major_joint_motion(
    path: &Path,
    key: &str,
    poses: &[f64],
    frames: usize,
    roots: &[Mat3],
    skeleton: &Skeleton,
) -> Result<Motion> {
    let mut local: Vec<Pose> = Vec::with_capacity(frames);
    for t in 0..frames {
        let row = &poses[t * 135..(t + 1) * 135];
        if let Some(i) = row.iter().position(|v| !v.is_finite()) {
            return Err(DataError::Frame {
                path: path.to_path_buf(),
                frame: t,
                msg: format!("`{key}` value {i} is not finite"),
            });
        }
        let mut pose = identity_pose();
        let root = roots[t];
        pose[0] = if root.iter().all(|v| v.is_finite()) {
            project_so3(&root)
        } else {
            Mat3::identity()
        };
        for (n, &j) in DIP_POSE_JOINTS.iter().enumerate() {
            pose[j] = project_so3(&Mat3::from_row_slice(&row[9 * n..9 * n + 9]));
        }
        local.push(pose);
    }
    let j0 = skeleton.rest_joints[0];
    Ok(Motion::from_local(
        measured::REAL_FPS,
        skeleton.clone(),
        vec![j0; frames],
        &local,
    ))
}

/// The per-sequence arrays of a DIP network-file key: an object array of `[T, width]`
/// arrays, or one numeric `[N, T, width]` / `[T, width]` array.
fn nn_sequences(npz: &mut Npz, key: &str, width: usize) -> Result<Vec<(usize, Vec<f64>)>> {
    let a: NdArray = npz.array(key)?;
    let one = |i: usize, v: &PyValue| -> Result<(usize, Vec<f64>)> {
        let (shape, data) = v
            .to_f64_nested()
            .map_err(|m| npz.key_err(key, format!("sequence {i}: {m}")))?;
        if shape.len() != 2 || shape[1] != width {
            return Err(npz.key_err(
                key,
                format!("sequence {i}: shape {shape:?}: expected [T, {width}]"),
            ));
        }
        Ok((shape[0], data))
    };
    match a.objects() {
        Some(objs) => objs.iter().enumerate().map(|(i, v)| one(i, v)).collect(),
        None => {
            let v = a.to_f64().map_err(|m| npz.key_err(key, m))?;
            match a.shape.as_slice() {
                [t, w] if *w == width => Ok(vec![(*t, v)]),
                [n, t, w] if *w == width => Ok((0..*n)
                    .map(|i| (*t, v[i * t * w..(i + 1) * t * w].to_vec()))
                    .collect()),
                s => Err(npz.key_err(
                    key,
                    format!("shape {s:?}: expected sequences of [T, {width}]"),
                )),
            }
        }
    }
}

/// Reads a DIP network file (`imu_own_*.npz` and DIP's synthetic sets in that form): one
/// measured sequence per element, with its index (see the module doc).
pub fn read_dip_nn(path: &Path, skeleton: &Skeleton) -> Result<Vec<(usize, MeasuredSequence)>> {
    let mut npz = Npz::open(path)?;
    let ori = nn_sequences(&mut npz, "orientation", 45)?;
    let acc = nn_sequences(&mut npz, "acceleration", 15)?;
    let pose = nn_sequences(&mut npz, "smpl_pose", 135)?;
    if ori.len() != acc.len() || ori.len() != pose.len() {
        return Err(DataError::invalid(
            path,
            format!(
                "{} orientation, {} acceleration and {} smpl_pose sequences",
                ori.len(),
                acc.len(),
                pose.len()
            ),
        ));
    }
    let ids = |key: &str, npz: &mut Npz| -> Vec<Option<String>> {
        if !npz.has(key) {
            return vec![None; ori.len()];
        }
        match npz.array(key) {
            Ok(a) => match a.objects() {
                Some(o) => o.iter().map(|v| v.as_string()).collect(),
                None => a
                    .to_strings()
                    .map(|v| v.into_iter().map(Some).collect())
                    .unwrap_or_default(),
            },
            Err(_) => vec![None; ori.len()],
        }
    };
    let data_id = ids("data_id", &mut npz);
    let file_id = ids("file_id", &mut npz);
    let mut out = Vec::with_capacity(ori.len());
    for (i, ((o, a), p)) in ori.into_iter().zip(acc).zip(pose).enumerate() {
        let mut notes = vec![];
        let frames = frames_note(
            &mut notes,
            &[
                ("orientation", o.0),
                ("acceleration", a.0),
                ("smpl_pose", p.0),
            ],
        );
        let mut raw = RawImu {
            ori: vec![[Mat3::identity(); NUM_SENSORS]; frames],
            acc: vec![[Vec3::zeros(); NUM_SENSORS]; frames],
        };
        for t in 0..frames {
            for k in 0..NUM_SENSORS - 1 {
                let b = (t * 5 + k) * 9;
                raw.ori[t][k] = Mat3::from_row_slice(&o.1[b..b + 9]);
                let c = (t * 5 + k) * 3;
                raw.acc[t][k] = Vec3::new(a.1[c], a.1[c + 1], a.1[c + 2]);
            }
        }
        let roots = vec![Mat3::identity(); frames];
        let motion = major_joint_motion(path, "smpl_pose", &p.1, frames, &roots, skeleton)?;
        let ids: Vec<String> = [("data_id", &data_id), ("file_id", &file_id)]
            .iter()
            .filter_map(|(k, v)| v.get(i).cloned().flatten().map(|s| format!("{k} {s}")))
            .collect();
        notes.push(format!(
            "DIP network file, sequence {i}{}; root-normalised inputs as stored",
            if ids.is_empty() {
                String::new()
            } else {
                format!(" ({})", ids.join(", "))
            }
        ));
        out.push((
            i,
            MeasuredSequence {
                motion,
                raw,
                notes,
                first_frame: 0,
            },
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::pickle;
    use aagc_body::graph::NODE_JOINTS;
    use aagc_body::imu::Imu;
    use aagc_body::normalize::network_input;
    use aagc_body::sensors::SENSOR_NODES;
    use aagc_body::{Body, normalize::mat_from_row_major};

    /// Float32 storage in the fixtures: orientations agree to this.
    const F32_ROT_TOL: f64 = 2e-6;

    fn fixtures() -> std::path::PathBuf {
        std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures"))
    }

    #[test]
    fn dip_pose_joints_are_the_graph_nodes() {
        assert_eq!(DIP_POSE_JOINTS, NODE_JOINTS);
    }

    /// The fixture's six DIP columns hold the global rotations of the sensor joints computed by
    /// numpy FK of `gt` (the other 11 columns random rotations): after the column selection, the
    /// pelvis-relative measured orientations (the network input) equal the pelvis-relative FK
    /// rotations of the sensor joints from `gt` (the target), computed here in Rust. A wrong
    /// column, trim or FK would differ by tens of degrees.
    #[test]
    fn dip_imu_columns_match_the_ground_truth() {
        for (file, filled) in [("s_01/01.pkl", 3), ("s_09/05.pkl", 0)] {
            let path = fixtures().join("datasets/dip_imu").join(file);
            let dict = pickle::load_file(&path, &[]).unwrap();
            let s = Skeleton::smpl(Body::Neutral);
            let mut seq = read_dip_imu(&path, &dict, &s).unwrap();
            assert_eq!(seq.motion.frames(), 30 - 2 * DIP_IMU_TRIM_FRAMES);
            let report = measured::fill_gaps(&mut seq.raw, measured::MAX_GAP_FRAMES, 0).unwrap();
            assert_eq!(report.ori_filled[0], filled, "{file}");
            crate::source::project_orientations(&mut seq.raw).unwrap();
            let imu = Imu {
                fps: 60.0,
                ori: seq.raw.ori.clone(),
                acc: seq.raw.acc.clone(),
            };
            let x = network_input(&imu);
            let y = aagc_body::normalize::network_target(&seq.motion);
            let mut worst = 0f64;
            for t in 0..seq.motion.frames() {
                // The gap (file frames 14..=16, 8..=10 after trimming) is interpolated.
                if filled > 0 && (8..11).contains(&t) {
                    continue;
                }
                for k in 0..NUM_SENSORS - 1 {
                    let node = SENSOR_NODES[k];
                    let xr = mat_from_row_major(&x[(t * 15 + node) * 12..(t * 15 + node) * 12 + 9]);
                    let yr = mat_from_row_major(&y[(t * 15 + node) * 9..(t * 15 + node) * 9 + 9]);
                    worst = worst.max((xr - yr).amax());
                }
            }
            eprintln!("{file}: max |x_rot - y_rot| over sensor nodes {worst:.2e}");
            assert!(worst < F32_ROT_TOL, "{file}: {worst}");
        }
    }

    /// Same cross-check for the DIP network file (numpy-normalised inputs vs Rust FK of the
    /// stored local rotations) and its object-array layout.
    #[test]
    fn dip_nn_file_inputs_match_targets() {
        let path = fixtures().join("datasets/dip_nn/imu_own_validation.npz");
        let seqs = read_dip_nn(&path, &Skeleton::default()).unwrap();
        assert_eq!(seqs.len(), 2);
        assert_eq!(
            (seqs[0].1.motion.frames(), seqs[1].1.motion.frames()),
            (20, 16)
        );
        assert!(
            seqs[0].1.notes.iter().any(|n| n.contains("data_id s_03")),
            "{:?}",
            seqs[0].1.notes
        );
        for (_, s) in &seqs {
            let imu = Imu {
                fps: 60.0,
                ori: s.raw.ori.clone(),
                acc: s.raw.acc.clone(),
            };
            let x = network_input(&imu);
            let y = aagc_body::normalize::network_target(&s.motion);
            for t in 0..s.motion.frames() {
                for k in 0..NUM_SENSORS - 1 {
                    let node = SENSOR_NODES[k];
                    let xr = mat_from_row_major(&x[(t * 15 + node) * 12..(t * 15 + node) * 12 + 9]);
                    let yr = mat_from_row_major(&y[(t * 15 + node) * 9..(t * 15 + node) * 9 + 9]);
                    assert!((xr - yr).amax() < F32_ROT_TOL, "t={t} k={k}");
                }
            }
        }
    }

    #[test]
    fn dip_synthetic_protocol0_lists() {
        let path = fixtures().join("datasets/dip_synthetic/AMASS_CMU/01_01_poses.pkl");
        let dict = pickle::load_file(&path, &[]).unwrap();
        let seq = read_dip_synthetic(&path, &dict, &Skeleton::default()).unwrap();
        assert_eq!(seq.motion.frames(), 10);
        // The root is the pelvis sensor's orientation, so global = sensor orientation for all
        // six sensors (float64 storage, poses rounded to 1e-6 in the file).
        for t in 0..10 {
            for k in 0..NUM_SENSORS {
                let g = seq.motion.global[t][aagc_body::sensors::SENSOR_JOINTS[k]];
                assert!((g - seq.raw.ori[t][k]).amax() < 1e-5, "t={t} k={k}");
            }
        }
    }

    /// Wrong keys, wrong shapes and truncation are rejected naming file and key.
    #[test]
    fn bad_dip_files_are_rejected() {
        let bad = fixtures().join("bad");
        let s = Skeleton::default();
        let p = bad.join("dip_imu/s_02/wrong_keys.pkl");
        let d = pickle::load_file(&p, &[]).unwrap();
        let e = read_dip_imu(&p, &d, &s).unwrap_err();
        assert!(
            matches!(&e, DataError::Key { key, path, .. } if key == "imu_ori" && path == &p),
            "{e}"
        );
        assert!(
            e.to_string().contains("imu_orientation"),
            "lists the keys found: {e}"
        );
        let p = bad.join("dip_imu/s_02/wrong_shape.pkl");
        let d = pickle::load_file(&p, &[]).unwrap();
        let e = read_dip_imu(&p, &d, &s).unwrap_err();
        assert!(
            matches!(&e, DataError::Key { key, .. } if key == "imu_ori"),
            "{e}"
        );
        assert!(e.to_string().contains("[16, 17, 3]"), "{e}");
        let p = bad.join("dip_imu/s_02/truncated.pkl");
        let e = pickle::load_file(&p, &[]).unwrap_err();
        assert!(
            e.to_string().contains("truncated.pkl") && e.to_string().contains("truncated at byte"),
            "{e}"
        );
        let p = bad.join("dip_nn/wrong_shape.npz");
        let e = read_dip_nn(&p, &s).unwrap_err();
        assert!(
            matches!(&e, DataError::Key { key, .. } if key == "orientation"),
            "{e}"
        );
        eprintln!("{e}");
    }

    /// NaN in the ground truth discards the sequence (TransPose), naming the file's frame.
    #[test]
    fn nan_ground_truth_is_rejected_with_the_file_frame() {
        let path = fixtures().join("datasets/dip_imu/s_09/05.pkl");
        let mut dict = pickle::load_file(&path, &[]).unwrap();
        let PyValue::Dict(items) = &mut dict else {
            panic!()
        };
        let (_, PyValue::Array(gt)) = items
            .iter_mut()
            .find(|(k, _)| *k == PyValue::Str("gt".into()))
            .unwrap()
        else {
            panic!()
        };
        let crate::formats::pickle::ArrayData::Raw(raw) = &mut gt.data else {
            panic!()
        };
        assert_eq!(gt.dtype.itemsize, 8);
        let at = (10 * 72 + 5) * 8;
        raw[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        match read_dip_imu(&path, &dict, &Skeleton::default()) {
            Err(DataError::Frame { frame, path: p, .. }) => assert_eq!((frame, p), (10, path)),
            other => panic!("{other:?}"),
        }
    }
}
