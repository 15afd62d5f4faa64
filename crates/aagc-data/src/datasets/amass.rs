//! AMASS (and AIST++) SMPL parameters with an SMPL model: the skeleton follows the file's
//! `betas` and the virtual sensors sit on mesh vertices.
//!
//! The parameters are read by [`smpl_npz`] (AMASS npz: SMPL-H `poses` `[T, 156]` → the 24
//! SMPL joints, Z-up → Y-up, `trans`, `betas`, `mocap_framerate`; see its decisions). Without a
//! model the motion drives a mean-shape skeleton with TransPose's sensor offsets; with one
//! ([`read_shaped`]) the skeleton is [`SmplModel::skeleton`] of the file's betas and the IMUs
//! come from [`SmplModel::synthesize`] (LBS of TransPose's vertices), after resampling to 60 Hz
//! (120 fps AMASS keeps every second frame, as TransPose does).
//!
//! # Decisions
//! - The first `min(B_model, B_file)` betas are used (AMASS SMPL-H files hold 16, the SMPL
//!   1.0.0 model 10: TransPose uses `betas[:10]` the same way); a file without `betas` gets the
//!   mean shape.
//! - The pelvis follows the shaped model: `pelvis = C · (trans + J_0(β))` (AMASS, `C` the Z-up
//!   → Y-up rotation), i.e. the mean-shape pelvis moved by `C · (J_0(β) − J_0(mean))`.
//! - One model for every file (pass the gender's model you want; TransPose uses one model for
//!   all of AMASS). AMASS `gender` is recorded, not used to pick a model.

use crate::formats::pickle::PyValue;
use crate::formats::smpl_model::SmplModel;
use crate::formats::smpl_npz::{self, NpzInfo, NpzKind};
use crate::{DataError, Result, UpAxis};
use aagc_body::{Body, Motion, Skeleton};
use ndarray::{ArrayD, IxDyn};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The SMPL-parameter keys (AMASS and AIST++) taken from a pickle.
const PARAM_KEYS: [&str; 9] = [
    "poses",
    "trans",
    "betas",
    "mocap_framerate",
    "mocap_frame_rate",
    "smpl_poses",
    "smpl_trans",
    "smpl_scaling",
    "fps",
];

/// Whether a loaded pickle holds SMPL parameters (AMASS `poses` + `trans`, or AIST++
/// `smpl_poses`).
pub fn is_smpl_params_pickle(v: &PyValue) -> bool {
    (v.get("poses").is_some() && v.get("trans").is_some()) || v.get("smpl_poses").is_some()
}

/// Reads SMPL parameters stored as a pickled dict of numpy arrays (e.g. AIST++'s
/// `*.pkl`: `smpl_poses`, `smpl_trans`, `smpl_scaling`), with the same keys, conventions and
/// errors as the npz reader ([`smpl_npz::read_smpl_npz`]).
///
/// The arrays are handed to that reader through a temporary npz (deleted again), so there is
/// one implementation of the parameter conventions; errors name `path`, not the temporary file.
pub fn read_smpl_params_pickle(
    path: &Path,
    dict: &PyValue,
    skeleton: &Skeleton,
) -> Result<(Motion, NpzInfo)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let tmp = std::env::temp_dir().join(format!(
        ".aagc-params-{}-{}.npz",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let write = || -> Result<()> {
        let file = std::fs::File::create(&tmp).map_err(|e| DataError::io(&tmp, e))?;
        let mut w = ndarray_npy::NpzWriter::new(file);
        for key in PARAM_KEYS {
            let Some(v) = dict.get(key) else { continue };
            let (shape, data) = v.to_f64_nested().map_err(|m| DataError::Key {
                path: path.to_path_buf(),
                key: key.to_string(),
                msg: m,
            })?;
            let a = ArrayD::from_shape_vec(IxDyn(&shape), data).map_err(|e| DataError::Key {
                path: path.to_path_buf(),
                key: key.to_string(),
                msg: e.to_string(),
            })?;
            w.add_array(key, &a)
                .map_err(|e| DataError::invalid(&tmp, e.to_string()))?;
        }
        w.finish()
            .map_err(|e| DataError::invalid(&tmp, e.to_string()))?;
        Ok(())
    };
    let result = write().and_then(|()| smpl_npz::read_smpl_npz(&tmp, skeleton));
    let _ = std::fs::remove_file(&tmp);
    result.map_err(|e| renamed(e, &tmp, path))
}

/// The error with the temporary file's name replaced by the real one.
fn renamed(e: DataError, tmp: &Path, real: &Path) -> DataError {
    let fix = |p: PathBuf| if p == tmp { real.to_path_buf() } else { p };
    match e {
        DataError::Io { path, source } => DataError::Io {
            path: fix(path),
            source,
        },
        DataError::Parse { path, line, msg } => DataError::Parse {
            path: fix(path),
            line,
            msg,
        },
        DataError::Frame { path, frame, msg } => DataError::Frame {
            path: fix(path),
            frame,
            msg,
        },
        DataError::Key { path, key, msg } => DataError::Key {
            path: fix(path),
            key,
            msg,
        },
        DataError::Invalid { path, msg } => DataError::Invalid {
            path: fix(path),
            msg,
        },
        DataError::Refused { path, msg } => DataError::Refused {
            path: fix(path),
            msg,
        },
    }
}

/// Reads an AMASS / AIST++ npz onto the skeleton of `model` for the file's betas. Returns the
/// motion (file frame rate), what the file said, and the betas used (length `model.num_betas`).
pub fn read_shaped(path: &Path, model: &SmplModel) -> Result<(Motion, NpzInfo, Vec<f64>)> {
    let (motion, info) = smpl_npz::read_smpl_npz(path, &Skeleton::smpl(Body::Neutral))?;
    let (motion, betas) = apply_shape(motion, &info, model)?;
    Ok((motion, info, betas))
}

/// Puts a motion read on the neutral mean-shape skeleton (`Skeleton::smpl(Body::Neutral)`)
/// onto `model`'s skeleton for the file's betas (see the module doc); returns it with the
/// betas used (length `model.num_betas`).
pub fn apply_shape(
    mut motion: Motion,
    info: &NpzInfo,
    model: &SmplModel,
) -> Result<(Motion, Vec<f64>)> {
    let mean = Skeleton::smpl(Body::Neutral);
    let mut betas = vec![0.0; model.num_betas];
    if let Some(b) = &info.betas {
        for (d, s) in betas.iter_mut().zip(b) {
            *d = *s;
        }
    }
    let skeleton = model.skeleton(&betas)?;
    let c = match info.kind {
        NpzKind::Amass => UpAxis::Z.to_smpl(),
        NpzKind::AistPlusPlus => UpAxis::Y.to_smpl(),
    };
    let shift = c * (skeleton.rest_joints[0] - mean.rest_joints[0]);
    for p in &mut motion.pelvis {
        *p += shift;
    }
    motion.skeleton = skeleton;
    Ok((motion, betas))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::fk;

    const POS_TOL_M: f64 = 1e-9;
    /// Rotation entries of float32 parameters read two ways.
    const F32_ROT_TOL: f64 = 1e-6;

    /// A real pickle (protocol 4, numpy): the shared AIST++ take read from its `.pkl` through
    /// the safe reader equals the same take read from its lossless `.npz` conversion.
    #[test]
    fn shared_aistpp_pickle_equals_its_npz() {
        let Some(data) = crate::test_data::shared_data() else {
            return;
        };
        let dir = data.join("smpl_motion");
        let pkl = dir.join("aistpp_gBR_sBM_cAll_d04_mBR0_ch01.pkl");
        let s = Skeleton::default();
        let dict = crate::formats::pickle::load_file(&pkl, &[]).unwrap();
        assert!(is_smpl_params_pickle(&dict));
        let (a, ia) = read_smpl_params_pickle(&pkl, &dict, &s).unwrap();
        let (b, ib) =
            smpl_npz::read_smpl_npz(&dir.join("aistpp_gBR_sBM_cAll_d04_mBR0_ch01.npz"), &s)
                .unwrap();
        assert_eq!((ia.kind, ia.frames, a.frames()), (ib.kind, 720, 720));
        let mut worst = (0f64, 0f64);
        for t in 0..720 {
            worst.1 = worst.1.max((a.pelvis[t] - b.pelvis[t]).amax());
            for j in 0..24 {
                worst.0 = worst.0.max((a.global[t][j] - b.global[t][j]).amax());
            }
        }
        eprintln!(
            "AIST++ pkl vs npz: rotations {:.1e}, pelvis {:.1e} m",
            worst.0, worst.1
        );
        assert!(worst.0 < F32_ROT_TOL && worst.1 < F32_ROT_TOL);
        let bad = PyValue::Dict(vec![(PyValue::Str("smpl_poses".into()), PyValue::Int(3))]);
        let e = read_smpl_params_pickle(&pkl, &bad, &s).unwrap_err();
        assert!(
            matches!(&e, DataError::Key { path, .. } if path == &pkl),
            "{e}"
        );
    }

    /// With the fake model and the AMASS fixture: the motion's rest joints are the model's
    /// regressed joints for the file's first 10 betas, and the pelvis keeps `trans + J0(β)`
    /// rotated Z-up → Y-up, i.e. it differs from the mean-shape reading by exactly
    /// `C · (J0(β) − J0(mean))`.
    #[test]
    fn amass_fixture_follows_the_betas() {
        let dir =
            std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures"));
        let model = SmplModel::load(&dir.join("smpl/fake_smpl.npz")).unwrap();
        let path = dir.join("datasets/amass/CMU/01/01_01_poses.npz");
        let (m, info, betas) = read_shaped(&path, &model).unwrap();
        assert_eq!(betas.len(), 10);
        assert_eq!(&betas[..], &info.betas.as_ref().unwrap()[..10]);
        let rest = model.rest_joints(&betas);
        for j in 0..24 {
            assert!((m.skeleton.rest_joints[j] - rest[j]).amax() < POS_TOL_M);
        }
        let (mean_m, _) = smpl_npz::read_smpl_npz(&path, &Skeleton::smpl(Body::Neutral)).unwrap();
        let c = UpAxis::Z.to_smpl();
        let shift = c * (rest[0] - Skeleton::smpl(Body::Neutral).rest_joints[0]);
        for t in 0..m.frames() {
            assert!((m.pelvis[t] - (mean_m.pelvis[t] + shift)).amax() < POS_TOL_M);
            // Same rotations, other bone lengths.
            assert!((m.global[t][4] - mean_m.global[t][4]).amax() < POS_TOL_M);
        }
        let p = fk::joint_positions(&m.global[0], m.pelvis[0], &m.skeleton);
        assert!((p[0] - m.pelvis[0]).amax() < POS_TOL_M);
    }
}
