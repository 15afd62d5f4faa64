//! Joint limits of the generator: per SMPL joint an Euler order and a range per axis of the local
//! rotation ([`JOINT_LIMITS`]; orders and anatomical signs in the [module doc](super)), Euler
//! composition and decomposition in any order, and the soft clamp every generated rotation goes
//! through. `aagc stats` reads joint angles in the same orders.

use aagc_body::Mat3;
use aagc_body::rotation::{Axis, axis_rotation};
use aagc_body::skeleton::NUM_JOINTS;
use std::f64::consts::PI;

/// Largest margin of the soft clamp, degrees.
const SOFT_MARGIN_DEG: f64 = 6.0;

pub(super) const DEG: f64 = PI / 180.0;

/// Range of the local rotation of one SMPL joint, as Euler angles in a joint-specific order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Composition order, outermost first: `R = R_{order[0]} · R_{order[1]} · R_{order[2]}`.
    pub order: [Axis; 3],
    /// `[lo, hi]` of the angle about x, y and z (indexed by axis, not by order), degrees.
    /// A range of `[-180, 180]` means unbounded (the pelvis yaw: the heading).
    pub range_deg: [[f64; 2]; 3],
}

pub(super) const XYZ: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

const fn lim(order: [Axis; 3], x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> JointLimit {
    JointLimit {
        order,
        range_deg: [x, y, z],
    }
}

/// The right-side limit of a left-side joint: `(x, y, z) → (x, −y, −z)`.
const fn mirror(l: JointLimit) -> JointLimit {
    let [x, y, z] = l.range_deg;
    JointLimit {
        order: l.order,
        range_deg: [x, [-y[1], -y[0]], [-z[1], -z[0]]],
    }
}

const HIP_L: JointLimit = lim(XYZ, [-130.0, 30.0], [-45.0, 45.0], [-30.0, 50.0]);
const KNEE_L: JointLimit = lim(XYZ, [0.0, 140.0], [-15.0, 15.0], [-8.0, 8.0]);
const ANKLE_L: JointLimit = lim(XYZ, [-35.0, 50.0], [-25.0, 25.0], [-25.0, 25.0]);
const FOOT_L: JointLimit = lim(XYZ, [-50.0, 25.0], [-10.0, 10.0], [-10.0, 10.0]);
const COLLAR_L: JointLimit = lim(XYZ, [-25.0, 15.0], [-25.0, 25.0], [-15.0, 40.0]);
const SHOULDER_L: JointLimit = lim(XYZ, [-170.0, 60.0], [-75.0, 75.0], [-120.0, 95.0]);
const ELBOW_L: JointLimit = lim(
    [Axis::Y, Axis::Z, Axis::X],
    [-60.0, 60.0],
    [-145.0, 0.0],
    [-15.0, 15.0],
);
const WRIST_L: JointLimit = lim(XYZ, [-60.0, 60.0], [-30.0, 30.0], [-75.0, 75.0]);
const HAND_L: JointLimit = lim(XYZ, [-20.0, 20.0], [-20.0, 20.0], [-20.0, 20.0]);

/// Anatomical limits of the local rotation of each SMPL joint (see the module doc for the signs).
///
/// | joint | order | x (deg) | y (deg) | z (deg) |
/// |---|---|---|---|---|
/// | Pelvis (global) | YXZ | −30..60 tilt | free (heading) | −30..30 roll |
/// | L_Hip | XYZ | −130..30 | −45..45 | −30..50 |
/// | L_Knee | XYZ | 0..140 | −15..15 | −8..8 |
/// | Spine1 | XYZ | −20..40 | −20..20 | −20..20 |
/// | Spine2 | XYZ | −15..30 | −15..15 | −15..15 |
/// | Spine3 | XYZ | −15..30 | −20..20 | −15..15 |
/// | L_Ankle | XYZ | −35..50 | −25..25 | −25..25 |
/// | L_Foot | XYZ | −50..25 | −10..10 | −10..10 |
/// | Neck | XYZ | −35..45 | −45..45 | −25..25 |
/// | L_Collar | XYZ | −25..15 | −25..25 | −15..40 |
/// | Head | XYZ | −35..35 | −45..45 | −25..25 |
/// | L_Shoulder | XYZ | −170..60 | −75..75 | −120..95 |
/// | L_Elbow | YZX | −60..60 | −145..0 | −15..15 |
/// | L_Wrist | XYZ | −60..60 | −30..30 | −75..75 |
/// | L_Hand | XYZ | −20..20 | −20..20 | −20..20 |
///
/// Right joints: x the same, y and z negated and swapped (`R_Elbow` y is 0..145).
///
/// Where the table was widened from a first, conservative version, and why anatomy allows it:
/// - **spine** (was Spine1 −15..30 / ±20 / ±15, Spine2–3 −10..25 / ±15 / ±12): the three joints
///   together now allow 100° of flexion, 50° of extension, ±50° of lateral flexion and ±55° of
///   axial rotation. Clinical ranges of the thoracolumbar spine (T1–S1, pelvis excluded) are
///   about 80–105° flexion (lumbar 50–60°, thoracic 30–40°), 45–55° extension, 50–60° lateral
///   flexion per side and 45–60° axial rotation per side, almost all of the rotation thoracic
///   (hence Spine3's wider y). Flexion is weighted to Spine1 (lumbar), as in forward bending.
///   The 12 real clips reach Spine1 x = 36° at p99, beyond the old 30°.
/// - **collar** (was x ±15, y ±20, z −15..30): the sternoclavicular joint elevates the clavicle
///   by up to about 45°, protracts / retracts it by 15–30° each way and rotates it posteriorly
///   about its long axis by 30–50° during full arm elevation (−x; anterior rotation is small);
///   with the scapulohumeral rhythm the collar now takes part of every arm elevation (module
///   doc), up to ~35° of elevation and ~15° of posterior rotation overhead.
pub const JOINT_LIMITS: [JointLimit; NUM_JOINTS] = [
    lim(
        [Axis::Y, Axis::X, Axis::Z],
        [-30.0, 60.0],
        [-180.0, 180.0],
        [-30.0, 30.0],
    ),
    HIP_L,
    mirror(HIP_L),
    lim(XYZ, [-20.0, 40.0], [-20.0, 20.0], [-20.0, 20.0]),
    KNEE_L,
    mirror(KNEE_L),
    lim(XYZ, [-15.0, 30.0], [-15.0, 15.0], [-15.0, 15.0]),
    ANKLE_L,
    mirror(ANKLE_L),
    lim(XYZ, [-15.0, 30.0], [-20.0, 20.0], [-15.0, 15.0]),
    FOOT_L,
    mirror(FOOT_L),
    lim(XYZ, [-35.0, 45.0], [-45.0, 45.0], [-25.0, 25.0]),
    COLLAR_L,
    mirror(COLLAR_L),
    lim(XYZ, [-35.0, 35.0], [-45.0, 45.0], [-25.0, 25.0]),
    SHOULDER_L,
    mirror(SHOULDER_L),
    ELBOW_L,
    mirror(ELBOW_L),
    WRIST_L,
    mirror(WRIST_L),
    HAND_L,
    mirror(HAND_L),
];

pub(super) fn axis_index(a: Axis) -> usize {
    match a {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

/// Composes Euler angles (radians, indexed by axis x, y, z) in `order`, outermost first.
pub fn euler_to_matrix_ordered(order: [Axis; 3], xyz_rad: [f64; 3]) -> Mat3 {
    order.iter().fold(Mat3::identity(), |r, &a| {
        r * axis_rotation(a, xyz_rad[axis_index(a)])
    })
}

/// Decomposes a rotation into Euler angles (radians, indexed by axis x, y, z) of `order`
/// (three distinct axes, outermost first). The middle angle is in `[−π/2, π/2]`, the others in
/// `(−π, π]`; the decomposition is unique while the middle angle is inside `(−π/2, π/2)`.
pub fn matrix_to_euler_ordered(order: [Axis; 3], r: &Mat3) -> [f64; 3] {
    let (a, b, c) = (
        axis_index(order[0]),
        axis_index(order[1]),
        axis_index(order[2]),
    );
    // +1 for the cyclic orders XYZ, YZX, ZXY; −1 for the others.
    let e = if (b + 3 - a) % 3 == 1 { 1.0 } else { -1.0 };
    let mid = (e * r[(a, c)]).clamp(-1.0, 1.0).asin();
    let outer = (-e * r[(b, c)]).atan2(r[(c, c)]);
    let inner = (-e * r[(a, b)]).atan2(r[(a, a)]);
    let mut out = [0.0; 3];
    out[a] = outer;
    out[b] = mid;
    out[c] = inner;
    out
}

/// The Euler angles of a local rotation of joint `j` in the order of [`JOINT_LIMITS`], degrees,
/// indexed by axis (x, y, z).
pub fn joint_euler_deg(j: usize, local: &Mat3) -> [f64; 3] {
    matrix_to_euler_ordered(JOINT_LIMITS[j].order, local).map(|v| v / DEG)
}

/// `true` when the local rotation of joint `j` lies inside [`JOINT_LIMITS`] widened by `tol_deg`.
pub fn within_limits(j: usize, local: &Mat3, tol_deg: f64) -> bool {
    let e = joint_euler_deg(j, local);
    (0..3).all(|k| {
        let [lo, hi] = JOINT_LIMITS[j].range_deg[k];
        e[k] >= lo - tol_deg && e[k] <= hi + tol_deg
    })
}

fn soft_clamp(v: f64, lo: f64, hi: f64) -> f64 {
    let m = SOFT_MARGIN_DEG.min(0.25 * (hi - lo));
    if v > hi - m {
        hi - m * (-(v - (hi - m)) / m).exp()
    } else if v < lo + m {
        lo + m * (-((lo + m) - v) / m).exp()
    } else {
        v
    }
}

/// Softly clamps a local rotation of joint `j` into [`JOINT_LIMITS`] (per Euler component:
/// identity inside the range less a margin, a C¹ exponential approach to the bound beyond).
pub fn clamp_to_limits(j: usize, local: &Mat3) -> Mat3 {
    let l = &JOINT_LIMITS[j];
    let mut e = matrix_to_euler_ordered(l.order, local);
    for k in 0..3 {
        let [lo, hi] = l.range_deg[k];
        if lo <= -180.0 && hi >= 180.0 {
            continue;
        }
        e[k] = soft_clamp(e[k] / DEG, lo, hi) * DEG;
    }
    euler_to_matrix_ordered(l.order, e)
}
