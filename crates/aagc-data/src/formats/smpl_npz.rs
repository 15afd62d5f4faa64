//! SMPL-parameter npz readers: AMASS (SMPL, SMPL-H, SMPL-X) and AIST++.
//!
//! Both formats store per-frame axis-angle rotations of the SMPL joints (radians, each joint's
//! 3 values relative to its parent, in SMPL joint order) and a root translation. They are told
//! apart by their keys:
//!
//! | kind | poses | translation | frame rate | other |
//! |---|---|---|---|---|
//! | AMASS | `poses` `[T, 72 \| 156 \| 165]` | `trans` `[T, 3]`, metres | `mocap_framerate` (scalar; SMPL-X releases: `mocap_frame_rate`) | `betas`, `gender` (both optional here) |
//! | AIST++ | `smpl_poses` `[T, 72]` | `smpl_trans` `[T, 3]`, metres × `smpl_scaling` | `fps` (optional, default 60) | `smpl_scaling` `[1]` |
//!
//! Arrays may be float32 or float64 (integers are accepted for scalars), and the npz stored or
//! deflate-compressed.
//!
//! # Decisions
//! - **Joints.** The first 22 joints (66 values) are the SMPL body joints in SMPL order in all
//!   layouts. With 72 values joints 22 and 23 (`L_Hand`, `R_Hand`) come from the file. SMPL-H
//!   (156 = 66 + 2 × 45 finger values) and SMPL-X (165 = 66 + jaw + 2 eyes + 2 × 45) have no
//!   24-joint SMPL hand joints: joints 22 and 23 get the **identity** local rotation and the
//!   finger, jaw and eye values are ignored.
//! - **Root.** SMPL rotates the body about the rest pelvis `J0`, so the pelvis world position is
//!   `trans + skeleton.rest_joints[0]` (AIST++: `smpl_trans / smpl_scaling + J0`).
//! - **World axes.** AMASS is Z-up. With `C = UpAxis::Z.to_smpl()` (`(x, y, z) → (x, z, −y)`)
//!   the global rotations become `G' = C · G` (only the root's local rotation changes, `L0' =
//!   C · L0`; the joints' rest frames are the model's, only the world turns) and positions `p' =
//!   C · p`, so the pelvis is `C · (trans + J0)`. AIST++ is already Y-up and is not rotated. A
//!   standing AMASS body has root `R_x(+90°)`, which becomes the identity.
//! - **Shape.** `betas` and `gender` are recorded in [`NpzInfo`] but **not applied**: there is no
//!   SMPL model here, the motion drives the skeleton the caller chose (a mean shape), so bone
//!   lengths, and hence positions away from the pelvis, follow that skeleton, not the subject.
//! - **Gender** is read only when it is a numpy string (`<U…` or `|S…`) stored uncompressed
//!   (as `numpy.savez` writes it); otherwise (compressed entry, pickled object) it is `None`.
//!   It is informational only.
//! - **AIST++ scale.** AIST++ was fitted with the SMPL male model and a global scale; dividing
//!   the translation by `smpl_scaling` gives metres, the scale is not applied to the skeleton.
//! - The motion keeps the file's frame rate; resample with [`crate::pipeline::resample`].
//!
//! # Errors
//! Missing keys, wrong shapes, non-positive frame rates or scales: [`DataError::Key`] naming the
//! key. Non-finite pose or translation values: [`DataError::Frame`] with the frame. Not a zip
//! archive, truncated or corrupt entries: [`DataError::Invalid`].

use crate::formats::npz::Npz;
use crate::{DataError, Result, UpAxis};
use aagc_body::fk::{Pose, identity_pose};
use aagc_body::rotation::axis_angle_to_matrix;
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Motion, Skeleton, Vec3};
use ndarray::{ArrayD, IxDyn};
use std::path::Path;

/// Number of SMPL body joints every layout stores first (66 values).
const BODY_JOINTS: usize = 22;
/// Frame rate of AIST++ when the file does not say.
pub const AISTPP_DEFAULT_FPS: f64 = 60.0;

/// Which SMPL-parameter npz flavour a file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NpzKind {
    /// AMASS (`poses`, `trans`, `mocap_framerate`, `betas`, `gender`), Z-up world.
    Amass,
    /// AIST++ (`smpl_poses`, `smpl_trans`, `smpl_scaling`, optional `fps`), Y-up world.
    AistPlusPlus,
}

impl NpzKind {
    /// A short label for manifests and messages: `amass-npz` or `aistpp-npz`.
    pub fn label(self) -> &'static str {
        match self {
            NpzKind::Amass => "amass-npz",
            NpzKind::AistPlusPlus => "aistpp-npz",
        }
    }
}

/// What a SMPL npz file said besides the motion.
#[derive(Clone, Debug, PartialEq)]
pub struct NpzInfo {
    /// The detected flavour.
    pub kind: NpzKind,
    /// Frames per second stated by the file (AIST++ without `fps`: 60).
    pub fps: f64,
    /// Number of frames.
    pub frames: usize,
    /// SMPL shape coefficients (AMASS `betas`, flattened; 10 or 16 values); recorded, not applied.
    pub betas: Option<Vec<f64>>,
    /// AMASS `gender` (`"male"`, `"female"`, `"neutral"`), when readable; not applied.
    pub gender: Option<String>,
}

/// Reads an AMASS or AIST++ npz into a motion on `skeleton` at the file's frame rate, in SMPL
/// axes (+Y up), metres. See the module doc for the conventions and errors.
pub fn read_smpl_npz(path: &Path, skeleton: &Skeleton) -> Result<(Motion, NpzInfo)> {
    let mut npz = Npz::open(path)?;
    let names = npz.keys().to_vec();
    let has = |k: &str| names.iter().any(|n| n == k);

    let kind = match (has("poses"), has("smpl_poses")) {
        (true, false) => NpzKind::Amass,
        (false, true) => NpzKind::AistPlusPlus,
        (true, true) => {
            return Err(DataError::invalid(
                path,
                "holds both `poses` (AMASS) and `smpl_poses` (AIST++); refusing to guess",
            ));
        }
        (false, false) => {
            return Err(key_err(
                path,
                "poses",
                format!(
                    "neither `poses` (AMASS) nor `smpl_poses` (AIST++) found; keys: [{}]",
                    names.join(", ")
                ),
            ));
        }
    };

    let (pose_key, trans_key, allowed_cols): (&str, &str, &[usize]) = match kind {
        NpzKind::Amass => ("poses", "trans", &[72, 156, 165]),
        NpzKind::AistPlusPlus => ("smpl_poses", "smpl_trans", &[72]),
    };
    let poses = read_array(&mut npz, path, pose_key)?;
    let (frames, cols) = matrix_shape(path, pose_key, &poses)?;
    if !allowed_cols.contains(&cols) {
        return Err(key_err(
            path,
            pose_key,
            format!(
                "shape [{frames}, {cols}]: expected {} columns (3 axis-angle values per joint)",
                allowed_cols
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join(" or ")
            ),
        ));
    }
    if frames == 0 {
        return Err(key_err(path, pose_key, "has no frames"));
    }
    let trans = read_array(&mut npz, path, trans_key)?;
    let (t_rows, t_cols) = matrix_shape(path, trans_key, &trans)?;
    if t_rows != frames || t_cols != 3 {
        return Err(key_err(
            path,
            trans_key,
            format!("shape [{t_rows}, {t_cols}]: expected [{frames}, 3] (one row per pose)"),
        ));
    }

    let (fps, scale, betas, gender) = match kind {
        NpzKind::Amass => {
            let fps_key = if has("mocap_framerate") {
                "mocap_framerate"
            } else if has("mocap_frame_rate") {
                "mocap_frame_rate"
            } else {
                return Err(key_err(
                    path,
                    "mocap_framerate",
                    "missing (nor `mocap_frame_rate`): the frame rate is required",
                ));
            };
            let fps = positive_scalar(&mut npz, path, fps_key)?;
            let betas = if has("betas") {
                let b = read_array(&mut npz, path, "betas")?;
                if b.shape().iter().filter(|&&d| d != 1).count() > 1 {
                    return Err(key_err(
                        path,
                        "betas",
                        format!("shape {:?}: expected a vector", b.shape()),
                    ));
                }
                let v: Vec<f64> = b.iter().copied().collect();
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(key_err(path, "betas", "non-finite value"));
                }
                Some(v)
            } else {
                None
            };
            let gender = if has("gender") {
                npz.array("gender")
                    .ok()
                    .and_then(|a| a.to_strings().ok())
                    .and_then(|v| v.into_iter().next())
            } else {
                None
            };
            (fps, 1.0, betas, gender)
        }
        NpzKind::AistPlusPlus => {
            let fps = if has("fps") {
                positive_scalar(&mut npz, path, "fps")?
            } else {
                AISTPP_DEFAULT_FPS
            };
            if !has("smpl_scaling") {
                return Err(key_err(
                    path,
                    "smpl_scaling",
                    "missing: AIST++ translations are in units of smpl_scaling",
                ));
            }
            let scale = positive_scalar(&mut npz, path, "smpl_scaling")?;
            let (lo, hi) = crate::limits::SCALING_RANGE;
            if !(lo..=hi).contains(&scale) {
                return Err(key_err(
                    path,
                    "smpl_scaling",
                    format!(
                        "value {scale:e}: outside the accepted {lo}–{hi} \
                         (aagc_data::limits::SCALING_RANGE)"
                    ),
                ));
            }
            (fps, scale, None, None)
        }
    };

    let fps_key = match kind {
        NpzKind::Amass if has("mocap_frame_rate") && !has("mocap_framerate") => "mocap_frame_rate",
        NpzKind::Amass => "mocap_framerate",
        NpzKind::AistPlusPlus => "fps",
    };
    crate::limits::check_fps(fps, &format!("`{fps_key}` = {fps}"))
        .and_then(|()| crate::limits::check_source_size(frames, joints_of(cols), fps))
        .map_err(|m| key_err(path, fps_key, m))?;
    let c = match kind {
        NpzKind::Amass => UpAxis::Z.to_smpl(),
        NpzKind::AistPlusPlus => UpAxis::Y.to_smpl(),
    };
    let j0 = skeleton.rest_joints[0];
    let joints_in_file = if cols == 72 { NUM_JOINTS } else { BODY_JOINTS };
    let mut local: Vec<Pose> = Vec::with_capacity(frames);
    let mut pelvis: Vec<Vec3> = Vec::with_capacity(frames);
    for t in 0..frames {
        let row = |a: &ArrayD<f64>, i: usize| a[[t, i]];
        if let Some(i) = (0..cols).find(|&i| !row(&poses, i).is_finite()) {
            return Err(frame_err(
                path,
                t,
                format!("non-finite value in `{pose_key}` column {i}"),
            ));
        }
        if let Some(i) = (0..3).find(|&i| !row(&trans, i).is_finite()) {
            return Err(frame_err(
                path,
                t,
                format!("non-finite value in `{trans_key}` column {i}"),
            ));
        }
        let mut pose = identity_pose();
        for (j, r) in pose.iter_mut().enumerate().take(joints_in_file) {
            *r = axis_angle_to_matrix(Vec3::new(
                row(&poses, 3 * j),
                row(&poses, 3 * j + 1),
                row(&poses, 3 * j + 2),
            ));
        }
        pose[0] = c * pose[0];
        local.push(pose);
        let tr = Vec3::new(row(&trans, 0), row(&trans, 1), row(&trans, 2)) / scale;
        if tr.amax() > crate::limits::MAX_POSITION_M {
            return Err(frame_err(
                path,
                t,
                format!(
                    "`{trans_key}` puts the root {:.3e} m from the origin, beyond {} m \
                     (aagc_data::limits::MAX_POSITION_M)",
                    tr.amax(),
                    crate::limits::MAX_POSITION_M
                ),
            ));
        }
        pelvis.push(c * (tr + j0));
    }

    let motion = Motion::from_local(fps, skeleton.clone(), pelvis, &local);
    let info = NpzInfo {
        kind,
        fps,
        frames,
        betas,
        gender,
    };
    Ok((motion, info))
}

/// Joints stored per frame for `cols` pose values.
fn joints_of(cols: usize) -> usize {
    cols / 3
}

fn key_err(path: &Path, key: &str, msg: impl Into<String>) -> DataError {
    DataError::Key {
        path: path.to_path_buf(),
        key: key.to_string(),
        msg: msg.into(),
    }
}

fn frame_err(path: &Path, frame: usize, msg: impl Into<String>) -> DataError {
    DataError::Frame {
        path: path.to_path_buf(),
        frame,
        msg: msg.into(),
    }
}

/// Reads one array as f64, accepting f64, f32, i64 and i32 elements. The npz reader checks the
/// entry's size and the shape against the bytes present before anything is allocated
/// ([`crate::limits`]).
fn read_array(npz: &mut Npz, _path: &Path, key: &str) -> Result<ArrayD<f64>> {
    let a = npz.array(key)?;
    if !matches!(
        (a.dtype.kind, a.dtype.itemsize),
        ('f', 8 | 4) | ('i', 8 | 4)
    ) {
        return Err(npz.key_err(
            key,
            format!(
                "element type {}: expected float32, float64 or an integer",
                a.dtype.descr()
            ),
        ));
    }
    let v = a.to_f64().map_err(|m| npz.key_err(key, m))?;
    ArrayD::from_shape_vec(IxDyn(&a.shape), v).map_err(|e| npz.key_err(key, e.to_string()))
}

/// The `[rows, cols]` of a 2-D array, or a key error.
fn matrix_shape(path: &Path, key: &str, a: &ArrayD<f64>) -> Result<(usize, usize)> {
    match a.shape() {
        [r, c] => Ok((*r, *c)),
        s => Err(key_err(
            path,
            key,
            format!("shape {s:?}: expected a 2-D array [frames, values]"),
        )),
    }
}

/// A scalar (shape `[]` or `[1]`) that must be finite and positive.
fn positive_scalar(npz: &mut Npz, path: &Path, key: &str) -> Result<f64> {
    let a = read_array(npz, path, key)?;
    if a.len() != 1 {
        return Err(key_err(
            path,
            key,
            format!("shape {:?}: expected a scalar", a.shape()),
        ));
    }
    let v = a.iter().copied().next().unwrap_or(f64::NAN);
    if !(v.is_finite() && v > 0.0) {
        return Err(key_err(
            path,
            key,
            format!("value {v}: expected finite and > 0"),
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{Axis, axis_rotation};
    use aagc_body::{Body, Mat3};
    use ndarray::{Array1, Array2, arr0};
    use ndarray_npy::NpzWriter;
    use std::fs::File;

    /// Agreement of rotations and positions computed two ways in f64.
    const EXACT_TOL: f64 = 1e-12;
    /// Agreement when the file stored float32 (relative precision ~6e-8 on values of order 1).
    const F32_TOL: f64 = 1e-6;
    /// Joint positions: reader vs an independently stated figure.
    const POS_TOL_M: f64 = 1e-6;

    fn aistpp_path() -> Option<std::path::PathBuf> {
        Some(
            crate::test_data::shared_data()?
                .join("smpl_motion/aistpp_gBR_sBM_cAll_d04_mBR0_ch01.npz"),
        )
    }

    /// An npz written with ndarray-npy, float64 or float32 elements.
    enum Arr {
        M(Array2<f64>),
        V(Array1<f64>),
        S(f64),
    }

    fn write_npz(path: &Path, arrays: &[(&str, Arr)], f32_: bool, compressed: bool) {
        let f = File::create(path).unwrap();
        let mut w = if compressed {
            NpzWriter::new_compressed(f)
        } else {
            NpzWriter::new(f)
        };
        for (k, a) in arrays {
            match (a, f32_) {
                (Arr::M(m), false) => w.add_array(*k, m).unwrap(),
                (Arr::M(m), true) => w.add_array(*k, &m.mapv(|v| v as f32)).unwrap(),
                (Arr::V(v), false) => w.add_array(*k, v).unwrap(),
                (Arr::V(v), true) => w.add_array(*k, &v.mapv(|x| x as f32)).unwrap(),
                (Arr::S(s), false) => w.add_array(*k, &arr0(*s)).unwrap(),
                (Arr::S(s), true) => w.add_array(*k, &arr0(*s as f32)).unwrap(),
            }
        }
        w.finish().unwrap();
    }

    /// Axis-angle of `R_x(+90°)`: model +Y → world +Z (a body standing in AMASS's Z-up world).
    const STAND_Z_UP: [f64; 3] = [std::f64::consts::FRAC_PI_2, 0.0, 0.0];

    /// Axis-angle of `R_z(θ) · R_x(+90°)`: standing and turned by θ about the Z-up vertical.
    fn turned_stand(theta: f64) -> [f64; 3] {
        let r = axis_rotation(Axis::Z, theta) * axis_rotation(Axis::X, std::f64::consts::FRAC_PI_2);
        let aa = aagc_body::rotation::matrix_to_axis_angle(&r);
        [aa.x, aa.y, aa.z]
    }

    /// AMASS SMPL-H fixture (156 columns), 3 frames:
    /// - frame 0: root `R_x(90°)` (standing, Z-up), everything else zero; `trans = (1, 2, 3)`.
    /// - frame 1: as 0 plus `L_Knee` axis-angle `(0.5, 0, 0)`.
    /// - frame 2: root `R_z(0.7)·R_x(90°)`, `trans = (0, 0, 0.9)`.
    ///
    /// Finger columns 66.. hold non-zero values that must be ignored.
    fn amass_smplh(f32_: bool, compressed: bool, dir: &Path) -> std::path::PathBuf {
        let mut poses = Array2::<f64>::zeros((3, 156));
        for t in 0..3 {
            for i in 66..156 {
                poses[[t, i]] = 0.3 + 0.001 * i as f64;
            }
        }
        let roots = [STAND_Z_UP, STAND_Z_UP, turned_stand(0.7)];
        for (t, r) in roots.iter().enumerate() {
            for i in 0..3 {
                poses[[t, i]] = r[i];
            }
        }
        poses[[1, 3 * 4]] = 0.5;
        let trans =
            Array2::from_shape_vec((3, 3), vec![1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.9])
                .unwrap();
        let betas = Array1::from_iter((0..16).map(|i| 0.1 * i as f64));
        let p = dir.join(format!("amass_{f32_}_{compressed}.npz"));
        write_npz(
            &p,
            &[
                ("poses", Arr::M(poses)),
                ("trans", Arr::M(trans)),
                ("mocap_framerate", Arr::S(120.0)),
                ("betas", Arr::V(betas)),
            ],
            f32_,
            compressed,
        );
        p
    }

    /// The AMASS fixture gives, analytically, in SMPL Y-up axes (`C (x, y, z) = (x, z, −y)`):
    /// - frame 0: root global rotation `C R_x(90°) = I`, pelvis `C (trans + J0) = (1 + J0x,
    ///   3 + J0z, −2 − J0y)`, every joint at `pelvis + (rest_j − J0)` (a rigid T-pose).
    /// - frame 1: `G[L_Knee] = R_x(0.5)`, `G[L_Ankle] = R_x(0.5)`, hands (fingers ignored)
    ///   `G[22] = G[20] = I`.
    /// - frame 2: root `C R_z(0.7) R_x(90°) = R_y(0.7)` (Z-up yaw becomes Y-up yaw), joints at
    ///   `pelvis + R_y(0.7) (rest_j − J0)`.
    #[test]
    fn amass_smplh_z_up_matches_analytic_y_up() {
        let dir = tempfile::tempdir().unwrap();
        let s = Skeleton::smpl(Body::Neutral);
        let j0 = s.rest_joints[0];
        for (f32_, compressed) in [(false, false), (true, false), (false, true), (true, true)] {
            let tol = if f32_ { F32_TOL } else { EXACT_TOL };
            let p = amass_smplh(f32_, compressed, dir.path());
            let (m, info) = read_smpl_npz(&p, &s).unwrap();
            assert_eq!(info.kind, NpzKind::Amass);
            assert_eq!((info.frames, info.fps, m.fps), (3, 120.0, 120.0));
            let betas = info.betas.as_ref().unwrap();
            assert_eq!(betas.len(), 16);
            assert!((betas[5] - 0.5).abs() < tol);
            assert_eq!(info.gender, None);

            let pel0 = Vec3::new(1.0 + j0.x, 3.0 + j0.z, -2.0 - j0.y);
            let pel2 = Vec3::new(j0.x, 0.9 + j0.z, -j0.y);
            assert!((m.pelvis[0] - pel0).amax() < tol, "{}", m.pelvis[0]);
            assert!((m.pelvis[2] - pel2).amax() < tol, "{}", m.pelvis[2]);
            assert!((m.global[0][0] - Mat3::identity()).amax() < tol);
            let ry = axis_rotation(Axis::Y, 0.7);
            assert!((m.global[2][0] - ry).amax() < tol, "{}", m.global[2][0]);
            let rx = axis_rotation(Axis::X, 0.5);
            assert!((m.global[1][4] - rx).amax() < tol);
            assert!((m.global[1][7] - rx).amax() < tol);
            for t in 0..3 {
                assert!((m.global[t][22] - m.global[t][20]).amax() < tol);
                assert!((m.global[t][23] - m.global[t][21]).amax() < tol);
            }
            let pos = m.joint_positions();
            for j in 0..NUM_JOINTS {
                let e0 = pel0 + (s.rest_joints[j] - j0);
                let e2 = pel2 + ry * (s.rest_joints[j] - j0);
                assert!((pos[0][j] - e0).amax() < tol, "frame 0 joint {j}");
                assert!((pos[2][j] - e2).amax() < tol, "frame 2 joint {j}");
            }
            assert!(m.validate().is_ok());
        }
    }

    /// AIST++ fixture: metres = smpl_trans / smpl_scaling; Y-up, not rotated; `fps` optional.
    #[test]
    fn aistpp_fixture_scaling_and_fps() {
        let dir = tempfile::tempdir().unwrap();
        let s = Skeleton::smpl(Body::Male);
        let j0 = s.rest_joints[0];
        for (f32_, with_fps) in [(false, true), (true, false)] {
            let tol = if f32_ { F32_TOL } else { EXACT_TOL };
            let mut poses = Array2::<f64>::zeros((2, 72));
            poses[[1, 1]] = 0.4; // root yaw about +Y
            poses[[1, 3 * 22]] = 0.2; // L_Hand (kept with 72 columns)
            let trans = Array2::from_shape_vec((2, 3), vec![0.2, 1.8, 0.4, 0.0, 1.6, 0.0]).unwrap();
            let mut arrays = vec![
                ("smpl_poses", Arr::M(poses)),
                ("smpl_trans", Arr::M(trans)),
                ("smpl_scaling", Arr::V(Array1::from_elem(1, 2.0))),
            ];
            if with_fps {
                arrays.push(("fps", Arr::S(30.0)));
            }
            let p = dir.path().join(format!("aist_{f32_}.npz"));
            write_npz(&p, &arrays, f32_, false);
            let (m, info) = read_smpl_npz(&p, &s).unwrap();
            assert_eq!(info.kind, NpzKind::AistPlusPlus);
            let fps = if with_fps { 30.0 } else { AISTPP_DEFAULT_FPS };
            assert_eq!((info.fps, m.fps, info.frames), (fps, fps, 2));
            assert_eq!((info.betas.clone(), info.gender.clone()), (None, None));
            assert!((m.pelvis[0] - (Vec3::new(0.1, 0.9, 0.2) + j0)).amax() < tol);
            assert!((m.pelvis[1] - (Vec3::new(0.0, 0.8, 0.0) + j0)).amax() < tol);
            assert!((m.global[1][0] - axis_rotation(Axis::Y, 0.4)).amax() < tol);
            let hand = axis_rotation(Axis::Y, 0.4) * axis_rotation(Axis::X, 0.2);
            assert!((m.global[1][22] - hand).amax() < tol);
        }
    }

    /// The shared AIST++ take: 720 frames at 60 fps; the pelvis equals the file's own
    /// precomputed `trans_m` (= smpl_trans / smpl_scaling, written by the converter) plus J0.
    #[test]
    fn shared_aistpp_take() {
        let Some(path) = aistpp_path() else {
            return;
        };
        let s = Skeleton::smpl(Body::Neutral);
        let (m, info) = read_smpl_npz(&path, &s).unwrap();
        assert_eq!(info.kind, NpzKind::AistPlusPlus);
        assert_eq!((info.frames, m.frames()), (720, 720));
        assert_eq!(info.fps, 60.0);
        assert!(m.validate().is_ok());
        let mut npz = Npz::open(&path).unwrap();
        let tm = read_array(&mut npz, &path, "trans_m").unwrap();
        let mut max_err = 0f64;
        for t in 0..720 {
            let e = Vec3::new(tm[[t, 0]], tm[[t, 1]], tm[[t, 2]]) + s.rest_joints[0];
            max_err = max_err.max((m.pelvis[t] - e).amax());
        }
        eprintln!("AIST++ pelvis vs trans_m + J0: max error {max_err:.3e} m");
        assert!(max_err < POS_TOL_M);
        // SOURCES.md: "the feet are near y = 0.7".
        let pos = m.joint_positions();
        let mean_foot_y: f64 = pos.iter().map(|p| (p[10].y + p[11].y) / 2.0).sum::<f64>() / 720.0;
        eprintln!("AIST++ mean foot height {mean_foot_y:.3} m");
        assert!((0.5..0.9).contains(&mean_foot_y), "{mean_foot_y}");
    }

    /// CRC-32 (IEEE) for the hand-made zip below.
    fn crc32(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in data {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    (c >> 1) ^ 0xEDB8_8320
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    /// A `.npy` of dtype `descr`, `shape` text, raw data (npy format 1.0).
    fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((h.len() as u16).to_le_bytes());
        out.extend(h.as_bytes());
        out.extend(data);
        out
    }

    /// A stored (uncompressed) zip of `(name, bytes)` entries, as `numpy.savez` writes.
    fn stored_zip(entries: &[(String, Vec<u8>)]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut central = Vec::new();
        for (name, data) in entries {
            let off = out.len() as u32;
            let crc = crc32(data);
            let mut hdr = Vec::new();
            hdr.extend(20u16.to_le_bytes()); // version needed
            hdr.extend(0u16.to_le_bytes()); // flags
            hdr.extend(0u16.to_le_bytes()); // method: stored
            hdr.extend(0u32.to_le_bytes()); // time, date
            hdr.extend(crc.to_le_bytes());
            hdr.extend((data.len() as u32).to_le_bytes());
            hdr.extend((data.len() as u32).to_le_bytes());
            hdr.extend((name.len() as u16).to_le_bytes());
            hdr.extend(0u16.to_le_bytes()); // extra
            out.extend(b"PK\x03\x04");
            out.extend(&hdr);
            out.extend(name.as_bytes());
            out.extend(data);
            central.extend(b"PK\x01\x02");
            central.extend(20u16.to_le_bytes()); // version made by
            central.extend(&hdr);
            central.extend(0u16.to_le_bytes()); // comment
            central.extend(0u16.to_le_bytes()); // disk
            central.extend(0u16.to_le_bytes()); // internal attrs
            central.extend(0u32.to_le_bytes()); // external attrs
            central.extend(off.to_le_bytes());
            central.extend(name.as_bytes());
        }
        let cd_off = out.len() as u32;
        out.extend(&central);
        out.extend(b"PK\x05\x06");
        out.extend(0u32.to_le_bytes()); // disk numbers
        out.extend((entries.len() as u16).to_le_bytes());
        out.extend((entries.len() as u16).to_le_bytes());
        out.extend((central.len() as u32).to_le_bytes());
        out.extend(cd_off.to_le_bytes());
        out.extend(0u16.to_le_bytes());
        out
    }

    fn f64_bytes(v: &[f64]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    /// A numpy-style AMASS file with a `<U6` (UTF-32) gender or `|S4` bytes gender, written
    /// without ndarray-npy (which cannot write strings): the reader gets the gender back and
    /// the numeric arrays through the normal path.
    #[test]
    fn amass_gender_strings() {
        let dir = tempfile::tempdir().unwrap();
        for (descr, raw, want) in [
            (
                "<U6",
                "female"
                    .chars()
                    .flat_map(|c| (c as u32).to_le_bytes())
                    .collect::<Vec<u8>>(),
                "female",
            ),
            ("|S4", b"male".to_vec(), "male"),
            ("|S8", b"male\0\0\0\0".to_vec(), "male"),
        ] {
            let entries = vec![
                (
                    "poses.npy".to_string(),
                    npy("<f8", "(1, 72)", &f64_bytes(&[0.0; 72])),
                ),
                (
                    "trans.npy".to_string(),
                    npy("<f8", "(1, 3)", &f64_bytes(&[0.0, 0.0, 1.0])),
                ),
                (
                    "mocap_framerate.npy".to_string(),
                    npy("<f8", "()", &f64_bytes(&[60.0])),
                ),
                ("gender.npy".to_string(), npy(descr, "()", &raw)),
            ];
            let p = dir.path().join("g.npz");
            std::fs::write(&p, stored_zip(&entries)).unwrap();
            let (m, info) = read_smpl_npz(&p, &Skeleton::default()).unwrap();
            assert_eq!(info.gender.as_deref(), Some(want), "{descr}");
            assert_eq!(info.betas, None);
            assert_eq!(m.frames(), 1);
        }
    }

    #[derive(Debug)]
    enum Want {
        Key(&'static str),
        Frame(usize),
    }

    /// Bad inputs: each gives the stated error variant naming the key or frame.
    #[test]
    fn bad_inputs_give_typed_errors() {
        let dir = tempfile::tempdir().unwrap();
        let good = |rows: usize, cols: usize| Array2::<f64>::zeros((rows, cols));
        let mut nan_pose = good(5, 72);
        nan_pose[[3, 10]] = f64::NAN;
        let mut inf_trans = good(5, 3);
        inf_trans[[2, 1]] = f64::INFINITY;
        type Case = (&'static str, Vec<(&'static str, Arr)>, Want);
        let cases: Vec<Case> = vec![
            (
                "70 columns",
                vec![
                    ("poses", Arr::M(good(5, 70))),
                    ("trans", Arr::M(good(5, 3))),
                    ("mocap_framerate", Arr::S(60.0)),
                ],
                Want::Key("poses"),
            ),
            (
                "trans rows != poses rows",
                vec![
                    ("poses", Arr::M(good(5, 156))),
                    ("trans", Arr::M(good(4, 3))),
                    ("mocap_framerate", Arr::S(60.0)),
                ],
                Want::Key("trans"),
            ),
            (
                "missing trans",
                vec![
                    ("poses", Arr::M(good(5, 72))),
                    ("mocap_framerate", Arr::S(60.0)),
                ],
                Want::Key("trans"),
            ),
            (
                "missing frame rate",
                vec![
                    ("poses", Arr::M(good(5, 72))),
                    ("trans", Arr::M(good(5, 3))),
                ],
                Want::Key("mocap_framerate"),
            ),
            (
                "zero frame rate",
                vec![
                    ("poses", Arr::M(good(5, 72))),
                    ("trans", Arr::M(good(5, 3))),
                    ("mocap_framerate", Arr::S(0.0)),
                ],
                Want::Key("mocap_framerate"),
            ),
            (
                "1-D poses",
                vec![
                    ("poses", Arr::V(Array1::zeros(72))),
                    ("trans", Arr::M(good(1, 3))),
                    ("mocap_framerate", Arr::S(60.0)),
                ],
                Want::Key("poses"),
            ),
            (
                "no pose key",
                vec![("trans", Arr::M(good(5, 3)))],
                Want::Key("poses"),
            ),
            (
                "NaN pose at frame 3",
                vec![
                    ("poses", Arr::M(nan_pose)),
                    ("trans", Arr::M(good(5, 3))),
                    ("mocap_framerate", Arr::S(60.0)),
                ],
                Want::Frame(3),
            ),
            (
                "inf trans at frame 2",
                vec![
                    ("smpl_poses", Arr::M(good(5, 72))),
                    ("smpl_trans", Arr::M(inf_trans)),
                    ("smpl_scaling", Arr::V(Array1::from_elem(1, 1.0))),
                ],
                Want::Frame(2),
            ),
            (
                "AIST++ 156 columns",
                vec![
                    ("smpl_poses", Arr::M(good(5, 156))),
                    ("smpl_trans", Arr::M(good(5, 3))),
                    ("smpl_scaling", Arr::V(Array1::from_elem(1, 1.0))),
                ],
                Want::Key("smpl_poses"),
            ),
            (
                "AIST++ missing scaling",
                vec![
                    ("smpl_poses", Arr::M(good(5, 72))),
                    ("smpl_trans", Arr::M(good(5, 3))),
                ],
                Want::Key("smpl_scaling"),
            ),
            (
                "AIST++ negative scaling",
                vec![
                    ("smpl_poses", Arr::M(good(5, 72))),
                    ("smpl_trans", Arr::M(good(5, 3))),
                    ("smpl_scaling", Arr::V(Array1::from_elem(1, -1.0))),
                ],
                Want::Key("smpl_scaling"),
            ),
        ];
        for (i, (what, arrays, want)) in cases.into_iter().enumerate() {
            let p = dir.path().join(format!("bad{i}.npz"));
            write_npz(&p, &arrays, false, false);
            let err = read_smpl_npz(&p, &Skeleton::default()).unwrap_err();
            let ok = match (&want, &err) {
                (Want::Key(k), DataError::Key { key, path, .. }) => key == k && path == &p,
                (Want::Frame(f), DataError::Frame { frame, path, .. }) => frame == f && path == &p,
                _ => false,
            };
            assert!(ok, "{what}: wanted {want:?}, got {err}");
            eprintln!("{what}: {err}");
        }
    }

    #[test]
    fn not_a_zip_or_truncated_is_invalid() {
        let dir = tempfile::tempdir().unwrap();
        let text = dir.path().join("text.npz");
        std::fs::write(&text, "poses,trans\n1,2\n").unwrap();
        let good = amass_smplh(false, false, dir.path());
        let bytes = std::fs::read(&good).unwrap();
        let cut = dir.path().join("cut.npz");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let comp = amass_smplh(false, true, dir.path());
        let mut cbytes = std::fs::read(&comp).unwrap();
        // Damage the deflate stream of the first entry (poses), keep the directory intact.
        for b in &mut cbytes[60..200] {
            *b ^= 0x5A;
        }
        let damaged = dir.path().join("damaged.npz");
        std::fs::write(&damaged, &cbytes).unwrap();
        for p in [&text, &cut, &damaged] {
            match read_smpl_npz(p, &Skeleton::default()) {
                Err(DataError::Invalid { path, msg }) => {
                    assert_eq!(&path, p);
                    eprintln!("{}: {msg}", p.display());
                }
                other => panic!("{}: expected Invalid, got {other:?}", p.display()),
            }
        }
        let missing = dir.path().join("missing.npz");
        assert!(matches!(
            read_smpl_npz(&missing, &Skeleton::default()),
            Err(DataError::Io { .. })
        ));
    }
}
