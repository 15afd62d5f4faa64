//! Test helpers: smooth random motions from a seed (no RNG dependency: SplitMix64).

use crate::fk::Pose;
use crate::rotation::axis_angle_to_matrix;
use crate::{Motion, Skeleton, Vec3};

fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// A smooth random motion: every joint swings about a random axis with a random amplitude
/// (< 1 rad), frequency (< 2 Hz) and phase; the pelvis wanders smoothly.
pub fn random_motion(seed: u64, frames: usize, skeleton: Skeleton) -> Motion {
    let mut s = seed;
    let params: Vec<(Vec3, f64, f64, f64)> = (0..24)
        .map(|_| {
            let axis = Vec3::new(splitmix(&mut s), splitmix(&mut s), splitmix(&mut s));
            let axis = axis.try_normalize(1e-6).unwrap_or(Vec3::x());
            (
                axis,
                splitmix(&mut s).abs(),
                2.0 * splitmix(&mut s).abs(),
                3.0 * splitmix(&mut s),
            )
        })
        .collect();
    let drift = Vec3::new(splitmix(&mut s), 0.2 * splitmix(&mut s), splitmix(&mut s));
    let fps = 60.0;
    let local: Vec<Pose> = (0..frames)
        .map(|t| {
            let tt = t as f64 / fps;
            std::array::from_fn(|j| {
                let (a, amp, f, ph) = params[j];
                axis_angle_to_matrix(a * amp * (std::f64::consts::TAU * f * tt + ph).sin())
            })
        })
        .collect();
    let pelvis = (0..frames)
        .map(|t| {
            let tt = t as f64 / fps;
            Vec3::new(0.0, 0.9, 0.0) + drift * (0.7 * tt).sin()
        })
        .collect();
    Motion::from_local(fps, skeleton, pelvis, &local)
}
