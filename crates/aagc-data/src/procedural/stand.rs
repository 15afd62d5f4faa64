//! Standing: weight shifts, turns in place, looking around, trunk sway, gestures, and the
//! whole-body events one after another (bending down, leaning, twisting, side steps and wide
//! stances, kicks, rising on the toes, shrugs).

use super::arms::ArmLayer;
use super::common::{
    Action, Angles, KeyTrack, L_ANKLE, L_COLLAR, L_ELBOW, L_FOOT, L_HIP, L_KNEE, L_SHOULDER,
    PELVIS, Sample, Side, Style, Wave, lerp, look_track, rest_angles, spread_head, spread_spine,
    sym, uni,
};
use super::limits::DEG;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Key poses built one move after the other: each move starts where the previous one ended.
#[derive(Clone, Debug)]
struct KeyBuilder<const N: usize> {
    track: KeyTrack<N>,
    cur: [f64; N],
    t: f64,
}

impl<const N: usize> KeyBuilder<N> {
    fn new(t: f64) -> Self {
        KeyBuilder {
            track: KeyTrack::constant([0.0; N]),
            cur: [0.0; N],
            t,
        }
    }

    /// A minimum-jerk move of `d` seconds to the current values changed by `f`.
    fn mv(&mut self, d: f64, f: impl FnOnce(&mut [f64; N])) {
        let mut v = self.cur;
        f(&mut v);
        self.track.push(self.t, d, v);
        self.cur = v;
        self.t += d;
    }

    fn hold(&mut self, d: f64) {
        self.t += d;
    }

    /// Back to all zeros in `d` seconds.
    fn home(&mut self, d: f64) {
        self.mv(d, |v| *v = [0.0; N]);
    }
}

// Channels of the standing event track (degrees; legs in left-side anatomical terms).
/// Pelvis forward tilt, taken up at the hips (the legs stay where they are).
const B_TILT: usize = 0;
/// Trunk flexion (+ forward), lateral bend (+ to the right) and twist (+ to the left).
const B_FLEX: usize = 1;
const B_SIDE: usize = 2;
const B_TWIST: usize = 3;
/// Head pitch (+ down) and yaw (+ left) relative to the trunk.
const B_LOOK: usize = 4;
const B_HEAD_YAW: usize = 5;
/// Weight (0–1) of the arms reaching down to the floor.
const B_REACH: usize = 6;
/// Collar elevation of both sides (a shrug).
const B_SHRUG: usize = 7;
/// Per leg (left, then right), five channels from here: hip flexion (+ forward), hip abduction,
/// knee flexion, ankle plantarflexion, toe extension.
const B_LEG: usize = 8;
const B_HIP_FLEX: usize = 0;
const B_HIP_ABD: usize = 1;
const B_KNEE: usize = 2;
const B_PLANTAR: usize = 3;
const B_TOE: usize = 4;
const B_N: usize = B_LEG + 10;

fn leg_ch(k: usize, c: usize) -> usize {
    B_LEG + 5 * k + c
}

/// Puts leg `k` in a flat-foot crouch: thigh `thigh` degrees forward of vertical, shank `shank`
/// degrees (knee ahead of the ankle), on top of the standing pose.
fn crouch_keys(v: &mut [f64; B_N], k: usize, thigh: f64, shank: f64) {
    v[leg_ch(k, B_HIP_FLEX)] = thigh;
    v[leg_ch(k, B_KNEE)] = thigh + shank;
    v[leg_ch(k, B_PLANTAR)] = -shank;
}

/// Lifts foot `k` straight up off the floor: knee `knee` degrees, the hip half of it (the shank
/// tilts back by the other half), the ankle dorsiflexed against that tilt so the toes do not
/// drop; the foot hovers 4–10 cm up, above where it stood.
fn hover_keys(v: &mut [f64; B_N], k: usize, knee: f64) {
    v[leg_ch(k, B_KNEE)] = knee;
    v[leg_ch(k, B_HIP_FLEX)] = 0.5 * knee;
    v[leg_ch(k, B_PLANTAR)] = -0.45 * knee;
}

/// Bending down to pick something up or to reach the floor: pelvis tilt and spine flexion, the
/// hips moving back, knees bending a little or a lot, arms reaching down, eyes on the floor.
fn ev_bend(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng, s: &Style) {
    let tilt = uni(rng, 12.0, 55.0);
    let flex = uni(rng, 10.0, 55.0);
    let knee = uni(rng, 0.0, 1.0).powi(2) * 65.0;
    let back = 0.12 * tilt;
    let (side, twist) = (sym(rng, 12.0), sym(rng, 25.0));
    let look = -uni(rng, 0.1, 0.45) * (tilt + flex);
    let reach = if rng.random_bool(0.8) { 1.0 } else { 0.0 };
    b.mv(uni(rng, 0.6, 1.4) / s.energy, |v| {
        v[B_TILT] = tilt;
        v[B_FLEX] = flex;
        v[B_SIDE] = side;
        v[B_TWIST] = twist;
        v[B_LOOK] = look;
        v[B_REACH] = reach;
        for k in 0..2 {
            crouch_keys(v, k, back + knee, -back + 0.3 * knee);
        }
    });
    // Rummaging on the floor: a few small trunk moves while down.
    for _ in 0..rng.random_range(0..3u32) {
        let (dx, dz, dy) = (sym(rng, 10.0), sym(rng, 8.0), sym(rng, 15.0));
        b.hold(uni(rng, 0.1, 0.6));
        b.mv(uni(rng, 0.3, 0.7), |v| {
            v[B_FLEX] = flex + dx;
            v[B_SIDE] = side + dz;
            v[B_TWIST] = twist + dy;
        });
    }
    b.hold(uni(rng, 0.2, 1.2));
    b.home(uni(rng, 0.6, 1.4) / s.energy);
}

/// Leaning while standing: a side bend (to one side, sometimes then the other) or a backward
/// stretch, with some twist.
fn ev_lean(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng) {
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let reps = if rng.random_bool(0.4) { 2 } else { 1 };
    for r in 0..reps {
        let side = sign * if r == 0 { 1.0 } else { -1.0 } * uni(rng, 10.0, 38.0);
        let flex = uni(rng, -25.0, 10.0);
        let twist = sym(rng, 18.0);
        let tilt = 0.4 * flex.min(0.0);
        b.mv(uni(rng, 0.6, 1.4), |v| {
            v[B_SIDE] = side;
            v[B_FLEX] = flex;
            v[B_TWIST] = twist;
            v[B_TILT] = tilt;
            v[B_HEAD_YAW] = -0.5 * twist;
        });
        b.hold(uni(rng, 0.3, 1.8));
    }
    b.home(uni(rng, 0.6, 1.3));
}

/// Twisting the trunk to look or reach behind.
fn ev_twist(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng) {
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let twist = sign * uni(rng, 20.0, 42.0);
    let head = sign * uni(rng, 15.0, 45.0);
    let side = sym(rng, 10.0);
    b.mv(uni(rng, 0.5, 1.2), |v| {
        v[B_TWIST] = twist;
        v[B_HEAD_YAW] = head;
        v[B_SIDE] = side;
    });
    b.hold(uni(rng, 0.3, 1.5));
    b.home(uni(rng, 0.5, 1.2));
}

/// Side steps. One step to side `lead` (0 left, 1 right): the lead foot lifts, both legs abduct
/// by `abd` (the planted trail leg carries the pelvis over), the lead foot lands in a wide
/// stance; closing lifts the trail foot and brings both legs back to vertical (the planted lead
/// leg carries the pelvis on). Lift, abduction and landing are separate moves, so no foot
/// slides while both are on the floor. Either 1–3 steps, or a wide stance held and closed again.
fn ev_side_steps(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng, s: &Style) {
    let lead = rng.random_range(0..2usize);
    let trail = 1 - lead;
    let abd = uni(rng, 7.0, 22.0);
    // Abduction that keeps a foot lifted by knee flexion `knee` at the lateral offset it has
    // with the knee straight at abduction `a`: hip abduction is the innermost rotation, so the
    // offset is `(L_thigh + L_shank cos knee) sin a` (thigh ≈ shank).
    let comp = |a: f64, knee: f64| {
        let r = 2.0 / (1.0 + (knee * DEG).cos());
        (r * (a * DEG).sin()).clamp(-0.9, 0.9).asin() / DEG
    };
    // One step of leg `k`: lift it straight up, move both legs to abduction `to` (the planted
    // one carries the pelvis), put it straight down.
    let step = |b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng, k: usize, to: f64| {
        let knee = uni(rng, 35.0, 55.0);
        let from = b.cur[leg_ch(k, B_HIP_ABD)];
        b.mv(uni(rng, 0.12, 0.22) / s.energy, |v| {
            hover_keys(v, k, knee);
            v[leg_ch(k, B_HIP_ABD)] = comp(from, knee);
        });
        b.mv(uni(rng, 0.2, 0.4) / s.energy, |v| {
            v[leg_ch(k, B_HIP_ABD)] = comp(to, knee);
            v[leg_ch(1 - k, B_HIP_ABD)] = to;
        });
        b.mv(uni(rng, 0.12, 0.25) / s.energy, |v| {
            for c in [B_KNEE, B_HIP_FLEX, B_PLANTAR] {
                v[leg_ch(k, c)] = 0.0;
            }
            v[leg_ch(k, B_HIP_ABD)] = to;
        });
    };
    if rng.random_bool(0.45) {
        // Wide stance: open, hold, close. (No knee bend in the wide stance: flexing the knee
        // of an abducted leg about its own axis would move the planted feet sideways.)
        step(b, rng, lead, abd);
        b.hold(uni(rng, 0.5, 3.0));
        step(b, rng, lead, 0.0);
    } else {
        for _ in 0..rng.random_range(1..=3u32) {
            step(b, rng, lead, abd);
            b.hold(uni(rng, 0.0, 0.3));
            step(b, rng, trail, 0.0);
            b.hold(uni(rng, 0.05, 0.4));
        }
    }
}

/// A kick on one leg (front, side, back, or a soccer-like swing), the stance knee a little bent,
/// the trunk balancing it.
fn ev_kick(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng, s: &Style) {
    let k = rng.random_range(0..2usize);
    let st = 1 - k;
    // Trunk side bend away from the kicking leg: left kicks lean right (+).
    let away = if k == 0 { 1.0 } else { -1.0 };
    let sk = uni(rng, 4.0, 16.0);
    let e = s.energy;
    let kind = rng.random_range(0..4u32);
    let set = |v: &mut [f64; B_N], hip: f64, abd: f64, knee: f64, plantar: f64| {
        v[leg_ch(k, B_HIP_FLEX)] = hip;
        v[leg_ch(k, B_HIP_ABD)] = abd;
        v[leg_ch(k, B_KNEE)] = knee;
        v[leg_ch(k, B_PLANTAR)] = plantar;
    };
    // Chamber (knee up, stance knee bent), then the kick.
    let (ch_hip, ch_abd, ch_knee) = match kind {
        0 => (uni(rng, 45.0, 75.0), 0.0, uni(rng, 70.0, 100.0)),
        1 => (
            uni(rng, 30.0, 55.0),
            uni(rng, 15.0, 30.0),
            uni(rng, 70.0, 100.0),
        ),
        2 => (uni(rng, 20.0, 40.0), 0.0, uni(rng, 80.0, 110.0)),
        _ => (-uni(rng, 10.0, 25.0), 0.0, uni(rng, 60.0, 90.0)),
    };
    // The foot leaves the floor vertically before it swings.
    b.mv(uni(rng, 0.12, 0.2) / e, |v| {
        hover_keys(v, k, uni(rng, 35.0, 50.0));
        crouch_keys(v, st, 0.25 * sk, 0.25 * sk);
    });
    b.mv(uni(rng, 0.2, 0.35) / e, |v| {
        set(v, ch_hip, ch_abd, ch_knee, uni(rng, 0.0, 20.0));
        crouch_keys(v, st, 0.5 * sk, 0.5 * sk);
    });
    let (hip, abd, knee, flex, side) = match kind {
        0 => (
            uni(rng, 55.0, 95.0),
            sym(rng, 8.0),
            uni(rng, 0.0, 20.0),
            -uni(rng, 5.0, 15.0),
            0.0,
        ),
        1 => (
            uni(rng, 5.0, 30.0),
            uni(rng, 30.0, 45.0),
            uni(rng, 0.0, 15.0),
            uni(rng, 0.0, 10.0),
            away * uni(rng, 10.0, 25.0),
        ),
        2 => (
            -uni(rng, 10.0, 25.0),
            0.0,
            uni(rng, 5.0, 30.0),
            uni(rng, 10.0, 25.0),
            0.0,
        ),
        _ => (
            uni(rng, 50.0, 80.0),
            sym(rng, 10.0),
            uni(rng, 0.0, 15.0),
            -uni(rng, 0.0, 12.0),
            away * uni(rng, 0.0, 10.0),
        ),
    };
    if kind == 3 {
        // The swing passes under the hip with the knee still bent (the foot clears the
        // floor); the knee snaps straight only once the thigh is forward.
        b.mv(uni(rng, 0.1, 0.15) / e, |v| {
            set(
                v,
                uni(rng, 15.0, 30.0),
                0.5 * abd,
                uni(rng, 70.0, 90.0),
                15.0,
            );
        });
    }
    b.mv(uni(rng, 0.12, 0.25) / e, |v| {
        set(v, hip, abd, knee, uni(rng, 10.0, 35.0));
        v[B_FLEX] = flex;
        v[B_SIDE] = side;
        v[B_LOOK] = uni(rng, 5.0, 20.0);
    });
    b.hold(uni(rng, 0.0, 0.3));
    if kind == 3 {
        // Follow-through, then down.
        b.mv(uni(rng, 0.2, 0.35) / e, |v| {
            set(
                v,
                hip + uni(rng, 0.0, 15.0),
                abd,
                uni(rng, 15.0, 40.0),
                10.0,
            );
        });
    } else {
        b.mv(uni(rng, 0.2, 0.3) / e, |v| {
            set(v, ch_hip, ch_abd, ch_knee, 10.0);
            v[B_FLEX] = 0.0;
            v[B_SIDE] = 0.3 * side;
        });
    }
    // Back above where the foot stood, then straight down.
    b.mv(uni(rng, 0.25, 0.4) / e, |v| {
        v[leg_ch(k, B_HIP_ABD)] = 0.0;
        hover_keys(v, k, uni(rng, 35.0, 50.0));
        crouch_keys(v, st, 0.25 * sk, 0.25 * sk);
        v[B_FLEX] = 0.0;
        v[B_SIDE] = 0.0;
        v[B_LOOK] = 0.0;
    });
    b.home(uni(rng, 0.15, 0.25) / e);
}

/// Rising onto the toes (heels up, toes flat), 1–3 times.
fn ev_tiptoe(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng) {
    for _ in 0..rng.random_range(1..=3u32) {
        let p = uni(rng, 15.0, 35.0);
        let toe = p * uni(rng, 0.85, 1.0);
        let knee = uni(rng, 0.0, 8.0);
        b.mv(uni(rng, 0.35, 0.8), |v| {
            for k in 0..2 {
                v[leg_ch(k, B_PLANTAR)] = p;
                v[leg_ch(k, B_TOE)] = toe;
                v[leg_ch(k, B_KNEE)] = knee;
                v[leg_ch(k, B_HIP_FLEX)] = 0.5 * knee;
            }
        });
        b.hold(uni(rng, 0.1, 1.2));
        b.home(uni(rng, 0.35, 0.8));
        b.hold(uni(rng, 0.0, 0.4));
    }
}

/// Shrugging the shoulders, once or twice.
fn ev_shrug(b: &mut KeyBuilder<B_N>, rng: &mut ChaCha8Rng) {
    for _ in 0..rng.random_range(1..=2u32) {
        let up = uni(rng, 10.0, 25.0);
        let look = sym(rng, 10.0);
        b.mv(uni(rng, 0.2, 0.4), |v| {
            v[B_SHRUG] = up;
            v[B_LOOK] = look;
        });
        b.hold(uni(rng, 0.0, 0.8));
        b.home(uni(rng, 0.3, 0.5));
        b.hold(uni(rng, 0.0, 0.3));
    }
}

/// The whole-body events of a standing segment, one after the other, all back to zero by
/// `dur`; between them, still standing.
fn stand_events(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> KeyTrack<B_N> {
    let mut b = KeyBuilder::new(uni(rng, 0.2, 1.2));
    if rng.random_bool(0.15) {
        return b.track;
    }
    // Up to four draws for an event that still fits before the end.
    let mut misses = 0;
    while b.t < dur - 1.0 && misses < 4 {
        let mut e = b.clone();
        match rng.random_range(0..100u32) {
            0..26 => ev_bend(&mut e, rng, s),
            26..40 => ev_lean(&mut e, rng),
            40..48 => ev_twist(&mut e, rng),
            48..65 => ev_side_steps(&mut e, rng, s),
            65..79 => ev_kick(&mut e, rng, s),
            79..89 => ev_tiptoe(&mut e, rng),
            _ => ev_shrug(&mut e, rng),
        }
        if e.t > dur - 0.2 {
            misses += 1;
            continue;
        }
        b = e;
        b.hold(uni(rng, 0.2, 1.5));
    }
    b.track
}

/// Standing: weight shifts, turns in place, looking around (with nods and head shakes), trunk
/// sway, gestures, and whole-body events: bending down, leaning, twisting, side steps and wide
/// stances, kicks, rising on the toes, shrugs.
#[derive(Clone, Debug)]
pub(super) struct Stand {
    base: Angles,
    shift: Wave,
    yaw: KeyTrack<1>,
    head: KeyTrack<3>,
    /// Nods (axis 0) and head shakes (axis 1): `(t0, t1, Hz, amplitude deg, axis)`.
    head_osc: Vec<(f64, f64, f64, f64, usize)>,
    trunk: KeyTrack<3>,
    events: KeyTrack<B_N>,
    /// Which arms reach down in a bend, and how far past the trunk's bend they point.
    reach_sides: Vec<Side>,
    reach_gain: f64,
    pub(super) arms: Option<ArmLayer>,
}

impl Stand {
    pub(super) fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64, gestures: bool) -> Self {
        let mut yaw = KeyTrack::constant([0.0]);
        let mut t = uni(rng, 0.2, 2.0);
        let mut heading = 0.0;
        while t < dur - 1.0 {
            if rng.random_bool(0.5) {
                let d = uni(rng, 0.8, 2.0);
                heading += sym(rng, 150.0);
                yaw.push(t, d, [heading]);
                t += d;
            }
            t += uni(rng, 1.0, 3.0);
        }
        let trunk = KeyTrack::random(rng, [0.0; 3], 0.0, dur, (0.6, 1.5), (0.5, 3.0), |r| {
            [uni(r, -10.0, 28.0), sym(r, 30.0), sym(r, 18.0)]
        });
        let shift_amp = uni(rng, 1.0, 5.0);
        let shift = Wave::new(rng, shift_amp, 0.05, 0.3);
        let both = rng.random_bool(0.4);
        let arms = gestures.then(|| ArmLayer::new(rng, s, dur, both));
        let mut head_osc = Vec::new();
        let mut t = uni(rng, 0.5, 4.0);
        while t < dur - 1.0 {
            let len = uni(rng, 0.5, 1.5);
            let axis = rng.random_range(0..2usize);
            head_osc.push((t, t + len, uni(rng, 1.5, 3.0), uni(rng, 5.0, 14.0), axis));
            t += len + uni(rng, 2.0, 6.0);
        }
        let events = stand_events(rng, s, dur);
        let reach_sides = match rng.random_range(0..3u32) {
            0 => vec![Side::L],
            1 => vec![Side::R],
            _ => vec![Side::L, Side::R],
        };
        Stand {
            base: rest_angles(s),
            shift,
            yaw,
            head: look_track(rng, dur, 70.0, (-25.0, 35.0)),
            head_osc,
            trunk,
            events,
            reach_sides,
            reach_gain: uni(rng, 0.75, 1.05),
            arms,
        }
    }
}

impl Action for Stand {
    fn sample(&self, t: f64) -> Sample {
        let mut a = self.base;
        let r = self.shift.at(t);
        a.0[PELVIS][2] += r;
        // Legs stay vertical under a rolling pelvis; the unloaded knee bends a little.
        for side in Side::BOTH {
            a.0[side.joint(L_HIP)][2] -= r;
            a.0[side.joint(L_ANKLE)][2] += r;
        }
        for (side, x) in [(Side::L, -r), (Side::R, r)] {
            let unload = (1.0 + x.exp()).ln(); // softplus: smooth in r
            a.add(L_KNEE, side, [2.0 * unload, 0.0, 0.0]);
            a.add(L_HIP, side, [-unload, 0.0, 0.0]);
        }
        let ev = self.events.value(t);
        let tilt = ev[B_TILT];
        a.0[PELVIS][0] += tilt;
        for (k, side) in Side::BOTH.into_iter().enumerate() {
            let abd = ev[leg_ch(k, B_HIP_ABD)];
            a.add(L_HIP, side, [-(ev[leg_ch(k, B_HIP_FLEX)] + tilt), 0.0, abd]);
            a.add(L_KNEE, side, [ev[leg_ch(k, B_KNEE)], 0.0, 0.0]);
            a.add(L_ANKLE, side, [ev[leg_ch(k, B_PLANTAR)], 0.0, -abd]);
            a.add(L_FOOT, side, [-ev[leg_ch(k, B_TOE)], 0.0, 0.0]);
            a.add(L_COLLAR, side, [0.0, 0.0, ev[B_SHRUG]]);
        }
        // Turning in place: head and thorax lead the turn (the yaw rate is in deg/s).
        let turn = (self.yaw.rate(t)[0] / 120.0).tanh();
        let tr = self.trunk.value(t);
        spread_spine(
            &mut a,
            [
                tr[0] + ev[B_FLEX],
                tr[1] + ev[B_TWIST] + 12.0 * turn,
                tr[2] + ev[B_SIDE],
            ],
        );
        let mut h = self.head.value(t);
        h[0] += ev[B_LOOK];
        h[1] += ev[B_HEAD_YAW] + 25.0 * turn;
        for &(t0, t1, f, amp, axis) in &self.head_osc {
            if t > t0 && t < t1 {
                let env = (PI * (t - t0) / (t1 - t0)).sin().powi(2);
                h[axis] += amp * env * (TAU * f * (t - t0)).sin();
            }
        }
        spread_head(&mut a, h);
        if let Some(arms) = &self.arms {
            arms.apply(&mut a, t);
        }
        // Arms reaching down towards the floor: they point about as far forward as the trunk
        // is bent (so they hang down), a little further, elbows nearly straight.
        let w = ev[B_REACH];
        if w > 0.0 {
            let bend = tilt + ev[B_FLEX];
            for &side in &self.reach_sides {
                let target = [-(bend * self.reach_gain + 10.0), 0.0, -80.0];
                let j = side.joint(L_SHOULDER);
                let m = |v: [f64; 3]| match side {
                    Side::L => v,
                    Side::R => [v[0], -v[1], -v[2]],
                };
                let tg = m(target);
                for c in 0..3 {
                    a.0[j][c] = lerp(a.0[j][c], tg[c], w);
                }
                let el = side.joint(L_ELBOW);
                let flex = m([0.0, -10.0, 0.0])[1];
                a.0[el][1] = lerp(a.0[el][1], flex, w);
            }
        }
        let mut s = Sample::new(a);
        s.yaw_rate = self.yaw.rate(t)[0] * DEG;
        s
    }
}
