//! Per-joint statistics of local joint rotations, to compare synthetic with real motion.
//!
//! For every SMPL joint and every frame the *local* rotation (relative to the parent; for the
//! pelvis the global orientation) gives
//! - its geodesic angle from the identity (the rest T-pose), degrees, summarised by the 1st, 50th
//!   and 99th percentile;
//! - its Euler angles about x, y and z, degrees, summarised by the 1st and 99th percentile.
//!
//! The Euler angles are taken in the joint's order of [`crate::procedural::JOINT_LIMITS`]
//! (XYZ for most joints, YXZ for the pelvis, YZX for the elbows), the same decomposition the
//! procedural generator's limits use, so the ranges can be read against that table. The order is
//! printed per joint. For the pelvis, y is the heading and its range says little.
//!
//! Percentiles are linear interpolations between the order statistics (`p · (n − 1)`, the usual
//! "type 7"). With no frames every value is NaN. Axes are SMPL axes (+Y up, +Z front, +X left).

use crate::procedural::limits::{JOINT_LIMITS, joint_euler_deg};
use aagc_body::rotation::{Axis, geodesic_angle};
use aagc_body::skeleton::{JOINT_NAMES, NUM_JOINTS};
use aagc_body::{Mat3, Motion};
use std::fmt::Write as _;

/// Ranges of one joint's local rotation over a set of frames, degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRange {
    /// Number of frames summarised.
    pub frames: usize,
    /// Geodesic angle from the identity: `[p1, p50, p99]`, degrees.
    pub angle_deg: [f64; 3],
    /// Euler angles about x, y, z (indexed by axis) in the joint's order: `[p1, p99]` each,
    /// degrees.
    pub euler_deg: [[f64; 2]; 3],
}

/// An accumulator of local joint rotations over any number of motions; [`JointAngleStats::ranges`]
/// summarises them.
#[derive(Clone, Debug, Default)]
pub struct JointAngleStats {
    /// Per joint: geodesic angles, degrees, one per frame.
    angle: Vec<Vec<f64>>,
    /// Per joint and axis: Euler angles, degrees, one per frame.
    euler: Vec<[Vec<f64>; 3]>,
}

impl JointAngleStats {
    /// An empty accumulator.
    pub fn new() -> Self {
        JointAngleStats {
            angle: vec![Vec::new(); NUM_JOINTS],
            euler: (0..NUM_JOINTS).map(|_| Default::default()).collect(),
        }
    }

    /// Adds every frame of `motion` (its local rotations).
    pub fn add(&mut self, motion: &Motion) {
        if self.angle.is_empty() {
            *self = JointAngleStats::new();
        }
        for local in motion.local() {
            for j in 0..NUM_JOINTS {
                self.add_rotation(j, &local[j]);
            }
        }
    }

    /// Adds one local rotation of joint `j`.
    fn add_rotation(&mut self, j: usize, r: &Mat3) {
        self.angle[j].push(geodesic_angle(&Mat3::identity(), r).to_degrees());
        let e = joint_euler_deg(j, r);
        for k in 0..3 {
            self.euler[j][k].push(e[k]);
        }
    }

    /// Frames added so far.
    pub fn frames(&self) -> usize {
        self.angle.first().map_or(0, Vec::len)
    }

    /// The per-joint summary of everything added.
    pub fn ranges(&self) -> [JointRange; NUM_JOINTS] {
        std::array::from_fn(|j| {
            let (angle, euler) = match (self.angle.get(j), self.euler.get(j)) {
                (Some(a), Some(e)) => (a.as_slice(), [&e[0][..], &e[1][..], &e[2][..]]),
                _ => (&[][..], [&[][..]; 3]),
            };
            let a = sorted(angle);
            JointRange {
                frames: a.len(),
                angle_deg: [
                    percentile(&a, 1.0),
                    percentile(&a, 50.0),
                    percentile(&a, 99.0),
                ],
                euler_deg: std::array::from_fn(|k| {
                    let e = sorted(euler[k]);
                    [percentile(&e, 1.0), percentile(&e, 99.0)]
                }),
            }
        })
    }
}

fn sorted(v: &[f64]) -> Vec<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s
}

/// The `p`-th percentile (0–100) of sorted values, interpolating linearly between order
/// statistics; NaN for no values.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let x = (p / 100.0).clamp(0.0, 1.0) * (n - 1) as f64;
            let i = (x.floor() as usize).min(n - 2);
            let f = x - i as f64;
            sorted[i] + f * (sorted[i + 1] - sorted[i])
        }
    }
}

/// Per-joint ranges of the local rotations of all frames of `motions` (see the module doc).
pub fn joint_angle_ranges(motions: &[&Motion]) -> [JointRange; NUM_JOINTS] {
    let mut s = JointAngleStats::new();
    for m in motions {
        s.add(m);
    }
    s.ranges()
}

fn order_name(order: [Axis; 3]) -> String {
    order
        .iter()
        .map(|a| match a {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        })
        .collect()
}

/// A text table with one line per SMPL joint and, side by side, one block per named group
/// (e.g. `("synthetic", …)`, `("real", …)`): the geodesic angle's p1/p50/p99 and the p1..p99
/// range of each Euler component, all in degrees. Values are rounded to whole degrees; `nan`
/// marks a group without frames.
pub fn format_table(rows: &[(&str, [JointRange; NUM_JOINTS])]) -> String {
    const BLOCK: usize = 45;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Local joint rotations, degrees. angle = geodesic angle from the rest T-pose (p1/p50/p99); \
         x, y, z = Euler angles in the joint's order (p1..p99), SMPL axes (+Y up, +Z front, +X left)."
    );
    let mut head1 = format!("{:<11} {:<4}", "", "");
    let mut head2 = format!("{:<11} {:<4}", "joint", "ord");
    for (name, r) in rows {
        let frames = r.first().map_or(0, |j| j.frames);
        let title = format!("{name} ({frames} frames)");
        let _ = write!(head1, " | {title:<BLOCK$}");
        let _ = write!(
            head2,
            " | {:<13} {:<10} {:<10} {:<10}",
            "angle p1/50/99", "x p1..p99", "y p1..p99", "z p1..p99"
        );
    }
    let _ = writeln!(out, "{}", head1.trim_end());
    let _ = writeln!(out, "{}", head2.trim_end());
    let d = |v: f64| {
        if v.is_nan() {
            "nan".to_string()
        } else {
            // Whole degrees, without a "-0".
            format!("{:.0}", v.round() + 0.0)
        }
    };
    for j in 0..NUM_JOINTS {
        let mut line = format!(
            "{:<11} {:<4}",
            JOINT_NAMES[j],
            order_name(JOINT_LIMITS[j].order)
        );
        for (_, r) in rows {
            let jr = &r[j];
            let angle = format!(
                "{}/{}/{}",
                d(jr.angle_deg[0]),
                d(jr.angle_deg[1]),
                d(jr.angle_deg[2])
            );
            let e: Vec<String> = jr
                .euler_deg
                .iter()
                .map(|[lo, hi]| format!("{}..{}", d(*lo), d(*hi)))
                .collect();
            let _ = write!(
                line,
                " | {:<13} {:<10} {:<10} {:<10}",
                angle, e[0], e[1], e[2]
            );
        }
        let _ = writeln!(out, "{}", line.trim_end());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_data::motion_of;
    use aagc_body::Vec3;

    /// Percentiles of hand-built data are exact to rounding.
    const PCT_TOL_DEG: f64 = 1e-9;

    #[test]
    fn percentiles_of_a_ramp() {
        // 0, 1, …, 100 degrees: p1 = 1, p50 = 50, p99 = 99 by construction.
        let ramp: Vec<f64> = (0..=100).map(f64::from).collect();
        let m = motion_of(4, Vec3::x(), &ramp); // L_Knee flexion about +x
        let r = joint_angle_ranges(&[&m]);
        let k = &r[4];
        assert_eq!(k.frames, 101);
        for (got, want) in k.angle_deg.iter().zip([1.0, 50.0, 99.0]) {
            assert!((got - want).abs() < PCT_TOL_DEG, "{got} vs {want}");
        }
        // A pure x rotation: x spans 1..99, y and z stay 0.
        assert!((k.euler_deg[0][0] - 1.0).abs() < PCT_TOL_DEG);
        assert!((k.euler_deg[0][1] - 99.0).abs() < PCT_TOL_DEG);
        for a in 1..3 {
            for v in k.euler_deg[a] {
                assert!(v.abs() < PCT_TOL_DEG);
            }
        }
        // Untouched joints are at the identity.
        assert!(r[7].angle_deg.iter().all(|v| v.abs() < PCT_TOL_DEG));
    }

    #[test]
    fn elbow_flexion_reads_on_y_in_its_order() {
        // Left elbow flexion is −y (order YZX): −10 … −130 degrees. Not reachable as a single XYZ
        // middle angle beyond 90°, which is why the joint's own order is used.
        let deg: Vec<f64> = (0..=120).map(|i| -10.0 - i as f64).collect();
        let m = motion_of(18, Vec3::y(), &deg);
        let k = joint_angle_ranges(&[&m])[18];
        assert!(
            (k.euler_deg[1][0] - (-128.8)).abs() < 1e-6,
            "{:?}",
            k.euler_deg
        );
        assert!((k.euler_deg[1][1] - (-11.2)).abs() < 1e-6);
        assert!((k.angle_deg[1] - 70.0).abs() < 1e-9);
    }

    #[test]
    fn several_motions_pool_their_frames() {
        let a = motion_of(3, Vec3::z(), &[10.0; 50]);
        let b = motion_of(3, Vec3::z(), &[20.0; 50]);
        let r = joint_angle_ranges(&[&a, &b]);
        assert_eq!(r[3].frames, 100);
        assert!((r[3].angle_deg[0] - 10.0).abs() < PCT_TOL_DEG);
        assert!((r[3].angle_deg[2] - 20.0).abs() < PCT_TOL_DEG);
        assert!((r[3].angle_deg[1] - 15.0).abs() < PCT_TOL_DEG);
    }

    #[test]
    fn empty_input_gives_nan_and_the_table_says_so() {
        let r = joint_angle_ranges(&[]);
        assert_eq!(r[0].frames, 0);
        assert!(r[0].angle_deg[1].is_nan());
        let t = format_table(&[("none", r)]);
        assert!(t.contains("nan"));
    }
}
