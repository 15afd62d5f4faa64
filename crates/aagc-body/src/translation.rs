//! Global translation of the root, beyond the paper (as TransPose and PIP estimate it): the
//! foot–ground contact labels a network learns, the fusion of contact and regressed velocity
//! into a root trajectory, and the drift metrics that measure one.
//!
//! Frames and units: world (SMPL axes, +Y up), metres, seconds, `fps` frames per second.
//!
//! - **Contact labels** ([`foot_contacts`]): a foot (SMPL `L_Foot`, `R_Foot`, [`FEET`]) is
//!   planted at frame `t` when its speed between `t − 1` and `t` (frame 0: between 0 and 1) is
//!   below [`CONTACT_SPEED`], 0.48 m/s: TransPose's threshold of 0.008 m per frame at 60 Hz,
//!   stated per second so that it does not depend on the rate.
//! - **Fusion** ([`fuse_translation`]): per frame the root velocity from the feet, `v_f`, assumes
//!   that the foot with the higher contact probability `p` stays where it is, so the root moves
//!   by minus that foot's displacement relative to the root: `v_f = −(f_t − f_{t−1}) · fps`, with
//!   `f` the foot's position relative to the root, in world orientation. The regressed velocity
//!   `v_r` is used where no foot is planted; in between they blend with
//!   `k = clamp((p − lower) / (upper − lower), 0, 1)`, `v = k v_f + (1 − k) v_r`
//!   ([`FusionOptions`], default 0.5 and 0.9). The translation is the running sum of `v / fps`
//!   from a start position; frame 0 has no velocity and stays at the start.
//! - **Drift** ([`translation_drift`]): the estimated and true trajectories are compared after
//!   moving both to start at the origin: the error at the end, the error per metre of
//!   horizontal path, and the mean error of every 10 s stretch (each second a new start,
//!   both trajectories re-aligned at that start), the "after 10 s" figure an avatar shows.

use crate::Vec3;
use crate::skeleton::NUM_JOINTS;

/// SMPL joints whose ground contact is labelled: `L_Foot` (10), `R_Foot` (11).
pub const FEET: [usize; 2] = [10, 11];

/// Speed (m/s) below which a foot counts as planted: 0.008 m per frame at 60 Hz (TransPose).
pub const CONTACT_SPEED: f64 = 0.48;

/// Seconds of the stretches of [`DriftMetrics::error_after_10s_cm`].
pub const DRIFT_WINDOW_S: f64 = 10.0;

/// Per frame, whether each foot of [`FEET`] is planted (see the module doc), from world joint
/// positions `[T][24]` at `fps`. Empty for an empty motion; a one-frame motion is planted.
pub fn foot_contacts(positions: &[[Vec3; NUM_JOINTS]], fps: f64) -> Vec<[bool; 2]> {
    let t = positions.len();
    (0..t)
        .map(|i| {
            let (a, b) = match (i, t) {
                (_, 1) => (0, 0),
                (0, _) => (0, 1),
                _ => (i - 1, i),
            };
            FEET.map(|j| (positions[b][j] - positions[a][j]).norm() * fps < CONTACT_SPEED)
        })
        .collect()
}

/// Per frame the root velocity (m/s, world): `(p_t − p_{t−1}) · fps`, zero at frame 0. The
/// regression target of a velocity branch.
pub fn root_velocity(pelvis: &[Vec3], fps: f64) -> Vec<Vec3> {
    (0..pelvis.len())
        .map(|i| {
            if i == 0 {
                Vec3::zeros()
            } else {
                (pelvis[i] - pelvis[i - 1]) * fps
            }
        })
        .collect()
}

/// Positions of the two feet of [`FEET`] relative to the root (world orientation), per frame:
/// what [`fuse_translation`] reads off a pose.
pub fn feet_relative(positions: &[[Vec3; NUM_JOINTS]]) -> Vec<[Vec3; 2]> {
    positions.iter().map(feet_of).collect()
}

/// [`feet_relative`] of one frame: the two feet of [`FEET`] relative to the root.
pub fn feet_of(positions: &[Vec3; NUM_JOINTS]) -> [Vec3; 2] {
    FEET.map(|j| positions[j] - positions[0])
}

/// The contact probabilities at which [`fuse_translation`] trusts the feet not at all
/// (`lower`) and fully (`upper`), and whether the ground is taken as flat.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FusionOptions {
    /// Below this probability the regressed velocity alone is used.
    pub lower: f64,
    /// From this probability on the foot velocity alone is used.
    pub upper: f64,
    /// A flat floor at the height of the lower foot of the first frame: with the same blend
    /// weight as the foot velocity, the root's height is pulled to the one that puts the
    /// planted foot on that floor, so the body does not sink or float away over time (off for
    /// stairs and uneven ground).
    pub floor: bool,
}

impl Default for FusionOptions {
    /// 0.5, 0.9, no floor.
    fn default() -> Self {
        FusionOptions {
            lower: 0.5,
            upper: 0.9,
            floor: false,
        }
    }
}

/// What is wrong with the inputs of [`fuse_translation`] or [`translation_drift`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TranslationError {
    /// Two per-frame inputs have different lengths.
    #[error("{what} has {got} frames, {want} expected")]
    Frames {
        /// The input, e.g. `velocity`.
        what: &'static str,
        /// Its frames.
        got: usize,
        /// The frames of the first input.
        want: usize,
    },
    /// A value that must be finite (or a probability in [0, 1]) is not.
    #[error("{what}, frame {frame}: {value} is not {expected}")]
    Value {
        /// The input.
        what: &'static str,
        /// The frame.
        frame: usize,
        /// The value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// Options that do not describe a blend (`0 ≤ lower < upper ≤ 1`, rate > 0).
    #[error("{0}")]
    Options(String),
}

fn check_frames(what: &'static str, got: usize, want: usize) -> Result<(), TranslationError> {
    if got == want {
        Ok(())
    } else {
        Err(TranslationError::Frames { what, got, want })
    }
}

fn check_finite(what: &'static str, frame: usize, v: &Vec3) -> Result<(), TranslationError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(TranslationError::Value {
            what,
            frame,
            value,
            expected: "finite",
        }),
        None => Ok(()),
    }
}

/// The root trajectory from contact probabilities `[T][2]` (feet of [`FEET`]), the feet's
/// positions relative to the root `[T][2]` ([`feet_relative`]) and a regressed root velocity
/// `[T]` (m/s, world), starting at `start` (module doc).
///
/// # Errors
/// Inputs of different lengths, a non-finite value or a probability outside [0, 1] (named
/// with its frame), or options that are not `0 ≤ lower < upper ≤ 1` with `fps > 0`.
pub fn fuse_translation(
    contact: &[[f64; 2]],
    feet: &[[Vec3; 2]],
    velocity: &[Vec3],
    fps: f64,
    start: Vec3,
    opts: FusionOptions,
) -> Result<Vec<Vec3>, TranslationError> {
    let t = contact.len();
    check_frames("feet", feet.len(), t)?;
    check_frames("velocity", velocity.len(), t)?;
    let mut fusion = RootFusion::new(fps, start, opts)?;
    (0..t)
        .map(|i| fusion.step(contact[i], feet[i], velocity[i]))
        .collect()
}

/// [`fuse_translation`] one frame at a time, as a streaming session runs it: the position so
/// far and the previous frame's feet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RootFusion {
    opts: FusionOptions,
    fps: f64,
    pos: Vec3,
    prev_feet: Option<[Vec3; 2]>,
    frame: usize,
    /// World height of the floor ([`FusionOptions::floor`]), set at the first frame.
    floor_y: Option<f64>,
}

impl RootFusion {
    /// A trajectory starting at `start`, frames at `fps`.
    ///
    /// # Errors
    /// Options that are not `0 ≤ lower < upper ≤ 1` with `fps > 0`, or a non-finite start.
    pub fn new(fps: f64, start: Vec3, opts: FusionOptions) -> Result<Self, TranslationError> {
        let FusionOptions { lower, upper, .. } = opts;
        if !(0.0 <= lower && lower < upper && upper <= 1.0 && fps > 0.0 && fps.is_finite()) {
            return Err(TranslationError::Options(format!(
                "fusion needs 0 ≤ lower < upper ≤ 1 and fps > 0 (got lower {lower}, upper \
                 {upper}, fps {fps})"
            )));
        }
        check_finite("start", 0, &start)?;
        Ok(RootFusion {
            opts,
            fps,
            pos: start,
            prev_feet: None,
            frame: 0,
            floor_y: None,
        })
    }

    /// The position after the frames stepped so far (the start before any).
    pub fn position(&self) -> Vec3 {
        self.pos
    }

    /// A fresh trajectory with the same options from a finite `start` (a new stream, or the
    /// same one after a break: the frame after it does not move the root).
    pub fn restarted_at(self, start: Vec3) -> Self {
        RootFusion {
            pos: if start.iter().all(|v| v.is_finite()) {
                start
            } else {
                self.pos
            },
            prev_feet: None,
            frame: 0,
            floor_y: None,
            ..self
        }
    }

    /// Frames stepped so far.
    pub fn frames(&self) -> usize {
        self.frame
    }

    /// The next frame: its contact probabilities, feet relative to the root (world
    /// orientation) and regressed root velocity (m/s, world); returns the root's position at
    /// it (the first frame stays where the trajectory starts).
    ///
    /// # Errors
    /// A probability outside [0, 1] or a non-finite value, named with the frame (counted from
    /// the first step); the state is then unchanged.
    pub fn step(
        &mut self,
        contact: [f64; 2],
        feet: [Vec3; 2],
        velocity: Vec3,
    ) -> Result<Vec3, TranslationError> {
        let i = self.frame;
        for p in contact {
            if !(0.0..=1.0).contains(&p) {
                return Err(TranslationError::Value {
                    what: "contact",
                    frame: i,
                    value: p,
                    expected: "a probability in [0, 1]",
                });
            }
        }
        check_finite("feet", i, &feet[0])?;
        check_finite("feet", i, &feet[1])?;
        check_finite("velocity", i, &velocity)?;
        let FusionOptions {
            lower,
            upper,
            floor,
        } = self.opts;
        let k_foot = usize::from(contact[1] > contact[0]);
        let k = ((contact[k_foot] - lower) / (upper - lower)).clamp(0.0, 1.0);
        if let Some(prev) = self.prev_feet {
            let v_foot = -(feet[k_foot] - prev[k_foot]) * self.fps;
            self.pos += (v_foot * k + velocity * (1.0 - k)) / self.fps;
        }
        if floor {
            match self.floor_y {
                None => self.floor_y = Some(self.pos.y + feet[0].y.min(feet[1].y)),
                Some(f) => {
                    let on_floor = f - feet[k_foot].y;
                    self.pos.y = k * on_floor + (1.0 - k) * self.pos.y;
                }
            }
        }
        self.prev_feet = Some(feet);
        self.frame += 1;
        Ok(self.pos)
    }
}

/// How far an estimated root trajectory drifts from the true one ([`translation_drift`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftMetrics {
    /// Seconds compared.
    pub seconds: f64,
    /// Horizontal path length of the true trajectory, metres.
    pub path_m: f64,
    /// Distance between the two at the last frame, both started at the origin, cm.
    pub end_error_cm: f64,
    /// `end_error_cm` per metre of `path_m` (NaN for a path under 1 cm).
    pub cm_per_m: f64,
    /// Mean distance over all frames, both started at the origin, cm.
    pub mean_error_cm: f64,
    /// Mean over the 10 s stretches (one starting each second) of the distance after 10 s,
    /// both re-aligned at the stretch's start, cm; NaN for a clip shorter than 10 s.
    pub error_after_10s_cm: f64,
}

/// The drift of `estimate` against `truth` (`[T]` world positions of the root, metres) at
/// `fps` (module doc). An empty input gives zeros and NaN.
///
/// # Errors
/// Lengths that differ, a non-finite position (named with its frame), or `fps ≤ 0`.
pub fn translation_drift(
    estimate: &[Vec3],
    truth: &[Vec3],
    fps: f64,
) -> Result<DriftMetrics, TranslationError> {
    let t = truth.len();
    check_frames("estimate", estimate.len(), t)?;
    if !(fps > 0.0 && fps.is_finite()) {
        return Err(TranslationError::Options(format!(
            "fps must be > 0 (got {fps})"
        )));
    }
    for i in 0..t {
        check_finite("estimate", i, &estimate[i])?;
        check_finite("truth", i, &truth[i])?;
    }
    if t == 0 {
        return Ok(DriftMetrics {
            seconds: 0.0,
            path_m: 0.0,
            end_error_cm: 0.0,
            cm_per_m: f64::NAN,
            mean_error_cm: f64::NAN,
            error_after_10s_cm: f64::NAN,
        });
    }
    let err =
        |i: usize, s: usize| ((estimate[i] - estimate[s]) - (truth[i] - truth[s])).norm() * 100.0;
    let path_m: f64 = truth
        .windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            (d.x * d.x + d.z * d.z).sqrt()
        })
        .sum();
    let end_error_cm = err(t - 1, 0);
    let window = (DRIFT_WINDOW_S * fps).round() as usize;
    let step = fps.round().max(1.0) as usize;
    let stretches: Vec<f64> = (0..)
        .map(|k| k * step)
        .take_while(|s| s + window < t)
        .map(|s| err(s + window, s))
        .collect();
    Ok(DriftMetrics {
        seconds: (t - 1) as f64 / fps,
        path_m,
        end_error_cm,
        cm_per_m: if path_m >= 0.01 {
            end_error_cm / path_m
        } else {
            f64::NAN
        },
        mean_error_cm: (0..t).map(|i| err(i, 0)).sum::<f64>() / t as f64,
        error_after_10s_cm: if stretches.is_empty() {
            f64::NAN
        } else {
            stretches.iter().sum::<f64>() / stretches.len() as f64
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const FPS: f64 = 60.0;

    /// A walk along +Z at `speed` m/s with alternating stance: in each half-cycle of `half`
    /// frames one foot stays on the ground while the other swings forward by one stride
    /// (twice the root's advance), so exactly one foot is still at every frame but the first.
    /// Returns world joint positions (only the root and the feet matter) and which foot is
    /// planted.
    fn walk(frames: usize, half: usize, speed: f64) -> (Vec<[Vec3; NUM_JOINTS]>, Vec<usize>) {
        let step = speed / FPS;
        let mut feet = [Vec3::new(0.1, 0.0, 0.0), Vec3::new(-0.1, 0.0, 0.0)];
        let mut out = Vec::new();
        let mut planted = Vec::new();
        for i in 0..frames {
            let stance = (i / half) % 2; // foot on the ground in this half-cycle
            let swing = 1 - stance;
            if i > 0 {
                feet[swing].z += 2.0 * step;
            }
            let root = Vec3::new(0.0, 0.9 + 0.02 * (i as f64 * 0.3).sin(), step * i as f64);
            let mut p = [root; NUM_JOINTS];
            p[FEET[0]] = feet[0];
            p[FEET[1]] = feet[1];
            out.push(p);
            planted.push(stance);
        }
        (out, planted)
    }

    #[test]
    fn contacts_label_the_still_foot() {
        let (pos, planted) = walk(240, 30, 1.2);
        let c = foot_contacts(&pos, FPS);
        assert_eq!(c.len(), 240);
        for (i, (c, &s)) in c.iter().zip(&planted).enumerate().skip(1) {
            assert!(c[s], "frame {i}: the stance foot is not planted");
            assert!(!c[1 - s], "frame {i}: the swing foot (2.4 m/s) is planted");
        }
        // The threshold is TransPose's 0.008 m per frame at 60 Hz.
        assert!((CONTACT_SPEED / 60.0 - 0.008).abs() < 1e-12);
        assert_eq!(foot_contacts(&pos[..1], FPS), vec![[true, true]]);
        assert!(foot_contacts(&[], FPS).is_empty());
    }

    /// With the true contacts the feet alone give the root's trajectory exactly (the stance foot
    /// is still, so the root moves by minus its relative displacement), whatever the regressed
    /// velocity; without contact the regressed velocity is integrated; half-way contacts blend.
    #[test]
    fn fusion_follows_the_planted_foot_or_the_regressed_velocity() {
        let (pos, planted) = walk(300, 30, 1.2);
        let pelvis: Vec<Vec3> = pos.iter().map(|p| p[0]).collect();
        let feet = feet_relative(&pos);
        let wrong = vec![Vec3::new(5.0, 0.0, -3.0); 300];
        let sure: Vec<[f64; 2]> = planted
            .iter()
            .map(|&s| if s == 0 { [1.0, 0.0] } else { [0.0, 1.0] })
            .collect();
        let opts = FusionOptions::default();
        let got = fuse_translation(&sure, &feet, &wrong, FPS, pelvis[0], opts).unwrap();
        for (i, (g, w)) in got.iter().zip(&pelvis).enumerate() {
            assert!((g - w).norm() < 1e-9, "frame {i}: {g:?} vs {w:?}");
        }
        let none = vec![[0.2, 0.1]; 300];
        let vel = root_velocity(&pelvis, FPS);
        let got = fuse_translation(&none, &feet, &vel, FPS, pelvis[0], opts).unwrap();
        for (g, w) in got.iter().zip(&pelvis) {
            assert!((g - w).norm() < 1e-9);
        }
        // p = 0.7: k = 0.5, half of each.
        let half: Vec<[f64; 2]> = sure.iter().map(|c| c.map(|v| v * 0.7)).collect();
        let got = fuse_translation(&half, &feet, &wrong, FPS, Vec3::zeros(), opts).unwrap();
        let want = (pelvis[299] - pelvis[0]) * 0.5 + wrong[0] * 0.5 * (299.0 / FPS);
        assert!(
            (got[299] - want).norm() < 1e-9,
            "{:?} vs {want:?}",
            got[299]
        );
    }

    #[test]
    fn fusion_names_bad_input() {
        let feet = vec![[Vec3::zeros(); 2]; 3];
        let vel = vec![Vec3::zeros(); 3];
        let ok = vec![[0.5, 0.5]; 3];
        let o = FusionOptions::default();
        let e = fuse_translation(&ok, &feet[..2], &vel, FPS, Vec3::zeros(), o).unwrap_err();
        assert_eq!(e.to_string(), "feet has 2 frames, 3 expected");
        let mut bad = ok.clone();
        bad[2][1] = 1.5;
        let e = fuse_translation(&bad, &feet, &vel, FPS, Vec3::zeros(), o).unwrap_err();
        assert_eq!(
            e.to_string(),
            "contact, frame 2: 1.5 is not a probability in [0, 1]"
        );
        let mut v = vel.clone();
        v[1].y = f64::NAN;
        let e = fuse_translation(&ok, &feet, &v, FPS, Vec3::zeros(), o).unwrap_err();
        assert!(e.to_string().starts_with("velocity, frame 1: NaN"), "{e}");
        let swapped = FusionOptions {
            lower: 0.9,
            upper: 0.5,
            floor: false,
        };
        let e = fuse_translation(&ok, &feet, &vel, FPS, Vec3::zeros(), swapped).unwrap_err();
        assert!(e.to_string().contains("lower < upper"), "{e}");
    }

    /// A flat floor holds the root's height where a half-trusted foot (p = 0.7, weight ½)
    /// stands still while the regressed velocity rises at 0.5 m/s: without the floor the
    /// root climbs 0.5 · 0.5 m/s for a second (≈ 0.25 m); with it the height settles at the
    /// fixed point of `y ← ½ · 0 + ½ (y + d)`, `d = 0.25 / 60` m, i.e. `y = d`. Horizontal
    /// motion is the same either way.
    #[test]
    fn a_flat_floor_keeps_the_planted_foot_down() {
        let t = 61;
        let contact = vec![[0.7, 0.1]; t];
        let feet = vec![[Vec3::new(0.1, -0.9, 0.0), Vec3::new(-0.1, -0.8, 0.2)]; t];
        let velocity = vec![Vec3::new(0.3, 0.5, 0.0); t];
        let run = |floor| {
            let o = FusionOptions {
                floor,
                ..FusionOptions::default()
            };
            fuse_translation(&contact, &feet, &velocity, FPS, Vec3::zeros(), o).unwrap()
        };
        let (free, floored) = (run(false), run(true));
        let d = 0.25 / FPS;
        assert!((free[t - 1].y - 0.25).abs() < 1e-9, "{}", free[t - 1].y);
        assert!((floored[t - 1].y - d).abs() < 1e-9, "{}", floored[t - 1].y);
        for (a, b) in free.iter().zip(&floored) {
            assert_eq!((a.x, a.z), (b.x, b.z));
        }
    }

    /// Drift of hand-made trajectories: a constant lateral offset growing linearly in time.
    #[test]
    fn drift_figures_by_hand() {
        // 30 s along +Z at 1 m/s; the estimate drifts 2 cm per second along +X.
        let t = 30 * 60 + 1;
        let truth: Vec<Vec3> = (0..t)
            .map(|i| Vec3::new(0.0, 0.9, i as f64 / FPS))
            .collect();
        let est: Vec<Vec3> = truth
            .iter()
            .enumerate()
            .map(|(i, p)| p + Vec3::new(0.02 * i as f64 / FPS, 0.0, 0.0) + Vec3::new(3.0, 0.0, 0.0))
            .collect();
        let d = translation_drift(&est, &truth, FPS).unwrap();
        assert!((d.seconds - 30.0).abs() < 1e-12);
        assert!((d.path_m - 30.0).abs() < 1e-9, "{}", d.path_m);
        assert!((d.end_error_cm - 60.0).abs() < 1e-9, "{}", d.end_error_cm);
        assert!((d.cm_per_m - 2.0).abs() < 1e-9);
        assert!((d.mean_error_cm - 30.0).abs() < 1e-9, "{}", d.mean_error_cm);
        // Every 10 s stretch drifts 20 cm, wherever it starts.
        assert!(
            (d.error_after_10s_cm - 20.0).abs() < 1e-9,
            "{}",
            d.error_after_10s_cm
        );
        let short = translation_drift(&est[..300], &truth[..300], FPS).unwrap();
        assert!(short.error_after_10s_cm.is_nan());
        let e = translation_drift(&est[..3], &truth[..2], FPS).unwrap_err();
        assert_eq!(e.to_string(), "estimate has 3 frames, 2 expected");
    }
}
