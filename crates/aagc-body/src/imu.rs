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
    let pos = sensor_positions(motion);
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
