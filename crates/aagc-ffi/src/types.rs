//! The plain-data structs of the ABI and their conversion to and from the runtime's types.
//!
//! Every field is an integer or a `float`/`double` (any bit pattern is a valid value, so
//! reading a caller's struct is always defined); matrices are row-major; quaternions wxyz.

use aagc_body::graph::NUM_NODES;
use aagc_body::rotation::{is_rotation, matrix_to_quat_wxyz, quat_wxyz_to_matrix};
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Mat3, Vec3};
use aagc_runtime::PoseFrame;
use aagc_runtime::session::ROTATION_TOL;

use crate::error::{FfiError, FfiResult};

/// `AagcFrame::orientation_kind`: each sensor's row holds a unit quaternion **wxyz** in its
/// first 4 floats (the other 5 are ignored).
pub const AAGC_ORIENTATION_QUAT_WXYZ: u32 = 0;
/// `AagcFrame::orientation_kind`: each sensor's row holds a row-major 3×3 rotation matrix.
pub const AAGC_ORIENTATION_MATRIX: u32 = 1;
/// Number of sensors in a frame.
pub const AAGC_NUM_SENSORS: u32 = 6;
/// Number of graph nodes in a pose.
pub const AAGC_NUM_NODES: u32 = 15;
/// Number of SMPL joints in a pose.
pub const AAGC_NUM_JOINTS: u32 = 24;
/// How far a quaternion's norm may be from 1 (it is normalised then).
pub const AAGC_QUAT_NORM_TOL: f64 = 1e-3;

/// One frame of the six sensors.
///
/// Sensor order (rows): left forearm, right forearm, left shank, right shank, head, pelvis.
/// Orientations map sensor to world; accelerations are in m/s², world frame. Without a
/// calibration the session expects calibrated data in the SMPL world frame (+Y up, +Z the
/// subject's front, +X the subject's left): the bone's global rotation and its free
/// acceleration (gravity removed). With a calibration attached, raw sensor data (see
/// `AagcCalibrationOptions`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AagcFrame {
    /// `AAGC_ORIENTATION_QUAT_WXYZ` or `AAGC_ORIENTATION_MATRIX`.
    pub orientation_kind: u32,
    /// Per sensor: a quaternion wxyz in the first 4 floats, or a row-major 3×3 matrix.
    pub orientation: [[f32; 9]; 6],
    /// Per sensor: acceleration x, y, z in m/s².
    pub acceleration: [[f32; 3]; 6],
}

/// The pose of one frame (f32, row-major 3×3 rotations).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AagcPose {
    /// Index of the frame this pose belongs to (0 = first frame pushed since creation or
    /// reset).
    pub frame: u64,
    /// The 15 graph nodes' global rotations relative to the pelvis sensor (the network's
    /// output projected to SO(3)), node order of the model's `aagc.nodes` metadata.
    pub nodes: [[f32; 9]; 15],
    /// World-frame global rotations of the 24 SMPL joints (joints the network does not
    /// predict follow their parent).
    pub global: [[f32; 9]; 24],
    /// SMPL local rotations (child relative to parent; the root's is its global rotation),
    /// ready for an SMPL-style rig; non-predicted joints are identity.
    pub local: [[f32; 9]; 24],
    /// `local` as unit quaternions wxyz with w ≥ 0.
    pub local_quat_wxyz: [[f32; 4]; 24],
    /// The 24 joint positions by forward kinematics on the SMPL neutral skeleton, metres,
    /// world axes, pelvis at the origin (add `translation` to place the body in the world).
    pub positions: [[f32; 3]; 24],
    /// 1 when the model has a root-motion head (`aagc fit-root`) and the three fields below
    /// hold its outputs; 0 otherwise (they are then zero and the root stays at the origin).
    pub has_root: u32,
    /// Probability that the left (0) and right (1) foot (SMPL `L_Foot`, `R_Foot`) is planted.
    pub contact: [f32; 2],
    /// The regressed root velocity, world axes, m/s.
    pub root_velocity: [f32; 3],
    /// The root (pelvis) position, world axes (the calibration's world when one is attached),
    /// metres: the planted foot's motion fused with the regressed velocity, from the origin
    /// at the first frame since the session was made or reset.
    pub translation: [f32; 3],
}

/// Sizes and facts of a loaded model.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AagcModelInfo {
    /// Hidden features per node (`H`, 512 for the paper's network).
    pub hidden: u32,
    /// Number of AAGC-LSTM layers.
    pub layers: u32,
    /// Graph nodes (15).
    pub nodes: u32,
    /// 1 for a bidirectional network (any lookahead), 0 for a causal one (lookahead 0 only).
    pub bidirectional: u32,
    /// Frames per second the network expects (60).
    pub fps: f64,
    /// 1 when the model has a root-motion head (poses carry `translation`), else 0.
    pub has_root: u32,
    /// Always 0 (names the 4 bytes that would otherwise be padding).
    pub reserved: u32,
}

impl AagcPose {
    /// All zeros (frame 0).
    pub const ZERO: AagcPose = AagcPose {
        frame: 0,
        nodes: [[0.0; 9]; 15],
        global: [[0.0; 9]; 24],
        local: [[0.0; 9]; 24],
        local_quat_wxyz: [[0.0; 4]; 24],
        positions: [[0.0; 3]; 24],
        has_root: 0,
        contact: [0.0; 2],
        root_velocity: [0.0; 3],
        translation: [0.0; 3],
    };
}

impl AagcFrame {
    /// All zeros, matrix kind.
    pub const ZERO: AagcFrame = AagcFrame {
        orientation_kind: AAGC_ORIENTATION_MATRIX,
        orientation: [[0.0; 9]; 6],
        acceleration: [[0.0; 3]; 6],
    };

    /// A frame of matrix kind from rotations and accelerations.
    pub fn from_matrices(ori: &[Mat3; NUM_SENSORS], acc: &[Vec3; NUM_SENSORS]) -> AagcFrame {
        AagcFrame {
            orientation_kind: AAGC_ORIENTATION_MATRIX,
            orientation: std::array::from_fn(|k| mat_to_row_major(&ori[k])),
            acceleration: std::array::from_fn(|k| vec_to_f32(&acc[k])),
        }
    }

    /// A frame of quaternion kind from rotations and accelerations.
    pub fn from_quaternions(ori: &[Mat3; NUM_SENSORS], acc: &[Vec3; NUM_SENSORS]) -> AagcFrame {
        AagcFrame {
            orientation_kind: AAGC_ORIENTATION_QUAT_WXYZ,
            orientation: std::array::from_fn(|k| {
                let q = matrix_to_quat_wxyz(&ori[k]);
                let mut row = [0.0; 9];
                for i in 0..4 {
                    row[i] = q[i] as f32;
                }
                row
            }),
            acceleration: std::array::from_fn(|k| vec_to_f32(&acc[k])),
        }
    }
}

fn vec_to_f32(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn mat_to_row_major(m: &Mat3) -> [f32; 9] {
    std::array::from_fn(|i| m[(i / 3, i % 3)] as f32)
}

/// Converts and checks a caller's frame (`what` names it in errors): finite values, a known
/// kind, unit quaternions (normalised) or rotation matrices. Returns f64 rotations and
/// accelerations.
pub(crate) fn frame_inputs(
    f: &AagcFrame,
    what: &str,
) -> FfiResult<([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS])> {
    let sensor = |k: usize| format!("{what}: sensor {k} ({})", SENSOR_NAMES[k]);
    let mut ori = [Mat3::identity(); NUM_SENSORS];
    let mut acc = [Vec3::zeros(); NUM_SENSORS];
    for k in 0..NUM_SENSORS {
        let row = &f.orientation[k];
        ori[k] = match f.orientation_kind {
            AAGC_ORIENTATION_QUAT_WXYZ => {
                let q = &row[..4];
                if let Some(v) = q.iter().find(|v| !v.is_finite()) {
                    return Err(FfiError::value(format!(
                        "{}: quaternion component {v} is not finite",
                        sensor(k)
                    )));
                }
                let q = [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64];
                let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                if (norm - 1.0).abs() > AAGC_QUAT_NORM_TOL {
                    return Err(FfiError::value(format!(
                        "{}: quaternion (w, x, y, z) = ({}, {}, {}, {}) has norm {norm:.6}, \
                         not 1 within {AAGC_QUAT_NORM_TOL}",
                        sensor(k),
                        q[0],
                        q[1],
                        q[2],
                        q[3]
                    )));
                }
                quat_wxyz_to_matrix(q.map(|v| v / norm))
            }
            AAGC_ORIENTATION_MATRIX => {
                if let Some(v) = row.iter().find(|v| !v.is_finite()) {
                    return Err(FfiError::value(format!(
                        "{}: matrix entry {v} is not finite",
                        sensor(k)
                    )));
                }
                let m = Mat3::from_fn(|i, j| row[3 * i + j] as f64);
                if !is_rotation(&m, ROTATION_TOL) {
                    return Err(FfiError::value(format!(
                        "{}: the matrix is not a rotation (|RᵀR − I| or |det R − 1| above \
                         {ROTATION_TOL}); rows {:?}",
                        sensor(k),
                        row
                    )));
                }
                m
            }
            other => {
                return Err(FfiError::value(format!(
                    "{what}: orientation_kind {other} is neither AAGC_ORIENTATION_QUAT_WXYZ (0) \
                     nor AAGC_ORIENTATION_MATRIX (1)"
                )));
            }
        };
        let a = &f.acceleration[k];
        if let Some(v) = a.iter().find(|v| !v.is_finite()) {
            return Err(FfiError::value(format!(
                "{}: acceleration component {v} is not finite",
                sensor(k)
            )));
        }
        acc[k] = Vec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
    }
    Ok((ori, acc))
}

/// A runtime pose in the ABI's layout.
pub(crate) fn pose_out(p: &PoseFrame) -> AagcPose {
    const _: () = assert!(NUM_NODES == 15 && NUM_JOINTS == 24 && NUM_SENSORS == 6);
    AagcPose {
        frame: p.frame,
        nodes: std::array::from_fn(|k| mat_to_row_major(&p.nodes[k])),
        global: std::array::from_fn(|j| mat_to_row_major(&p.global[j])),
        local: std::array::from_fn(|j| mat_to_row_major(&p.local[j])),
        local_quat_wxyz: std::array::from_fn(|j| {
            matrix_to_quat_wxyz(&p.local[j]).map(|v| v as f32)
        }),
        positions: std::array::from_fn(|j| vec_to_f32(&p.positions[j])),
        has_root: u32::from(p.root.is_some()),
        contact: p.root.map_or([0.0; 2], |r| r.contact.map(|v| v as f32)),
        root_velocity: p.root.map_or([0.0; 3], |r| vec_to_f32(&r.velocity)),
        translation: p.root.map_or([0.0; 3], |r| vec_to_f32(&r.translation)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{axis_angle_to_matrix, geodesic_angle};

    /// f32 round trip of a rotation, in radians.
    const F32_ANGLE_TOL: f64 = 1e-5;

    fn sample() -> ([Mat3; 6], [Vec3; 6]) {
        let ori = std::array::from_fn(|k| {
            axis_angle_to_matrix(Vec3::new(0.3, -0.2 * k as f64, 0.1 + k as f64))
        });
        let acc = std::array::from_fn(|k| Vec3::new(k as f64, -1.5, 9.0));
        (ori, acc)
    }

    #[test]
    fn struct_layouts_are_the_documented_ones() {
        // Sizes as gcc lays out include/aagc.h on x86-64 (and /tmp/capi_spec.md states for
        // the bindings); a change here is an ABI break.
        use std::mem::{align_of, size_of};
        assert_eq!((size_of::<AagcFrame>(), align_of::<AagcFrame>()), (292, 4));
        assert_eq!((size_of::<AagcPose>(), align_of::<AagcPose>()), (2984, 8));
        assert_eq!(size_of::<AagcModelInfo>(), 32);
        assert_eq!(size_of::<crate::AagcCalibrationOptions>(), 64);
        assert_eq!(size_of::<crate::AagcHeading>(), 104);
        assert_eq!(size_of::<crate::AagcCalibrationParts>(), 648);
    }

    #[test]
    fn both_kinds_give_the_same_rotations() {
        let (ori, acc) = sample();
        for f in [
            AagcFrame::from_matrices(&ori, &acc),
            AagcFrame::from_quaternions(&ori, &acc),
        ] {
            let (o, a) = frame_inputs(&f, "frame").unwrap();
            for k in 0..6 {
                assert!(geodesic_angle(&o[k], &ori[k]) < F32_ANGLE_TOL);
                assert!((a[k] - acc[k]).norm() < 1e-6);
            }
        }
    }

    #[test]
    fn bad_frames_are_refused_naming_the_sensor() {
        let (ori, acc) = sample();
        let q = AagcFrame::from_quaternions(&ori, &acc);
        let m = AagcFrame::from_matrices(&ori, &acc);
        let mut cases: Vec<(AagcFrame, &str)> = Vec::new();
        let mut f = q;
        f.orientation[2][1] = f32::NAN;
        cases.push((f, "sensor 2 (left_shank): quaternion component NaN"));
        let mut f = q;
        f.orientation[0] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        cases.push((f, "sensor 0 (left_forearm): quaternion"));
        let mut f = q;
        f.orientation[4][0] *= 1.01;
        cases.push((f, "sensor 4 (head): quaternion"));
        let mut f = m;
        f.orientation[5][4] = f32::INFINITY;
        cases.push((f, "sensor 5 (pelvis): matrix entry inf"));
        let mut f = m;
        f.orientation[1] = [2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        cases.push((f, "sensor 1 (right_forearm): the matrix is not a rotation"));
        let mut f = m;
        f.orientation[3] = [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        cases.push((f, "sensor 3 (right_shank): the matrix is not a rotation"));
        let mut f = m;
        f.acceleration[3][2] = f32::NEG_INFINITY;
        cases.push((f, "sensor 3 (right_shank): acceleration component -inf"));
        let mut f = m;
        f.orientation_kind = 2;
        cases.push((f, "orientation_kind 2"));
        for (f, want) in cases {
            let e = frame_inputs(&f, "frame").unwrap_err();
            assert_eq!(e.status, crate::AagcStatus::AAGC_BAD_VALUE);
            assert!(e.msg.contains(want), "{} / {want}", e.msg);
        }
        // Slightly off-unit quaternions (within the tolerance) are normalised.
        let mut f = q;
        f.orientation[0][..4].iter_mut().for_each(|v| *v *= 1.0005);
        let (o, _) = frame_inputs(&f, "frame").unwrap();
        assert!(geodesic_angle(&o[0], &ori[0]) < F32_ANGLE_TOL);
        assert!(is_rotation(&o[0], 1e-9));
    }
}
