//! Jumps (crouch, push-off, ballistic flight, landing) and jumping jacks.

use super::common::{
    Action, Angles, GRAVITY_MPS2, L_ANKLE, L_ELBOW, L_FOOT, L_SHOULDER, Sample, Side, Style,
    crouch, lerp, min_jerk, rest_angles, set_pelvis, spread_head, spread_spine, uni,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// One jump's timeline (seconds, local): crouch from `t_crouch`, lift ramp from `t_lift`,
/// take-off at `t_lift + ramp`, touch-down at `t_land`, lift zero again at `t_land + ramp`.
#[derive(Clone, Copy, Debug)]
struct JumpEvent {
    t_crouch: f64,
    depth: f64,
    t_lift: f64,
    ramp: f64,
    v0: f64,
    t_land: f64,
    land_depth: f64,
    recover: f64,
    forward: f64,
    tuck: f64,
    /// Jumping jack: the open state (0 feet together and arms down, 1 feet apart and arms up)
    /// before and after this jump; the legs change in flight, the arms from push-off to landing.
    jack: [f64; 2],
}

impl JumpEvent {
    /// Open state of the legs (0–1) of a jumping jack at local time `t`.
    fn jack_legs(&self, t: f64) -> f64 {
        let t_off = self.t_lift + self.ramp;
        lerp(
            self.jack[0],
            self.jack[1],
            min_jerk((t - t_off) / self.flight()),
        )
    }

    /// Open state of the arms (0–1) of a jumping jack at local time `t`.
    fn jack_arms(&self, t: f64) -> f64 {
        let t0 = self.t_lift - PUSH_OFF_S;
        lerp(
            self.jack[0],
            self.jack[1],
            min_jerk((t - t0) / (self.t_land - t0)),
        )
    }

    fn flight(&self) -> f64 {
        2.0 * self.v0 / GRAVITY_MPS2
    }

    fn end(&self) -> f64 {
        self.t_land + self.ramp + 0.25 + self.recover
    }

    /// Pelvis lift: acceleration `v0 / ramp` for `ramp`, ballistic flight, the same deceleration.
    fn lift(&self, t: f64) -> f64 {
        let a = self.v0 / self.ramp;
        let t1 = self.t_lift + self.ramp;
        let h1 = 0.5 * a * self.ramp * self.ramp;
        if t <= self.t_lift {
            0.0
        } else if t <= t1 {
            0.5 * a * (t - self.t_lift).powi(2)
        } else if t <= self.t_land {
            let u = t - t1;
            h1 + self.v0 * u - 0.5 * GRAVITY_MPS2 * u * u
        } else if t <= self.t_land + self.ramp {
            let u = self.t_land + self.ramp - t;
            0.5 * a * u * u
        } else {
            0.0
        }
    }

    /// Crouch thigh angle (degrees), ankle plantarflexion (degrees) and arm swing (−1 back …
    /// +1.5 forward-up) at local time `t`; all start and end at zero.
    fn legs(&self, t: f64) -> (f64, f64, f64) {
        let t_ext = self.t_lift - PUSH_OFF_S;
        let t_off = self.t_lift + self.ramp;
        let mut th = if t < t_ext {
            self.depth * min_jerk((t - self.t_crouch) / (t_ext - self.t_crouch))
        } else if t < t_off {
            self.depth * (1.0 - min_jerk((t - t_ext) / (t_off - t_ext)))
        } else {
            0.0
        };
        // Tuck in flight (zero at take-off and touch-down), then absorb the landing.
        let fl = self.flight();
        if t > t_off && t < self.t_land {
            th += self.tuck * (PI * (t - t_off) / fl).sin().powi(2);
        }
        let t_abs = self.t_land - 0.03;
        let abs_peak = t_abs + self.ramp + 0.25;
        if t > t_abs {
            th += if t < abs_peak {
                self.land_depth * min_jerk((t - t_abs) / (abs_peak - t_abs))
            } else {
                self.land_depth * (1.0 - min_jerk((t - abs_peak) / self.recover))
            };
        }
        // Plantarflexion from push-off to just before touch-down.
        let plant = 30.0
            * min_jerk((t - (self.t_lift - 0.1)) / 0.15)
            * (1.0 - min_jerk((t - (self.t_land - 0.12)) / 0.15));
        // Arms: back during the crouch, forward-up through take-off, down after landing.
        let t_fwd = t_ext - 0.05;
        let arms = if t < t_fwd {
            -min_jerk((t - self.t_crouch) / (t_fwd - self.t_crouch))
        } else if t < self.t_land {
            -1.0 + 2.5 * min_jerk((t - t_fwd) / (t_off + 0.1 - t_fwd))
        } else {
            1.5 * (1.0 - min_jerk((t - self.t_land) / (0.4 + self.recover)))
        };
        (th, plant, arms)
    }

    /// 1 in flight (the legs move freely under a ballistic pelvis), 0 on the ground.
    fn flight_window(&self, t: f64) -> f64 {
        let a = self.t_lift + self.ramp;
        let r = 0.1;
        min_jerk((t - a + 0.5 * r) / r) * (1.0 - min_jerk((t - self.t_land + 0.5 * r) / r))
    }

    fn airborne_window(&self, t: f64) -> f64 {
        let a = self.t_lift;
        let b = self.t_land + self.ramp;
        let r = 0.15;
        min_jerk((t - a + r) / r) * (1.0 - min_jerk((t - b) / r))
    }
}

/// Leg extension before the lift ramp of a jump starts, seconds.
const PUSH_OFF_S: f64 = 0.18;

/// Jumps: crouch, push-off, ballistic flight, landing; or (30 %) jumping jacks: small hops
/// that open the legs (hip abduction) and raise the arms sideways overhead, then close again.
#[derive(Clone, Debug)]
pub(super) struct Jump {
    base: Angles,
    jumps: Vec<JumpEvent>,
    arm_back: f64,
    arm_up: f64,
    /// Jumping jacks: extra hip abduction of the open stance, shoulder abduction overhead
    /// (left-side z, degrees), elbow flexion on the way.
    jacks: bool,
    jack_abd: f64,
    jack_arm: f64,
    jack_elbow: f64,
}

impl Jump {
    pub(super) fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> Self {
        let jacks = rng.random_bool(0.3);
        let mut jumps: Vec<JumpEvent> = Vec::new();
        let mut t = uni(rng, 0.3, 0.6);
        let mut open = 0.0;
        loop {
            let e = if jacks {
                let h = uni(rng, 0.05, 0.12) * s.energy;
                let v0 = (2.0 * GRAVITY_MPS2 * h).sqrt();
                let ramp = uni(rng, 0.1, 0.14);
                let t_lift = t + uni(rng, 0.12, 0.22) + PUSH_OFF_S;
                JumpEvent {
                    t_crouch: t,
                    depth: uni(rng, 8.0, 22.0),
                    t_lift,
                    ramp,
                    v0,
                    t_land: t_lift + ramp + 2.0 * v0 / GRAVITY_MPS2,
                    land_depth: uni(rng, 8.0, 20.0),
                    recover: uni(rng, 0.12, 0.3),
                    forward: 0.0,
                    tuck: 0.0,
                    jack: [open, 1.0 - open],
                }
            } else {
                let h = uni(rng, 0.06, 0.35) * s.energy;
                let v0 = (2.0 * GRAVITY_MPS2 * h).sqrt();
                let crouch_dur = uni(rng, 0.35, 0.65);
                let ramp = uni(rng, 0.14, 0.2);
                let t_lift = t + crouch_dur + PUSH_OFF_S;
                JumpEvent {
                    t_crouch: t,
                    depth: uni(rng, 35.0, 70.0),
                    t_lift,
                    ramp,
                    v0,
                    t_land: t_lift + ramp + 2.0 * v0 / GRAVITY_MPS2,
                    land_depth: uni(rng, 20.0, 50.0),
                    recover: uni(rng, 0.4, 0.8),
                    forward: if rng.random_bool(0.5) {
                        uni(rng, 0.3, 1.8)
                    } else {
                        0.0
                    },
                    tuck: uni(rng, 0.0, 30.0),
                    jack: [0.0; 2],
                }
            };
            if e.end() > dur - 0.3 && !jumps.is_empty() {
                break;
            }
            t = e.end() + uni(rng, 0.1, 0.5) * if jacks { 0.3 } else { 1.0 };
            open = e.jack[1];
            jumps.push(e);
            if t > dur - 1.8 {
                break;
            }
        }
        // Jacks end closed: the last opening hop becomes a plain hop.
        if let Some(e) = jumps.last_mut() {
            e.jack[1] = 0.0;
        }
        Jump {
            base: rest_angles(s),
            jumps,
            arm_back: uni(rng, 20.0, 45.0),
            arm_up: uni(rng, 40.0, 100.0),
            jacks,
            jack_abd: uni(rng, 10.0, 20.0),
            jack_arm: uni(rng, 55.0, 85.0) - (-90.0 + s.arm_abd),
            jack_elbow: uni(rng, 5.0, 30.0),
        }
    }

    fn event(&self, t: f64) -> Option<&JumpEvent> {
        self.last_started(t).filter(|e| t <= e.end() + 0.01)
    }

    fn last_started(&self, t: f64) -> Option<&JumpEvent> {
        self.jumps.iter().rev().find(|e| t >= e.t_crouch - 0.01)
    }
}

impl Action for Jump {
    fn sample(&self, t: f64) -> Sample {
        let mut a = self.base;
        let (th, plant, arms, lift, air, hold, forward) = match self.event(t) {
            Some(e) => {
                let (th, plant, arms) = e.legs(t);
                let (air, hold) = (e.airborne_window(t), e.flight_window(t));
                (th, plant, arms, e.lift(t), air, hold, e.forward)
            }
            None => (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        };
        let tilt = 0.35 * th;
        let (legs_open, arms_open) = self
            .last_started(t)
            .map_or((0.0, 0.0), |e| (e.jack_legs(t), e.jack_arms(t)));
        let abd = 4.0 + self.jack_abd * legs_open;
        for side in Side::BOTH {
            crouch(&mut a, side, th, 0.35 * th, tilt, abd, 8.0);
            a.add(L_ANKLE, side, [plant, 0.0, 0.0]);
            a.add(L_FOOT, side, [plant * 0.3, 0.0, 0.0]);
        }
        set_pelvis(&mut a, tilt, 0.0, 0.0);
        spread_spine(&mut a, [0.2 * th, 0.0, 0.0]);
        spread_head(&mut a, [-0.6 * (tilt + 0.2 * th), 0.0, 0.0]);
        // Arms swing back in the crouch (+x), forward and up at take-off (−x).
        let f = if self.jacks {
            0.0
        } else if arms < 0.0 {
            arms * self.arm_back
        } else {
            arms * self.arm_up * 0.67
        };
        for side in Side::BOTH {
            a.add(L_SHOULDER, side, [-f, 0.0, 0.0]);
            // Elbows bend with the swing either way (smooth in f, zero at f = 0).
            a.add(
                L_ELBOW,
                side,
                [0.0, -0.2 * ((f * f + 100.0).sqrt() - 10.0), 0.0],
            );
            // Jacks: the arms go up sideways, elbows bending on the way.
            let bend = self.jack_elbow * (PI * arms_open).sin();
            a.add(L_SHOULDER, side, [0.0, 0.0, self.jack_arm * arms_open]);
            a.add(L_ELBOW, side, [0.0, -bend, 0.0]);
        }
        let mut s = Sample::new(a);
        s.lift = lift;
        s.vel = [0.0, forward * air];
        s.anchor = 1.0 - air;
        s.hold = hold;
        s
    }
}
