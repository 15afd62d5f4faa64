//! The paper's metrics and the TransPose/PIP forms, with units in their names.
//!
//! Inputs are pelvis-relative global rotations of the 15 nodes (`[T][15]`, the network's output
//! after [`project_so3`](crate::rotation::project_so3), and the targets). Positions come from FK on
//! the SMPL skeleton with the root fixed at the origin with identity rotation and the non-node
//! joints given identity local rotations (paper §4.3).
//!
//! - **DIP Err** (deg): mean global angle over nodes {0, 1, 11, 12} (hips, shoulders).
//! - **Ang Err** (deg): mean global angle over the 15 nodes.
//! - **Pos Err** (cm): mean position error over the 15 node joints.
//! - **Jerk Err** (km/s³): mean ‖j_pred − j_true‖ over the 15 node joints, with
//!   `j_t = (p_t − 3p_{t−1} + 3p_{t−2} − p_{t−3}) / Δt³`, frames t ≥ 3.
//! - TransPose/PIP form over all 24 joints: SIP error (deg, joints 1, 2, 16, 17), angular error
//!   (deg), positional error (cm), and the jitter of the prediction alone, `mean ‖j_pred‖`, in
//!   TransPose's unit (100 m/s³) and PIP's (km/s³).
//!
//! Per sequence every metric is a mean over frames (and joints); [`MeanStd::of`] then gives the
//! mean and standard deviation over sequences.

use crate::fk::{self, Pose, joint_positions_with_offsets};
use crate::graph::{DIP_NODES, NODE_JOINTS, NUM_NODES};
use crate::rotation::geodesic_angle;
use crate::skeleton::{NUM_JOINTS, PARENTS, Skeleton};
use crate::{Mat3, Vec3};

/// SMPL joints of the SIP error (hips and shoulders).
pub const SIP_JOINTS: [usize; 4] = [1, 2, 16, 17];

/// A 24-joint pelvis-relative global pose from the 15 node rotations: root identity, non-node
/// joints identity local rotation (so their global rotation equals the parent's).
pub fn pose_from_nodes(nodes: &[Mat3; NUM_NODES]) -> Pose {
    let mut g = fk::identity_pose();
    let mut node_iter = 0;
    for j in 1..NUM_JOINTS {
        if node_iter < NUM_NODES && NODE_JOINTS[node_iter] == j {
            g[j] = nodes[node_iter];
            node_iter += 1;
        } else {
            g[j] = g[PARENTS[j].expect("non-root")];
        }
    }
    g
}

/// The 15 node joints' positions (metres, root at the origin, in the frame of the rotations:
/// the pelvis frame for network targets) from the node rotations by FK on `skeleton`, the
/// same FK as the Pos Err of [`paper_errors`]. A node's position depends only on its
/// ancestors' rotations, which are all nodes or the root.
pub fn node_positions(nodes: &[Mat3; NUM_NODES], skeleton: &Skeleton) -> [Vec3; NUM_NODES] {
    let p = root_relative_positions(&pose_from_nodes(nodes), &skeleton.offsets());
    std::array::from_fn(|n| p[NODE_JOINTS[n]])
}

/// Joint positions with the root at the origin, metres, `[24]`.
fn root_relative_positions(g: &Pose, offsets: &[Vec3; NUM_JOINTS]) -> [Vec3; NUM_JOINTS] {
    joint_positions_with_offsets(g, Vec3::zeros(), offsets)
}

/// Jerk per frame t ≥ 3 of a position track, m/s³.
fn jerk(p: &[Vec3], t: usize, fps: f64) -> Vec3 {
    (p[t] - 3.0 * p[t - 1] + 3.0 * p[t - 2] - p[t - 3]) * fps.powi(3)
}

/// Per-frame errors of one sequence in the paper's form.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PaperFrameErrors {
    /// DIP Err per frame, degrees.
    pub dip_err_deg: Vec<f64>,
    /// Ang Err per frame, degrees.
    pub ang_err_deg: Vec<f64>,
    /// Pos Err per frame, centimetres.
    pub pos_err_cm: Vec<f64>,
    /// Jerk Err per frame (frames 3.. only), km/s³.
    pub jerk_err_km_s3: Vec<f64>,
}

/// One sequence's means in the paper's form.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PaperMetrics {
    /// Mean DIP Err, degrees.
    pub dip_err_deg: f64,
    /// Mean Ang Err, degrees.
    pub ang_err_deg: f64,
    /// Mean Pos Err, centimetres.
    pub pos_err_cm: f64,
    /// Mean Jerk Err, km/s³ (NaN for fewer than 4 frames).
    pub jerk_err_km_s3: f64,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

impl PaperFrameErrors {
    /// Frame means.
    pub fn means(&self) -> PaperMetrics {
        PaperMetrics {
            dip_err_deg: mean(&self.dip_err_deg),
            ang_err_deg: mean(&self.ang_err_deg),
            pos_err_cm: mean(&self.pos_err_cm),
            jerk_err_km_s3: mean(&self.jerk_err_km_s3),
        }
    }
}

/// The paper's per-frame errors of one sequence; `fps` for the jerk. Panics if the lengths
/// differ.
pub fn paper_errors(
    pred: &[[Mat3; NUM_NODES]],
    truth: &[[Mat3; NUM_NODES]],
    skeleton: &Skeleton,
    fps: f64,
) -> PaperFrameErrors {
    assert_eq!(
        pred.len(),
        truth.len(),
        "prediction and truth have the same frames"
    );
    let off = skeleton.offsets();
    let pos = |seq: &[[Mat3; NUM_NODES]]| -> Vec<[Vec3; NUM_JOINTS]> {
        seq.iter()
            .map(|n| root_relative_positions(&pose_from_nodes(n), &off))
            .collect()
    };
    let (pp, pt) = (pos(pred), pos(truth));
    let mut e = PaperFrameErrors::default();
    for t in 0..pred.len() {
        let ang: [f64; NUM_NODES] =
            std::array::from_fn(|n| geodesic_angle(&pred[t][n], &truth[t][n]).to_degrees());
        e.ang_err_deg
            .push(ang.iter().sum::<f64>() / NUM_NODES as f64);
        e.dip_err_deg
            .push(DIP_NODES.iter().map(|&n| ang[n]).sum::<f64>() / DIP_NODES.len() as f64);
        let d: f64 = NODE_JOINTS
            .iter()
            .map(|&j| (pp[t][j] - pt[t][j]).norm())
            .sum();
        e.pos_err_cm.push(100.0 * d / NUM_NODES as f64);
        if t >= 3 {
            let s: f64 = NODE_JOINTS
                .iter()
                .map(|&j| {
                    let a: Vec<Vec3> = (t - 3..=t).map(|k| pp[k][j]).collect();
                    let b: Vec<Vec3> = (t - 3..=t).map(|k| pt[k][j]).collect();
                    (jerk(&a, 3, fps) - jerk(&b, 3, fps)).norm()
                })
                .sum();
            e.jerk_err_km_s3.push(s / NUM_NODES as f64 / 1000.0);
        }
    }
    e
}

/// One sequence's means in the TransPose/PIP form (24 joints).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TransPoseMetrics {
    /// SIP error: mean global angle over joints 1, 2, 16, 17, degrees.
    pub sip_err_deg: f64,
    /// Mean global angle over the 24 joints, degrees.
    pub ang_err_deg: f64,
    /// Mean joint position error over the 24 joints, root aligned, centimetres.
    pub pos_err_cm: f64,
    /// Mean jerk magnitude of the predicted joints, in TransPose's unit, 100 m/s³.
    pub jitter_100m_s3: f64,
    /// The same jitter in PIP's unit, km/s³.
    pub jitter_km_s3: f64,
}

/// The TransPose/PIP form from 24-joint pelvis-relative global poses (`[T]`); use
/// [`pose_from_nodes`] for the network's output. Panics if the lengths differ.
pub fn transpose_metrics(
    pred: &[Pose],
    truth: &[Pose],
    skeleton: &Skeleton,
    fps: f64,
) -> TransPoseMetrics {
    assert_eq!(
        pred.len(),
        truth.len(),
        "prediction and truth have the same frames"
    );
    let off = skeleton.offsets();
    let pp: Vec<_> = pred
        .iter()
        .map(|g| root_relative_positions(g, &off))
        .collect();
    let pt: Vec<_> = truth
        .iter()
        .map(|g| root_relative_positions(g, &off))
        .collect();
    let (mut sip, mut ang, mut pos, mut jit) = (vec![], vec![], vec![], vec![]);
    for t in 0..pred.len() {
        let a: [f64; NUM_JOINTS] =
            std::array::from_fn(|j| geodesic_angle(&pred[t][j], &truth[t][j]).to_degrees());
        ang.push(a.iter().sum::<f64>() / NUM_JOINTS as f64);
        sip.push(SIP_JOINTS.iter().map(|&j| a[j]).sum::<f64>() / SIP_JOINTS.len() as f64);
        pos.push(
            100.0
                * (0..NUM_JOINTS)
                    .map(|j| (pp[t][j] - pt[t][j]).norm())
                    .sum::<f64>()
                / NUM_JOINTS as f64,
        );
        if t >= 3 {
            let s: f64 = (0..NUM_JOINTS)
                .map(|j| {
                    let a: Vec<Vec3> = (t - 3..=t).map(|k| pp[k][j]).collect();
                    jerk(&a, 3, fps).norm()
                })
                .sum();
            jit.push(s / NUM_JOINTS as f64);
        }
    }
    let j = mean(&jit);
    TransPoseMetrics {
        sip_err_deg: mean(&sip),
        ang_err_deg: mean(&ang),
        pos_err_cm: mean(&pos),
        jitter_100m_s3: j / 100.0,
        jitter_km_s3: j / 1000.0,
    }
}

/// Mean and (population) standard deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
}

impl MeanStd {
    /// Of a list of values (NaN values are skipped; empty gives NaN).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let v: Vec<f64> = values.into_iter().filter(|x| !x.is_nan()).collect();
        let m = mean(&v);
        let var = mean(&v.iter().map(|x| (x - m) * (x - m)).collect::<Vec<_>>());
        MeanStd {
            mean: m,
            std: var.sqrt(),
        }
    }
}

impl std::fmt::Display for MeanStd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = f.precision().unwrap_or(2);
        write!(f, "{:.p$} (±{:.p$})", self.mean, self.std)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{Axis, axis_rotation};

    fn seq(t: usize, f: impl Fn(usize) -> [Mat3; NUM_NODES]) -> Vec<[Mat3; NUM_NODES]> {
        (0..t).map(f).collect()
    }

    #[test]
    fn perfect_prediction_has_zero_error() {
        let truth = seq(10, |t| {
            std::array::from_fn(|n| axis_rotation(Axis::X, 0.01 * (t + n) as f64))
        });
        let m = paper_errors(&truth, &truth, &Skeleton::default(), 60.0).means();
        assert_eq!(
            m,
            PaperMetrics {
                dip_err_deg: 0.0,
                ang_err_deg: 0.0,
                pos_err_cm: 0.0,
                jerk_err_km_s3: 0.0
            }
        );
    }

    /// One wrong node by a known angle: Ang Err = angle / 15; DIP Err = angle / 4 for a DIP node;
    /// Pos Err from the bone geometry computed by hand.
    #[test]
    fn errors_match_hand_computed_values() {
        let s = Skeleton::default();
        let ang = 30f64;
        let truth = seq(5, |_| [Mat3::identity(); NUM_NODES]);
        // Node 11 = L_Shoulder (joint 16): rotating it moves joints 18 (elbow) ... but only node
        // joints count: L_Elbow (node 13) moves, by |2 sin(θ/2)| · |offset of joint 18|.
        let pred = seq(5, |_| {
            let mut n = [Mat3::identity(); NUM_NODES];
            n[11] = axis_rotation(Axis::Z, ang.to_radians());
            n
        });
        let m = paper_errors(&pred, &truth, &s, 60.0).means();
        assert!((m.ang_err_deg - ang / 15.0).abs() < 1e-9);
        assert!((m.dip_err_deg - ang / 4.0).abs() < 1e-9);
        // The elbow node keeps its own (identity) global rotation, so only its position moves:
        // |R o − o| = 2 sin(θ/2) |o⊥z|, with o the L_Elbow offset (z part is on the axis).
        let o = s.offsets()[18];
        let o_perp = (o.x * o.x + o.y * o.y).sqrt();
        let expect_cm = 100.0 * 2.0 * (ang.to_radians() / 2.0).sin() * o_perp / 15.0;
        assert!(
            (m.pos_err_cm - expect_cm).abs() < 1e-9,
            "{} vs {expect_cm}",
            m.pos_err_cm
        );
        assert!(m.jerk_err_km_s3.abs() < 1e-9, "constant error has no jerk");
    }

    /// The third difference of a cubic is exact: p = c·t³ has jerk 6c (m/s³).
    #[test]
    fn jerk_of_a_cubic_is_six_c() {
        let fps = 60.0;
        let c = Vec3::new(0.5, -2.0, 3.0);
        let p: Vec<Vec3> = (0..6).map(|t| c * (t as f64 / fps).powi(3)).collect();
        for t in 3..6 {
            assert!((jerk(&p, t, fps) - 6.0 * c).amax() < 1e-6);
        }
    }

    #[test]
    fn still_poses_have_no_jitter_and_units_differ_by_ten() {
        let truth: Vec<Pose> = (0..8).map(|_| fk::identity_pose()).collect();
        let pred: Vec<Pose> = (0..8)
            .map(|t| {
                let nodes = std::array::from_fn(|n| {
                    axis_rotation(Axis::Y, 0.02 * (t * t * t) as f64 + 0.1 * n as f64)
                });
                pose_from_nodes(&nodes)
            })
            .collect();
        let still = transpose_metrics(&truth, &truth, &Skeleton::default(), 60.0);
        // Rounding of the third difference, amplified by fps³, stays far below any real jitter.
        const JITTER_ZERO_KM_S3: f64 = 1e-9;
        assert!(still.jitter_km_s3.abs() < JITTER_ZERO_KM_S3);
        assert_eq!((still.ang_err_deg, still.pos_err_cm), (0.0, 0.0));
        let moving = transpose_metrics(&pred, &truth, &Skeleton::default(), 60.0);
        assert!(moving.jitter_km_s3 > 0.0);
        assert!((moving.jitter_100m_s3 - 10.0 * moving.jitter_km_s3).abs() < 1e-12);
    }

    #[test]
    fn pose_from_nodes_gives_non_nodes_their_parent_rotation() {
        let nodes = std::array::from_fn(|n| axis_rotation(Axis::X, 0.1 * (n + 1) as f64));
        let g = pose_from_nodes(&nodes);
        assert_eq!(g[0], Mat3::identity());
        for (n, &j) in NODE_JOINTS.iter().enumerate() {
            assert_eq!(g[j], nodes[n]);
        }
        for j in [7, 8, 10, 11, 20, 21, 22, 23] {
            assert_eq!(g[j], g[PARENTS[j].unwrap()]);
        }
    }

    #[test]
    fn mean_std_of_values() {
        let m = MeanStd::of([1.0, 3.0, f64::NAN]);
        assert_eq!((m.mean, m.std), (2.0, 1.0));
        assert_eq!(format!("{m:.1}"), "2.0 (±1.0)");
    }
}
