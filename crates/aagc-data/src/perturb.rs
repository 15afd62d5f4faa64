//! Real-sensor errors on IMU data: the training-time augmentation of `aagc train --perturb`
//! and the test-time perturbation of `aagc eval --perturb`, one model for both.
//!
//! Virtual IMUs are perfect: the orientation is the bone's, the acceleration the second
//! difference of an exact point on it. A real, calibrated IMU differs (TransPose and PIP report
//! the same kinds of error for Xsens sensors; consumer AHRS such as the BNO08x are worse):
//! - **orientation**: a constant sensor-to-bone error left by the calibration (`mount_deg`), a
//!   constant heading error about the world's vertical (`heading_deg`, magnetometer), a heading
//!   drift that grows as a random walk (`drift_deg_per_10s`) and white noise (`ori_noise_deg`);
//! - **acceleration**: the sensor sits a few centimetres off the bone point the synthesis used
//!   (`offset_m`: it then also measures `α × r + ω × (ω × r)`), has a per-axis scale error
//!   (`acc_scale`), a constant bias (`acc_bias`) and white noise (`acc_noise`), all in the
//!   sensor's own frame; and the free acceleration is computed with the *erroneous* orientation,
//!   so an orientation error of θ leaves up to `g sin θ` of gravity in it (≈ 0.17 m/s² per
//!   degree).
//!
//! # The model (per sensor k, frame t; world frame SMPL, +Y up, m/s², seconds)
//! Specific force at the offset point: `f = a + α × (R r) + ω × (ω × (R r)) + g ŷ` with ω, α
//! the bone's angular velocity and acceleration from the orientation track (central
//! differences), `g = 9.81`. Measured orientation `R̃ = Rz_ŷ(h + d(t)) R M W(t)` (heading error
//! h, drift d, mount error M, white noise W). Measured specific force in the sensor frame
//! `m = (1 + s) ⊙ (Rᵀ f) + b + n(t)`. The free acceleration a user feeds in is then
//! `ã = R̃ m − g ŷ`. Every constant is drawn once per sensor and sequence; `h`, `M`, the
//! per-axis angles of `W`, `r`, `s`, `b` and `n` are zero-mean normal with the stated standard
//! deviation (per axis), `d` a random walk with `d(0) = 0` whose standard deviation after 10 s
//! is `drift_deg_per_10s`.
//!
//! [`SensorNoise::default`] is "a good consumer IMU after a T-pose calibration"; a user with
//! other sensors can state theirs. With [`SensorNoise::none`] the output equals the input.

use aagc_body::imu::Imu;
use aagc_body::rotation::{axis_angle_to_matrix, matrix_to_axis_angle};
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Gravity, m/s² (the synthesis's and the model's; the value only matters for the coupling of
/// orientation errors into the free acceleration).
pub const GRAVITY: f64 = 9.81;

/// Standard deviations of the sensor errors (module doc). Degrees, metres, m/s², and a
/// relative scale.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorNoise {
    /// Constant sensor-to-bone orientation error per axis, degrees.
    pub mount_deg: f64,
    /// Constant heading error about the world vertical, degrees.
    pub heading_deg: f64,
    /// Heading drift (random walk) after 10 s, degrees.
    pub drift_deg_per_10s: f64,
    /// White orientation noise per axis and frame, degrees.
    pub ori_noise_deg: f64,
    /// Position of the sensor off the synthesis point, per axis in the bone frame, metres.
    pub offset_m: f64,
    /// Relative per-axis scale error of the accelerometer.
    pub acc_scale: f64,
    /// Constant accelerometer bias per axis, m/s².
    pub acc_bias: f64,
    /// White accelerometer noise per axis and frame, m/s².
    pub acc_noise: f64,
}

impl Default for SensorNoise {
    /// A good consumer IMU after a T-pose calibration: mount 3°, heading 3°, drift 2° per 10 s,
    /// orientation noise 0.5°, offset 2 cm, scale 2 %, bias 0.1 m/s², noise 0.15 m/s².
    fn default() -> Self {
        SensorNoise {
            mount_deg: 3.0,
            heading_deg: 3.0,
            drift_deg_per_10s: 2.0,
            ori_noise_deg: 0.5,
            offset_m: 0.02,
            acc_scale: 0.02,
            acc_bias: 0.1,
            acc_noise: 0.15,
        }
    }
}

impl SensorNoise {
    /// No error at all: [`perturb`] returns its input.
    pub fn none() -> Self {
        SensorNoise {
            mount_deg: 0.0,
            heading_deg: 0.0,
            drift_deg_per_10s: 0.0,
            ori_noise_deg: 0.0,
            offset_m: 0.0,
            acc_scale: 0.0,
            acc_bias: 0.0,
            acc_noise: 0.0,
        }
    }

    /// Every standard deviation times `k` (`k = 0`: none; 2: twice the default's errors).
    pub fn scaled(&self, k: f64) -> Self {
        SensorNoise {
            mount_deg: self.mount_deg * k,
            heading_deg: self.heading_deg * k,
            drift_deg_per_10s: self.drift_deg_per_10s * k,
            ori_noise_deg: self.ori_noise_deg * k,
            offset_m: self.offset_m * k,
            acc_scale: self.acc_scale * k,
            acc_bias: self.acc_bias * k,
            acc_noise: self.acc_noise * k,
        }
    }

    /// Whether every standard deviation is zero.
    pub fn is_none(&self) -> bool {
        *self == SensorNoise::none()
    }

    /// Checks that every value is finite and non-negative; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("mount_deg", self.mount_deg),
            ("heading_deg", self.heading_deg),
            ("drift_deg_per_10s", self.drift_deg_per_10s),
            ("ori_noise_deg", self.ori_noise_deg),
            ("offset_m", self.offset_m),
            ("acc_scale", self.acc_scale),
            ("acc_bias", self.acc_bias),
            ("acc_noise", self.acc_noise),
        ];
        for (name, v) in fields {
            if !v.is_finite() || v < 0.0 {
                return Err(format!(
                    "sensor noise `{name}` = {v}: must be finite and ≥ 0"
                ));
            }
        }
        Ok(())
    }
}

/// `N(0, σ)` per axis (σ = 0 gives zeros without drawing, so that a zero field leaves the
/// random stream of the others unchanged).
fn normal3(rng: &mut impl Rng, sigma: f64) -> Vec3 {
    if sigma <= 0.0 {
        return Vec3::zeros();
    }
    let d = Normal::new(0.0, sigma).expect("finite σ > 0");
    Vec3::new(d.sample(rng), d.sample(rng), d.sample(rng))
}

fn normal(rng: &mut impl Rng, sigma: f64) -> f64 {
    if sigma <= 0.0 {
        return 0.0;
    }
    Normal::new(0.0, sigma).expect("finite σ > 0").sample(rng)
}

fn yaw(rad: f64) -> Mat3 {
    axis_angle_to_matrix(Vec3::new(0.0, rad, 0.0))
}

/// World-frame angular velocities `[T]` (rad/s) of an orientation track at `fps`: central
/// differences of `log(R_{t+1} R_{t−1}ᵀ) / 2Δt`, one-sided at the ends; zeros for `T < 2`.
pub fn angular_velocity(ori: &[Mat3], fps: f64) -> Vec<Vec3> {
    let t = ori.len();
    if t < 2 {
        return vec![Vec3::zeros(); t];
    }
    (0..t)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(t - 1));
            let dt = (b - a) as f64 / fps;
            matrix_to_axis_angle(&(ori[b] * ori[a].transpose())) / dt
        })
        .collect()
}

/// Derivative of a vector track (central differences, one-sided at the ends).
fn derivative(v: &[Vec3], fps: f64) -> Vec<Vec3> {
    let t = v.len();
    if t < 2 {
        return vec![Vec3::zeros(); t];
    }
    (0..t)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(t - 1));
            (v[b] - v[a]) * (fps / (b - a) as f64)
        })
        .collect()
}

/// `imu` as a real sensor set with errors of `noise` would report it (module doc). Draws every
/// constant and noise value from `rng`; deterministic for a seeded `rng`.
pub fn perturb(imu: &Imu, noise: &SensorNoise, rng: &mut impl Rng) -> Imu {
    let frames = imu.frames();
    let mut out = imu.clone();
    if noise.is_none() || frames == 0 {
        return out;
    }
    let deg = std::f64::consts::PI / 180.0;
    let up = Vec3::new(0.0, GRAVITY, 0.0);
    let drift_step = noise.drift_deg_per_10s * deg / (10.0 * imu.fps).sqrt();
    for k in 0..NUM_SENSORS {
        let mount = axis_angle_to_matrix(normal3(rng, noise.mount_deg * deg));
        let heading = normal(rng, noise.heading_deg * deg);
        let offset = normal3(rng, noise.offset_m);
        let scale = Vec3::repeat(1.0) + normal3(rng, noise.acc_scale);
        let bias = normal3(rng, noise.acc_bias);
        let track: Vec<Mat3> = imu.ori.iter().map(|o| o[k]).collect();
        let (omega, alpha) = if noise.offset_m > 0.0 {
            let w = angular_velocity(&track, imu.fps);
            let a = derivative(&w, imu.fps);
            (w, a)
        } else {
            (vec![Vec3::zeros(); frames], vec![Vec3::zeros(); frames])
        };
        let mut drift = 0.0;
        for t in 0..frames {
            let r = track[t];
            let lever = r * offset;
            let f = imu.acc[t][k]
                + alpha[t].cross(&lever)
                + omega[t].cross(&omega[t].cross(&lever))
                + up;
            let white = axis_angle_to_matrix(normal3(rng, noise.ori_noise_deg * deg));
            let r_meas = yaw(heading + drift) * r * mount * white;
            let m =
                (r.transpose() * f).component_mul(&scale) + bias + normal3(rng, noise.acc_noise);
            out.ori[t][k] = r_meas;
            out.acc[t][k] = r_meas * m - up;
            drift += normal(rng, drift_step);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::geodesic_angle;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A smooth sensor stream: rotations about fixed axes, accelerations of a few m/s².
    fn stream(frames: usize) -> Imu {
        let (ori, acc) = (0..frames)
            .map(|t| {
                let s = t as f64 / 60.0;
                let ori = std::array::from_fn(|k| {
                    axis_angle_to_matrix(
                        Vec3::new(0.3, 0.5 + 0.1 * k as f64, -0.2) * (2.0 * s).sin(),
                    )
                });
                let acc =
                    std::array::from_fn(|k| Vec3::new(1.0, -2.0, 0.5) * (3.0 * s + k as f64).cos());
                (ori, acc)
            })
            .unzip();
        Imu {
            fps: 60.0,
            ori,
            acc,
        }
    }

    fn max_angle_deg(a: &Imu, b: &Imu) -> f64 {
        a.ori
            .iter()
            .zip(&b.ori)
            .flat_map(|(x, y)| (0..NUM_SENSORS).map(move |k| geodesic_angle(&x[k], &y[k])))
            .fold(0.0, f64::max)
            .to_degrees()
    }

    fn acc_rms_diff(a: &Imu, b: &Imu) -> f64 {
        let n = (a.frames() * NUM_SENSORS) as f64;
        (a.acc
            .iter()
            .zip(&b.acc)
            .flat_map(|(x, y)| (0..NUM_SENSORS).map(move |k| (x[k] - y[k]).norm_squared()))
            .sum::<f64>()
            / n)
            .sqrt()
    }

    #[test]
    fn no_noise_is_the_identity() {
        let imu = stream(50);
        let out = perturb(
            &imu,
            &SensorNoise::none(),
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert_eq!(out, imu);
        assert!(SensorNoise::default().scaled(0.0).is_none());
    }

    /// Each error alone has the size it is meant to have (table-driven): the measured
    /// orientation and acceleration differences of one field against its stated σ.
    #[test]
    fn each_error_has_its_stated_size() {
        let imu = stream(600);
        let z = SensorNoise::none();
        // (noise, expected max angle range (deg), expected acc RMS difference range (m/s²))
        let cases = [
            (
                SensorNoise {
                    mount_deg: 3.0,
                    ..z
                },
                (1.0, 15.0),
                (0.05, 2.0),
            ),
            (
                SensorNoise {
                    heading_deg: 3.0,
                    ..z
                },
                (0.5, 15.0),
                (0.0, 0.5),
            ),
            (
                SensorNoise {
                    ori_noise_deg: 0.5,
                    ..z
                },
                (0.5, 5.0),
                (0.02, 0.5),
            ),
            (
                SensorNoise {
                    acc_noise: 0.15,
                    ..z
                },
                (0.0, 1e-9),
                (0.15, 0.4),
            ),
            (SensorNoise { acc_bias: 0.1, ..z }, (0.0, 1e-9), (0.02, 0.5)),
            (
                SensorNoise {
                    offset_m: 0.02,
                    ..z
                },
                (0.0, 1e-9),
                (0.001, 0.5),
            ),
        ];
        for (i, (noise, (a_lo, a_hi), (r_lo, r_hi))) in cases.into_iter().enumerate() {
            let out = perturb(&imu, &noise, &mut ChaCha8Rng::seed_from_u64(7));
            let ang = max_angle_deg(&imu, &out);
            let rms = acc_rms_diff(&imu, &out);
            assert!(ang >= a_lo && ang <= a_hi, "case {i}: max angle {ang}°");
            assert!(rms >= r_lo && rms <= r_hi, "case {i}: acc RMS diff {rms}");
        }
    }

    /// An orientation error `Q = R̃ Rᵀ` (angle θ) leaves gravity in the free acceleration:
    /// `|ã| = g |Q ŷ − ŷ|`, at most `g · 2 sin(θ/2)` (all of it when the error axis is
    /// horizontal, none about the vertical).
    #[test]
    fn orientation_errors_leak_gravity() {
        let mut imu = stream(10);
        imu.acc
            .iter_mut()
            .for_each(|a| *a = [Vec3::zeros(); NUM_SENSORS]);
        let noise = SensorNoise {
            mount_deg: 2.0,
            ..SensorNoise::none()
        };
        let out = perturb(&imu, &noise, &mut ChaCha8Rng::seed_from_u64(3));
        let up = Vec3::new(0.0, 1.0, 0.0);
        for k in 0..NUM_SENSORS {
            let q = out.ori[0][k] * imu.ori[0][k].transpose();
            let theta = geodesic_angle(&imu.ori[0][k], &out.ori[0][k]);
            let leak = out.acc[0][k].norm();
            let want = GRAVITY * (q * up - up).norm();
            assert!((leak - want).abs() < 1e-9, "sensor {k}: {leak} vs {want}");
            assert!(leak > 0.0 && leak <= GRAVITY * 2.0 * (theta / 2.0).sin() + 1e-12);
        }
    }

    /// The heading drift is a random walk: its spread after 10 s is the stated σ.
    #[test]
    fn drift_grows_as_stated() {
        let imu = stream(601);
        let noise = SensorNoise {
            drift_deg_per_10s: 2.0,
            ..SensorNoise::none()
        };
        let mut sq = 0.0;
        let runs = 200;
        for seed in 0..runs {
            let out = perturb(&imu, &noise, &mut ChaCha8Rng::seed_from_u64(seed));
            for k in 0..NUM_SENSORS {
                sq += geodesic_angle(&imu.ori[600][k], &out.ori[600][k])
                    .to_degrees()
                    .powi(2);
            }
        }
        let sd = (sq / (runs as f64 * NUM_SENSORS as f64)).sqrt();
        // 1,200 samples: the sample σ is within ±10 % of 2° far beyond 3 standard errors.
        assert!((sd - 2.0).abs() < 0.2, "drift σ after 10 s: {sd}°");
    }

    #[test]
    fn angular_velocity_of_a_constant_spin() {
        let w = Vec3::new(0.0, 1.5, 0.0);
        let ori: Vec<Mat3> = (0..20)
            .map(|t| axis_angle_to_matrix(w * (t as f64 / 60.0)))
            .collect();
        for v in angular_velocity(&ori, 60.0) {
            assert!((v - w).norm() < 1e-9);
        }
    }

    #[test]
    fn bad_values_are_named() {
        let e = SensorNoise {
            acc_noise: -1.0,
            ..SensorNoise::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("acc_noise"), "{e}");
        assert!(SensorNoise::default().validate().is_ok());
    }
}
