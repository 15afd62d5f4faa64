//! Walking and running: cadence tied to speed, hip amplitude calibrated so the stance foot moves
//! under the pelvis at the gait speed, gait-shaped knee, ankle and toe curves, pelvis and trunk
//! rotation, arm swing, curved paths.

use super::arms::ArmLayer;
use super::common::{
    Action, Angles, ArmPose, GRAVITY_MPS2, KeyTrack, L_ANKLE, L_FOOT, L_HIP, L_KNEE, Sample, Side,
    Style, Wave, apply_arm, arm_rest, bump, lerp, look_track, min_jerk, set_pelvis, spread_head,
    spread_spine, sym, uni,
};
use super::floor::{CONTACT_TEMP_M, SOLE_POINTS, SoleModel, contact_weights};
use super::limits::DEG;
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Skeleton, Vec3, fk};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Gait (walk or run) at constant speed and cadence along a curving path.
#[derive(Clone, Debug)]
pub(super) struct Gait {
    run: bool,
    pub(super) speed: f64,
    cadence: f64,
    phase0: f64,
    hip_mean: f64,
    hip_amp: f64,
    hip_phase: f64,
    knee_min: f64,
    knee_st: f64,
    knee_sw: f64,
    ankle: f64,
    toe: f64,
    arm_swing: [f64; 2],
    arm_abd: f64,
    arm_mean: f64,
    elbow_mean: f64,
    elbow_amp: f64,
    pel_yaw: f64,
    pel_roll: f64,
    counter: f64,
    lean: f64,
    toe_out: f64,
    step_abd: f64,
    yaw0: f64,
    yaw_wave: Wave,
    head: KeyTrack<3>,
    pub(super) arms: Option<ArmLayer>,
    /// Trunk side bend against the pelvis obliquity (share of it), flexion bob per step (deg).
    sway: f64,
    bob_flex: f64,
    /// Twist of the thorax and lead of the head into turns, degrees per rad/s of yaw rate.
    turn_twist: f64,
    turn_head: f64,
    /// Relaxed arm: wrist pose and its lagging flap with the swing, collar posture (degrees).
    rest_arm: ArmPose,
    wrist_flap: f64,
    /// Trunk posture of the segment (flexion, degrees; carrying, looking at a phone, tired) and
    /// a slow band-limited sway `[flex, twist, side]` on top.
    posture: f64,
    trunk: [Wave; 3],
    /// The relaxed foot in swing: adduction (toe-in, y) and inversion (−z), degrees.
    swing_foot: [f64; 2],
    /// Running: mean pelvis height over the contact reference and its peak-to-peak bob, metres.
    run_height: f64,
    run_bob: f64,
}

impl Gait {
    pub(super) fn new(
        rng: &mut ChaCha8Rng,
        s: &Style,
        run: bool,
        dur: f64,
        gestures: bool,
    ) -> Self {
        let (speed, cadence) = if run {
            (uni(rng, 2.5, 4.5), uni(rng, 2.55, 3.05))
        } else {
            let v = if gestures {
                uni(rng, 0.6, 1.4)
            } else {
                uni(rng, 0.6, 2.0)
            };
            (v, (1.45 + 0.33 * v) * uni(rng, 0.93, 1.07))
        };
        let swing = s.arm_swing * uni(rng, 0.8, 1.2);
        let asym = uni(rng, 0.85, 1.15);
        let turn_max = if run { 0.35 } else { 0.6 };
        let yaw0 = if rng.random_bool(0.5) {
            sym(rng, turn_max)
        } else {
            0.0
        };
        let (run_f, walk_f) = if run { (1.0, 0.0) } else { (0.0, 1.0) };
        let v_rel = if run {
            (speed - 2.5) / 2.0
        } else {
            (speed - 0.6) / 1.4
        };
        let mut g = Gait {
            run,
            speed,
            cadence,
            phase0: uni(rng, 0.0, 1.0),
            hip_mean: walk_f * uni(rng, 6.0, 12.0) + run_f * uni(rng, 14.0, 22.0),
            hip_amp: 20.0,
            hip_phase: walk_f * 0.05 + run_f * 0.15,
            knee_min: walk_f * uni(rng, 2.0, 6.0) + run_f * uni(rng, 8.0, 14.0),
            knee_st: walk_f * uni(rng, 8.0, 18.0) * (0.6 + 0.6 * v_rel)
                + run_f * uni(rng, 25.0, 35.0),
            knee_sw: walk_f * uni(rng, 50.0, 60.0) * (0.85 + 0.2 * v_rel)
                + run_f * uni(rng, 80.0, 105.0) * (0.9 + 0.15 * v_rel),
            ankle: uni(rng, 0.85, 1.35),
            toe: uni(rng, 15.0, 35.0),
            arm_swing: [
                swing * asym * (walk_f * (8.0 + 12.0 * v_rel) + run_f * (25.0 + 10.0 * v_rel)),
                swing / asym * (walk_f * (8.0 + 12.0 * v_rel) + run_f * (25.0 + 10.0 * v_rel)),
            ],
            arm_abd: s.arm_abd + run_f * 5.0,
            arm_mean: walk_f * uni(rng, 0.0, 8.0) + run_f * uni(rng, 5.0, 20.0),
            elbow_mean: walk_f * (s.elbow + uni(rng, 0.0, 15.0)) + run_f * uni(rng, 70.0, 100.0),
            elbow_amp: walk_f * uni(rng, 3.0, 12.0) + run_f * uni(rng, 10.0, 25.0),
            pel_yaw: walk_f * uni(rng, 3.0, 8.0) + run_f * uni(rng, 5.0, 12.0),
            pel_roll: walk_f * uni(rng, 2.0, 6.0) + run_f * uni(rng, 3.0, 7.0),
            counter: uni(rng, 0.2, 0.8),
            lean: s.lean * 0.5 + walk_f * uni(rng, 0.0, 5.0) + run_f * uni(rng, 5.0, 14.0),
            toe_out: s.toe_out,
            step_abd: uni(rng, 0.0, 3.0),
            yaw0,
            yaw_wave: Wave::new(rng, if run { 0.25 } else { 0.4 }, 0.05, 0.3),
            head: look_track(rng, dur, 40.0 * walk_f + 15.0 * run_f, (-15.0, 25.0)),
            arms: None,
            sway: uni(rng, 0.3, 1.1),
            bob_flex: walk_f * uni(rng, 0.5, 2.5) + run_f * uni(rng, 2.0, 5.0),
            turn_twist: uni(rng, 4.0, 12.0),
            turn_head: uni(rng, 8.0, 25.0),
            rest_arm: arm_rest(s),
            wrist_flap: walk_f * uni(rng, 2.0, 8.0) + run_f * uni(rng, 3.0, 12.0),
            posture: if rng.random_bool(0.3) {
                uni(rng, 5.0, 22.0)
            } else {
                uni(rng, -4.0, 6.0)
            },
            trunk: [(1.0, 6.0), (2.0, 12.0), (1.0, 6.0)].map(|(lo, hi)| {
                let amp = uni(rng, lo, hi);
                Wave::new(rng, amp, 0.1, 0.5)
            }),
            swing_foot: [uni(rng, -3.0, 10.0), uni(rng, 0.0, 12.0)],
            run_height: 0.0,
            run_bob: run_f * uni(rng, 0.06, 0.1),
        };
        if gestures {
            let both = rng.random_bool(0.35);
            g.arms = Some(ArmLayer::new(rng, s, dur, both));
        }
        g
    }

    /// Leg pose at phase `p` of this side's cycle (0 = heel strike).
    fn leg(&self, a: &mut Angles, side: Side, p: f64, tilt: f64) {
        let hip = self.hip_mean + self.hip_amp * (TAU * (p + self.hip_phase)).cos();
        let (c_st, c_sw, k_sw) = if self.run {
            (0.16, 0.66, 2.5)
        } else {
            (0.13, 0.73, 3.0)
        };
        let knee =
            self.knee_min + self.knee_st * bump(p, c_st, 6.0) + self.knee_sw * bump(p, c_sw, k_sw);
        // Bump widths σ = 1 / (2π √κ) cycles: κ = 6 is 0.065 cycles (~70 ms walking).
        let dorsi = if self.run {
            18.0 * bump(p, 0.18, 6.0) - 22.0 * bump(p, 0.44, 7.0) + 5.0 * bump(p, 0.8, 4.0)
        } else {
            -6.0 * bump(p, 0.04, 12.0) + 10.0 * bump(p, 0.42, 4.0) - 18.0 * bump(p, 0.59, 8.0)
                + 2.0 * bump(p, 0.85, 5.0)
        } * self.ankle;
        // Flat foot from loading to heel rise: the ankle takes up the shank's tilt so the foot
        // translates without pitching (no sliding of the contact points).
        let (f0, f1) = self.stance_window();
        let ramp = 0.06;
        let flat = min_jerk((p - f0 + ramp) / ramp) * (1.0 - min_jerk((p - f1) / ramp));
        let dorsi = lerp(dorsi, knee - (hip - tilt), flat);
        // Toe clearance in swing: the ankle lifts the toes against the shank's backward tilt.
        let (s0, s1) = if self.run { (0.45, 0.9) } else { (0.64, 0.96) };
        let swing = min_jerk((p - s0) / 0.08) * (1.0 - min_jerk((p - s1) / 0.04));
        let shank_back = (knee - (hip - tilt)).max(0.0);
        let dorsi = dorsi + swing * (0.8 * shank_back + 4.0);
        let toe_c = if self.run { 0.38 } else { 0.57 };
        let toe = self.toe * bump(p, toe_c, 8.0);
        let abd = self.step_abd + 3.0 * bump(p, 0.75, 3.0);
        a.set(L_HIP, side, [-hip, self.toe_out, abd]);
        a.set(L_KNEE, side, [knee, 0.0, 0.0]);
        a.set(
            L_ANKLE,
            side,
            [
                -dorsi,
                self.swing_foot[0] * swing,
                -self.step_abd - self.swing_foot[1] * swing,
            ],
        );
        a.set(L_FOOT, side, [-toe, 0.0, 0.0]);
    }

    fn pose(&self, t: f64, yaw_rate: f64) -> Angles {
        let cyc = self.phase0 + t * self.cadence / 2.0;
        let pl = cyc.rem_euclid(1.0);
        let mut a = Angles::zero();
        let c = (TAU * pl).cos();
        for (k, side) in Side::BOTH.into_iter().enumerate() {
            let p = (pl + 0.5 * k as f64).rem_euclid(1.0);
            self.leg(&mut a, side, p, self.lean * 0.5);
            // The arm swings forward while this side's leg is back.
            let sw = (TAU * (p - 0.5 - 0.04)).cos();
            let f = self.arm_mean + self.arm_swing[k] * sw;
            let e = self.elbow_mean + self.elbow_amp * sw;
            // The relaxed hand lags the forearm: flexion peaks a quarter cycle after the swing.
            let flap = self.wrist_flap * (TAU * (p - 0.5 - 0.04) - 0.5 * PI).cos();
            let r = &self.rest_arm;
            let arm = [
                -f,
                0.0,
                -90.0 + self.arm_abd,
                e,
                0.0,
                r[5] + flap,
                r[6],
                r[7],
                r[8],
                r[9],
            ];
            apply_arm(&mut a, side, &arm);
        }
        let lean_turn = -(self.speed * yaw_rate / GRAVITY_MPS2).atan() / DEG;
        let lean_turn = lean_turn * if self.run { 1.0 } else { 0.5 };
        let (yaw, roll) = (-self.pel_yaw * c, self.pel_roll * (TAU * pl).sin());
        set_pelvis(&mut a, self.lean * 0.5, yaw, roll + lean_turn);
        // The hips take up the pelvis rotation and obliquity, so the feet do not swing with them.
        for side in Side::BOTH {
            a.0[side.joint(L_HIP)][1] -= yaw;
            a.0[side.joint(L_HIP)][2] -= roll;
            a.0[side.joint(L_ANKLE)][2] += roll;
        }
        // Torso counter-rotation: the thorax turns against the pelvis, bends sideways against
        // its obliquity, dips a little at each loading response, and turns into curves.
        let turn = (yaw_rate / 0.8).tanh() * 0.8;
        let step = (2.0 * TAU * (pl - 0.12)).cos();
        let tr: [f64; 3] = std::array::from_fn(|k| self.trunk[k].at(t));
        spread_spine(
            &mut a,
            [
                self.lean * 0.5 + self.posture + self.bob_flex * step + tr[0],
                self.pel_yaw * (1.0 + self.counter) * c + self.turn_twist * turn + tr[1],
                -self.sway * roll + tr[2],
            ],
        );
        // The head stays level, looks along the path and leads into turns.
        let h = self.head.value(t);
        spread_head(
            &mut a,
            [
                -self.lean * 0.7 - 0.6 * self.posture - self.bob_flex * step - tr[0] + h[0],
                -self.counter * self.pel_yaw * c + h[1] + self.turn_head * turn,
                h[2] * 0.5 - 0.6 * (1.0 - self.sway) * roll,
            ],
        );
        if let Some(arms) = &self.arms {
            arms.apply(&mut a, t);
        }
        a
    }

    fn yaw_rate(&self, t: f64) -> f64 {
        let max = if self.run { 0.6 } else { 0.9 };
        (self.yaw0 + self.yaw_wave.at(t)).clamp(-max, max)
    }

    /// Scales the hip amplitude so the stance foot moves backwards relative to the pelvis at
    /// about the gait speed (little foot skating).
    pub(super) fn calibrate(&mut self, skel: &Skeleton) {
        let offsets = skel.offsets();
        let sole = SoleModel::new(skel);
        let (lo, hi) = if self.run { (12.0, 38.0) } else { (6.0, 30.0) };
        for _ in 0..3 {
            let v_leg = self.stance_speed(&offsets, &sole);
            if v_leg <= 1e-3 {
                break;
            }
            self.hip_amp = (self.hip_amp * self.speed / v_leg).clamp(lo, hi);
        }
        if self.run {
            // Mean floor-contact height of the pelvis over the stance phases.
            const N: usize = 40;
            let period = 2.0 / self.cadence;
            let (p0, p1) = self.stance_window();
            let mut sum = 0.0;
            let mut n = 0.0f64;
            for i in 0..N {
                let t = i as f64 * period / N as f64;
                let p = (self.phase0 + t * self.cadence / 2.0).rem_euclid(1.0);
                let in_stance = |q: f64| q >= p0 && q <= p1;
                if !(in_stance(p) || in_stance((p + 0.5).rem_euclid(1.0))) {
                    continue;
                }
                let g = fk::local_to_global(&self.pose(t, 0.0).to_pose());
                let j = fk::joint_positions_with_offsets(&g, Vec3::zeros(), &offsets);
                sum += -contact_weights(&sole.points(&g, &j)).1;
                n += 1.0;
            }
            // Mid-stance is the bottom of the bob.
            self.run_height = sum / n.max(1.0) + 0.5 * self.run_bob;
        }
    }

    /// Mean backward speed, relative to the pelvis, of the left sole points in contact (material
    /// velocity weighted by the soft minimum over the left foot's three points) during the
    /// designed stance phase. A rolling foot's contact moves along the sole without slipping, so
    /// the material velocity, not the contact point's, must match the gait speed.
    fn stance_speed(&self, offsets: &[Vec3; NUM_JOINTS], sole: &SoleModel) -> f64 {
        const N: usize = 24;
        let (p0, p1) = self.stance_window();
        let period = 2.0 / self.cadence;
        let dt = (p1 - p0) * period / N as f64;
        let t0 = ((p0 - self.phase0).rem_euclid(1.0)) * period;
        let soles = |t: f64| -> [Vec3; SOLE_POINTS] {
            let g = fk::local_to_global(&self.pose(t, 0.0).to_pose());
            let p = fk::joint_positions_with_offsets(&g, Vec3::zeros(), offsets);
            sole.points(&g, &p)
        };
        let mut prev = soles(t0);
        let mut sum = 0.0;
        for i in 1..=N {
            let now = soles(t0 + i as f64 * dt);
            let m = now[..3].iter().map(|q| q.y).fold(f64::INFINITY, f64::min);
            let w: [f64; 3] = std::array::from_fn(|k| (-(now[k].y - m) / CONTACT_TEMP_M).exp());
            let ws: f64 = w.iter().sum();
            sum += (0..3)
                .map(|k| w[k] / ws * (prev[k].z - now[k].z))
                .sum::<f64>()
                / dt;
            prev = now;
        }
        sum / N as f64
    }

    /// Phase window of the left foot's flat stance (after loading, before heel rise).
    fn stance_window(&self) -> (f64, f64) {
        if self.run { (0.05, 0.2) } else { (0.08, 0.3) }
    }
}

impl Action for Gait {
    fn sample(&self, t: f64) -> Sample {
        let w = self.yaw_rate(t);
        let (hold, hold_height) = if self.run {
            // Running: the pelvis bobs at step frequency, lowest at mid-stance (the tops, where
            // the bob would fall faster than g, become ballistic flight in the frame loop).
            let pl = (self.phase0 + t * self.cadence / 2.0).rem_euclid(1.0);
            let bob = 0.5 * self.run_bob * (2.0 * TAU * (pl - 0.44)).cos();
            (1.0, Some(self.run_height + bob))
        } else {
            (0.0, None)
        };
        Sample {
            angles: self.pose(t, w),
            vel: [0.0, self.speed],
            yaw_rate: w,
            lift: 0.0,
            anchor: 0.0,
            hold,
            hold_height,
        }
    }
}
