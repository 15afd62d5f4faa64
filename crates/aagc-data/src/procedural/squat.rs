//! Squats: 1–4 repetitions, feet flat, the trunk leaning forward.

use super::arms::ArmLayer;
use super::common::{
    Action, Angles, KeyTrack, L_ELBOW, L_SHOULDER, Sample, Side, Style, crouch, look_track,
    rest_angles, set_pelvis, spread_head, spread_spine, uni,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Squats: 1–4 repetitions, feet flat, trunk leaning forward.
#[derive(Clone, Debug)]
pub(super) struct Squat {
    base: Angles,
    depth: KeyTrack<1>,
    shank_k: f64,
    tilt_k: f64,
    spine_k: f64,
    abd: f64,
    ext: f64,
    pub(super) arms: Option<ArmLayer>,
    arms_forward: bool,
    head: KeyTrack<3>,
}

impl Squat {
    pub(super) fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> Self {
        let mut depth = KeyTrack::constant([0.0]);
        let mut t = uni(rng, 0.3, 0.8);
        let reps = rng.random_range(1..=4u32);
        for _ in 0..reps {
            let down = uni(rng, 0.7, 1.5) / s.energy;
            let hold = uni(rng, 0.0, 0.6);
            let up = uni(rng, 0.6, 1.4) / s.energy;
            if t + down + hold + up > dur - 0.3 {
                break;
            }
            depth.push(t, down, [uni(rng, 45.0, 95.0)]);
            t += down + hold;
            depth.push(t, up, [0.0]);
            t += up + uni(rng, 0.1, 0.6);
        }
        let arms_forward = rng.random_bool(0.5);
        Squat {
            base: rest_angles(s),
            depth,
            shank_k: uni(rng, 0.25, 0.35),
            tilt_k: uni(rng, 0.2, 0.35),
            spine_k: uni(rng, 0.08, 0.3),
            abd: uni(rng, 5.0, 15.0),
            ext: uni(rng, 5.0, 20.0),
            arms: (!arms_forward && rng.random_bool(0.5)).then(|| ArmLayer::new(rng, s, dur, true)),
            arms_forward,
            head: look_track(rng, dur, 25.0, (-10.0, 15.0)),
        }
    }
}

impl Action for Squat {
    fn sample(&self, t: f64) -> Sample {
        let mut a = self.base;
        let th = self.depth.value(t)[0];
        let tilt = self.tilt_k * th;
        let u = th / 95.0;
        for side in Side::BOTH {
            crouch(
                &mut a,
                side,
                th,
                self.shank_k * th,
                tilt,
                self.abd * u,
                self.ext * u,
            );
        }
        set_pelvis(&mut a, tilt, 0.0, 0.0);
        spread_spine(&mut a, [self.spine_k * th, 0.0, 0.0]);
        let h = self.head.value(t);
        spread_head(
            &mut a,
            [h[0] - 0.6 * (tilt + self.spine_k * th), h[1], h[2]],
        );
        if self.arms_forward {
            for side in Side::BOTH {
                let r = a.0[side.joint(L_SHOULDER)];
                let z = if side == Side::L { r[2] } else { -r[2] };
                a.set(L_SHOULDER, side, [-80.0 * u + 3.0 * (1.0 - u), 0.0, z]);
                a.set(L_ELBOW, side, [0.0, -(10.0 + 10.0 * u), 0.0]);
            }
        }
        if let Some(arms) = &self.arms {
            arms.apply(&mut a, t);
        }
        Sample::new(a)
    }
}
