//! Arm gestures: key poses (reaching forward, up or to the side, hand to face, across the chest,
//! hand on hip, pointing, waving, free poses) joined by minimum-jerk moves on one arm or both,
//! the trunk following one-armed reaches.

use super::common::{
    Angles, ArmPose, KeyTrack, Side, Style, apply_arm, arm_rest, spread_spine, sym, uni,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// A random gesture target: reaching, pointing, hand to face, hands on hips, waving, free poses.
/// Returns the pose and whether it is a wave.
fn arm_target(rng: &mut ChaCha8Rng, s: &Style) -> (ArmPose, bool) {
    // Wrist flexion (+) / extension, deviation and twist: hands are rarely held neutral.
    let w = [
        s.wrist_flex + uni(rng, -60.0, 45.0),
        s.wrist_dev + sym(rng, 24.0),
        s.wrist_twist + sym(rng, 40.0),
    ];
    let k = rng.random_range(0..10u32);
    let (sx, sy, sz, el, tw, wave) = match k {
        // Reach forward.
        0 => (
            -uni(rng, 50.0, 110.0),
            sym(rng, 20.0),
            -90.0 + uni(rng, 0.0, 40.0),
            uni(rng, 0.0, 35.0),
            sym(rng, 30.0),
            false,
        ),
        // Reach up.
        1 => (
            -uni(rng, 120.0, 165.0),
            sym(rng, 20.0),
            -90.0 + uni(rng, 0.0, 30.0),
            uni(rng, 0.0, 25.0),
            sym(rng, 30.0),
            false,
        ),
        // Reach to the side.
        2 => (
            -uni(rng, 0.0, 35.0),
            sym(rng, 25.0),
            uni(rng, -35.0, 10.0),
            uni(rng, 0.0, 30.0),
            sym(rng, 30.0),
            false,
        ),
        // Hand to face or head.
        3 => (
            -uni(rng, 35.0, 85.0),
            sym(rng, 20.0),
            -90.0 + uni(rng, 15.0, 60.0),
            uni(rng, 110.0, 140.0),
            sym(rng, 40.0),
            false,
        ),
        // Hand in front of the chest, across the body.
        4 => (
            -uni(rng, 25.0, 70.0),
            sym(rng, 20.0),
            -uni(rng, 95.0, 115.0),
            uni(rng, 60.0, 115.0),
            sym(rng, 30.0),
            false,
        ),
        // Hand on the hip.
        5 => (
            uni(rng, -5.0, 15.0),
            sym(rng, 20.0),
            -90.0 + uni(rng, 30.0, 50.0),
            uni(rng, 80.0, 105.0),
            sym(rng, 20.0),
            false,
        ),
        // Point.
        6 => (
            -uni(rng, 55.0, 100.0),
            sym(rng, 15.0),
            -90.0 + uni(rng, 10.0, 70.0),
            uni(rng, 0.0, 12.0),
            sym(rng, 20.0),
            false,
        ),
        // Wave.
        7 => (
            -uni(rng, 10.0, 45.0),
            sym(rng, 15.0),
            uni(rng, -15.0, 25.0),
            uni(rng, 60.0, 100.0),
            sym(rng, 20.0),
            true,
        ),
        // Back to rest.
        8 => {
            let r = arm_rest(s);
            (r[0], 0.0, r[2], r[3], 0.0, false)
        }
        // A free pose anywhere comfortable.
        _ => (
            uni(rng, -150.0, 35.0),
            sym(rng, 45.0),
            uni(rng, -110.0, 50.0),
            uni(rng, 0.0, 130.0),
            sym(rng, 45.0),
            false,
        ),
    };
    // The rhythm moves the collar with the arm; on top: posture, sometimes a shrug, and a
    // protraction or retraction of the shoulder girdle.
    let shrug = if rng.random_bool(0.25) {
        uni(rng, 5.0, 18.0)
    } else {
        uni(rng, -2.0, 4.0)
    };
    let elevation = s.collar_elev + shrug;
    let protraction = s.collar_prot + sym(rng, 8.0);
    (
        [sx, sy, sz, el, tw, w[0], w[1], elevation, protraction, w[2]],
        wave,
    )
}

/// One gesture track, driving one arm or both (mirrored).
#[derive(Clone, Debug)]
struct ArmTrack {
    sides: Vec<Side>,
    keys: KeyTrack<10>,
    /// Waving windows `(t0, t1, frequency Hz, amplitude deg)`.
    waves: Vec<(f64, f64, f64, f64)>,
    /// How much the trunk follows the arm (twist towards a one-armed reach, lean into it).
    trunk: f64,
}

/// Gestures on one or both arms over a segment (independent tracks, or one mirrored track).
#[derive(Clone, Debug)]
pub(super) struct ArmLayer {
    tracks: Vec<ArmTrack>,
}

impl ArmLayer {
    pub(super) fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64, both: bool) -> Self {
        let groups: Vec<Vec<Side>> = if both {
            if rng.random_bool(0.4) {
                vec![vec![Side::L, Side::R]]
            } else {
                vec![vec![Side::L], vec![Side::R]]
            }
        } else if rng.random_bool(0.5) {
            vec![vec![Side::L]]
        } else {
            vec![vec![Side::R]]
        };
        let tracks = groups
            .into_iter()
            .map(|sides| {
                let mut keys = KeyTrack::constant(arm_rest(s));
                let trunk = uni(rng, 0.5, 1.2);
                let mut waves = Vec::new();
                let mut t = uni(rng, 0.0, 0.6);
                while t < dur {
                    let d = uni(rng, 0.4, 1.2);
                    let (v, wave) = arm_target(rng, s);
                    keys.push(t, d, v);
                    let hold = uni(rng, 0.2, 1.6);
                    if wave {
                        waves.push((
                            t + d,
                            t + d + hold,
                            uni(rng, 1.5, 3.0),
                            uni(rng, 10.0, 25.0),
                        ));
                    }
                    t += d + hold;
                }
                ArmTrack {
                    sides,
                    keys,
                    waves,
                    trunk,
                }
            })
            .collect();
        ArmLayer { tracks }
    }

    pub(super) fn apply(&self, a: &mut Angles, t: f64) {
        for tr in &self.tracks {
            let mut v = tr.keys.value(t);
            for &(t0, t1, f, amp) in &tr.waves {
                if t > t0 && t < t1 {
                    let env = (PI * (t - t0) / (t1 - t0)).sin().powi(2);
                    let o = (TAU * f * (t - t0)).sin() * amp * env;
                    v[3] += o;
                    v[1] += 0.6 * o;
                    // The hand waves from the wrist too, a little behind the forearm.
                    v[6] += 0.7 * (TAU * f * (t - t0) - 0.8).sin() * amp * env;
                }
            }
            for &side in &tr.sides {
                apply_arm(a, side, &v);
            }
            // The trunk takes part: it bends forward into a forward reach and extends under an
            // overhead one; for one arm it also twists to bring that shoulder forward and bends
            // away from an arm raised overhead (a side stretch).
            let fwd = (-v[0]).clamp(0.0, 170.0) / 90.0; // 1 = arm forward, ~1.9 = overhead
            let across = ((-90.0 - v[2]) / 25.0).clamp(0.0, 1.0); // hand past the midline
            let up = ((fwd - 1.0).max(0.0) + ((v[2] + 20.0) / 60.0).clamp(0.0, 1.5)).min(1.5);
            let flex = 6.0 * fwd.min(1.2) - 7.0 * up;
            let (twist, side_bend) = match tr.sides.as_slice() {
                [Side::L] => (-(9.0 * fwd.min(1.0) + 8.0 * across), 6.0 * up),
                [Side::R] => (9.0 * fwd.min(1.0) + 8.0 * across, -6.0 * up),
                _ => (0.0, 0.0),
            };
            spread_spine(a, [flex, twist, side_bend].map(|x| x * tr.trunk));
        }
    }
}
