//! The clip composer: draws the segments of a clip, cross-fades them, adds idle noise and the
//! scapulohumeral rhythm, and moves the root (gait velocity, planted feet, floor contact, ballistic
//! flight) frame by frame.

use super::common::{
    Action, GRAVITY_MPS2, HEAD, L_COLLAR, L_SHOULDER, NECK, PELVIS, SPINE1, SPINE2, SPINE3, Sample,
    Side, Style, Wave, lerp, min_jerk, uni,
};
use super::floor::{FLOOR_CLEARANCE_M, SOLE_POINTS, SoleModel, contact_weights};
use super::gait::Gait;
use super::jump::Jump;
use super::limits::{
    DEG, JOINT_LIMITS, clamp_to_limits, euler_to_matrix_ordered, matrix_to_euler_ordered,
};
use super::random::RandomMotion;
use super::sit::Sit;
use super::squat::Squat;
use super::stand::Stand;
use crate::TARGET_FPS;
use aagc_body::fk::Pose;
use aagc_body::rotation::{Axis, axis_rotation, slerp};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Mat3, Motion, Skeleton, Vec3, fk};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Duration of the cross-fade between consecutive segments, seconds.
pub const FADE_SECONDS: f64 = 0.6;
/// A frame counts as airborne when the ballistic rule lifts the pelvis this far above its
/// floor-contact height, metres (smaller floats occur at walking contact changes).
const AIRBORNE_EPS_M: f64 = 0.01;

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

/// What [`generate_clip_with_info`](super::generate_clip_with_info) generated, frame-aligned with
/// the motion.
#[derive(Clone, Debug, PartialEq)]
pub struct ClipInfo {
    /// The segments in time order.
    pub segments: Vec<SegmentInfo>,
    /// Per frame: the pelvis is lifted above the floor contact by a jump (feet may be in the air).
    pub airborne: Vec<bool>,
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
pub(super) fn scapular_rhythm(local: &mut Pose, gain: f64) {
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

pub(super) fn generate_frames(
    seed: u64,
    index: u64,
    frames: usize,
    skel: &Skeleton,
) -> (Motion, ClipInfo) {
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
