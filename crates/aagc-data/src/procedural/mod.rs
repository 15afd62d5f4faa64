//! Seeded procedural whole-body motion on the SMPL skeleton, for training without licensed data.
//!
//! A clip is a sequence of *segments* of 2–8 s, cross-faded over [`FADE_SECONDS`] with a C²
//! smootherstep weight: local rotations by slerp (by interpolation of the joint's Euler angles
//! inside the limit box where the two ends are more than 90° apart, blended smoothly between the
//! two from 67.5°: a slerp of nearly opposite, moving rotations can jump between arcs); root
//! velocity, yaw rate, jump lift and held heights by the same weight, so the root velocity stays
//! continuous. Segment kinds ([`SegmentKind`]):
//! - **walk** (0.6–2.0 m/s) and **run** (2.5–4.5 m/s): cadence tied to speed with random
//!   variation (walk `(1.45 + 0.33 v)` steps/s ± 7 %, run 2.55–3.05), hip amplitude calibrated per
//!   segment so the flat stance foot moves backwards under the pelvis at the gait speed, knee /
//!   ankle / toe curves shaped like normal gait (two knee peaks when walking, flat foot from
//!   loading to heel-off, toe clearance in swing), pelvis rotation and obliquity taken up at the
//!   hips, torso counter-rotation, a trunk side bend against the pelvis obliquity and a small
//!   flexion dip per step, a segment posture (30 %: bent forward 5–22°, as when carrying or
//!   looking at a phone) with slow trunk sway, a stabilised head, arm swing in counter-phase with
//!   elbows flexing on the forward swing and the relaxed wrist lagging it, the swing foot
//!   relaxing into inversion, curved paths (band-limited yaw rate) with a lean into turns and the
//!   thorax and head turning into them; walking may carry arm gestures on one or both arms;
//! - **stand**: weight shifts, turning in place (head and thorax leading), looking around with
//!   nods and head shakes, trunk sway (flexion, twist, side bend over Spine1–3), (75 %) arm
//!   gestures and reaching (shoulder / elbow / wrist / collar key poses — reach forward, up, to
//!   the side, hand to face, across the chest, hand on hip, point, wave, free poses — joined by
//!   minimum-jerk moves; one arm or both, mirrored or independent; wrists flexed, extended,
//!   deviated and twisted; the trunk leaning and twisting into one-armed reaches), and
//!   whole-body events one after another: bending down to pick up (pelvis tilt 12–55° plus spine
//!   flexion 10–55°, hips back, knees straight or bent, arms reaching to the floor), leaning
//!   sideways (10–38°) or back, twisting to look behind, side steps and wide stances (hip
//!   abduction 7–22°), kicks (front, side with 30–45° abduction, back, soccer swing), rising on
//!   the toes (plantarflexion 15–35°, toes extended) and shrugs (collars up 10–25°);
//! - **squat** (1–4 repetitions, hip and knee flexion with forward trunk lean, feet flat) and
//!   **sit** (sit down, stay seated with gestures, trunk moves, knees opening and closing, stand
//!   up with the forward lean of seat-off);
//! - **jump** (crouch, push-off, ballistic flight of the pelvis under g = 9.81 m/s², landing with
//!   absorption; vertical or forward, jump height 5–40 cm, 1–2 jumps), or (30 %) jumping jacks:
//!   small hops whose flight opens the legs (hip abduction +10–20°) while the arms go up sideways
//!   to overhead, and the next hop closes them;
//! - **random**: band-limited noise (three sinusoids of 0.1–1.0 Hz with random phases per Euler
//!   component) on every joint around a random comfortable pose (trunk, neck, collars and wrists
//!   over a larger share of their range).
//!
//! Every segment also gets a small idle noise layer on every joint (1–5°, 0.15–1.2 Hz), and all
//! segments of a clip share one random style (arm swing, posture, toe-out, knee bend, energy,
//! collar posture, relaxed wrist, forward head posture, gain of the scapulohumeral rhythm).
//!
//! # Shoulder girdle
//! After a segment's pose is built, `scapular_rhythm` lets the collar take part of every arm
//! elevation (clavicle elevation up to ~31°, protraction with the arm forward, posterior axial
//! rotation overhead) and re-expresses the shoulder under the moved collar, so the arm points
//! where the segment put it while the shoulder joint rises and moves forward with it. Gestures
//! add shrugs and protraction on top.
//!
//! # Feet planted in standing events
//! A foot that steps or kicks first lifts straight up (knee flexion, half of it at the hip, the
//! ankle dorsiflexed so the toes do not drop; 4–10 cm), then moves, then comes straight down
//! from above its landing spot; the abduction of a lifted leg is corrected for the bent knee
//! (`asin(2 sin a / (1 + cos knee))`, thigh ≈ shank), so lowering it does not pull the foot
//! sideways. Otherwise the soft floor contact would share the anchor between the planted foot
//! and a low, moving one, and the planted foot would slide.
//!
//! # Root motion and the floor
//! The world floor is the plane `y = 0` (SMPL axes: +Y up, +Z front, +X the subject's left).
//! Each foot has three sole points ([`sole_points`]): heel and ball (rigid with the ankle) and toe
//! tip (rigid with the toe joint), placed so that in the rest pose they lie 2.5 cm below the lower
//! foot joint. Each frame the pelvis height is set so that a soft minimum (temperature 1 cm) of the
//! sole heights equals [`FLOOR_CLEARANCE_M`], plus a jump's lift; in jump flight the height of the
//! last grounded frame is held, so the pelvis follows an exact parabola whatever the legs do.
//! Running instead holds a step-frequency bob (6–10 cm peak to peak, lowest at mid-stance)
//! around the stance contact height. Finally the ground can push but not pull: where this height
//! would fall faster than gravity (running take-off, walking contact changes) the pelvis flies
//! ballistically until the contact height catches up. [`ClipInfo::airborne`] marks the frames
//! whose pelvis height is not set by the floor contact (jump lift, running, ballistic floats of
//! more than 1 cm). Horizontally the pelvis moves with the gait velocity in the facing direction
//! (gait segments), or keeps the weighted stance foot still (every other segment: the
//! displacement of the segment's own sole points relative to the pelvis, weighted by the same
//! soft minimum, is cancelled), blended by the segments' weights.
//!
//! # Joint limits
//! [`JOINT_LIMITS`] gives per SMPL joint an Euler order and a range per axis (degrees) of the
//! *local* rotation, `R = R_{o0}(θ_{o0}) · R_{o1}(θ_{o1}) · R_{o2}(θ_{o2})` (the first axis outermost,
//! as [`aagc_body::rotation::euler_to_matrix`]). The order is XYZ except where a large range would
//! sit on the middle axis (which must stay inside ±90° for the decomposition to be unique):
//! pelvis YXZ (yaw = heading, free), elbows YZX (flexion about y up to 145°). Right joints are the
//! mirror of the left ones (`M = diag(−1, 1, 1)` maps `(x, y, z)` angles to `(x, −y, −z)`).
//! Anatomical signs for the left side (see the table for values):
//! - hip: flexion (leg forward) is **negative** x, abduction +z, external rotation +y;
//! - knee: flexion +x (0–140°); ankle: plantarflexion +x, dorsiflexion −x; toes: extension −x;
//! - spine, neck, head, pelvis: forward bend +x, turn left +y, lean right +z;
//! - collar: elevation +z, protraction −y;
//! - shoulder (XYZ; arm hanging is z ≈ −90°, the T-pose z = 0): forward flexion of the hanging
//!   arm −x, abduction +z, twist y;
//! - elbow: flexion −y (the forearm points along +x in the T-pose); wrist: flexion −z.
//!
//! Every generated local rotation goes through [`clamp_to_limits`], a soft clamp (identity inside
//! the range less a margin of up to 6°, an exponential approach to the bound beyond; C¹), so every
//! output lies strictly inside the table.
//!
//! # Determinism
//! Clip `k` of seed `s` is drawn from `ChaCha8Rng::seed_from_u64(s)` on stream `k`; clip lengths
//! come from stream `u64::MAX`. A clip does not depend on the total length asked for, and a shorter
//! clip is a prefix of a longer one with the same seed and index.
//!
//! # Files
//! Each file uses only those before it: `limits` (the joint limits, Euler helpers, the soft
//! clamp; all `aagc stats` uses), `common` (joint ids, smooth profiles, waves and key tracks, the
//! pose of an instant, the style, the arm pose, the segment interface), `floor` (sole points and
//! contact), `arms` (gestures), one file per segment kind (`gait`: walk and run, `stand` and its
//! events, `squat`, `sit`, `jump` with jumping jacks, `random`), `compose` (drawing, cross-fading
//! and rooting the segments of a clip), and this module (options and the public functions).

mod arms;
mod common;
mod compose;
mod floor;
mod gait;
mod jump;
pub(crate) mod limits;
mod random;
mod sit;
mod squat;
mod stand;
#[cfg(test)]
mod tests;

pub use common::GRAVITY_MPS2;
pub use compose::{ClipInfo, FADE_SECONDS, SegmentInfo, SegmentKind};
pub use floor::{FLOOR_CLEARANCE_M, sole_points};
pub use limits::{
    JOINT_LIMITS, JointLimit, clamp_to_limits, euler_to_matrix_ordered, joint_euler_deg,
    matrix_to_euler_ordered, within_limits,
};

use crate::TARGET_FPS;
use aagc_body::{Body, Motion, Skeleton};
use compose::generate_frames;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Shortest clip [`generate`] emits: a shorter remainder is appended to the previous clip.
pub const MIN_CLIP_SECONDS: f64 = 1.0;
/// Stream of the clip-length generator.
const LENGTH_STREAM: u64 = u64::MAX;

/// Options of [`generate`].
#[derive(Clone, Debug, PartialEq)]
pub struct ProceduralOptions {
    /// Seed of the whole set; clip `k` depends only on `(seed, k)`.
    pub seed: u64,
    /// Total duration of all clips, seconds (rounded to whole 60 Hz frames).
    pub seconds: f64,
    /// Range of clip lengths, seconds (`(min, max)`); the last clip may be shorter.
    pub clip_seconds: (f64, f64),
    /// SMPL mean shape the motion is generated on.
    pub body: Body,
}

impl Default for ProceduralOptions {
    /// Seed 1, one minute, clips of 20–40 s, the neutral body.
    fn default() -> Self {
        ProceduralOptions {
            seed: 1,
            seconds: 60.0,
            clip_seconds: (20.0, 40.0),
            body: Body::Neutral,
        }
    }
}

/// Generates `opts.seconds` of motion as clips of `opts.clip_seconds` (the last one shorter),
/// named `proc-s<seed>-<index:04>`, 60 Hz, on `Skeleton::smpl(opts.body)`.
///
/// Clip `k` is the same whatever `seconds` is (the last clip is a prefix of its full version).
/// A remainder shorter than [`MIN_CLIP_SECONDS`] is appended to the previous clip. Non-finite or
/// non-positive `seconds` give no clips; a clip range that is not finite is replaced by the
/// default, a reversed one is swapped, and lengths are at least [`MIN_CLIP_SECONDS`].
pub fn generate(opts: &ProceduralOptions) -> Vec<(String, Motion)> {
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        return Vec::new();
    }
    let (mut lo, mut hi) = opts.clip_seconds;
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = ProceduralOptions::default().clip_seconds;
    }
    if lo > hi {
        std::mem::swap(&mut lo, &mut hi);
    }
    let lo = lo.max(MIN_CLIP_SECONDS);
    let hi = hi.max(lo);
    let total = (opts.seconds * TARGET_FPS).round() as usize;
    let min_frames = (MIN_CLIP_SECONDS * TARGET_FPS).round() as usize;
    let mut len_rng = ChaCha8Rng::seed_from_u64(opts.seed);
    len_rng.set_stream(LENGTH_STREAM);
    let mut lengths = Vec::new();
    let mut done = 0usize;
    while done < total {
        let full = (len_rng.random_range(lo..=hi) * TARGET_FPS).round() as usize;
        let n = full.min(total - done);
        if n < min_frames && !lengths.is_empty() {
            *lengths.last_mut().expect("not empty") += n;
        } else {
            lengths.push(n);
        }
        done += n;
    }
    let skeleton = Skeleton::smpl(opts.body);
    lengths
        .iter()
        .enumerate()
        .map(|(k, &n)| {
            let name = format!("proc-s{}-{k:04}", opts.seed);
            let (m, _) = generate_frames(opts.seed, k as u64, n, &skeleton);
            (name, m)
        })
        .collect()
}

/// Generates clip `index` of `seed`: `seconds` of motion (rounded to 60 Hz frames, at least one
/// frame) on `skeleton`. See the module doc for what it contains.
pub fn generate_clip(seed: u64, index: u64, seconds: f64, skeleton: &Skeleton) -> Motion {
    generate_clip_with_info(seed, index, seconds, skeleton).0
}

/// As [`generate_clip`], also returning the segment list and the airborne frames.
pub fn generate_clip_with_info(
    seed: u64,
    index: u64,
    seconds: f64,
    skeleton: &Skeleton,
) -> (Motion, ClipInfo) {
    let n = if seconds.is_finite() && seconds > 0.0 {
        ((seconds * TARGET_FPS).round() as usize).max(1)
    } else {
        1
    };
    generate_frames(seed, index, n, skeleton)
}
