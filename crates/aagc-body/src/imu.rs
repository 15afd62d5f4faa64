//! Virtual IMUs: sensor orientations and free (gravity-free) accelerations from a motion.
//!
//! Orientation of sensor k = global rotation of joint `SENSOR_JOINTS[k]`. Position = joint +
//! `R_joint · offset_k`. Acceleration = second difference of the position with smoothing `n`
//! (TransPose `_syn_acc`): `a_t = (p_{t−n} + p_{t+n} − 2 p_t) · fps² / n²` where the window fits,
//! `n = 1` near the ends, and at the first and last frame the second difference of the three
//! nearest frames (TransPose writes zeros there; a one-sided difference keeps the value
//! physical). World frame, m/s².

use crate::motion::Motion;
use crate::sensors::{NUM_SENSORS, SENSOR_JOINTS};
use crate::{Mat3, Vec3};

/// The default acceleration smoothing (TransPose, DESIGN.md).
pub const DEFAULT_SMOOTHING: usize = 4;

/// Virtual or real IMU data for the six sensors in sensor order.
///
/// # Shapes
/// `ori: [T][6]` rotation matrices (sensor → world), `acc: [T][6]` free acceleration, world
/// frame, m/s².
#[derive(Clone, Debug, PartialEq)]
pub struct Imu {
    /// Frames per second.
    pub fps: f64,
    /// Sensor orientations per frame.
    pub ori: Vec<[Mat3; NUM_SENSORS]>,
    /// Sensor accelerations per frame (world frame, gravity removed), m/s².
    pub acc: Vec<[Vec3; NUM_SENSORS]>,
}

impl Imu {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.ori.len()
    }

    /// Root-mean-square acceleration magnitude per sensor over all frames, m/s².
    pub fn acc_rms(&self) -> [f64; NUM_SENSORS] {
        let t = self.acc.len().max(1) as f64;
        std::array::from_fn(|k| {
            (self.acc.iter().map(|a| a[k].norm_squared()).sum::<f64>() / t).sqrt()
        })
    }
}

/// World positions of the six sensors per frame, `[T][6]`, metres.
pub fn sensor_positions(motion: &Motion) -> Vec<[Vec3; NUM_SENSORS]> {
    motion
        .joint_positions()
        .iter()
        .zip(&motion.global)
        .map(|(p, g)| {
            std::array::from_fn(|k| {
                let j = SENSOR_JOINTS[k];
                p[j] + g[j] * motion.skeleton.sensor_offsets[k]
            })
        })
        .collect()
}

/// Second-difference acceleration of a position track sampled at `fps`, with smoothing `n`
/// (see the module doc). Fewer than 3 frames give zeros.
pub fn acceleration(positions: &[Vec3], fps: f64, n: usize) -> Vec<Vec3> {
    let t_len = positions.len();
    let mut acc = vec![Vec3::zeros(); t_len];
    if t_len < 3 {
        return acc;
    }
    let f2 = fps * fps;
    let n = n.max(1);
    for t in 0..t_len {
        let (c, m) = if t == 0 {
            (1, 1)
        } else if t == t_len - 1 {
            (t_len - 2, 1)
        } else if t >= n && t + n < t_len {
            (t, n)
        } else {
            (t, 1)
        };
        acc[t] = (positions[c - m] + positions[c + m] - 2.0 * positions[c]) * (f2 / (m * m) as f64);
    }
    acc
}

/// Synthesises the six virtual IMUs of a motion with acceleration smoothing `n`.
pub fn synthesize(motion: &Motion, n: usize) -> Imu {
    from_positions(motion, &sensor_positions(motion), n)
}

/// The six virtual IMUs of a motion from given sensor position tracks `pos [T][6]` (world,
/// metres; e.g. mesh vertices): orientation = global rotation of joint `SENSOR_JOINTS[k]`,
/// acceleration = [`acceleration`] of each track with smoothing `n` (m/s², gravity-free).
pub fn from_positions(motion: &Motion, pos: &[[Vec3; NUM_SENSORS]], n: usize) -> Imu {
    let mut acc = vec![[Vec3::zeros(); NUM_SENSORS]; pos.len()];
    for k in 0..NUM_SENSORS {
        let track: Vec<Vec3> = pos.iter().map(|p| p[k]).collect();
        for (t, a) in acceleration(&track, motion.fps, n).into_iter().enumerate() {
            acc[t][k] = a;
        }
    }
    let ori = motion
        .global
        .iter()
        .map(|g| std::array::from_fn(|k| g[SENSOR_JOINTS[k]]))
        .collect();
    Imu {
        fps: motion.fps,
        ori,
        acc,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fk::identity_pose;
    use crate::rotation::{Axis, axis_rotation, is_rotation};
    use crate::testutil::random_motion;
    use crate::{Body, Skeleton};
    use proptest::prelude::*;

    /// Relative tolerance of the circular-motion check (the 1 %).
    const CIRCULAR_REL_TOL: f64 = 0.01;
    /// Absolute tolerance for "zero" acceleration of uniform motion, m/s² (rounding × fps²).
    const ZERO_ACC_TOL: f64 = 1e-6;

    fn still_motion(
        frames: usize,
        pelvis: impl Fn(f64) -> Vec3,
        rot: impl Fn(f64) -> Mat3,
    ) -> Motion {
        let fps = 60.0;
        let global = (0..frames)
            .map(|t| {
                let r = rot(t as f64 / fps);
                let mut g = identity_pose();
                for x in g.iter_mut() {
                    *x = r;
                }
                g
            })
            .collect();
        Motion {
            fps,
            skeleton: Skeleton::smpl(Body::Neutral),
            pelvis: (0..frames).map(|t| pelvis(t as f64 / fps)).collect(),
            global,
        }
    }

    proptest! {
        /// Acceptance: uniform linear motion gives zero acceleration at every frame, every sensor.
        #[test]
        fn uniform_linear_motion_has_zero_acceleration(
            v in prop::array::uniform3(-5.0f64..5.0), p0 in prop::array::uniform3(-3.0f64..3.0),
            yaw in -3.0f64..3.0, n in 1usize..6, frames in 3usize..200,
        ) {
            let (v, p0) = (Vec3::from(v), Vec3::from(p0));
            let m = still_motion(frames, |t| p0 + v * t, |_| axis_rotation(Axis::Y, yaw));
            let imu = synthesize(&m, n);
            for a in imu.acc.iter().flatten() {
                prop_assert!(a.norm() < ZERO_ACC_TOL, "{a}");
            }
        }

        /// Acceptance: a body spinning about the vertical axis through its pelvis at ω moves each
        /// sensor on a circle of radius r (its horizontal distance from the axis); the synthetic
        /// acceleration is ω²r towards the axis within 1 %. Frames 1..T−1 (the two end frames
        /// use a one-sided stencil, checked for magnitude only).
        #[test]
        fn uniform_circular_motion_gives_omega_squared_r(omega in 0.5f64..4.0, n in 1usize..=4, frames in 20usize..300) {
            let pelvis = Vec3::new(0.3, 0.9, -0.2);
            let m = still_motion(frames, |_| pelvis, |t| axis_rotation(Axis::Y, omega * t));
            let imu = synthesize(&m, n);
            let pos = sensor_positions(&m);
            for t in 0..frames {
                for k in 0..NUM_SENSORS {
                    let mut radial = pos[t][k] - pelvis;
                    radial.y = 0.0;
                    let expect = -omega * omega * radial;
                    let a = imu.acc[t][k];
                    let tol = CIRCULAR_REL_TOL * expect.norm() + ZERO_ACC_TOL;
                    if t == 0 || t == frames - 1 {
                        prop_assert!((a.norm() - expect.norm()).abs() <= tol);
                    } else {
                        prop_assert!((a - expect).norm() <= tol, "t={t} k={k}: {a} vs {expect}");
                    }
                }
            }
        }

        /// Acceptance: sensor orientations of smooth random motions are orthonormal to 1e-5.
        #[test]
        fn orientations_are_rotations(seed in any::<u64>()) {
            let imu = synthesize(&random_motion(seed, 30, Skeleton::default()), DEFAULT_SMOOTHING);
            for r in imu.ori.iter().flatten() {
                prop_assert!(is_rotation(r, 1e-5));
            }
        }
    }

    #[test]
    fn acceleration_stencil_matches_the_formula() {
        // p_t = t² (metres, per frame index): second difference is 2 / frame² -> 2·fps².
        let fps = 60.0;
        let p: Vec<Vec3> = (0..20)
            .map(|t| Vec3::new((t * t) as f64, 0.0, 0.0))
            .collect();
        for a in acceleration(&p, fps, 4) {
            assert!((a.x - 2.0 * fps * fps).abs() < 1e-6);
        }
        assert_eq!(acceleration(&p[..2], fps, 4), vec![Vec3::zeros(); 2]);
    }
}
