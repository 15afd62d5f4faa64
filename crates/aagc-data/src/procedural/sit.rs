//! Sitting down on an imaginary chair, staying seated (gestures, trunk moves, knees opening and
//! closing) and standing up.

use super::arms::ArmLayer;
use super::common::{
    Action, Angles, KeyTrack, Sample, Side, Style, Wave, crouch, look_track, rest_angles,
    set_pelvis, spread_head, spread_spine, sym, uni,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Sitting down on an imaginary chair, staying seated, standing up.
#[derive(Clone, Debug)]
pub(super) struct Sit {
    base: Angles,
    sit: KeyTrack<1>,
    thigh: f64,
    shank: f64,
    seat_tilt: f64,
    lean: f64,
    abd: f64,
    slouch: f64,
    head: KeyTrack<3>,
    pub(super) arms: Option<ArmLayer>,
    legs: [Wave; 2],
    /// Seated trunk moves (lean forward to the knees, back, sideways, twist) and knees opening
    /// and closing.
    trunk: KeyTrack<3>,
    knees: [Wave; 2],
}

impl Sit {
    pub(super) fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> Self {
        let down = uni(rng, 1.5, 2.5) / s.energy;
        let up = uni(rng, 1.4, 2.4) / s.energy;
        let t0 = uni(rng, 0.2, 0.5);
        let seated = (dur - t0 - down - up - uni(rng, 0.2, 0.5)).max(0.3);
        let mut sit = KeyTrack::constant([0.0]);
        sit.push(t0, down, [1.0]);
        sit.push(t0 + down + seated, up, [0.0]);
        Sit {
            base: rest_angles(s),
            sit,
            thigh: uni(rng, 80.0, 92.0),
            shank: uni(rng, -15.0, 15.0),
            seat_tilt: uni(rng, -10.0, 8.0),
            lean: uni(rng, 20.0, 35.0),
            abd: uni(rng, 3.0, 15.0),
            slouch: uni(rng, 0.0, 25.0),
            head: look_track(rng, dur, 60.0, (-25.0, 30.0)),
            arms: if rng.random_bool(0.6) {
                let both = rng.random_bool(0.4);
                Some(ArmLayer::new(rng, s, dur, both))
            } else {
                None
            },
            legs: [Wave::new(rng, 6.0, 0.1, 0.4), Wave::new(rng, 6.0, 0.1, 0.4)],
            trunk: KeyTrack::random(rng, [0.0; 3], 0.0, dur, (0.5, 1.3), (0.4, 2.5), |r| {
                [uni(r, -15.0, 30.0), sym(r, 30.0), sym(r, 18.0)]
            }),
            knees: [Wave::new(rng, 8.0, 0.1, 0.5), Wave::new(rng, 8.0, 0.1, 0.5)],
        }
    }
}

impl Action for Sit {
    fn sample(&self, t: f64) -> Sample {
        let mut a = self.base;
        let s = self.sit.value(t)[0];
        // Forward lean peaks mid-transition (seat-off / touch-down).
        let lean = self.lean * (PI * s).sin().powi(2);
        let tilt = self.seat_tilt * s + lean;
        let th = self.thigh * s;
        for (k, side) in Side::BOTH.into_iter().enumerate() {
            let shank = self.shank * s + 0.15 * th * (1.0 - s) + self.legs[k].at(t) * s;
            let abd = (self.abd + self.knees[k].at(t)) * s;
            crouch(&mut a, side, th, shank, tilt, abd, 8.0 * s);
        }
        set_pelvis(&mut a, tilt, 0.0, 0.0);
        let tr = self.trunk.value(t).map(|x| x * s);
        spread_spine(&mut a, [self.slouch * s + 0.4 * lean + tr[0], tr[1], tr[2]]);
        let h = self.head.value(t);
        spread_head(&mut a, [h[0] - 0.5 * (tilt + self.slouch * s), h[1], h[2]]);
        if let Some(arms) = &self.arms {
            arms.apply(&mut a, t);
        }
        Sample::new(a)
    }
}
