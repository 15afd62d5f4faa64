//! What the segments share: SMPL joint ids, smooth profiles and random draws, band-limited waves,
//! key-pose tracks, the pose of one instant ([`Angles`], [`Sample`]), the per-clip [`Style`], the
//! relaxed standing pose and the pose helpers, the arm pose, and the [`Action`] every segment
//! implements.

use super::limits::{DEG, JOINT_LIMITS, euler_to_matrix_ordered};
use aagc_body::fk::Pose;
use aagc_body::skeleton::NUM_JOINTS;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;

/// Gravity for the ballistic flight of jumps, m/s².
pub const GRAVITY_MPS2: f64 = 9.81;

// SMPL joint ids.
pub(super) const PELVIS: usize = 0;
pub(super) const L_HIP: usize = 1;
pub(super) const SPINE1: usize = 3;
pub(super) const L_KNEE: usize = 4;
pub(super) const SPINE2: usize = 6;
pub(super) const L_ANKLE: usize = 7;
pub(super) const SPINE3: usize = 9;
pub(super) const L_FOOT: usize = 10;
pub(super) const NECK: usize = 12;
pub(super) const L_COLLAR: usize = 13;
pub(super) const HEAD: usize = 15;
pub(super) const L_SHOULDER: usize = 16;
pub(super) const L_ELBOW: usize = 18;
pub(super) const L_WRIST: usize = 20;

// ---------------------------------------------------------------------------------------------
// Small building blocks.

/// C² smootherstep on `[0, 1]` (the minimum-jerk profile).
pub(super) fn min_jerk(u: f64) -> f64 {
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
pub(super) fn bump(p: f64, c: f64, k: f64) -> f64 {
    (k * ((TAU * (p - c)).cos() - 1.0)).exp()
}

pub(super) fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

pub(super) fn uni(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

pub(super) fn sym(rng: &mut ChaCha8Rng, a: f64) -> f64 {
    uni(rng, -a, a)
}

/// A band-limited signal: three sinusoids with random weights, frequencies and phases; its value
/// never exceeds `amp` in magnitude.
#[derive(Clone, Copy, Debug)]
pub(super) struct Wave {
    a: [f64; 3],
    w: [f64; 3],
    ph: [f64; 3],
}

impl Wave {
    pub(super) fn new(rng: &mut ChaCha8Rng, amp: f64, f_lo: f64, f_hi: f64) -> Self {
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

    pub(super) fn zero() -> Self {
        Wave {
            a: [0.0; 3],
            w: [1.0; 3],
            ph: [0.0; 3],
        }
    }

    pub(super) fn at(&self, t: f64) -> f64 {
        (0..3)
            .map(|k| self.a[k] * (self.w[k] * t + self.ph[k]).sin())
            .sum()
    }
}

/// Key poses joined by minimum-jerk moves: move `i` goes from `vals[i]` to `vals[i + 1]` during
/// `[start[i], start[i] + dur[i]]`; values hold in between.
#[derive(Clone, Debug)]
pub(super) struct KeyTrack<const N: usize> {
    start: Vec<f64>,
    dur: Vec<f64>,
    vals: Vec<[f64; N]>,
}

impl<const N: usize> KeyTrack<N> {
    pub(super) fn constant(v: [f64; N]) -> Self {
        KeyTrack {
            start: Vec::new(),
            dur: Vec::new(),
            vals: vec![v],
        }
    }

    pub(super) fn push(&mut self, start: f64, dur: f64, to: [f64; N]) {
        self.start.push(start);
        self.dur.push(dur.max(1e-3));
        self.vals.push(to);
    }

    /// Random key poses from `t0` to `t_end`: holds of `hold` seconds, moves of `mv` seconds.
    pub(super) fn random(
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

    pub(super) fn value(&self, t: f64) -> [f64; N] {
        match self.seg(t) {
            None => self.vals[0],
            Some((i, u)) => {
                let s = min_jerk(u);
                std::array::from_fn(|c| lerp(self.vals[i][c], self.vals[i + 1][c], s))
            }
        }
    }

    pub(super) fn rate(&self, t: f64) -> [f64; N] {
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
pub(super) enum Side {
    L,
    R,
}

impl Side {
    pub(super) const BOTH: [Side; 2] = [Side::L, Side::R];
    pub(super) fn joint(self, left: usize) -> usize {
        match self {
            Side::L => left,
            Side::R => left + 1,
        }
    }
}

/// Euler angles (degrees, indexed by axis) of every joint's local rotation, in the orders of
/// [`JOINT_LIMITS`]; the pelvis entry is relative to the heading.
#[derive(Clone, Copy, Debug)]
pub(super) struct Angles(pub(super) [[f64; 3]; NUM_JOINTS]);

impl Angles {
    pub(super) fn zero() -> Self {
        Angles([[0.0; 3]; NUM_JOINTS])
    }

    /// Sets a paired joint from left-side anatomical angles (the right side is mirrored).
    pub(super) fn set(&mut self, left: usize, side: Side, v: [f64; 3]) {
        self.0[side.joint(left)] = match side {
            Side::L => v,
            Side::R => [v[0], -v[1], -v[2]],
        };
    }

    pub(super) fn add(&mut self, left: usize, side: Side, v: [f64; 3]) {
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

    pub(super) fn to_pose(self) -> Pose {
        std::array::from_fn(|j| {
            euler_to_matrix_ordered(JOINT_LIMITS[j].order, self.0[j].map(|v| v * DEG))
        })
    }
}

/// What a segment says about one instant.
#[derive(Clone, Copy, Debug)]
pub(super) struct Sample {
    pub(super) angles: Angles,
    /// Root velocity in the heading frame: `[lateral (+x, left), forward (+z)]`, m/s.
    pub(super) vel: [f64; 2],
    /// Heading rate about +y, rad/s (positive turns left).
    pub(super) yaw_rate: f64,
    /// Pelvis lift above the floor contact (jumps), metres.
    pub(super) lift: f64,
    /// Weight of keeping the stance foot still versus moving with `vel`.
    pub(super) anchor: f64,
    /// Weight of holding the pelvis height (jump flight, running) instead of the floor contact.
    pub(super) hold: f64,
    /// The held pelvis height above the floor contact reference (`-soft_min`), metres; `None`
    /// holds the contact height of the last grounded frame.
    pub(super) hold_height: Option<f64>,
}

impl Sample {
    pub(super) fn new(angles: Angles) -> Self {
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
pub(super) struct Style {
    pub(super) arm_swing: f64,
    pub(super) arm_abd: f64,
    pub(super) elbow: f64,
    pub(super) lean: f64,
    pub(super) toe_out: f64,
    knee: f64,
    stance_abd: f64,
    pub(super) energy: f64,
    /// Collar posture: elevation and protraction (rounded shoulders), degrees.
    pub(super) collar_elev: f64,
    pub(super) collar_prot: f64,
    /// Gain of the scapulohumeral rhythm (collar share of the arm elevation).
    pub(super) rhythm: f64,
    /// Relaxed wrist: flexion, deviation and twist, degrees.
    pub(super) wrist_flex: f64,
    pub(super) wrist_dev: f64,
    pub(super) wrist_twist: f64,
    /// Forward head posture: neck flexion compensated by head extension, degrees.
    head_fwd: f64,
}

impl Style {
    pub(super) fn new(rng: &mut ChaCha8Rng) -> Self {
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
pub(super) fn rest_angles(s: &Style) -> Angles {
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
pub(super) fn crouch(
    a: &mut Angles,
    side: Side,
    thigh: f64,
    shank: f64,
    tilt: f64,
    abd: f64,
    ext_rot: f64,
) {
    a.set(L_HIP, side, [-(thigh + tilt), ext_rot, abd]);
    a.set(L_KNEE, side, [thigh + shank, 0.0, 0.0]);
    a.set(L_ANKLE, side, [-shank, 0.0, -abd]);
    a.set(L_FOOT, side, [0.0, 0.0, 0.0]);
}

pub(super) fn set_pelvis(a: &mut Angles, tilt: f64, yaw: f64, roll: f64) {
    a.0[PELVIS] = [tilt, yaw, roll];
}

/// Spreads a trunk bend `[flex, twist, side]` (degrees; forward, to the left, to the right) over
/// the three spine joints: flexion mostly lumbar (Spine1), axial rotation mostly thoracic
/// (Spine3), lateral flexion even.
pub(super) fn spread_spine(a: &mut Angles, v: [f64; 3]) {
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
pub(super) fn spread_head(a: &mut Angles, v: [f64; 3]) {
    a.add_center(NECK, [v[0] * 0.55, v[1] * 0.45, v[2] * 0.55]);
    a.add_center(HEAD, [v[0] * 0.45, v[1] * 0.55, v[2] * 0.45]);
}

/// Looking around: key poses `[pitch (down +), yaw (left +), roll]` of the whole head, degrees.
pub(super) fn look_track(
    rng: &mut ChaCha8Rng,
    t_end: f64,
    yaw: f64,
    pitch: (f64, f64),
) -> KeyTrack<3> {
    KeyTrack::random(rng, [0.0; 3], 0.0, t_end, (0.3, 0.9), (0.4, 2.5), |r| {
        // Glances: mostly small, sometimes far (a look over the shoulder).
        let far = r.random_bool(0.3);
        let y = if far { sym(r, yaw) } else { sym(r, 0.45 * yaw) };
        [uni(r, pitch.0, pitch.1), y, sym(r, 20.0)]
    })
}

// ---------------------------------------------------------------------------------------------
// The arm pose.

/// Arm parameters (left-side anatomical degrees): shoulder x, y, z; elbow flexion; elbow twist;
/// wrist flexion; wrist deviation; collar elevation; collar protraction; wrist twist. The collar
/// entries are the posture and shrugs on top of the scapulohumeral rhythm, which
/// `scapular_rhythm` adds from the arm direction.
pub(super) type ArmPose = [f64; 10];

pub(super) fn arm_rest(s: &Style) -> ArmPose {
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

pub(super) fn apply_arm(a: &mut Angles, side: Side, v: &ArmPose) {
    a.set(L_SHOULDER, side, [v[0], v[1], v[2]]);
    a.set(L_ELBOW, side, [v[4], -v[3], 0.0]);
    a.set(L_WRIST, side, [v[9], v[6], -v[5]]);
    a.set(L_COLLAR, side, [0.0, -v[8], v[7]]);
}

// ---------------------------------------------------------------------------------------------
// What every segment kind implements.

pub(super) trait Action {
    /// The pose and root motion at local time `t` (seconds from the nominal start; may be a
    /// little negative or beyond the duration during fades).
    fn sample(&self, t: f64) -> Sample;
}
