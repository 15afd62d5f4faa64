//! Resampling motions in time, and bringing them to the pipeline's 60 Hz.
//!
//! # Decisions
//! - Output frame `i` is at time `i / fps` (the first source frame is at time 0), for every `i`
//!   with `i / fps` not after the last source time `(T − 1) / fps_src` (a tolerance of 1e-9
//!   source frames absorbs rounding). So the output never extrapolates.
//! - Each joint's **global** rotation is slerped between the two source frames around the time
//!   (shorter arc), the pelvis position interpolated linearly. Globals rather than locals: the
//!   segment orientations, which the sensors see, move on the geodesic. The two are the same
//!   when only one joint moves.
//! - A time that falls on a source frame (within 1e-9 frames) copies that frame bit for bit, so
//!   120 → 60 Hz keeps every second frame exactly.
//! - [`to_target_fps`] snaps rates within 0.1 % of an integer multiple of 60 Hz (MoMask's BVH
//!   says `Frame Time: 0.016667`, 59.9988 fps; cgspeed's CMU BVH 0.008333 s, 120.0005 fps) to
//!   that multiple and keeps every k-th frame untouched: resampling would blur every frame for a
//!   rounding of the stated frame time.

use crate::TARGET_FPS;
use aagc_body::fk::Pose;
use aagc_body::rotation::slerp;
use aagc_body::{Motion, Vec3};

/// A source time closer than this to a source frame (in frames) counts as on it.
const ON_FRAME_TOL: f64 = 1e-9;
/// Relative distance from `k · 60` Hz under which [`to_target_fps`] decimates instead of
/// resampling.
pub const SNAP_REL_TOL: f64 = 1e-3;

/// Resamples `motion` to `fps` frames per second (module doc): frame `i` at time `i / fps`,
/// up to the last source time; slerp of each joint's global rotation and linear interpolation
/// of the pelvis between the two nearest source frames. Keeps the skeleton.
///
/// # Shapes
/// `[T_src]` → `[floor((T_src − 1) · fps / fps_src) + 1]` frames (empty stays empty).
///
/// # Panics
/// If `fps` or `motion.fps` is not finite and positive (a caller bug: file readers reject such
/// rates).
pub fn resample(motion: &Motion, fps: f64) -> Motion {
    assert!(
        fps.is_finite() && fps > 0.0,
        "resample: target rate {fps} is not positive"
    );
    assert!(
        motion.fps.is_finite() && motion.fps > 0.0,
        "resample: source rate {} is not positive",
        motion.fps
    );
    let n = motion.frames().min(motion.pelvis.len());
    let mut out = Motion {
        fps,
        skeleton: motion.skeleton.clone(),
        pelvis: Vec::new(),
        global: Vec::new(),
    };
    if n == 0 {
        return out;
    }
    let last = (n - 1) as f64;
    // Source frame position of output frame i: u = i · fps_src / fps.
    let ratio = motion.fps / fps;
    let count = ((last / ratio) + ON_FRAME_TOL).floor() as usize + 1;
    out.pelvis.reserve(count);
    out.global.reserve(count);
    for i in 0..count {
        let u = (i as f64 * motion.fps / fps).min(last);
        let nearest = u.round();
        if (u - nearest).abs() <= ON_FRAME_TOL {
            let k = nearest as usize;
            out.pelvis.push(motion.pelvis[k]);
            out.global.push(motion.global[k]);
            continue;
        }
        let k = u.floor() as usize;
        let a = u - k as f64;
        let (g0, g1) = (&motion.global[k], &motion.global[k + 1]);
        let pose: Pose = std::array::from_fn(|j| slerp(&g0[j], &g1[j], a));
        let p: Vec3 = motion.pelvis[k] * (1.0 - a) + motion.pelvis[k + 1] * a;
        out.pelvis.push(p);
        out.global.push(pose);
    }
    out
}

/// `motion` at [`TARGET_FPS`]. A rate within [`SNAP_REL_TOL`] of an integer multiple `k · 60`
/// (files write the frame time rounded, e.g. 0.008333 s = 120.0005 fps, 0.0166667 s =
/// 59.9988 fps) is taken as exactly that multiple and every `k`-th frame is kept, untouched;
/// any other rate is [`resample`]d.
///
/// # Panics
/// As [`resample`], if `motion.fps` is not finite and positive.
pub fn to_target_fps(motion: &Motion) -> Motion {
    let ratio = motion.fps / TARGET_FPS;
    let k = ratio.round();
    if k >= 1.0 && ((ratio - k) / k).abs() < SNAP_REL_TOL {
        let step = k as usize;
        let mut m = motion.clone();
        m.fps = TARGET_FPS;
        m.pelvis = motion.pelvis.iter().step_by(step).copied().collect();
        m.global = motion.global.iter().step_by(step).copied().collect();
        m
    } else {
        resample(motion, TARGET_FPS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{
        axis_angle_to_matrix, geodesic_angle, is_rotation, matrix_to_axis_angle,
    };
    use aagc_body::skeleton::NUM_JOINTS;
    use aagc_body::{Body, Mat3, Skeleton};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Slerp and Rodrigues agree to rounding.
    const ROT_TOL: f64 = 1e-9;
    const POS_TOL_M: f64 = 1e-12;

    fn random_motion(fps: f64, frames: usize, seed: u64) -> Motion {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = || {
            Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        let mut global = Vec::new();
        let mut pelvis = Vec::new();
        for _ in 0..frames {
            global.push(std::array::from_fn(|_| axis_angle_to_matrix(v() * 1.2)));
            pelvis.push(v());
        }
        Motion {
            fps,
            skeleton: Skeleton::smpl(Body::Neutral),
            pelvis,
            global,
        }
    }

    #[test]
    fn halving_the_rate_keeps_every_second_frame_exactly() {
        for frames in [11, 12] {
            let m = random_motion(120.0, frames, 1);
            let r = resample(&m, 60.0);
            assert_eq!(r.fps, 60.0);
            assert_eq!(r.frames(), frames.div_ceil(2));
            for i in 0..r.frames() {
                assert_eq!(r.global[i], m.global[2 * i]);
                assert_eq!(r.pelvis[i], m.pelvis[2 * i]);
            }
        }
    }

    #[test]
    fn doubling_the_rate_puts_midpoints_between_frames() {
        let m = random_motion(30.0, 5, 2);
        let r = resample(&m, 60.0);
        assert_eq!(r.frames(), 9);
        for i in 0..r.frames() {
            if i % 2 == 0 {
                assert_eq!(r.global[i], m.global[i / 2]);
                continue;
            }
            let (a, b) = (&m.global[i / 2], &m.global[i / 2 + 1]);
            for j in 0..NUM_JOINTS {
                // The geodesic midpoint, by Rodrigues: a · exp(½ log(aᵀ b)).
                let half =
                    axis_angle_to_matrix(matrix_to_axis_angle(&(a[j].transpose() * b[j])) * 0.5);
                let want = a[j] * half;
                assert!(
                    (r.global[i][j] - want).amax() < ROT_TOL,
                    "frame {i} joint {j}"
                );
                assert!(is_rotation(&r.global[i][j], ROT_TOL));
            }
            let p = (m.pelvis[i / 2] + m.pelvis[i / 2 + 1]) * 0.5;
            assert!((r.pelvis[i] - p).amax() < POS_TOL_M);
        }
    }

    #[test]
    fn constant_angular_velocity_is_reproduced_analytically() {
        // R(t) = R0 · exp(t ω), p(t) = p0 + v t, sampled at 119.875 fps.
        let src_fps = 119.875;
        let omega = Vec3::new(0.4, -1.1, 2.3); // rad/s, fixed axis
        let r0 = axis_angle_to_matrix(Vec3::new(0.2, 0.7, -0.4));
        let (p0, vel) = (Vec3::new(0.1, 0.9, -0.3), Vec3::new(1.2, 0.0, -0.5));
        let at = |t: f64| -> (Mat3, Vec3) { (r0 * axis_angle_to_matrix(omega * t), p0 + vel * t) };
        let frames = 200;
        let mut m = random_motion(src_fps, frames, 3);
        for k in 0..frames {
            let (r, p) = at(k as f64 / src_fps);
            m.global[k] = [r; NUM_JOINTS];
            m.pelvis[k] = p;
        }
        let r = resample(&m, 60.0);
        let last_t = (frames - 1) as f64 / src_fps;
        assert_eq!(r.frames(), (last_t * 60.0).floor() as usize + 1);
        let mut worst: f64 = 0.0;
        for i in 0..r.frames() {
            let (want, p) = at(i as f64 / 60.0);
            for j in 0..NUM_JOINTS {
                worst = worst.max(geodesic_angle(&r.global[i][j], &want));
            }
            assert!((r.pelvis[i] - p).amax() < 1e-9);
        }
        assert!(worst < ROT_TOL, "max angle error {worst} rad");
        // to_target_fps resamples 119.875 Hz.
        assert_eq!(to_target_fps(&m), r);
    }

    #[test]
    fn near_60_hz_is_relabelled_not_resampled() {
        let m = random_motion(1.0 / 0.016667, 7, 4);
        let t = to_target_fps(&m);
        assert_eq!(t.fps, 60.0);
        assert_eq!(t.global, m.global);
        assert_eq!(t.pelvis, m.pelvis);
        // 59 Hz is resampled: 60 frames span 1 s, giving 61 frames at 60 Hz.
        let m = random_motion(59.0, 60, 5);
        let t = to_target_fps(&m);
        assert_eq!(t.fps, 60.0);
        assert_eq!(t.frames(), 61);
        assert_eq!(t.global[60], m.global[59]);
        assert_ne!(t.global[1], m.global[1]);
        // 120.0005 Hz (a rounded frame time of 0.008333 s) keeps every second frame.
        let m = random_motion(1.0 / 0.008333, 9, 6);
        let t = to_target_fps(&m);
        assert_eq!(t.fps, 60.0);
        let every_second: Vec<_> = m.global.iter().step_by(2).copied().collect();
        assert_eq!(t.global, every_second);
        assert_eq!(t.frames(), 5);
    }

    #[test]
    fn empty_and_single_frame_motions() {
        let m = random_motion(120.0, 0, 6);
        assert_eq!(resample(&m, 60.0).frames(), 0);
        let m = random_motion(120.0, 1, 6);
        let r = resample(&m, 60.0);
        assert_eq!((r.frames(), r.global[0]), (1, m.global[0]));
    }
}
