//! The floor contact: three sole points per foot and the soft minimum of their heights (see
//! "Root motion and the floor" in the [module doc](super)).

use super::common::{L_ANKLE, L_FOOT};
use aagc_body::fk::Pose;
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Skeleton, Vec3};

/// Height of the soft-lowest sole point above the floor when not jumping, metres.
pub const FLOOR_CLEARANCE_M: f64 = 0.005;

/// Sole points sit this far below the lower rest-pose foot joint, metres.
const SOLE_BELOW_FOOT_JOINT_M: f64 = 0.025;
/// Heel behind the ankle joint, toe tip ahead of the toe joint, metres.
const HEEL_BACK_M: f64 = 0.05;
const TOE_AHEAD_M: f64 = 0.05;
/// Soft-minimum temperature of the floor contact, metres.
pub(super) const CONTACT_TEMP_M: f64 = 0.01;

pub(super) const SOLE_POINTS: usize = 6;

/// The sole points of both feet (see [`sole_points`]).
#[derive(Clone, Debug)]
pub(super) struct SoleModel {
    heel: [Vec3; 2],
    ball: [Vec3; 2],
    toe: [Vec3; 2],
}

impl SoleModel {
    pub(super) fn new(skel: &Skeleton) -> Self {
        let r = &skel.rest_joints;
        let floor = r[L_FOOT].y.min(r[L_FOOT + 1].y) - SOLE_BELOW_FOOT_JOINT_M;
        let mk = |k: usize| {
            let ankle = r[L_ANKLE + k];
            let foot = r[L_FOOT + k];
            (
                Vec3::new(0.0, floor - ankle.y, -HEEL_BACK_M),
                Vec3::new(foot.x - ankle.x, floor - ankle.y, foot.z - ankle.z),
                Vec3::new(0.0, floor - foot.y, TOE_AHEAD_M),
            )
        };
        let (h0, b0, t0) = mk(0);
        let (h1, b1, t1) = mk(1);
        SoleModel {
            heel: [h0, h1],
            ball: [b0, b1],
            toe: [t0, t1],
        }
    }

    pub(super) fn points(&self, g: &Pose, p: &[Vec3; NUM_JOINTS]) -> [Vec3; SOLE_POINTS] {
        let mut out = [Vec3::zeros(); SOLE_POINTS];
        for k in 0..2 {
            let (a, f) = (L_ANKLE + k, L_FOOT + k);
            out[3 * k] = p[a] + g[a] * self.heel[k];
            out[3 * k + 1] = p[a] + g[a] * self.ball[k];
            out[3 * k + 2] = p[f] + g[f] * self.toe[k];
        }
        out
    }
}

/// World positions of the six sole points — left heel, left ball, left toe tip, then the right
/// ones — for global rotations `global` and joint positions `joints` (world, metres). Heel and
/// ball move with the ankle, the toe tip with the toe joint; in the rest pose all six lie
/// 2.5 cm below the lower foot joint (the floor of [`generate_clip`](super::generate_clip)'s
/// output is `y = 0`).
pub fn sole_points(
    skeleton: &Skeleton,
    global: &Pose,
    joints: &[Vec3; NUM_JOINTS],
) -> [Vec3; SOLE_POINTS] {
    SoleModel::new(skeleton).points(global, joints)
}

/// Soft-minimum weights of the sole heights and the soft minimum itself.
pub(super) fn contact_weights(pts: &[Vec3; SOLE_POINTS]) -> ([f64; SOLE_POINTS], f64) {
    let m = pts.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let e: [f64; SOLE_POINTS] = std::array::from_fn(|k| (-(pts[k].y - m) / CONTACT_TEMP_M).exp());
    let s: f64 = e.iter().sum();
    (e.map(|x| x / s), m - CONTACT_TEMP_M * s.ln())
}
