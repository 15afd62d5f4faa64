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

use crate::TARGET_FPS;
use aagc_body::fk::{self, Pose};
use aagc_body::rotation::{Axis, axis_rotation, slerp};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Body, Mat3, Motion, Skeleton, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Gravity for the ballistic flight of jumps, m/s².
pub const GRAVITY_MPS2: f64 = 9.81;
/// Height of the soft-lowest sole point above the floor when not jumping, metres.
pub const FLOOR_CLEARANCE_M: f64 = 0.005;
/// Duration of the cross-fade between consecutive segments, seconds.
pub const FADE_SECONDS: f64 = 0.6;
/// A frame counts as airborne when the ballistic rule lifts the pelvis this far above its
/// floor-contact height, metres (smaller floats occur at walking contact changes).
const AIRBORNE_EPS_M: f64 = 0.01;
/// Shortest clip [`generate`] emits: a shorter remainder is appended to the previous clip.
pub const MIN_CLIP_SECONDS: f64 = 1.0;

/// Sole points sit this far below the lower rest-pose foot joint, metres.
const SOLE_BELOW_FOOT_JOINT_M: f64 = 0.025;
/// Heel behind the ankle joint, toe tip ahead of the toe joint, metres.
const HEEL_BACK_M: f64 = 0.05;
const TOE_AHEAD_M: f64 = 0.05;
/// Soft-minimum temperature of the floor contact, metres.
const CONTACT_TEMP_M: f64 = 0.01;
/// Largest margin of the soft clamp, degrees.
const SOFT_MARGIN_DEG: f64 = 6.0;
/// Stream of the clip-length generator.
const LENGTH_STREAM: u64 = u64::MAX;

const DEG: f64 = PI / 180.0;

// SMPL joint ids.
const PELVIS: usize = 0;
const L_HIP: usize = 1;
const SPINE1: usize = 3;
const L_KNEE: usize = 4;
const SPINE2: usize = 6;
const L_ANKLE: usize = 7;
const SPINE3: usize = 9;
const L_FOOT: usize = 10;
const NECK: usize = 12;
const L_COLLAR: usize = 13;
const HEAD: usize = 15;
const L_SHOULDER: usize = 16;
const L_ELBOW: usize = 18;
const L_WRIST: usize = 20;

/// Range of the local rotation of one SMPL joint, as Euler angles in a joint-specific order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Composition order, outermost first: `R = R_{order[0]} · R_{order[1]} · R_{order[2]}`.
    pub order: [Axis; 3],
    /// `[lo, hi]` of the angle about x, y and z (indexed by axis, not by order), degrees.
    /// A range of `[-180, 180]` means unbounded (the pelvis yaw: the heading).
    pub range_deg: [[f64; 2]; 3],
}

const XYZ: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

const fn lim(order: [Axis; 3], x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> JointLimit {
    JointLimit {
        order,
        range_deg: [x, y, z],
    }
}

/// The right-side limit of a left-side joint: `(x, y, z) → (x, −y, −z)`.
const fn mirror(l: JointLimit) -> JointLimit {
    let [x, y, z] = l.range_deg;
    JointLimit {
        order: l.order,
        range_deg: [x, [-y[1], -y[0]], [-z[1], -z[0]]],
    }
}

const HIP_L: JointLimit = lim(XYZ, [-130.0, 30.0], [-45.0, 45.0], [-30.0, 50.0]);
const KNEE_L: JointLimit = lim(XYZ, [0.0, 140.0], [-15.0, 15.0], [-8.0, 8.0]);
const ANKLE_L: JointLimit = lim(XYZ, [-35.0, 50.0], [-25.0, 25.0], [-25.0, 25.0]);
const FOOT_L: JointLimit = lim(XYZ, [-50.0, 25.0], [-10.0, 10.0], [-10.0, 10.0]);
const COLLAR_L: JointLimit = lim(XYZ, [-25.0, 15.0], [-25.0, 25.0], [-15.0, 40.0]);
const SHOULDER_L: JointLimit = lim(XYZ, [-170.0, 60.0], [-75.0, 75.0], [-120.0, 95.0]);
const ELBOW_L: JointLimit = lim(
    [Axis::Y, Axis::Z, Axis::X],
    [-60.0, 60.0],
    [-145.0, 0.0],
    [-15.0, 15.0],
);
const WRIST_L: JointLimit = lim(XYZ, [-60.0, 60.0], [-30.0, 30.0], [-75.0, 75.0]);
const HAND_L: JointLimit = lim(XYZ, [-20.0, 20.0], [-20.0, 20.0], [-20.0, 20.0]);

/// Anatomical limits of the local rotation of each SMPL joint (see the module doc for the signs).
///
/// | joint | order | x (deg) | y (deg) | z (deg) |
/// |---|---|---|---|---|
/// | Pelvis (global) | YXZ | −30..60 tilt | free (heading) | −30..30 roll |
/// | L_Hip | XYZ | −130..30 | −45..45 | −30..50 |
/// | L_Knee | XYZ | 0..140 | −15..15 | −8..8 |
/// | Spine1 | XYZ | −20..40 | −20..20 | −20..20 |
/// | Spine2 | XYZ | −15..30 | −15..15 | −15..15 |
/// | Spine3 | XYZ | −15..30 | −20..20 | −15..15 |
/// | L_Ankle | XYZ | −35..50 | −25..25 | −25..25 |
/// | L_Foot | XYZ | −50..25 | −10..10 | −10..10 |
/// | Neck | XYZ | −35..45 | −45..45 | −25..25 |
/// | L_Collar | XYZ | −25..15 | −25..25 | −15..40 |
/// | Head | XYZ | −35..35 | −45..45 | −25..25 |
/// | L_Shoulder | XYZ | −170..60 | −75..75 | −120..95 |
/// | L_Elbow | YZX | −60..60 | −145..0 | −15..15 |
/// | L_Wrist | XYZ | −60..60 | −30..30 | −75..75 |
/// | L_Hand | XYZ | −20..20 | −20..20 | −20..20 |
///
/// Right joints: x the same, y and z negated and swapped (`R_Elbow` y is 0..145).
///
/// Where the table was widened from a first, conservative version, and why anatomy allows it:
/// - **spine** (was Spine1 −15..30 / ±20 / ±15, Spine2–3 −10..25 / ±15 / ±12): the three joints
///   together now allow 100° of flexion, 50° of extension, ±50° of lateral flexion and ±55° of
///   axial rotation. Clinical ranges of the thoracolumbar spine (T1–S1, pelvis excluded) are
///   about 80–105° flexion (lumbar 50–60°, thoracic 30–40°), 45–55° extension, 50–60° lateral
///   flexion per side and 45–60° axial rotation per side, almost all of the rotation thoracic
///   (hence Spine3's wider y). Flexion is weighted to Spine1 (lumbar), as in forward bending.
///   The 12 real clips reach Spine1 x = 36° at p99, beyond the old 30°.
/// - **collar** (was x ±15, y ±20, z −15..30): the sternoclavicular joint elevates the clavicle
///   by up to about 45°, protracts / retracts it by 15–30° each way and rotates it posteriorly
///   about its long axis by 30–50° during full arm elevation (−x; anterior rotation is small);
///   with the scapulohumeral rhythm the collar now takes part of every arm elevation (module
///   doc), up to ~35° of elevation and ~15° of posterior rotation overhead.
pub const JOINT_LIMITS: [JointLimit; NUM_JOINTS] = [
    lim(
        [Axis::Y, Axis::X, Axis::Z],
        [-30.0, 60.0],
        [-180.0, 180.0],
        [-30.0, 30.0],
    ),
    HIP_L,
    mirror(HIP_L),
    lim(XYZ, [-20.0, 40.0], [-20.0, 20.0], [-20.0, 20.0]),
    KNEE_L,
    mirror(KNEE_L),
    lim(XYZ, [-15.0, 30.0], [-15.0, 15.0], [-15.0, 15.0]),
    ANKLE_L,
    mirror(ANKLE_L),
    lim(XYZ, [-15.0, 30.0], [-20.0, 20.0], [-15.0, 15.0]),
    FOOT_L,
    mirror(FOOT_L),
    lim(XYZ, [-35.0, 45.0], [-45.0, 45.0], [-25.0, 25.0]),
    COLLAR_L,
    mirror(COLLAR_L),
    lim(XYZ, [-35.0, 35.0], [-45.0, 45.0], [-25.0, 25.0]),
    SHOULDER_L,
    mirror(SHOULDER_L),
    ELBOW_L,
    mirror(ELBOW_L),
    WRIST_L,
    mirror(WRIST_L),
    HAND_L,
    mirror(HAND_L),
];

fn axis_index(a: Axis) -> usize {
    match a {
        Axis::X => 0,
        Axis::Y => 1,
        Axis::Z => 2,
    }
}

/// Composes Euler angles (radians, indexed by axis x, y, z) in `order`, outermost first.
pub fn euler_to_matrix_ordered(order: [Axis; 3], xyz_rad: [f64; 3]) -> Mat3 {
    order.iter().fold(Mat3::identity(), |r, &a| {
        r * axis_rotation(a, xyz_rad[axis_index(a)])
    })
}

/// Decomposes a rotation into Euler angles (radians, indexed by axis x, y, z) of `order`
/// (three distinct axes, outermost first). The middle angle is in `[−π/2, π/2]`, the others in
/// `(−π, π]`; the decomposition is unique while the middle angle is inside `(−π/2, π/2)`.
pub fn matrix_to_euler_ordered(order: [Axis; 3], r: &Mat3) -> [f64; 3] {
    let (a, b, c) = (
        axis_index(order[0]),
        axis_index(order[1]),
        axis_index(order[2]),
    );
    // +1 for the cyclic orders XYZ, YZX, ZXY; −1 for the others.
    let e = if (b + 3 - a) % 3 == 1 { 1.0 } else { -1.0 };
    let mid = (e * r[(a, c)]).clamp(-1.0, 1.0).asin();
    let outer = (-e * r[(b, c)]).atan2(r[(c, c)]);
    let inner = (-e * r[(a, b)]).atan2(r[(a, a)]);
    let mut out = [0.0; 3];
    out[a] = outer;
    out[b] = mid;
    out[c] = inner;
    out
}

/// The Euler angles of a local rotation of joint `j` in the order of [`JOINT_LIMITS`], degrees,
/// indexed by axis (x, y, z).
pub fn joint_euler_deg(j: usize, local: &Mat3) -> [f64; 3] {
    matrix_to_euler_ordered(JOINT_LIMITS[j].order, local).map(|v| v / DEG)
}

/// `true` when the local rotation of joint `j` lies inside [`JOINT_LIMITS`] widened by `tol_deg`.
pub fn within_limits(j: usize, local: &Mat3, tol_deg: f64) -> bool {
    let e = joint_euler_deg(j, local);
    (0..3).all(|k| {
        let [lo, hi] = JOINT_LIMITS[j].range_deg[k];
        e[k] >= lo - tol_deg && e[k] <= hi + tol_deg
    })
}

fn soft_clamp(v: f64, lo: f64, hi: f64) -> f64 {
    let m = SOFT_MARGIN_DEG.min(0.25 * (hi - lo));
    if v > hi - m {
        hi - m * (-(v - (hi - m)) / m).exp()
    } else if v < lo + m {
        lo + m * (-((lo + m) - v) / m).exp()
    } else {
        v
    }
}

/// Softly clamps a local rotation of joint `j` into [`JOINT_LIMITS`] (per Euler component:
/// identity inside the range less a margin, a C¹ exponential approach to the bound beyond).
pub fn clamp_to_limits(j: usize, local: &Mat3) -> Mat3 {
    let l = &JOINT_LIMITS[j];
    let mut e = matrix_to_euler_ordered(l.order, local);
    for k in 0..3 {
        let [lo, hi] = l.range_deg[k];
        if lo <= -180.0 && hi >= 180.0 {
            continue;
        }
        e[k] = soft_clamp(e[k] / DEG, lo, hi) * DEG;
    }
    euler_to_matrix_ordered(l.order, e)
}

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

/// The kind of a segment of a procedural clip.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SegmentKind {
    /// Standing: weight shifts, turning in place, looking around, often arm gestures.
    Stand,
    /// Walking (0.6–2.0 m/s), sometimes with arm gestures.
    Walk,
    /// Running (2.5–4.5 m/s).
    Run,
    /// Squats.
    Squat,
    /// Sitting down, staying seated, standing up.
    Sit,
    /// Jumps with a ballistic flight.
    Jump,
    /// Band-limited random motion of every joint.
    Random,
}

impl SegmentKind {
    /// Lower-case name (`stand`, `walk`, …).
    pub fn name(self) -> &'static str {
        match self {
            SegmentKind::Stand => "stand",
            SegmentKind::Walk => "walk",
            SegmentKind::Run => "run",
            SegmentKind::Squat => "squat",
            SegmentKind::Sit => "sit",
            SegmentKind::Jump => "jump",
            SegmentKind::Random => "random",
        }
    }
}

/// One segment of a generated clip.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentInfo {
    /// What the segment does.
    pub kind: SegmentKind,
    /// Nominal start (the middle of the fade in), seconds from the clip start.
    pub start_s: f64,
    /// Nominal end (the middle of the fade out), seconds; may exceed the clip length.
    pub end_s: f64,
    /// Gait speed for walk and run, m/s.
    pub speed_mps: Option<f64>,
    /// Whether arm gestures are layered on the segment.
    pub gestures: bool,
}

/// What [`generate_clip_with_info`] generated, frame-aligned with the motion.
#[derive(Clone, Debug, PartialEq)]
pub struct ClipInfo {
    /// The segments in time order.
    pub segments: Vec<SegmentInfo>,
    /// Per frame: the pelvis is lifted above the floor contact by a jump (feet may be in the air).
    pub airborne: Vec<bool>,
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

// ---------------------------------------------------------------------------------------------
// Small building blocks.

/// C² smootherstep on `[0, 1]` (the minimum-jerk profile).
fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// Derivative of [`min_jerk`] with respect to `u`.
fn min_jerk_d(u: f64) -> f64 {
    if !(0.0..=1.0).contains(&u) {
        return 0.0;
    }
    30.0 * u * u * (1.0 - u) * (1.0 - u)
}

/// Periodic bump of height 1 at phase `c` (von Mises shape), phase in cycles.
fn bump(p: f64, c: f64, k: f64) -> f64 {
    (k * ((TAU * (p - c)).cos() - 1.0)).exp()
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

fn uni(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

fn sym(rng: &mut ChaCha8Rng, a: f64) -> f64 {
    uni(rng, -a, a)
}

/// A band-limited signal: three sinusoids with random weights, frequencies and phases; its value
/// never exceeds `amp` in magnitude.
#[derive(Clone, Copy, Debug)]
struct Wave {
    a: [f64; 3],
    w: [f64; 3],
    ph: [f64; 3],
}

impl Wave {
    fn new(rng: &mut ChaCha8Rng, amp: f64, f_lo: f64, f_hi: f64) -> Self {
        let raw: [f64; 3] = std::array::from_fn(|_| uni(rng, 0.3, 1.0));
        let s: f64 = raw.iter().sum();
        let w = std::array::from_fn(|_| TAU * (uni(rng, f_lo.ln(), f_hi.ln())).exp());
        let ph = std::array::from_fn(|_| uni(rng, 0.0, TAU));
        Wave {
            a: raw.map(|r| amp * r / s),
            w,
            ph,
        }
    }

    fn zero() -> Self {
        Wave {
            a: [0.0; 3],
            w: [1.0; 3],
            ph: [0.0; 3],
        }
    }

    fn at(&self, t: f64) -> f64 {
        (0..3)
            .map(|k| self.a[k] * (self.w[k] * t + self.ph[k]).sin())
            .sum()
    }
}

/// Key poses joined by minimum-jerk moves: move `i` goes from `vals[i]` to `vals[i + 1]` during
/// `[start[i], start[i] + dur[i]]`; values hold in between.
#[derive(Clone, Debug)]
struct KeyTrack<const N: usize> {
    start: Vec<f64>,
    dur: Vec<f64>,
    vals: Vec<[f64; N]>,
}

impl<const N: usize> KeyTrack<N> {
    fn constant(v: [f64; N]) -> Self {
        KeyTrack {
            start: Vec::new(),
            dur: Vec::new(),
            vals: vec![v],
        }
    }

    fn push(&mut self, start: f64, dur: f64, to: [f64; N]) {
        self.start.push(start);
        self.dur.push(dur.max(1e-3));
        self.vals.push(to);
    }

    /// Random key poses from `t0` to `t_end`: holds of `hold` seconds, moves of `mv` seconds.
    fn random(
        rng: &mut ChaCha8Rng,
        v0: [f64; N],
        t0: f64,
        t_end: f64,
        mv: (f64, f64),
        hold: (f64, f64),
        mut next: impl FnMut(&mut ChaCha8Rng) -> [f64; N],
    ) -> Self {
        let mut tr = KeyTrack::constant(v0);
        let mut t = t0 + uni(rng, hold.0, hold.1) * 0.5;
        while t < t_end {
            let d = uni(rng, mv.0, mv.1);
            let v = next(rng);
            tr.push(t, d, v);
            t += d + uni(rng, hold.0, hold.1);
        }
        tr
    }

    fn seg(&self, t: f64) -> Option<(usize, f64)> {
        let k = self.start.partition_point(|&s| s <= t);
        if k == 0 {
            None
        } else {
            let i = k - 1;
            Some((i, (t - self.start[i]) / self.dur[i]))
        }
    }

    fn value(&self, t: f64) -> [f64; N] {
        match self.seg(t) {
            None => self.vals[0],
            Some((i, u)) => {
                let s = min_jerk(u);
                std::array::from_fn(|c| lerp(self.vals[i][c], self.vals[i + 1][c], s))
            }
        }
    }

    fn rate(&self, t: f64) -> [f64; N] {
        match self.seg(t) {
            None => [0.0; N],
            Some((i, u)) => {
                let s = min_jerk_d(u) / self.dur[i];
                std::array::from_fn(|c| (self.vals[i + 1][c] - self.vals[i][c]) * s)
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    L,
    R,
}

impl Side {
    const BOTH: [Side; 2] = [Side::L, Side::R];
    fn joint(self, left: usize) -> usize {
        match self {
            Side::L => left,
            Side::R => left + 1,
        }
    }
}

/// Euler angles (degrees, indexed by axis) of every joint's local rotation, in the orders of
/// [`JOINT_LIMITS`]; the pelvis entry is relative to the heading.
#[derive(Clone, Copy, Debug)]
struct Angles([[f64; 3]; NUM_JOINTS]);

impl Angles {
    fn zero() -> Self {
        Angles([[0.0; 3]; NUM_JOINTS])
    }

    /// Sets a paired joint from left-side anatomical angles (the right side is mirrored).
    fn set(&mut self, left: usize, side: Side, v: [f64; 3]) {
        self.0[side.joint(left)] = match side {
            Side::L => v,
            Side::R => [v[0], -v[1], -v[2]],
        };
    }

    fn add(&mut self, left: usize, side: Side, v: [f64; 3]) {
        let j = side.joint(left);
        let m = match side {
            Side::L => v,
            Side::R => [v[0], -v[1], -v[2]],
        };
        for k in 0..3 {
            self.0[j][k] += m[k];
        }
    }

    fn add_center(&mut self, j: usize, v: [f64; 3]) {
        for k in 0..3 {
            self.0[j][k] += v[k];
        }
    }

    fn to_pose(self) -> Pose {
        std::array::from_fn(|j| {
            euler_to_matrix_ordered(JOINT_LIMITS[j].order, self.0[j].map(|v| v * DEG))
        })
    }
}

/// What a segment says about one instant.
#[derive(Clone, Copy, Debug)]
struct Sample {
    angles: Angles,
    /// Root velocity in the heading frame: `[lateral (+x, left), forward (+z)]`, m/s.
    vel: [f64; 2],
    /// Heading rate about +y, rad/s (positive turns left).
    yaw_rate: f64,
    /// Pelvis lift above the floor contact (jumps), metres.
    lift: f64,
    /// Weight of keeping the stance foot still versus moving with `vel`.
    anchor: f64,
    /// Weight of holding the pelvis height (jump flight, running) instead of the floor contact.
    hold: f64,
    /// The held pelvis height above the floor contact reference (`-soft_min`), metres; `None`
    /// holds the contact height of the last grounded frame.
    hold_height: Option<f64>,
}

impl Sample {
    fn new(angles: Angles) -> Self {
        Sample {
            angles,
            vel: [0.0; 2],
            yaw_rate: 0.0,
            lift: 0.0,
            anchor: 1.0,
            hold: 0.0,
            hold_height: None,
        }
    }
}

/// Per-clip style: the same person does every segment of a clip.
#[derive(Clone, Copy, Debug)]
struct Style {
    arm_swing: f64,
    arm_abd: f64,
    elbow: f64,
    lean: f64,
    toe_out: f64,
    knee: f64,
    stance_abd: f64,
    energy: f64,
    /// Collar posture: elevation and protraction (rounded shoulders), degrees.
    collar_elev: f64,
    collar_prot: f64,
    /// Gain of the scapulohumeral rhythm (collar share of the arm elevation).
    rhythm: f64,
    /// Relaxed wrist: flexion, deviation and twist, degrees.
    wrist_flex: f64,
    wrist_dev: f64,
    wrist_twist: f64,
    /// Forward head posture: neck flexion compensated by head extension, degrees.
    head_fwd: f64,
}

impl Style {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        Style {
            arm_swing: uni(rng, 0.6, 1.4),
            arm_abd: uni(rng, 6.0, 16.0),
            elbow: uni(rng, 6.0, 25.0),
            lean: uni(rng, -4.0, 10.0),
            toe_out: uni(rng, 0.0, 12.0),
            knee: uni(rng, 2.0, 8.0),
            stance_abd: uni(rng, 0.0, 5.0),
            energy: uni(rng, 0.8, 1.2),
            collar_elev: uni(rng, -3.0, 6.0),
            collar_prot: uni(rng, -4.0, 10.0),
            rhythm: uni(rng, 0.75, 1.25),
            wrist_flex: uni(rng, -5.0, 20.0),
            wrist_dev: sym(rng, 8.0),
            wrist_twist: sym(rng, 15.0),
            head_fwd: uni(rng, -3.0, 12.0),
        }
    }
}

/// A relaxed standing pose of the style (heading-relative pelvis upright).
fn rest_angles(s: &Style) -> Angles {
    let mut a = Angles::zero();
    for side in Side::BOTH {
        a.set(L_HIP, side, [-s.knee * 0.4, s.toe_out, s.stance_abd]);
        a.set(L_KNEE, side, [s.knee, 0.0, 0.0]);
        a.set(L_ANKLE, side, [-s.knee * 0.4, 0.0, -s.stance_abd]);
        apply_arm(&mut a, side, &arm_rest(s));
    }
    a.0[SPINE1][0] = s.lean * 0.4;
    a.0[SPINE2][0] = s.lean * 0.3;
    a.0[SPINE3][0] = s.lean * 0.3;
    a.0[NECK][0] = -s.lean * 0.5 + s.head_fwd;
    a.0[HEAD][0] = -0.8 * s.head_fwd;
    a
}

/// Lower body of a crouch: thigh tilted `thigh` degrees forward of vertical, shank `shank` degrees
/// (knee ahead of the ankle), pelvis tilted `tilt` forward; the foot stays flat.
fn crouch(a: &mut Angles, side: Side, thigh: f64, shank: f64, tilt: f64, abd: f64, ext_rot: f64) {
    a.set(L_HIP, side, [-(thigh + tilt), ext_rot, abd]);
    a.set(L_KNEE, side, [thigh + shank, 0.0, 0.0]);
    a.set(L_ANKLE, side, [-shank, 0.0, -abd]);
    a.set(L_FOOT, side, [0.0, 0.0, 0.0]);
}

fn set_pelvis(a: &mut Angles, tilt: f64, yaw: f64, roll: f64) {
    a.0[PELVIS] = [tilt, yaw, roll];
}

/// Spreads a trunk bend `[flex, twist, side]` (degrees; forward, to the left, to the right) over
/// the three spine joints: flexion mostly lumbar (Spine1), axial rotation mostly thoracic
/// (Spine3), lateral flexion even.
fn spread_spine(a: &mut Angles, v: [f64; 3]) {
    for (j, w) in [
        (SPINE1, [0.38, 0.28, 0.36]),
        (SPINE2, [0.3, 0.3, 0.32]),
        (SPINE3, [0.32, 0.42, 0.32]),
    ] {
        a.add_center(j, [v[0] * w[0], v[1] * w[1], v[2] * w[2]]);
    }
}

/// Spreads a head motion `[pitch, yaw, roll]` over neck and head: flexion and lateral bend
/// mostly in the lower cervical spine (Neck), rotation mostly at the atlas and axis (Head).
fn spread_head(a: &mut Angles, v: [f64; 3]) {
    a.add_center(NECK, [v[0] * 0.55, v[1] * 0.45, v[2] * 0.55]);
    a.add_center(HEAD, [v[0] * 0.45, v[1] * 0.55, v[2] * 0.45]);
}

/// Looking around: key poses `[pitch (down +), yaw (left +), roll]` of the whole head, degrees.
fn look_track(rng: &mut ChaCha8Rng, t_end: f64, yaw: f64, pitch: (f64, f64)) -> KeyTrack<3> {
    KeyTrack::random(rng, [0.0; 3], 0.0, t_end, (0.3, 0.9), (0.4, 2.5), |r| {
        // Glances: mostly small, sometimes far (a look over the shoulder).
        let far = r.random_bool(0.3);
        let y = if far { sym(r, yaw) } else { sym(r, 0.45 * yaw) };
        [uni(r, pitch.0, pitch.1), y, sym(r, 20.0)]
    })
}

// ---------------------------------------------------------------------------------------------
// Arm gestures.

/// Arm parameters (left-side anatomical degrees): shoulder x, y, z; elbow flexion; elbow twist;
/// wrist flexion; wrist deviation; collar elevation; collar protraction; wrist twist. The collar
/// entries are the posture and shrugs on top of the scapulohumeral rhythm, which
/// `scapular_rhythm` adds from the arm direction.
type ArmPose = [f64; 10];

fn arm_rest(s: &Style) -> ArmPose {
    [
        3.0,
        0.0,
        -90.0 + s.arm_abd,
        s.elbow,
        0.0,
        s.wrist_flex,
        s.wrist_dev,
        s.collar_elev,
        s.collar_prot,
        s.wrist_twist,
    ]
}

fn apply_arm(a: &mut Angles, side: Side, v: &ArmPose) {
    a.set(L_SHOULDER, side, [v[0], v[1], v[2]]);
    a.set(L_ELBOW, side, [v[4], -v[3], 0.0]);
    a.set(L_WRIST, side, [v[9], v[6], -v[5]]);
    a.set(L_COLLAR, side, [0.0, -v[8], v[7]]);
}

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
struct ArmLayer {
    tracks: Vec<ArmTrack>,
}

impl ArmLayer {
    fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64, both: bool) -> Self {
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

    fn apply(&self, a: &mut Angles, t: f64) {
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

// ---------------------------------------------------------------------------------------------
// Segments.

trait Action {
    /// The pose and root motion at local time `t` (seconds from the nominal start; may be a
    /// little negative or beyond the duration during fades).
    fn sample(&self, t: f64) -> Sample;
}

/// Gait (walk or run) at constant speed and cadence along a curving path.
#[derive(Clone, Debug)]
struct Gait {
    run: bool,
    speed: f64,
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
    arms: Option<ArmLayer>,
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
    fn new(rng: &mut ChaCha8Rng, s: &Style, run: bool, dur: f64, gestures: bool) -> Self {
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
    fn calibrate(&mut self, skel: &Skeleton) {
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
struct Stand {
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
    arms: Option<ArmLayer>,
}

impl Stand {
    fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64, gestures: bool) -> Self {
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

/// Squats: 1–4 repetitions, feet flat, trunk leaning forward.
#[derive(Clone, Debug)]
struct Squat {
    base: Angles,
    depth: KeyTrack<1>,
    shank_k: f64,
    tilt_k: f64,
    spine_k: f64,
    abd: f64,
    ext: f64,
    arms: Option<ArmLayer>,
    arms_forward: bool,
    head: KeyTrack<3>,
}

impl Squat {
    fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> Self {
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

/// Sitting down on an imaginary chair, staying seated, standing up.
#[derive(Clone, Debug)]
struct Sit {
    base: Angles,
    sit: KeyTrack<1>,
    thigh: f64,
    shank: f64,
    seat_tilt: f64,
    lean: f64,
    abd: f64,
    slouch: f64,
    head: KeyTrack<3>,
    arms: Option<ArmLayer>,
    legs: [Wave; 2],
    /// Seated trunk moves (lean forward to the knees, back, sideways, twist) and knees opening
    /// and closing.
    trunk: KeyTrack<3>,
    knees: [Wave; 2],
}

impl Sit {
    fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> Self {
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
struct Jump {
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
    fn new(rng: &mut ChaCha8Rng, s: &Style, dur: f64) -> Self {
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

/// Band-limited random motion of every joint around a random comfortable pose.
#[derive(Clone, Debug)]
struct RandomMotion {
    center: Angles,
    waves: Vec<[Wave; 3]>,
    yaw: Wave,
}

impl RandomMotion {
    fn new(rng: &mut ChaCha8Rng, s: &Style) -> Self {
        let mut center = rest_angles(s);
        let mut amp = [[0.0f64; 3]; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            for k in 0..3 {
                let [lo, hi] = JOINT_LIMITS[j].range_deg[k];
                if lo <= -180.0 {
                    continue;
                }
                // Torso, neck, head, collars and wrists sway over more of their range.
                let share = match j {
                    SPINE1 | SPINE2 | SPINE3 => 0.45,
                    NECK | HEAD | 20 | 21 => 0.3,
                    13 | 14 => 0.25,
                    _ => 0.2,
                };
                amp[j][k] = share * (hi - lo);
            }
        }
        let trunk = [uni(rng, -5.0, 25.0), sym(rng, 20.0), sym(rng, 15.0)];
        spread_spine(&mut center, trunk);
        // Comfortable centres and amplitudes (left-side anatomical degrees) for the big joints.
        for side in Side::BOTH {
            let hip = [-uni(rng, 0.0, 35.0), sym(rng, 15.0), uni(rng, -5.0, 22.0)];
            center.set(L_HIP, side, hip);
            center.set(L_KNEE, side, [uni(rng, 5.0, 40.0), 0.0, 0.0]);
            let (sx, sz) = (uni(rng, -110.0, 20.0), uni(rng, -95.0, 20.0));
            center.set(L_SHOULDER, side, [sx, sym(rng, 30.0), sz]);
            center.set(L_ELBOW, side, [sym(rng, 20.0), -uni(rng, 10.0, 100.0), 0.0]);
            let j = side.joint(L_HIP);
            amp[j] = [25.0, 15.0, 16.0];
            amp[side.joint(L_KNEE)] = [25.0, 3.0, 2.0];
            amp[side.joint(L_SHOULDER)] = [45.0, 30.0, 35.0];
            amp[side.joint(L_ELBOW)] = [25.0, 40.0, 5.0];
        }
        center.0[PELVIS] = [uni(rng, -5.0, 20.0), 0.0, 0.0];
        amp[PELVIS] = [10.0, 15.0, 8.0];
        let energy = uni(rng, 0.5, 1.1);
        let waves = (0..NUM_JOINTS)
            .map(|j| std::array::from_fn(|k| Wave::new(rng, amp[j][k] * energy, 0.1, 1.0)))
            .collect();
        let yaw_amp = uni(rng, 0.0, 0.7);
        let yaw = Wave::new(rng, yaw_amp, 0.05, 0.3);
        RandomMotion { center, waves, yaw }
    }
}

impl Action for RandomMotion {
    fn sample(&self, t: f64) -> Sample {
        let mut a = self.center;
        for j in 0..NUM_JOINTS {
            for k in 0..3 {
                a.0[j][k] += self.waves[j][k].at(t);
            }
        }
        let mut s = Sample::new(a);
        s.yaw_rate = self.yaw.at(t);
        s
    }
}

struct Segment {
    info: SegmentInfo,
    action: Box<dyn Action>,
}

fn draw_segment(rng: &mut ChaCha8Rng, style: &Style, start: f64, skel: &Skeleton) -> Segment {
    let u: f64 = rng.random();
    let kind = match u {
        x if x < 0.19 => SegmentKind::Walk,
        x if x < 0.28 => SegmentKind::Run,
        x if x < 0.50 => SegmentKind::Stand,
        x if x < 0.60 => SegmentKind::Walk, // with gestures
        x if x < 0.67 => SegmentKind::Squat,
        x if x < 0.74 => SegmentKind::Sit,
        x if x < 0.84 => SegmentKind::Jump,
        _ => SegmentKind::Random,
    };
    let gesture_walk = (0.50..0.60).contains(&u);
    let (lo, hi) = match kind {
        SegmentKind::Sit => (5.5, 8.0),
        SegmentKind::Jump => (2.5, 6.0),
        SegmentKind::Squat => (3.0, 8.0),
        SegmentKind::Random => (3.0, 8.0),
        SegmentKind::Stand => (3.0, 10.0),
        _ => (2.0, 8.0),
    };
    let dur = uni(rng, lo, hi);
    let mut speed = None;
    let mut gestures = false;
    let action: Box<dyn Action> = match kind {
        SegmentKind::Walk | SegmentKind::Run => {
            let mut g = Gait::new(rng, style, kind == SegmentKind::Run, dur, gesture_walk);
            g.calibrate(skel);
            speed = Some(g.speed);
            gestures = g.arms.is_some();
            Box::new(g)
        }
        SegmentKind::Stand => {
            let g = rng.random_bool(0.75);
            let s = Stand::new(rng, style, dur, g);
            gestures = s.arms.is_some();
            Box::new(s)
        }
        SegmentKind::Squat => {
            let s = Squat::new(rng, style, dur);
            gestures = s.arms.is_some();
            Box::new(s)
        }
        SegmentKind::Sit => {
            let s = Sit::new(rng, style, dur);
            gestures = s.arms.is_some();
            Box::new(s)
        }
        SegmentKind::Jump => Box::new(Jump::new(rng, style, dur)),
        SegmentKind::Random => Box::new(RandomMotion::new(rng, style)),
    };
    Segment {
        info: SegmentInfo {
            kind,
            start_s: start,
            end_s: start + dur,
            speed_mps: speed,
            gestures,
        },
        action,
    }
}

// ---------------------------------------------------------------------------------------------
// Floor contact.

const SOLE_POINTS: usize = 6;

/// The sole points of both feet (see [`sole_points`]).
#[derive(Clone, Debug)]
struct SoleModel {
    heel: [Vec3; 2],
    ball: [Vec3; 2],
    toe: [Vec3; 2],
}

impl SoleModel {
    fn new(skel: &Skeleton) -> Self {
        let r = &skel.rest_joints;
        let floor = r[L_FOOT].y.min(r[L_FOOT + 1].y) - SOLE_BELOW_FOOT_JOINT_M;
        let mk = |k: usize| {
            let ankle = r[L_ANKLE + k];
            let foot = r[L_FOOT + k];
            (
                Vec3::new(0.0, floor - ankle.y, -HEEL_BACK_M),
                Vec3::new(foot.x - ankle.x, floor - ankle.y, foot.z - ankle.z),
                Vec3::new(0.0, floor - foot.y, TOE_AHEAD_M),
            )
        };
        let (h0, b0, t0) = mk(0);
        let (h1, b1, t1) = mk(1);
        SoleModel {
            heel: [h0, h1],
            ball: [b0, b1],
            toe: [t0, t1],
        }
    }

    fn points(&self, g: &Pose, p: &[Vec3; NUM_JOINTS]) -> [Vec3; SOLE_POINTS] {
        let mut out = [Vec3::zeros(); SOLE_POINTS];
        for k in 0..2 {
            let (a, f) = (L_ANKLE + k, L_FOOT + k);
            out[3 * k] = p[a] + g[a] * self.heel[k];
            out[3 * k + 1] = p[a] + g[a] * self.ball[k];
            out[3 * k + 2] = p[f] + g[f] * self.toe[k];
        }
        out
    }
}

/// World positions of the six sole points — left heel, left ball, left toe tip, then the right
/// ones — for global rotations `global` and joint positions `joints` (world, metres). Heel and
/// ball move with the ankle, the toe tip with the toe joint; in the rest pose all six lie
/// 2.5 cm below the lower foot joint (the floor of [`generate_clip`]'s output is `y = 0`).
pub fn sole_points(
    skeleton: &Skeleton,
    global: &Pose,
    joints: &[Vec3; NUM_JOINTS],
) -> [Vec3; SOLE_POINTS] {
    SoleModel::new(skeleton).points(global, joints)
}

/// Soft-minimum weights of the sole heights and the soft minimum itself.
fn contact_weights(pts: &[Vec3; SOLE_POINTS]) -> ([f64; SOLE_POINTS], f64) {
    let m = pts.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let e: [f64; SOLE_POINTS] = std::array::from_fn(|k| (-(pts[k].y - m) / CONTACT_TEMP_M).exp());
    let s: f64 = e.iter().sum();
    (e.map(|x| x / s), m - CONTACT_TEMP_M * s.ln())
}

// ---------------------------------------------------------------------------------------------
// The clip composer.

/// Idle noise on every joint: `[joint][axis]` waves in degrees.
fn idle_noise(rng: &mut ChaCha8Rng) -> Vec<[Wave; 3]> {
    (0..NUM_JOINTS)
        .map(|j| {
            let amp = match j {
                PELVIS => 1.0,
                1 | 2 | 4 | 5 | 7 | 8 => 1.5,
                10 | 11 => 2.0,
                SPINE1 | SPINE2 | SPINE3 => 2.0,
                NECK | HEAD => 4.0,
                13 | 14 => 2.5,
                16..=19 => 3.0,
                _ => 5.0,
            };
            std::array::from_fn(|k| {
                if j == PELVIS && k == 1 {
                    Wave::zero()
                } else {
                    Wave::new(rng, amp, 0.15, 1.2)
                }
            })
        })
        .collect()
}

/// Cross-fade of the local rotation of joint `j` from `a` (w = 0) to `b` (w = 1).
///
/// Slerp when the two rotations are within [`SLERP_MAX_DEG`] of each other (the usual case);
/// otherwise, and for the pelvis, the joint's Euler angles are interpolated: both ends lie in
/// the convex limit box, so the path stays inside the limits and cannot flip between the two
/// arcs the way a slerp of nearly opposite rotations does when both ends move. The two are
/// blended smoothly between 0.75 and 1 times the threshold, so the choice does not jump.
fn blend_rotation(j: usize, a: &Mat3, b: &Mat3, w: f64) -> Mat3 {
    let l = &JOINT_LIMITS[j];
    let ang = aagc_body::rotation::geodesic_angle(a, b) / DEG;
    let euler = || {
        let (ea, eb) = (
            matrix_to_euler_ordered(l.order, a),
            matrix_to_euler_ordered(l.order, b),
        );
        let mut e: [f64; 3] = std::array::from_fn(|k| {
            let mut d = eb[k] - ea[k];
            let [lo, hi] = l.range_deg[k];
            // Only an unbounded angle (the pelvis yaw) may wrap around.
            if lo <= -180.0 && hi >= 180.0 {
                if d > PI {
                    d -= TAU;
                } else if d < -PI {
                    d += TAU;
                }
            }
            ea[k] + w * d
        });
        for k in 0..3 {
            let [lo, hi] = l.range_deg[k];
            if lo > -180.0 || hi < 180.0 {
                e[k] = e[k].clamp(lo * DEG, hi * DEG);
            }
        }
        euler_to_matrix_ordered(l.order, e)
    };
    let mix = min_jerk((ang - 0.75 * SLERP_MAX_DEG) / (0.25 * SLERP_MAX_DEG));
    if mix <= 0.0 {
        // A slerp of two in-range rotations may leave the Euler box by a little; the Euler
        // round trip also re-orthonormalises (slerp output can be off by ~1e-9).
        clamp_hard(j, &slerp(a, b, w))
    } else if mix >= 1.0 {
        euler()
    } else {
        clamp_hard(j, &slerp(&clamp_hard(j, &slerp(a, b, w)), &euler(), mix))
    }
}

/// Largest angle between the two ends of a fade that is blended by slerp alone, degrees.
const SLERP_MAX_DEG: f64 = 90.0;

fn clamp_hard(j: usize, r: &Mat3) -> Mat3 {
    let l = &JOINT_LIMITS[j];
    let mut e = matrix_to_euler_ordered(l.order, r);
    for k in 0..3 {
        let [lo, hi] = l.range_deg[k];
        if lo > -180.0 || hi < 180.0 {
            e[k] = e[k].clamp(lo * DEG, hi * DEG);
        }
    }
    euler_to_matrix_ordered(l.order, e)
}

/// Smooth `max(x, 0)` with a knee of width `k` (softplus), same units as `x`.
fn softplus(x: f64, k: f64) -> f64 {
    let u = x / k;
    if u > 30.0 { x } else { k * u.exp().ln_1p() }
}

/// Scapulohumeral rhythm: the collar (shoulder girdle) takes part of every arm elevation.
///
/// From the arm direction relative to the thorax (`d`, Spine3 frame; the upper arm points along
/// `±x` in the rest pose), the collar gets an elevation of `0.2 · gain · softplus(e − 25°, 8°)`
/// for an arm elevation `e` above hanging (~31° overhead: clavicle elevation is 30–45° over the
/// full arm elevation, most of it above 30°), and a protraction of `10° · gain` per unit of the
/// arm's forward component (retraction when it points back) plus up to `10° · gain` for a hand
/// crossing the midline, and a posterior axial rotation (−x) of `0.1 · gain · softplus(e − 30°,
/// 8°)` (~15° overhead). The shoulder is then re-expressed under the new collar so the arm keeps
/// its direction: the collar moves the shoulder joint (a shrug), not where the arm points.
fn scapular_rhythm(local: &mut Pose, gain: f64) {
    for side in Side::BOTH {
        let (c, s) = (side.joint(L_COLLAR), side.joint(L_SHOULDER));
        let sign = if side == Side::L { 1.0 } else { -1.0 };
        let c0 = local[c];
        let cs = c0 * local[s];
        let d = cs * Vec3::new(sign, 0.0, 0.0);
        let e = (-d.y).clamp(-1.0, 1.0).acos() / DEG;
        let up = 0.2 * gain * softplus(e - 25.0, 8.0);
        let post = 0.1 * gain * softplus(e - 30.0, 8.0);
        let medial = -sign * d.x;
        let prot = gain * (10.0 * d.z + 10.0 * softplus(medial, 0.15).min(1.0));
        let mut ang = matrix_to_euler_ordered(JOINT_LIMITS[c].order, &c0);
        // Left-side anatomical: protraction −y, elevation +z, posterior rotation −x; the right
        // side is mirrored.
        ang[0] -= post * DEG;
        ang[1] -= sign * prot * DEG;
        ang[2] += sign * up * DEG;
        let c1 = euler_to_matrix_ordered(JOINT_LIMITS[c].order, ang);
        local[s] = c1.transpose() * cs;
        local[c] = c1;
    }
}

/// Per-clip evaluation context: the segments, the idle noise and the skeleton's constants.
struct Clip<'a> {
    segments: Vec<Segment>,
    noise: Vec<[Wave; 3]>,
    /// Gain of [`scapular_rhythm`].
    rhythm: f64,
    offsets: [Vec3; NUM_JOINTS],
    sole: SoleModel,
    skel: &'a Skeleton,
}

/// One segment evaluated at one instant: its sample and its final local pose (idle noise and
/// soft limits applied; pelvis relative to the heading).
struct Eval {
    s: Sample,
    local: Pose,
}

impl Clip<'_> {
    fn eval(&self, k: usize, t: f64) -> Eval {
        let seg = &self.segments[k];
        let s = seg.action.sample(t - seg.info.start_s);
        let mut local = s.angles.to_pose();
        scapular_rhythm(&mut local, self.rhythm);
        for j in 0..NUM_JOINTS {
            let n = Vec3::new(
                self.noise[j][0].at(t),
                self.noise[j][1].at(t),
                self.noise[j][2].at(t),
            ) * DEG;
            let noisy = local[j] * aagc_body::rotation::axis_angle_to_matrix(n);
            local[j] = clamp_to_limits(j, &noisy);
        }
        Eval { s, local }
    }

    /// Sole points relative to the pelvis (world orientation) for a local pose under `heading`.
    fn soles(&self, local: &Pose, heading: f64) -> ([Vec3; SOLE_POINTS], Pose) {
        let mut l = *local;
        l[PELVIS] = axis_rotation(Axis::Y, heading) * l[PELVIS];
        let g = fk::local_to_global(&l);
        let rel = fk::joint_positions_with_offsets(&g, Vec3::zeros(), &self.offsets);
        (self.sole.points(&g, &rel), g)
    }
}

fn generate_frames(seed: u64, index: u64, frames: usize, skel: &Skeleton) -> (Motion, ClipInfo) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    let style = Style::new(&mut rng);
    let noise = idle_noise(&mut rng);
    let mut heading = uni(&mut rng, -PI, PI);
    let dt = 1.0 / TARGET_FPS;
    let t_total = frames as f64 * dt;

    let mut segments: Vec<Segment> = Vec::new();
    let mut end = 0.0;
    while end < t_total + FADE_SECONDS {
        let s = draw_segment(&mut rng, &style, end, skel);
        end = s.info.end_s;
        segments.push(s);
    }
    let clip = Clip {
        segments,
        noise,
        rhythm: style.rhythm,
        offsets: skel.offsets(),
        sole: SoleModel::new(skel),
        skel,
    };

    let mut pelvis: Vec<Vec3> = Vec::with_capacity(frames);
    let mut global = Vec::with_capacity(frames);
    let mut airborne = Vec::with_capacity(frames);
    let mut pos_xz = [0.0f64; 2];
    let mut held = 0.0;
    // Sole points of each segment evaluated at the previous frame (for foot anchoring).
    let mut prev_soles: Vec<(usize, [Vec3; SOLE_POINTS])> = Vec::new();
    let mut heading_prev = heading;
    let mut k = 0usize;
    let half = 0.5 * FADE_SECONDS;
    for i in 0..frames {
        let t = i as f64 * dt;
        while k + 1 < clip.segments.len() && t >= clip.segments[k].info.end_s + half {
            k += 1;
        }
        // Active segments and their weights.
        let mut active = vec![(k, 1.0)];
        if k + 1 < clip.segments.len() {
            let b = clip.segments[k].info.end_s;
            if t > b - half {
                let w = min_jerk((t - (b - half)) / FADE_SECONDS);
                active = vec![(k, 1.0 - w), (k + 1, w)];
            }
        }
        let evals: Vec<Eval> = active.iter().map(|&(s, _)| clip.eval(s, t)).collect();
        let yaw_rate: f64 = active
            .iter()
            .zip(&evals)
            .map(|(a, e)| a.1 * e.s.yaw_rate)
            .sum();
        if i > 0 {
            heading += yaw_rate * dt;
        }
        // Horizontal root motion: gait velocity or the segment's own stance foot kept still.
        let head_rot = axis_rotation(Axis::Y, heading);
        let mut step = Vec3::zeros();
        let mut soles_now = Vec::new();
        for (&(s, w), e) in active.iter().zip(&evals) {
            let v = head_rot * Vec3::new(e.s.vel[0], 0.0, e.s.vel[1]) * dt;
            let mut d = Vec3::zeros();
            if e.s.anchor > 0.0 && i > 0 {
                let (now, _) = clip.soles(&e.local, heading);
                let before = match prev_soles.iter().find(|p| p.0 == s) {
                    Some(p) => p.1,
                    None => clip.soles(&clip.eval(s, t - dt).local, heading_prev).0,
                };
                let (cw, _) = contact_weights(&now);
                for m in 0..SOLE_POINTS {
                    d -= cw[m] * (now[m] - before[m]);
                }
                soles_now.push((s, now));
            } else if e.s.anchor > 0.0 {
                soles_now.push((s, clip.soles(&e.local, heading).0));
            }
            step += w * ((1.0 - e.s.anchor) * v + e.s.anchor * d);
        }
        prev_soles = soles_now;
        heading_prev = heading;
        pos_xz[0] += step.x;
        pos_xz[1] += step.z;
        // The blended pose.
        let mut local = evals[0].local;
        if let (Some(&(_, w)), Some(e)) = (active.get(1), evals.get(1)) {
            for j in 0..NUM_JOINTS {
                local[j] = blend_rotation(j, &local[j], &e.local[j], w);
            }
        }
        let (pts, g) = clip.soles(&local, heading);
        let (_, soft_min) = contact_weights(&pts);
        let hold: f64 = active.iter().zip(&evals).map(|(a, e)| a.1 * e.s.hold).sum();
        if hold <= 0.0 {
            held = -soft_min;
        }
        let lift: f64 = active.iter().zip(&evals).map(|(a, e)| a.1 * e.s.lift).sum();
        let base: f64 = active
            .iter()
            .zip(&evals)
            .map(|(a, e)| a.1 * lerp(-soft_min, e.s.hold_height.unwrap_or(held), e.s.hold))
            .sum();
        let contact = FLOOR_CLEARANCE_M + lift + base;
        // The ground can push but not pull: the pelvis never falls faster than gravity. Where the
        // contact height drops faster (running take-off), it flies ballistically until the contact
        // height catches up (touch-down).
        let y = match i {
            0 | 1 => contact,
            _ => {
                let (y1, y0) = (pelvis[i - 1].y, pelvis[i - 2].y);
                contact.max(2.0 * y1 - y0 - GRAVITY_MPS2 * dt * dt)
            }
        };
        pelvis.push(Vec3::new(pos_xz[0], y, pos_xz[1]));
        global.push(g);
        airborne.push(lift > 1e-9 || hold > 1e-9 || y > contact + AIRBORNE_EPS_M);
    }
    let motion = Motion {
        fps: TARGET_FPS,
        skeleton: clip.skel.clone(),
        pelvis,
        global,
    };
    let info = ClipInfo {
        segments: clip.segments.into_iter().map(|s| s.info).collect(),
        airborne,
    };
    (motion, info)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::imu;
    use aagc_body::rotation::{geodesic_angle, is_rotation};
    use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
    use aagc_body::skeleton::{JOINT_NAMES, MIRROR_JOINTS};

    /// Euler decomposition round trip, radians.
    const EULER_TOL_RAD: f64 = 1e-9;
    /// Slack on the joint limits for rounding in `global → local`, degrees.
    const LIMIT_TOL_DEG: f64 = 1e-6;
    /// Orthonormality of every output rotation.
    const ORTHO_TOL: f64 = 1e-9;
    /// Feet on the floor: the lower of the ankle and toe joints of the lower foot must be between
    /// these heights in every grounded frame, metres. The toe joint sits 2.5 cm above the sole
    /// when the foot is flat (plus the 0.5 cm clearance); with only the heel down (toes up ≤ 25°)
    /// the lower of ankle (8 cm above the sole when flat) and toe joint stays below ~10 cm.
    const FOOT_JOINT_MIN_M: f64 = 0.0;
    const FOOT_JOINT_MAX_M: f64 = 0.12;
    /// No sole point may sink below the floor by more than this (soft minimum), metres.
    const SOLE_BELOW_FLOOR_M: f64 = 1e-3;
    /// Mean measured gait speed vs the commanded one, relative.
    const SPEED_REL_TOL: f64 = 0.01;
    /// Pelvis vertical acceleration in mid-flight vs −g, m/s².
    const FLIGHT_ACC_TOL: f64 = 0.05;

    const ORDERS: [[Axis; 3]; 6] = [
        [Axis::X, Axis::Y, Axis::Z],
        [Axis::X, Axis::Z, Axis::Y],
        [Axis::Y, Axis::X, Axis::Z],
        [Axis::Y, Axis::Z, Axis::X],
        [Axis::Z, Axis::X, Axis::Y],
        [Axis::Z, Axis::Y, Axis::X],
    ];

    #[test]
    fn euler_round_trip_all_orders() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for order in ORDERS {
            for _ in 0..200 {
                let mut e = [0.0; 3];
                for (k, &ax) in order.iter().enumerate() {
                    let lim = if k == 1 { 1.5 } else { 3.1 };
                    e[axis_index(ax)] = uni(&mut rng, -lim, lim);
                }
                // Independent composition: aagc_body's euler_to_matrix with angles in order.
                let angles: Vec<f64> = order.iter().map(|&a| e[axis_index(a)]).collect();
                let r = aagc_body::rotation::euler_to_matrix(&order, &angles);
                assert!((euler_to_matrix_ordered(order, e) - r).amax() < 1e-12);
                let back = matrix_to_euler_ordered(order, &r);
                for k in 0..3 {
                    assert!(
                        (back[k] - e[k]).abs() < EULER_TOL_RAD,
                        "{order:?} {e:?} {back:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn limit_table_is_consistent() {
        for j in 0..NUM_JOINTS {
            let l = &JOINT_LIMITS[j];
            let mid = axis_index(l.order[1]);
            let [lo, hi] = l.range_deg[mid];
            assert!(
                lo > -90.0 && hi < 90.0,
                "{}: middle axis must stay inside ±90°",
                JOINT_NAMES[j]
            );
            for [lo, hi] in l.range_deg {
                assert!(lo < hi && lo >= -180.0 && hi <= 180.0);
            }
            // Right = mirror of left: x equal, y and z negated.
            let m = &JOINT_LIMITS[MIRROR_JOINTS[j]];
            assert_eq!(m.order, l.order);
            assert_eq!(m.range_deg[0], l.range_deg[0]);
            for k in 1..3 {
                assert_eq!(m.range_deg[k], [-l.range_deg[k][1], -l.range_deg[k][0]]);
            }
        }
    }

    #[test]
    fn soft_clamp_keeps_inside_and_lands_inside() {
        for j in 0..NUM_JOINTS {
            let l = &JOINT_LIMITS[j];
            // Mid-range is left alone.
            let mid: [f64; 3] =
                std::array::from_fn(|k| 0.5 * (l.range_deg[k][0] + l.range_deg[k][1]) * DEG);
            let r = euler_to_matrix_ordered(l.order, mid);
            assert!(geodesic_angle(&clamp_to_limits(j, &r), &r) < 1e-12);
            // Anything ends up inside.
            let mut rng = ChaCha8Rng::seed_from_u64(j as u64);
            for _ in 0..50 {
                let aa = Vec3::new(sym(&mut rng, 3.0), sym(&mut rng, 3.0), sym(&mut rng, 3.0));
                let c = clamp_to_limits(j, &aagc_body::rotation::axis_angle_to_matrix(aa));
                assert!(is_rotation(&c, ORTHO_TOL));
                assert!(within_limits(j, &c, LIMIT_TOL_DEG), "{}", JOINT_NAMES[j]);
            }
        }
    }

    /// The documented anatomical signs, checked by forward kinematics of the rest skeleton.
    #[test]
    fn anatomical_signs_by_fk() {
        let skel = Skeleton::default();
        struct Case {
            what: &'static str,
            joint: usize,
            deg: [f64; 3],
            extra: Option<(usize, [f64; 3])>,
            tip: usize,
            base: usize,
            dir: Vec3,
        }
        let z = Vec3::z();
        let cases = [
            Case {
                what: "L hip flexion −x: knee forward",
                joint: 1,
                deg: [-40.0, 0.0, 0.0],
                extra: None,
                tip: 4,
                base: 1,
                dir: z,
            },
            Case {
                what: "R hip flexion −x: knee forward",
                joint: 2,
                deg: [-40.0, 0.0, 0.0],
                extra: None,
                tip: 5,
                base: 2,
                dir: z,
            },
            Case {
                what: "L hip abduction +z: knee to the left",
                joint: 1,
                deg: [0.0, 0.0, 30.0],
                extra: None,
                tip: 4,
                base: 1,
                dir: Vec3::x(),
            },
            Case {
                what: "R hip abduction −z: knee to the right",
                joint: 2,
                deg: [0.0, 0.0, -30.0],
                extra: None,
                tip: 5,
                base: 2,
                dir: -Vec3::x(),
            },
            Case {
                what: "knee flexion +x: ankle backwards",
                joint: 4,
                deg: [60.0, 0.0, 0.0],
                extra: None,
                tip: 7,
                base: 4,
                dir: -z,
            },
            Case {
                what: "ankle dorsiflexion −x: toes up",
                joint: 7,
                deg: [-30.0, 0.0, 0.0],
                extra: None,
                tip: 10,
                base: 7,
                dir: Vec3::y(),
            },
            Case {
                what: "spine flexion +x: neck forward",
                joint: 3,
                deg: [30.0, 0.0, 0.0],
                extra: None,
                tip: 12,
                base: 3,
                dir: z,
            },
            Case {
                what: "L shoulder z −90: arm hangs",
                joint: 16,
                deg: [0.0, 0.0, -90.0],
                extra: None,
                tip: 18,
                base: 16,
                dir: -Vec3::y(),
            },
            Case {
                what: "R shoulder z +90: arm hangs",
                joint: 17,
                deg: [0.0, 0.0, 90.0],
                extra: None,
                tip: 19,
                base: 17,
                dir: -Vec3::y(),
            },
            Case {
                what: "L hanging arm, x −90: arm forward",
                joint: 16,
                deg: [-90.0, 0.0, -90.0],
                extra: None,
                tip: 18,
                base: 16,
                dir: z,
            },
            Case {
                what: "L elbow flexion −y: forearm forward",
                joint: 18,
                deg: [0.0, -90.0, 0.0],
                extra: None,
                tip: 20,
                base: 18,
                dir: z,
            },
            Case {
                what: "R elbow flexion +y: forearm forward",
                joint: 19,
                deg: [0.0, 90.0, 0.0],
                extra: None,
                tip: 21,
                base: 19,
                dir: z,
            },
            Case {
                what: "L hanging arm, elbow flexion: forearm forward",
                joint: 16,
                deg: [0.0, 0.0, -90.0],
                extra: Some((18, [0.0, -90.0, 0.0])),
                tip: 20,
                base: 18,
                dir: z,
            },
            Case {
                what: "L wrist flexion −z: hand down",
                joint: 20,
                deg: [0.0, 0.0, -60.0],
                extra: None,
                tip: 22,
                base: 20,
                dir: -Vec3::y(),
            },
            Case {
                what: "head turn +y: face left",
                joint: 15,
                deg: [0.0, 90.0, 0.0],
                extra: None,
                tip: 15,
                base: 15,
                dir: Vec3::x(),
            },
        ];
        for c in cases {
            let mut local = fk::identity_pose();
            local[c.joint] =
                euler_to_matrix_ordered(JOINT_LIMITS[c.joint].order, c.deg.map(|d| d * DEG));
            if let Some((j, d)) = c.extra {
                local[j] = euler_to_matrix_ordered(JOINT_LIMITS[j].order, d.map(|d| d * DEG));
            }
            let g = fk::local_to_global(&local);
            let p = fk::joint_positions(&g, Vec3::zeros(), &skel);
            // How the bone direction changed from the rest pose (the face direction for the head).
            let r = fk::joint_positions(&fk::identity_pose(), Vec3::zeros(), &skel);
            let (now, rest) = if c.tip == c.base {
                (g[c.tip] * Vec3::z(), Vec3::z())
            } else {
                (
                    (p[c.tip] - p[c.base]).normalize(),
                    (r[c.tip] - r[c.base]).normalize(),
                )
            };
            let change = now - rest;
            assert!(change.dot(&c.dir) > 0.25, "{}: {rest:?} -> {now:?}", c.what);
        }
    }

    /// One shared sample for the checks below: seeds 1–4, clips 0–1, 30 s each (240 s).
    fn pool() -> &'static [(Motion, ClipInfo)] {
        static POOL: std::sync::OnceLock<Vec<(Motion, ClipInfo)>> = std::sync::OnceLock::new();
        POOL.get_or_init(|| {
            let skel = Skeleton::default();
            (1..=4)
                .flat_map(|s| (0..2).map(move |k| (s, k)))
                .map(|(s, k)| generate_clip_with_info(s, k, 30.0, &skel))
                .collect()
        })
    }

    #[test]
    fn every_local_rotation_is_a_rotation_inside_the_limits() {
        let mut worst = [0.0f64; NUM_JOINTS];
        let mut frames = 0;
        for (m, _) in pool() {
            assert!(m.validate().is_ok());
            assert_eq!(m.fps, TARGET_FPS);
            for (g, l) in m.global.iter().zip(m.local()) {
                frames += 1;
                for j in 0..NUM_JOINTS {
                    assert!(
                        is_rotation(&g[j], ORTHO_TOL),
                        "{}: {:e}",
                        JOINT_NAMES[j],
                        (g[j].transpose() * g[j] - Mat3::identity()).amax()
                    );
                    assert!(
                        within_limits(j, &l[j], LIMIT_TOL_DEG),
                        "{} outside limits: {:?}",
                        JOINT_NAMES[j],
                        joint_euler_deg(j, &l[j])
                    );
                    worst[j] = worst[j].max(geodesic_angle(&Mat3::identity(), &l[j]) / DEG);
                }
            }
        }
        eprintln!("{frames} frames inside the limits; largest local angle per joint (deg):");
        for j in 1..NUM_JOINTS {
            eprintln!("  {:<11} {:6.1}", JOINT_NAMES[j], worst[j]);
        }
    }

    #[test]
    fn same_seed_same_clip_other_seed_other_clip() {
        let skel = Skeleton::default();
        let a = generate_clip(5, 2, 12.0, &skel);
        let b = generate_clip(5, 2, 12.0, &skel);
        assert_eq!(a, b);
        let c = generate_clip(6, 2, 12.0, &skel);
        let d = generate_clip(5, 3, 12.0, &skel);
        for other in [&c, &d] {
            let diff = a
                .global
                .iter()
                .zip(&other.global)
                .map(|(x, y)| geodesic_angle(&x[16], &y[16]))
                .fold(0.0, f64::max);
            assert!(
                diff > 10.0 * DEG,
                "clips should differ, max shoulder difference {diff}"
            );
        }
        // A shorter clip is a prefix of a longer one.
        let short = generate_clip(5, 2, 5.0, &skel);
        assert_eq!(short, a.slice(0..short.frames()));
    }

    #[test]
    fn generate_splits_into_clips_independent_of_total() {
        let opts = ProceduralOptions {
            seed: 9,
            seconds: 100.0,
            clip_seconds: (20.0, 40.0),
            body: Body::Female,
        };
        let set = generate(&opts);
        let total: usize = set.iter().map(|(_, m)| m.frames()).sum();
        assert_eq!(total, 6000);
        for (k, (name, m)) in set.iter().enumerate() {
            assert_eq!(name, &format!("proc-s9-{k:04}"));
            assert_eq!(m.skeleton, Skeleton::smpl(Body::Female));
            if k + 1 < set.len() {
                assert!((20.0 * 60.0..=40.0 * 60.0).contains(&(m.frames() as f64)));
            }
        }
        let longer = generate(&ProceduralOptions {
            seconds: 200.0,
            ..opts.clone()
        });
        for (k, (name, m)) in set.iter().enumerate() {
            let (n2, m2) = &longer[k];
            assert_eq!(name, n2);
            assert_eq!(*m, m2.slice(0..m.frames()));
        }
        assert!(
            generate(&ProceduralOptions {
                seconds: -1.0,
                ..opts.clone()
            })
            .is_empty()
        );
        assert!(
            generate(&ProceduralOptions {
                seconds: f64::NAN,
                ..opts.clone()
            })
            .is_empty()
        );
        // A tiny remainder joins the previous clip.
        let tiny = generate(&ProceduralOptions {
            seconds: 20.5,
            clip_seconds: (10.0, 10.0),
            ..opts
        });
        assert_eq!(tiny.len(), 2);
        assert_eq!(tiny[1].1.frames(), 630);
    }

    #[test]
    fn feet_stay_on_the_floor_when_not_jumping() {
        let skel = Skeleton::default();
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut sole_lo = f64::INFINITY;
        let mut grounded = 0;
        let mut air = 0;
        for (m, info) in pool() {
            for (t, p) in m.joint_positions().iter().enumerate() {
                if info.airborne[t] {
                    air += 1;
                    continue;
                }
                grounded += 1;
                let h = [7, 8, 10, 11]
                    .iter()
                    .map(|&j| p[j].y)
                    .fold(f64::INFINITY, f64::min);
                lo = lo.min(h);
                hi = hi.max(h);
                let s = sole_points(&skel, &m.global[t], p);
                sole_lo = sole_lo.min(s.iter().map(|q| q.y).fold(f64::INFINITY, f64::min));
            }
        }
        eprintln!(
            "{grounded} grounded frames: lowest foot joint {lo:.3}..{hi:.3} m, lowest sole point {sole_lo:.4} m; {air} airborne frames"
        );
        assert!(lo >= FOOT_JOINT_MIN_M && hi <= FOOT_JOINT_MAX_M);
        assert!(sole_lo >= -SOLE_BELOW_FLOOR_M);
        assert!(air > 0, "the sample should contain jumps");
    }

    #[test]
    fn gait_moves_the_pelvis_at_the_commanded_speed() {
        let mut n = 0;
        for (m, info) in pool() {
            for s in &info.segments {
                let Some(v) = s.speed_mps else { continue };
                let (a, b) = (
                    ((s.start_s + FADE_SECONDS) * TARGET_FPS) as usize,
                    ((s.end_s - FADE_SECONDS) * TARGET_FPS) as usize,
                );
                // `pelvis[t + 1]` is read for t < b, so b must be a frame index.
                if b >= m.frames() || b <= a + 30 {
                    continue;
                }
                let path: f64 = (a..b)
                    .map(|t| {
                        let d = m.pelvis[t + 1] - m.pelvis[t];
                        (d.x * d.x + d.z * d.z).sqrt()
                    })
                    .sum();
                let measured = path / ((b - a) as f64 / TARGET_FPS);
                let range = if s.kind == SegmentKind::Run {
                    2.5..=4.5
                } else {
                    0.6..=2.0
                };
                assert!(range.contains(&v));
                assert!(
                    (measured - v).abs() < SPEED_REL_TOL * v,
                    "{:?}: commanded {v:.2} m/s, measured {measured:.2}",
                    s.kind
                );
                n += 1;
            }
        }
        assert!(n > 3, "only {n} gait segments checked");
    }

    #[test]
    fn jumps_fly_ballistically() {
        let mut checked = 0;
        let mut free = 0;
        for (m, info) in pool() {
            let y: Vec<f64> = m.pelvis.iter().map(|p| p.y).collect();
            // Nowhere does the pelvis fall faster than gravity.
            for t in 1..m.frames() - 1 {
                let acc = (y[t + 1] + y[t - 1] - 2.0 * y[t]) * TARGET_FPS * TARGET_FPS;
                assert!(
                    acc >= -GRAVITY_MPS2 - FLIGHT_ACC_TOL,
                    "frame {t}: {acc} m/s²"
                );
            }
            for t in 3..m.frames() - 3 {
                // Mid-flight of a jump: airborne for ±3 frames, inside a jump segment.
                if !(t - 3..=t + 3).all(|u| info.airborne[u]) {
                    continue;
                }
                let ts = t as f64 / TARGET_FPS;
                let in_jump = info.segments.iter().any(|s| {
                    s.kind == SegmentKind::Jump
                        && ts > s.start_s + FADE_SECONDS
                        && ts < s.end_s - FADE_SECONDS
                });
                let e = info
                    .segments
                    .iter()
                    .find(|s| s.start_s <= ts && ts < s.end_s);
                if !in_jump || e.map(|s| s.kind) != Some(SegmentKind::Jump) {
                    continue;
                }
                // The lift window holds the take-off and landing ramps (2 × 0.14–0.2 s) around
                // the flight (2 v0 / g = 0.22–0.53 s): at least 30 % of it must be free fall.
                let acc = (y[t + 1] + y[t - 1] - 2.0 * y[t]) * TARGET_FPS * TARGET_FPS;
                checked += 1;
                if (acc + GRAVITY_MPS2).abs() < FLIGHT_ACC_TOL {
                    free += 1;
                }
            }
        }
        eprintln!(
            "{checked} mid-air frames of jumps, {free} in free fall (|a_y + g| < {FLIGHT_ACC_TOL} m/s²)"
        );
        assert!(checked > 20, "too few flight frames ({checked})");
        assert!(free as f64 >= 0.3 * checked as f64);
    }

    #[test]
    fn imu_accelerations_and_speeds_are_human() {
        let mut rows = Vec::new();
        for (m, _) in pool() {
            let imu = imu::synthesize(m, 4);
            let rms = imu.acc_rms();
            let peak: [f64; NUM_SENSORS] =
                std::array::from_fn(|k| imu.acc.iter().map(|a| a[k].norm()).fold(0.0, f64::max));
            let vmax = (1..m.frames())
                .map(|t| {
                    let d = m.pelvis[t] - m.pelvis[t - 1];
                    (d.x * d.x + d.z * d.z).sqrt() * TARGET_FPS
                })
                .fold(0.0, f64::max);
            rows.push((rms, peak, vmax));
        }
        eprintln!("per 60 s clip: acc RMS (peak) per sensor, m/s²; max pelvis speed");
        eprintln!("  {}", SENSOR_NAMES.join("  "));
        for (rms, peak, v) in &rows {
            let cells: Vec<String> = (0..NUM_SENSORS)
                .map(|k| format!("{:5.2} ({:5.1})", rms[k], peak[k]))
                .collect();
            eprintln!("  {}  | {v:.2} m/s", cells.join(" "));
            for k in 0..NUM_SENSORS {
                assert!(
                    (0.3..30.0).contains(&rms[k]),
                    "{}: RMS {}",
                    SENSOR_NAMES[k],
                    rms[k]
                );
            }
            assert!(*v < 6.0);
        }
    }

    /// A flat foot (heel and ball within this height of the lowest sole point), metres.
    const FLAT_FOOT_M: f64 = 0.01;
    /// Turning in place pivots the feet; frames turning faster than this are left out, rad/s.
    const TURN_RATE_RAD_S: f64 = 0.3;
    /// Horizontal heel speed of a flat foot while standing: 99th percentile and maximum, m/s.
    /// (A first version of the side steps, lifting the foot 2 cm with the toes down and without
    /// the abduction compensation, reached 0.65 m/s.)
    const SLIDE_P99_MPS: f64 = 0.15;
    const SLIDE_MAX_MPS: f64 = 0.5;

    /// Heading of the pelvis (its forward axis projected on the floor), radians.
    fn heading_of(g: &Mat3) -> f64 {
        let f = g * Vec3::z();
        f.x.atan2(f.z)
    }

    /// Side steps, kicks, bends and tiptoes keep the planted feet where they are: a foot lifts
    /// clear before it moves sideways and comes straight down, so a flat foot does not slide.
    #[test]
    fn standing_flat_feet_do_not_slide() {
        let skel = Skeleton::default();
        let mut speeds = Vec::new();
        for (m, info) in pool() {
            let jp = m.joint_positions();
            let soles: Vec<_> = (0..m.frames())
                .map(|t| sole_points(&skel, &m.global[t], &jp[t]))
                .collect();
            let flat = |t: usize, f: usize| {
                let lo = soles[t].iter().map(|q| q.y).fold(f64::INFINITY, f64::min);
                soles[t][3 * f].y < lo + FLAT_FOOT_M && soles[t][3 * f + 1].y < lo + FLAT_FOOT_M
            };
            for s in info
                .segments
                .iter()
                .filter(|s| s.kind == SegmentKind::Stand)
            {
                let a = ((s.start_s + FADE_SECONDS) * TARGET_FPS) as usize;
                let b = (((s.end_s - FADE_SECONDS) * TARGET_FPS) as usize).min(m.frames() - 1);
                for t in a..b {
                    if info.airborne[t] || info.airborne[t + 1] {
                        continue;
                    }
                    let mut turn =
                        heading_of(&m.global[t + 1][PELVIS]) - heading_of(&m.global[t][PELVIS]);
                    turn = (turn + PI).rem_euclid(TAU) - PI;
                    if turn.abs() * TARGET_FPS > TURN_RATE_RAD_S {
                        continue;
                    }
                    for f in 0..2 {
                        if flat(t, f) && flat(t + 1, f) {
                            let d = soles[t + 1][3 * f] - soles[t][3 * f];
                            speeds.push((d.x * d.x + d.z * d.z).sqrt() * TARGET_FPS);
                        }
                    }
                }
            }
        }
        speeds.sort_by(f64::total_cmp);
        let n = speeds.len();
        assert!(n > 300, "only {n} flat-foot frames");
        let (p99, max) = (speeds[(n - 1) * 99 / 100], speeds[n - 1]);
        eprintln!(
            "{n} flat-foot frames standing: heel speed p50 {:.3}, p99 {p99:.3}, max {max:.3} m/s",
            speeds[n / 2]
        );
        assert!(p99 < SLIDE_P99_MPS && max < SLIDE_MAX_MPS);
    }

    /// Arm direction kept by the scapulohumeral rhythm, radians.
    const ARM_DIR_TOL_RAD: f64 = 1e-9;

    /// The rhythm lifts the shoulder joint with the arm's elevation and leaves the arm pointing
    /// where it pointed: checked on joint positions by forward kinematics.
    #[test]
    fn scapular_rhythm_moves_the_shoulder_not_the_arm() {
        let skel = Skeleton::default();
        // (left shoulder z: −85 hanging, 0 T-pose, +80 overhead; shoulder rise, metres).
        // Clavicle elevation is ~0 with the arm down and 30–45° overhead; the collar–shoulder
        // bone is ~0.12 m long.
        let cases = [(-85.0, 0.0, 0.003), (0.0, 0.01, 0.05), (80.0, 0.03, 0.09)];
        let mut last_rise = -1.0;
        for (z, lo, hi) in cases {
            let mut local = fk::identity_pose();
            local[L_SHOULDER] = euler_to_matrix_ordered(XYZ, [0.0, 0.0, z * DEG]);
            local[L_SHOULDER + 1] = euler_to_matrix_ordered(XYZ, [0.0, 0.0, -z * DEG]);
            let mut after = local;
            scapular_rhythm(&mut after, 1.0);
            let p0 = fk::joint_positions(&fk::local_to_global(&local), Vec3::zeros(), &skel);
            let p1 = fk::joint_positions(&fk::local_to_global(&after), Vec3::zeros(), &skel);
            for k in 0..2 {
                let (sh, el) = (L_SHOULDER + k, L_ELBOW + k);
                let d0 = (p0[el] - p0[sh]).normalize();
                let d1 = (p1[el] - p1[sh]).normalize();
                assert!(d0.cross(&d1).norm() < ARM_DIR_TOL_RAD && d0.dot(&d1) > 0.0);
                let rise = p1[sh].y - p0[sh].y;
                assert!(
                    (lo..=hi).contains(&rise),
                    "{}: arm z {z}: shoulder rises {rise:.4} m",
                    JOINT_NAMES[sh]
                );
                assert!(within_limits(
                    L_COLLAR + k,
                    &after[L_COLLAR + k],
                    LIMIT_TOL_DEG
                ));
                if k == 0 {
                    assert!(rise > last_rise);
                    last_rise = rise;
                }
            }
        }
    }

    /// Coverage floor: on the 240 s pool, the p1..p99 range of these Euler components must span
    /// at least `COVERAGE_SHARE` of the range in the 12 real clips of `shared/data` (CMU walking,
    /// jumping jacks, soccer and dance moves, Meta dab / jump / wave, AIST++ break dance) as
    /// printed by `aagc stats` — (joint, axis, real p1, real p99), degrees. Components dominated
    /// by retargeting offsets (ankle y/z, collar z, hands) are left out.
    const REAL_RANGES: [(usize, usize, f64, f64); 16] = [
        (SPINE1, 0, -11.0, 36.0),
        (SPINE1, 1, -15.0, 13.0),
        (SPINE1, 2, -11.0, 14.0),
        (SPINE2, 0, -12.0, 15.0),
        (SPINE3, 0, -18.0, 30.0),
        (SPINE3, 1, -20.0, 7.0),
        (NECK, 0, -22.0, 35.0),
        (NECK, 1, -32.0, 14.0),
        (HEAD, 1, -23.0, 21.0),
        (L_HIP, 2, -15.0, 41.0),
        (L_ANKLE, 0, -49.0, 22.0),
        (L_COLLAR, 1, -27.0, 21.0),
        (L_SHOULDER, 0, -67.0, 34.0),
        (L_ELBOW, 1, -128.0, 12.0),
        (L_WRIST, 0, -25.0, 42.0),
        (L_WRIST, 2, -40.0, 66.0),
    ];
    const COVERAGE_SHARE: f64 = 0.5;

    #[test]
    fn covers_half_of_the_real_ranges() {
        let ms: Vec<&Motion> = pool().iter().map(|(m, _)| m).collect();
        let r = crate::stats::joint_angle_ranges(&ms);
        let mut short = Vec::new();
        for (j, k, lo, hi) in REAL_RANGES {
            let [a, b] = r[j].euler_deg[k];
            let share = (b - a) / (hi - lo);
            eprintln!(
                "  {:<10} {}: synth {a:6.1}..{b:6.1}, real {lo:6.1}..{hi:6.1}: {:3.0} %",
                JOINT_NAMES[j],
                ["x", "y", "z"][k],
                100.0 * share
            );
            if share < COVERAGE_SHARE {
                short.push(format!("{} {}", JOINT_NAMES[j], ["x", "y", "z"][k]));
            }
        }
        assert!(short.is_empty(), "too narrow: {short:?}");
    }

    /// A report, not a check: timing of 10 minutes, IMU statistics per segment kind against the
    /// real TransPose example recording, speeds and angle ranges. Run with
    /// `cargo test -p aagc-data --release report_ten_minutes -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn report_ten_minutes() {
        let t0 = std::time::Instant::now();
        let set = generate(&ProceduralOptions {
            seconds: 600.0,
            ..ProceduralOptions::default()
        });
        let t_gen = t0.elapsed();
        let t1 = std::time::Instant::now();
        let imus: Vec<imu::Imu> = set.iter().map(|(_, m)| imu::synthesize(m, 4)).collect();
        let t_imu = t1.elapsed();
        let frames: usize = set.iter().map(|(_, m)| m.frames()).sum();
        eprintln!(
            "10 min = {frames} frames in {} clips: generate {:.2} s, IMU synthesis {:.2} s",
            set.len(),
            t_gen.as_secs_f64(),
            t_imu.as_secs_f64()
        );
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/imu/transpose_example/acc.npy"
        );
        match ndarray_npy::read_npy::<_, ndarray::Array3<f32>>(path) {
            Ok(a) => {
                let n = a.shape()[0];
                let rms: Vec<String> = (0..NUM_SENSORS)
                    .map(|k| {
                        let s: f64 = (0..n)
                            .map(|t| (0..3).map(|c| f64::from(a[[t, k, c]]).powi(2)).sum::<f64>())
                            .sum();
                        format!("{:5.1}", (s / n as f64).sqrt())
                    })
                    .collect();
                eprintln!(
                    "real TransPose example ({n} frames) acc RMS: {}",
                    rms.join(" ")
                );
            }
            Err(e) => eprintln!("skipped real reference: {path}: {e}"),
        }
        let skel = Skeleton::default();
        let mut per_kind: std::collections::BTreeMap<&str, ([f64; NUM_SENSORS], usize)> =
            Default::default();
        let mut speeds: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
        for k in 0..set.len() {
            let (m, info) = generate_clip_with_info(1, k as u64, set[k].1.seconds(), &skel);
            assert_eq!(m, set[k].1);
            for s in &info.segments {
                let a = ((s.start_s + FADE_SECONDS) * TARGET_FPS) as usize;
                let b = (((s.end_s - FADE_SECONDS) * TARGET_FPS) as usize).min(m.frames());
                let e = per_kind
                    .entry(s.kind.name())
                    .or_insert(([0.0; NUM_SENSORS], 0));
                for t in a..b {
                    for q in 0..NUM_SENSORS {
                        e.0[q] += imus[k].acc[t][q].norm_squared();
                    }
                    e.1 += 1;
                }
                if let Some(v) = s.speed_mps {
                    speeds.entry(s.kind.name()).or_default().push(v);
                }
            }
        }
        eprintln!(
            "acc RMS per segment kind (interior frames), m/s²: {}",
            SENSOR_NAMES.join(" ")
        );
        for (kind, (sum, n)) in &per_kind {
            let v: Vec<String> = sum
                .iter()
                .map(|x| format!("{:5.1}", (x / (*n).max(1) as f64).sqrt()))
                .collect();
            eprintln!("  {kind:<7} {n:6} frames  {}", v.join(" "));
        }
        for (kind, v) in &speeds {
            let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = v.iter().cloned().fold(0.0, f64::max);
            eprintln!(
                "  {kind} speeds: {} segments, {lo:.2}..{hi:.2} m/s",
                v.len()
            );
        }
        let refs: Vec<&Motion> = set.iter().map(|(_, m)| m).collect();
        eprintln!(
            "{}",
            crate::stats::format_table(&[(
                "procedural 10 min",
                crate::stats::joint_angle_ranges(&refs)
            )])
        );
    }
}
