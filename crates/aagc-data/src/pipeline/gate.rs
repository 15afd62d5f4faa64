//! The data quality gate of `aagc prepare`: what is trimmed, repaired, cut, smoothed or refused
//! in real motion capture before it becomes training data.
//!
//! # Where it runs
//! [`gate`] acts on a motion already retargeted to the SMPL skeleton (local rotations and the
//! pelvis position, SMPL axes, metres) **at the source frame rate**, after retargeting and
//! before resampling to 60 Hz; [`check_acceleration`] acts on the virtual IMUs synthesised from
//! each gated piece at 60 Hz. Motion capture (BVH, ASF/AMC) and SMPL parameters (AMASS,
//! AIST++) pass through it. Real IMU datasets (DIP-IMU, TotalCapture, DIP's network and
//! synthetic files) do not: their sensors are measured (or given) frame for frame, and trimming
//! or filtering the motion would put the target out of step with the input. Procedural motion
//! (`aagc synth`) is smooth by construction and does not pass through it either.
//!
//! # Steps, in this order
//! All angles are geodesic angles between SMPL **local** rotations of consecutive frames
//! (the pelvis: its global rotation); "speed" is that angle times the frame rate.
//! 1. **Edges** ([`EDGE_WINDOW_S`]). Leading frames are trimmed when, among the steps of the
//!    first 0.1 s, the pelvis moves faster than [`TELEPORT_M_PER_S`], or frame 0 is the
//!    source's reference pose (every body joint within [`REST_POSE_DEG`] of the source rest
//!    pose, [`EdgeRest`]) and a joint turns faster than [`EDGE_STEP_DEG_PER_S`]: everything
//!    up to the last such step goes, plus [`EDGE_MARGIN_S`] (the blend out of the reference
//!    pose has a tail below the threshold). The same rule, mirrored, trims trailing frames.
//!    The frames are detected, not counted. A joint map's fixed `reference_frames` count is
//!    dropped first, by the retargeting; detection then runs on what is left, with "frame 0"
//!    the first frame of the file (the two combine: the frames a convention always writes are
//!    dropped by the map, the blend out of a reference pose, of varying length, by the gate).
//! 2. **Repair**, per joint. A single-frame out-and-back spike (the frame's neighbours are
//!    closer to each other than half its distance to either, [`spike_score`]) larger than
//!    [`SPIKE_DEG_AT_120_HZ`] (scaled by `(120 Hz / fps)²`: it is an angular-acceleration
//!    bound) is replaced by the midpoint (slerp) of its neighbours; two passes. Then an
//!    excursion of at most [`GLITCH_MAX_S`] entered by a step faster than
//!    [`GLITCH_DEG_PER_S`] and left back to within one such step of where it started is
//!    replaced by the slerp across it. The pelvis position gets the same excursion rule with
//!    [`TELEPORT_M_PER_S`] (linear interpolation).
//! 3. **Discontinuities**. A step left after the repair that is faster than
//!    [`DISCONTINUITY_DEG_PER_S`] on the pelvis or a graph-node joint
//!    ([`aagc_body::graph::NODE_JOINTS`]), or a pelvis step faster than [`TELEPORT_M_PER_S`],
//!    splits the motion there: each side becomes its own sequence (`name#p1`, `name#p2`, …),
//!    and a side shorter than [`MIN_PIECE_S`] is dropped (so a discontinuity within 0.5 s of an
//!    end cuts that end); a piece's end at a discontinuity is trimmed by the edge rule as if
//!    at rest (through the last step faster than [`EDGE_STEP_DEG_PER_S`] within
//!    [`EDGE_WINDOW_S`], plus [`EDGE_MARGIN_S`]): the step is often the fastest of a blend whose
//!    tail would stay. When a later discontinuity within [`EXCURSION_MAX_S`] undoes one (the
//!    joint that jumped, or the pelvis, lands closer to where it was before than half the
//!    jump), the frames between are a glitch too long to interpolate and are dropped whatever
//!    their length (the Character Creator rig's thigh flips). Splitting loses nothing a model
//!    could learn from, whereas interpolating across a real discontinuity would invent motion.
//!    When nothing of at least [`MIN_PIECE_S`] is left the file is refused
//!    ([`DataError::Refused`]).
//! 4. **Low-pass** ([`GateOptions::lowpass_hz`], default [`DEFAULT_LOWPASS_HZ`]): a zero-phase
//!    second-order Butterworth filter ([`filtfilt`]: forward and backward, so a fourth-order
//!    magnitude response and no delay) of each joint's local rotation (unit quaternions, made
//!    hemisphere-continuous, filtered per component, renormalised) and of the pelvis position,
//!    per piece, at the source rate. It removes marker jitter and is the anti-aliasing filter
//!    of the decimation to 60 Hz (120 → 60 Hz keeps every second frame). It applies whenever
//!    the cut-off is below the source's Nyquist frequency (`fps / 2`): at 120 Hz and 60 Hz
//!    (AIST++) it removes what lies above 10 Hz, at 30 fps (Bandai-Namco, some CMU files) the
//!    10–15 Hz band; a cut-off at or above Nyquist (a source at 20 fps or less) leaves the
//!    motion unfiltered, and the report says so. `0` switches the filter off.
//! 5. **Acceleration** ([`check_acceleration`]): a sequence whose virtual acceleration RMS
//!    exceeds [`ACC_RMS_BOUNDS`] at any sensor (pelvis or head 25 m/s², shank 50, forearm
//!    100) is refused, naming the sensor, its RMS and the bound: no human produces that over
//!    a whole clip (it means a wrong unit, a broken joint or a jittering root the steps above
//!    could not see).
//!
//! Every sequence records what the gate did in its manifest entry ([`GateReport`]) and notes.
//! The thresholds and the measurements that justify them: `docs/decisions.md`, "Data quality
//! gate (issue 13)".

use crate::pipeline::jointmap::JointMap;
use crate::{DataError, Result, SourceMotion};
use aagc_body::fk::Pose;
use aagc_body::graph::NODE_JOINTS;
use aagc_body::nalgebra::{Rotation3, UnitQuaternion};
use aagc_body::rotation::{geodesic_angle, slerp};
use aagc_body::sensors::{NUM_SENSORS, SENSOR_NAMES};
use aagc_body::skeleton::{JOINT_NAMES, NUM_JOINTS};
use aagc_body::{Mat3, Motion, Vec3};
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::path::Path;

/// A frame whose body joints are all within this of the source's rest pose is a reference
/// pose, degrees. Measured: the DAZ reference frames sit 3.6–10.6° from rest, every real
/// first frame of the corpus at least 91° (AMC 01_01: 136°).
pub const REST_POSE_DEG: f64 = 20.0;
/// A joint turning faster than this in the first (last) [`EDGE_WINDOW_S`] of a file that
/// starts (ends) in its reference pose is blending out of (into) it, degrees per second. The
/// DAZ blends step 24, 25, 22, 15, 6° per frame at 120 Hz (2,900–720°/s); the threshold is
/// 7.5° per frame at 120 Hz.
pub const EDGE_STEP_DEG_PER_S: f64 = 900.0;
/// A pelvis faster than this is a teleport, not motion, metres per second (a sprinter reaches
/// 12 m/s; 07_12's jump out of its reference pose is 2.64 m in one frame, 317 m/s).
pub const TELEPORT_M_PER_S: f64 = 15.0;
/// The edge rules look at the steps of the first and the last this many seconds.
pub const EDGE_WINDOW_S: f64 = 0.1;
/// Frames trimmed beyond the last edge step, seconds (the DAZ blends have a tail of 2–4
/// frames below [`EDGE_STEP_DEG_PER_S`] at 120 Hz).
pub const EDGE_MARGIN_S: f64 = 0.035;
/// Smallest repaired single-frame spike at 120 Hz, degrees ([`spike_score`]); at `fps` the
/// threshold is `6° · (120 / fps)²` (24° at 60 Hz, 96° at 30 fps): an out-and-back of `s`
/// over one frame each way is an angular acceleration of about `2 s · fps²`, 1.7·10⁵ °/s² here.
/// Measured at 120 Hz: the spike score's 99th percentile over AMC files is 0.3–3.3°, the
/// glitches reach 171° (01_02's hand flip).
pub const SPIKE_DEG_AT_120_HZ: f64 = 6.0;
/// The rate at which [`SPIKE_DEG_AT_120_HZ`] is stated, Hz.
const SPIKE_REFERENCE_FPS: f64 = 120.0;
/// A step into an excursion faster than this is a glitch when the joint comes back within
/// [`GLITCH_MAX_S`], degrees per second (25° per frame at 120 Hz; the fastest steps of clean
/// AMC takes are below 1,500°/s).
pub const GLITCH_DEG_PER_S: f64 = 3000.0;
/// Longest excursion repaired by interpolation, seconds.
pub const GLITCH_MAX_S: f64 = 0.1;
/// A step faster than this on the pelvis or a graph-node joint that the repair left is a
/// discontinuity, degrees per second.
pub const DISCONTINUITY_DEG_PER_S: f64 = 3000.0;
/// Longest excursion between two discontinuities that is dropped as a glitch when the second
/// undoes the first (the joint back closer to where it was than half the jump), seconds. The
/// Character Creator rig's thigh flips of 156–179° last 8–28 frames at 60 Hz and come back.
pub const EXCURSION_MAX_S: f64 = 1.0;
/// A piece shorter than this after a split is dropped, seconds (at 60 Hz 30 frames, above the
/// pipeline's minimum of 8).
pub const MIN_PIECE_S: f64 = 0.5;
/// Default cut-off of the low-pass, Hz. Measured on the CMU takes held both as DAZ BVH and as
/// AMC: the mean |log| ratio of their acceleration RMS is 0.31 trimmed only, 0.18 at 6 Hz,
/// 0.14 at 8 Hz, 0.13 at 10 and 12 Hz; 10 Hz keeps the most motion at the best agreement.
pub const DEFAULT_LOWPASS_HZ: f64 = 10.0;
/// Largest acceleration RMS over a sequence per sensor (sensor order: left forearm, right
/// forearm, left shank, right shank, head, pelvis), m/s². Measured after the gate: forearm
/// at most 36 (AIST++ dance) and 75 (Bandai "dash"), head 17 (AIST++), pelvis 16.
pub const ACC_RMS_BOUNDS: [f64; NUM_SENSORS] = [100.0, 100.0, 50.0, 50.0, 25.0, 25.0];
/// A frame count `seconds · fps` within this of an integer is that integer (files state
/// rounded frame times: 0.00833333 s is 120.00005 fps).
const FRAME_COUNT_TOL: f64 = 1e-3;
/// The "body" joints of the reference-pose test: every SMPL joint but the pelvis, the feet
/// and the hands (whose reference poses vary by rig).
const REST_TEST_JOINTS: [usize; 19] = [
    1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21,
];

/// Options of the gate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GateOptions {
    /// Run the gate at all (`aagc prepare --no-gate` switches it off: the motion is taken as
    /// read, as before the gate existed).
    pub enabled: bool,
    /// Cut-off of the zero-phase low-pass, Hz; `0` switches the filter off.
    pub lowpass_hz: f64,
}

impl Default for GateOptions {
    fn default() -> Self {
        GateOptions {
            enabled: true,
            lowpass_hz: DEFAULT_LOWPASS_HZ,
        }
    }
}

/// How far the first and the last frame given to [`gate`] are from the source's rest (or
/// reference) pose: the largest rotation of a body joint from its rest rotation, degrees.
/// [`rest_deviation_deg`] measures it on a source file, [`smpl_rest_deviation_deg`] on SMPL
/// parameters (whose rest pose is SMPL's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeRest {
    /// Frame 0, degrees.
    pub first_deg: f64,
    /// The last frame, degrees.
    pub last_deg: f64,
}

impl EdgeRest {
    /// Neither end is at rest (the edge rules then look for teleports only).
    pub const MOVING: EdgeRest = EdgeRest {
        first_deg: 180.0,
        last_deg: 180.0,
    };
}

/// What the gate did to one sequence (the manifest's `gate` field). Frame indices and counts
/// are **source frames** (at the source rate) of the motion given to the gate, i.e. after the
/// joint map's fixed reference frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GateReport {
    /// Frames given to the gate.
    pub input_frames: usize,
    /// Leading frames trimmed as reference pose or blend out of it (or a teleport).
    pub trimmed_start: usize,
    /// Trailing frames trimmed likewise.
    pub trimmed_end: usize,
    /// Joint-frames of this sequence repaired (spikes and glitch excursions; the pelvis
    /// position counts as one joint).
    pub repaired: usize,
    /// Frames of this sequence in which something was repaired.
    pub repaired_frames: usize,
    /// The file's discontinuities: the first frame after each step at which it was split.
    pub splits: Vec<usize>,
    /// What each split step was (same order as `splits`), e.g. `L_Knee 67°` (the largest joint
    /// step) or `pelvis 0.31 m`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub split_causes: Vec<String>,
    /// Excursions dropped: `[start, end)` between a jump out and the jump back within
    /// [`EXCURSION_MAX_S`] (frames counted in `dropped`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub excursions: Vec<[usize; 2]>,
    /// Frames of the file dropped at discontinuities: in excursions, at the pieces' ends next
    /// to a split, and in pieces shorter than [`MIN_PIECE_S`].
    pub dropped: usize,
    /// `[k, n]`: this sequence is piece `k` (1-based) of `n` kept pieces; `None` when the file
    /// was not split.
    pub part: Option<[usize; 2]>,
    /// The frames `[start, end)` of the gate's input this sequence holds.
    pub range: [usize; 2],
    /// The cut-off of the low-pass applied, Hz; `None` when the motion was not filtered.
    pub lowpass_hz: Option<f64>,
    /// Why the motion was not filtered, when it was not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lowpass_skipped: Option<String>,
}

impl GateReport {
    /// Human-readable lines for the manifest's notes.
    pub fn notes(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.trimmed_start > 0 || self.trimmed_end > 0 {
            v.push(format!(
                "gate: trimmed {} leading and {} trailing reference/transition frame(s) (source rate)",
                self.trimmed_start, self.trimmed_end
            ));
        }
        if self.repaired > 0 {
            v.push(format!(
                "gate: repaired {} joint-frame(s) in {} frame(s) (spikes and short glitches)",
                self.repaired, self.repaired_frames
            ));
        }
        if !self.splits.is_empty() {
            let at: Vec<String> = self
                .splits
                .iter()
                .zip(&self.split_causes)
                .map(|(s, c)| format!("{s} ({c})"))
                .collect();
            v.push(format!(
                "gate: split at discontinuities before frame(s) {}; {} frame(s) dropped ({} excursion(s) between a jump and its undoing, pieces under {MIN_PIECE_S} s){}",
                at.join(", "),
                self.dropped,
                self.excursions.len(),
                match self.part {
                    Some([k, n]) => format!(
                        "; this is piece {k} of {n}, frames {}..{}",
                        self.range[0], self.range[1]
                    ),
                    None => String::new(),
                }
            ));
        }
        match (self.lowpass_hz, &self.lowpass_skipped) {
            (Some(hz), _) => v.push(format!(
                "gate: zero-phase low-pass at {hz} Hz (2nd-order Butterworth, forward and backward)"
            )),
            (None, Some(why)) => v.push(format!("gate: not low-passed: {why}")),
            (None, None) => {}
        }
        v
    }
}

/// One sequence out of [`gate`]: a piece of the motion, at the source rate, and its report.
#[derive(Clone, Debug)]
pub struct GatedPiece {
    /// The gated motion (SMPL skeleton, source frame rate).
    pub motion: Motion,
    /// What was done.
    pub report: GateReport,
}

/// `seconds · fps` rounded up to whole frames (a count within [`FRAME_COUNT_TOL`] of an
/// integer is that integer).
fn frames_in(seconds: f64, fps: f64) -> usize {
    (seconds * fps - FRAME_COUNT_TOL).ceil().max(0.0) as usize
}

fn quat(r: &Mat3) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r))
}

/// The largest rotation (degrees) from the rest pose, over the source joints that `map` gives
/// the SMPL body joints (all but the pelvis, the feet and the hands), of frame `t` of `src`:
/// the source's own rest pose is the identity of its local rotations. A joint that is the
/// source root is left out (its rotation is the facing).
///
/// # Panics
/// If `t` is not a frame of `src`.
pub fn rest_deviation_deg(src: &SourceMotion, map: &JointMap, t: usize) -> f64 {
    REST_TEST_JOINTS
        .iter()
        .filter_map(|&j| map.map[j].as_deref().and_then(|n| src.skeleton.index(n)))
        .filter(|&k| src.skeleton.parents[k].is_some())
        .map(|k| geodesic_angle(&src.local[t][k], &Mat3::identity()).to_degrees())
        .fold(0.0, f64::max)
}

/// As [`rest_deviation_deg`] for a motion whose rest pose is SMPL's own (SMPL parameters):
/// the largest local rotation of an SMPL body joint in frame `t`, degrees.
///
/// # Panics
/// If `t` is not a frame of `motion`.
pub fn smpl_rest_deviation_deg(motion: &Motion, t: usize) -> f64 {
    let local = aagc_body::fk::global_to_local(&motion.global[t]);
    REST_TEST_JOINTS
        .iter()
        .map(|&j| geodesic_angle(&local[j], &Mat3::identity()).to_degrees())
        .fold(0.0, f64::max)
}

/// [`EdgeRest`] of a source file: its first and last frame. The first frame of the **file**,
/// also when the joint map's `reference_frames` drop it: a file that begins in its reference
/// pose then has the blend out of it trimmed by the gate after the map's fixed count (the
/// cgspeed DAZ files: the map drops frame 0, the gate the 7–8 blend frames after it).
pub fn source_edge_rest(src: &SourceMotion, map: &JointMap) -> EdgeRest {
    match src.frames() {
        0 => EdgeRest::MOVING,
        n => EdgeRest {
            first_deg: rest_deviation_deg(src, map, 0),
            last_deg: rest_deviation_deg(src, map, n - 1),
        },
    }
}

/// [`EdgeRest`] of a motion on SMPL's rest pose ([`smpl_rest_deviation_deg`]).
pub fn smpl_edge_rest(motion: &Motion) -> EdgeRest {
    match motion.frames() {
        0 => EdgeRest::MOVING,
        n => EdgeRest {
            first_deg: smpl_rest_deviation_deg(motion, 0),
            last_deg: smpl_rest_deviation_deg(motion, n - 1),
        },
    }
}

/// Single-frame spike score of frame `t` (needs `0 < t < T − 1`) of one joint, degrees:
/// `(d(t−1, t) + d(t, t+1) − d(t−1, t+1)) / 2` when the neighbours are closer to each other
/// than half the smaller step (an out-and-back frame), else 0. A frame on the path between
/// its neighbours scores 0; an out-and-back frame scores its distance.
pub fn spike_score(a: &Mat3, b: &Mat3, c: &Mat3) -> f64 {
    let (d01, d12, d02) = (
        geodesic_angle(a, b),
        geodesic_angle(b, c),
        geodesic_angle(a, c),
    );
    if d02 > 0.5 * d01.min(d12) {
        return 0.0;
    }
    (d01 + d12 - d02).to_degrees() / 2.0
}

/// Largest joint step between frames `t` and `t + 1` over `joints`, radians, and that joint.
fn max_step(local: &[Pose], t: usize, joints: &[usize]) -> (f64, usize) {
    joints
        .iter()
        .map(|&j| (geodesic_angle(&local[t][j], &local[t + 1][j]), j))
        .fold((0.0, 0), |m, x| if x.0 > m.0 { x } else { m })
}

/// Frames to trim at one edge: `steps[i]` is the largest joint step (degrees per second) and
/// `root[i]` the pelvis speed (m/s) of the `i`-th step counted from that edge.
fn edge_trim(steps: &[f64], root: &[f64], fps: f64, at_rest: bool) -> usize {
    let window = frames_in(EDGE_WINDOW_S, fps).min(steps.len());
    let last = (0..window)
        .filter(|&i| root[i] > TELEPORT_M_PER_S || (at_rest && steps[i] > EDGE_STEP_DEG_PER_S))
        .max();
    match last {
        Some(i) => i + 1 + frames_in(EDGE_MARGIN_S, fps),
        None => 0,
    }
}

/// Repairs spikes and glitch excursions of every joint's local rotation and of the pelvis
/// position in place (module doc, step 2); marks the repaired (frame, joint) pairs in
/// `mark[t]` (bit `j`, bit 24 for the pelvis position).
fn repair(local: &mut [Pose], pelvis: &mut [Vec3], fps: f64, mark: &mut [u32]) {
    let n = local.len();
    let spike_thr = SPIKE_DEG_AT_120_HZ * (SPIKE_REFERENCE_FPS / fps).powi(2);
    let step_thr = (GLITCH_DEG_PER_S / fps).to_radians();
    let max_len = ((GLITCH_MAX_S * fps).round() as usize).max(1);
    let set = |mark: &mut [u32], t: usize, bit: usize| mark[t] |= 1 << bit;
    for j in 0..NUM_JOINTS {
        for _pass in 0..2 {
            for t in 1..n.saturating_sub(1) {
                if spike_score(&local[t - 1][j], &local[t][j], &local[t + 1][j]) > spike_thr {
                    local[t][j] = slerp(&local[t - 1][j], &local[t + 1][j], 0.5);
                    set(mark, t, j);
                }
            }
        }
        let mut t = 0;
        while t + 1 < n {
            if geodesic_angle(&local[t][j], &local[t + 1][j]) <= step_thr {
                t += 1;
                continue;
            }
            let back = ((t + 2)..(t + 2 + max_len).min(n))
                .find(|&e| geodesic_angle(&local[t][j], &local[e][j]) <= step_thr);
            match back {
                Some(e) => {
                    let (a, b) = (local[t][j], local[e][j]);
                    for k in (t + 1)..e {
                        local[k][j] = slerp(&a, &b, (k - t) as f64 / (e - t) as f64);
                        set(mark, k, j);
                    }
                    t = e;
                }
                None => t += 1,
            }
        }
    }
    let root_thr = TELEPORT_M_PER_S / fps;
    let mut t = 0;
    while t + 1 < n {
        if (pelvis[t + 1] - pelvis[t]).norm() <= root_thr {
            t += 1;
            continue;
        }
        let back = ((t + 2)..(t + 2 + max_len).min(n))
            .find(|&e| (pelvis[e] - pelvis[t]).norm() <= root_thr);
        match back {
            Some(e) => {
                let (a, b) = (pelvis[t], pelvis[e]);
                for k in (t + 1)..e {
                    let u = (k - t) as f64 / (e - t) as f64;
                    pelvis[k] = a * (1.0 - u) + b * u;
                    set(mark, k, NUM_JOINTS);
                }
                t = e;
            }
            None => t += 1,
        }
    }
}

/// Coefficients `(b, a)` of the second-order Butterworth low-pass with cut-off `fc` at sample
/// rate `fs` (bilinear transform with pre-warping; `a[0] = 1`). Needs `0 < fc < fs / 2`.
pub fn butterworth2(fc: f64, fs: f64) -> ([f64; 3], [f64; 3]) {
    let k = (std::f64::consts::PI * fc / fs).tan();
    let q = std::f64::consts::FRAC_1_SQRT_2;
    let norm = 1.0 / (1.0 + k / q + k * k);
    let b0 = k * k * norm;
    (
        [b0, 2.0 * b0, b0],
        [
            1.0,
            2.0 * (k * k - 1.0) * norm,
            (1.0 - k / q + k * k) * norm,
        ],
    )
}

/// Runs the filter `(b, a)` over `x` starting in the steady state of `x[0]` (a constant input
/// passes unchanged: the low-pass has unit gain at 0 Hz).
fn lfilter(b: &[f64; 3], a: &[f64; 3], x: &[f64]) -> Vec<f64> {
    let mut y = Vec::with_capacity(x.len());
    let Some(&x0) = x.first() else {
        return y;
    };
    let (mut x1, mut x2, mut y1, mut y2) = (x0, x0, x0, x0);
    for &v in x {
        let out = b[0] * v + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2;
        (x2, x1, y2, y1) = (x1, v, y1, out);
        y.push(out);
    }
    y
}

/// Zero-phase low-pass of a signal sampled at `fs` Hz: the second-order Butterworth filter of
/// cut-off `fc` Hz ([`butterworth2`]) run forward, then backward (so no delay, the squared
/// magnitude response `1 / (1 + (f/fc)⁴)`: −6 dB at `fc`, 0.01 % loss at `fc / 10`), over
/// the signal extended at both ends by odd reflection (`2 x[0] − x[i]`) of `3 fs / fc`
/// samples (at most `len − 1`), which keeps the ends from ringing. Returns `x` unchanged when
/// it has fewer than 4 samples or `fc` is not in `(0, fs / 2)`.
///
/// # Shapes
/// `[n]` → `[n]`.
pub fn filtfilt(x: &[f64], fc: f64, fs: f64) -> Vec<f64> {
    let n = x.len();
    if n < 4 || !(fc > 0.0 && fc < fs / 2.0) {
        return x.to_vec();
    }
    let pad = ((3.0 * fs / fc).ceil() as usize).min(n - 1);
    let mut ext = Vec::with_capacity(n + 2 * pad);
    ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    let (b, a) = butterworth2(fc, fs);
    let mut y = lfilter(&b, &a, &ext);
    y.reverse();
    let mut y = lfilter(&b, &a, &y);
    y.reverse();
    y[pad..pad + n].to_vec()
}

/// [`filtfilt`] of every joint's local rotation (unit quaternions made hemisphere-continuous
/// along time, filtered per component, renormalised) and of the pelvis position, in place.
fn lowpass(local: &mut [Pose], pelvis: &mut [Vec3], fc: f64, fs: f64) {
    let n = local.len();
    for j in 0..NUM_JOINTS {
        let mut q: Vec<[f64; 4]> = Vec::with_capacity(n);
        for frame in local.iter() {
            let c = quat(&frame[j]).into_inner().coords;
            let mut v = [c[3], c[0], c[1], c[2]];
            if let Some(prev) = q.last()
                && (0..4).map(|i| v[i] * prev[i]).sum::<f64>() < 0.0
            {
                v = v.map(|x| -x);
            }
            q.push(v);
        }
        let comps: Vec<Vec<f64>> = (0..4)
            .map(|i| filtfilt(&q.iter().map(|v| v[i]).collect::<Vec<_>>(), fc, fs))
            .collect();
        for (t, frame) in local.iter_mut().enumerate() {
            let uq = UnitQuaternion::from_quaternion(aagc_body::nalgebra::Quaternion::new(
                comps[0][t],
                comps[1][t],
                comps[2][t],
                comps[3][t],
            ));
            frame[j] = uq.to_rotation_matrix().into_inner();
        }
    }
    for i in 0..3 {
        let x: Vec<f64> = pelvis.iter().map(|p| p[i]).collect();
        for (p, v) in pelvis.iter_mut().zip(filtfilt(&x, fc, fs)) {
            p[i] = v;
        }
    }
}

/// Runs the quality gate (module doc, steps 1–4) on `motion`: an SMPL-skeleton motion at the
/// source frame rate, as retargeted, before resampling. `edge_rest` says whether its first and
/// last frames are the source's reference pose ([`source_edge_rest`], [`smpl_edge_rest`]).
/// Returns the kept pieces in time order, each at the source rate with its report; one piece
/// when nothing was split. With [`GateOptions::enabled`] false, returns `motion` unchanged.
///
/// # Errors
/// [`DataError::Refused`] naming `path` and the frames when trimming leaves fewer than 2
/// frames or splitting leaves no piece of [`MIN_PIECE_S`].
pub fn gate(
    path: &Path,
    motion: &Motion,
    edge_rest: EdgeRest,
    opts: &GateOptions,
) -> Result<Vec<GatedPiece>> {
    let n = motion.frames().min(motion.pelvis.len());
    let fps = motion.fps;
    let mut report = GateReport {
        input_frames: n,
        trimmed_start: 0,
        trimmed_end: 0,
        repaired: 0,
        repaired_frames: 0,
        splits: Vec::new(),
        split_causes: Vec::new(),
        excursions: Vec::new(),
        dropped: 0,
        part: None,
        range: [0, n],
        lowpass_hz: None,
        lowpass_skipped: None,
    };
    if !opts.enabled || n < 3 || !(fps.is_finite() && fps > 0.0) {
        report.lowpass_skipped = Some("the quality gate is off".into());
        return Ok(vec![GatedPiece {
            motion: motion.clone(),
            report,
        }]);
    }
    let all: Vec<usize> = (0..NUM_JOINTS).collect();
    let mut local = motion.local();
    let mut pelvis = motion.pelvis[..n].to_vec();

    // 1. Edges.
    let speeds = |local: &[Pose], pelvis: &[Vec3], joints: &[usize]| -> (Vec<f64>, Vec<f64>) {
        (0..local.len().saturating_sub(1))
            .map(|t| {
                (
                    max_step(local, t, joints).0.to_degrees() * fps,
                    (pelvis[t + 1] - pelvis[t]).norm() * fps,
                )
            })
            .unzip()
    };
    let (steps, root) = speeds(&local, &pelvis, &all);
    let head = edge_trim(&steps, &root, fps, edge_rest.first_deg < REST_POSE_DEG);
    let rev = |v: &[f64]| v.iter().rev().copied().collect::<Vec<f64>>();
    let tail = edge_trim(
        &rev(&steps),
        &rev(&root),
        fps,
        edge_rest.last_deg < REST_POSE_DEG,
    );
    if head + tail + 2 > n {
        return Err(DataError::Refused {
            path: path.to_path_buf(),
            msg: format!(
                "{n} frames hold only reference poses or teleports: {head} leading and {tail} \
                 trailing frames would be trimmed"
            ),
        });
    }
    report.trimmed_start = head;
    report.trimmed_end = tail;
    let (lo, hi) = (head, n - tail);

    // 2. Repair (on the kept frames).
    let mut mark = vec![0u32; n];
    repair(
        &mut local[lo..hi],
        &mut pelvis[lo..hi],
        fps,
        &mut mark[lo..hi],
    );

    // 3. Discontinuities.
    let mut graph: Vec<usize> = vec![0];
    graph.extend(NODE_JOINTS);
    let disc_thr = (DISCONTINUITY_DEG_PER_S / fps).to_radians();
    let root_thr = TELEPORT_M_PER_S / fps;
    let mut cuts = Vec::new();
    let mut why = Vec::new();
    // Per cut: the joint that jumped (`None`: the pelvis position).
    let mut what: Vec<Option<usize>> = Vec::new();
    for t in lo..hi - 1 {
        let (a, j) = max_step(&local, t, &graph);
        let d = (pelvis[t + 1] - pelvis[t]).norm();
        if a > disc_thr || d > root_thr {
            cuts.push(t + 1);
            let teleport = d > root_thr;
            what.push((!teleport).then_some(j));
            why.push(if teleport {
                format!("pelvis {d:.2} m")
            } else {
                format!("{} {:.0}°", JOINT_NAMES[j], a.to_degrees())
            });
        }
    }
    // Excursions: a jump out at cut i undone at a later cut k within EXCURSION_MAX_S (the joint,
    // or the pelvis, back closer to where it was before the jump than half the jump). The frames
    // between are the glitch; they are dropped whatever their length.
    let max_excursion = frames_in(EXCURSION_MAX_S, fps);
    let mut excursions: Vec<[usize; 2]> = Vec::new();
    let mut i = 0;
    while i < cuts.len() {
        let (a, before) = (cuts[i], cuts[i] - 1);
        let jump_back = |k: usize| -> bool {
            let b = cuts[k];
            match what[i] {
                Some(j) => {
                    geodesic_angle(&local[b][j], &local[before][j])
                        < 0.5 * geodesic_angle(&local[a][j], &local[before][j])
                }
                None => {
                    (pelvis[b] - pelvis[before]).norm() < 0.5 * (pelvis[a] - pelvis[before]).norm()
                }
            }
        };
        match ((i + 1)..cuts.len())
            .take_while(|&k| cuts[k] - a <= max_excursion)
            .find(|&k| jump_back(k))
        {
            Some(k) => {
                excursions.push([a, cuts[k]]);
                i = k + 1;
            }
            None => i += 1,
        }
    }
    let mut bounds = vec![lo];
    bounds.extend(&cuts);
    bounds.push(hi);
    let min_len = frames_in(MIN_PIECE_S, fps);
    // A piece's end at a cut gets the edge rule (as if at rest): a discontinuity is often the
    // fastest step of a blend (DAZ 03_02: both arms swing 105° in 8 frames), whose tail goes.
    let (steps, root) = speeds(&local, &pelvis, &all);
    let at_cuts = |[mut a, mut b]: [usize; 2]| -> [usize; 2] {
        if a != lo && b > a + 1 {
            a = (a + edge_trim(&steps[a..b - 1], &root[a..b - 1], fps, true)).min(b);
        }
        if b != hi && b > a + 1 {
            let back = edge_trim(&rev(&steps[a..b - 1]), &rev(&root[a..b - 1]), fps, true);
            b = b.saturating_sub(back).max(a);
        }
        [a, b]
    };
    let ranges: Vec<[usize; 2]> = bounds
        .windows(2)
        .map(|w| [w[0], w[1]])
        .filter(|r| !excursions.iter().any(|e| e[0] <= r[0] && r[1] <= e[1]))
        .map(at_cuts)
        .filter(|r| cuts.is_empty() || r[1] - r[0] >= min_len)
        .collect();
    let kept: usize = ranges.iter().map(|r| r[1] - r[0]).sum();
    if ranges.is_empty() {
        let at: Vec<String> = cuts
            .iter()
            .zip(&why)
            .map(|(c, w)| format!("{c} ({w})"))
            .collect();
        return Err(DataError::Refused {
            path: path.to_path_buf(),
            msg: format!(
                "discontinuities before frame(s) {} leave no piece of at least {MIN_PIECE_S} s",
                at.join(", ")
            ),
        });
    }
    report.splits = cuts;
    report.split_causes = why;
    report.excursions = excursions;
    report.dropped = (hi - lo) - kept;

    // 4. Low-pass, per piece.
    let fc = opts.lowpass_hz;
    let filter = fc > 0.0 && fc < fps / 2.0;
    if fc <= 0.0 {
        report.lowpass_skipped = Some("low-pass off (--lowpass 0)".into());
    } else if !filter {
        report.lowpass_skipped = Some(format!(
            "cut-off {fc} Hz is not below the source's Nyquist frequency {:.1} Hz",
            fps / 2.0
        ));
    } else {
        report.lowpass_hz = Some(fc);
    }
    let count = ranges.len();
    let pieces = ranges
        .into_iter()
        .enumerate()
        .map(|(k, [a, b])| {
            let mut r = report.clone();
            r.range = [a, b];
            r.part = (count > 1 || !r.splits.is_empty()).then_some([k + 1, count]);
            r.repaired = mark[a..b].iter().map(|m| m.count_ones() as usize).sum();
            r.repaired_frames = mark[a..b].iter().filter(|m| **m != 0).count();
            let motion = if filter || r.repaired > 0 {
                let mut l = local[a..b].to_vec();
                let mut p = pelvis[a..b].to_vec();
                if filter {
                    lowpass(&mut l, &mut p, fc, fps);
                }
                Motion::from_local(fps, motion.skeleton.clone(), p, &l)
            } else {
                motion.slice(a..b)
            };
            GatedPiece { motion, report: r }
        })
        .collect();
    Ok(pieces)
}

/// Step 5 of the gate: `Err` when an acceleration RMS of `acc_rms` (sensor order, m/s², over a
/// whole sequence at 60 Hz) exceeds its bound in [`ACC_RMS_BOUNDS`]. The error names the file,
/// the sequence, every sensor above its bound with its RMS, and the bound.
///
/// # Errors
/// [`DataError::Refused`].
pub fn check_acceleration(path: &Path, name: &str, acc_rms: &[f64; NUM_SENSORS]) -> Result<()> {
    let over: Vec<String> = (0..NUM_SENSORS)
        // NaN counts as above.
        .filter(|&k| {
            matches!(
                acc_rms[k].partial_cmp(&ACC_RMS_BOUNDS[k]),
                Some(Ordering::Greater) | None
            )
        })
        .map(|k| {
            format!(
                "{} acceleration RMS {:.1} m/s² above {} m/s²",
                SENSOR_NAMES[k], acc_rms[k], ACC_RMS_BOUNDS[k]
            )
        })
        .collect();
    if over.is_empty() {
        return Ok(());
    }
    Err(DataError::Refused {
        path: path.to_path_buf(),
        msg: format!(
            "sequence {name}: {} (no human motion keeps that up over a clip)",
            over.join(", ")
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::resample::to_target_fps;
    use aagc_body::imu;
    use aagc_body::rotation::axis_angle_to_matrix;
    use aagc_body::{Body, Skeleton};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::TAU;

    /// The source rate of the synthetic motions (the CMU and DAZ files').
    const FPS: f64 = 120.0;
    /// Length of the synthetic motions, seconds.
    const SECONDS: f64 = 4.0;
    /// Angle agreement of rotations the gate must leave alone (rounding only), radians.
    const SAME_ROT: f64 = 1e-9;
    /// The forearm (left, right) sensors.
    const FOREARMS: [usize; 2] = [0, 1];
    /// The pelvis sensor.
    const PELVIS: usize = 5;

    fn path() -> &'static Path {
        Path::new("synthetic.bvh")
    }

    /// A smooth walking-like motion at `fps`: every joint swings about a fixed axis around a
    /// bent base pose (elbows 70°, knees 25°, shoulders 50° down: far from the rest pose) at
    /// 0.6–1.4 Hz with 8–20° amplitude; the pelvis walks forward at 1.2 m/s and bobs 2 cm at
    /// 2 Hz. Band-limited below 1.5 Hz.
    fn clean(fps: f64, seconds: f64) -> Motion {
        let n = (seconds * fps).round() as usize;
        let base: [Vec3; NUM_JOINTS] = std::array::from_fn(|j| match j {
            18 => Vec3::new(0.0, 1.2, 0.0),
            19 => Vec3::new(0.0, -1.2, 0.0),
            16 => Vec3::new(0.0, 0.0, -0.9),
            17 => Vec3::new(0.0, 0.0, 0.9),
            4 | 5 => Vec3::new(0.45, 0.0, 0.0),
            _ => Vec3::zeros(),
        });
        let local: Vec<Pose> = (0..n)
            .map(|t| {
                let s = t as f64 / fps;
                std::array::from_fn(|j| {
                    let f = 0.6 + 0.8 * (j as f64 / NUM_JOINTS as f64);
                    let amp = (8.0 + (j % 5) as f64 * 3.0).to_radians();
                    let axis = Vec3::new(1.0, 0.3 * (j % 3) as f64, 0.2).normalize();
                    axis_angle_to_matrix(base[j])
                        * axis_angle_to_matrix(axis * amp * (TAU * f * s + j as f64).sin())
                })
            })
            .collect();
        let pelvis = (0..n)
            .map(|t| {
                let s = t as f64 / fps;
                Vec3::new(0.0, 0.95 + 0.02 * (TAU * 2.0 * s).sin(), 1.2 * s)
            })
            .collect();
        Motion::from_local(fps, Skeleton::smpl(Body::Neutral), pelvis, &local)
    }

    /// Per-sensor acceleration RMS of a motion brought to 60 Hz as the pipeline does, m/s².
    fn acc_rms(m: &Motion) -> [f64; NUM_SENSORS] {
        imu::synthesize(&to_target_fps(m), imu::DEFAULT_SMOOTHING).acc_rms()
    }

    /// The largest of `sensors`' acceleration RMS over the pieces, m/s².
    fn worst(pieces: &[Motion], sensors: &[usize]) -> f64 {
        pieces
            .iter()
            .flat_map(|m| {
                let a = acc_rms(m);
                sensors.iter().map(move |&k| a[k])
            })
            .fold(0.0, f64::max)
    }

    fn run(m: &Motion, lowpass_hz: f64) -> Vec<GatedPiece> {
        let opts = GateOptions {
            enabled: true,
            lowpass_hz,
        };
        gate(path(), m, smpl_edge_rest(m), &opts).expect("gated")
    }

    fn max_angle(a: &Motion, b: &Motion) -> f64 {
        assert_eq!(a.frames(), b.frames());
        a.global
            .iter()
            .zip(&b.global)
            .flat_map(|(x, y)| (0..NUM_JOINTS).map(move |j| geodesic_angle(&x[j], &y[j])))
            .fold(0.0, f64::max)
    }

    /// Standard normal samples (Box–Muller).
    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
    }

    /// `m` with its local rotations replaced by `f(t, j, local)`.
    fn edit(m: &Motion, f: impl Fn(usize, usize, Mat3) -> Mat3) -> Motion {
        let local: Vec<Pose> = m
            .local()
            .iter()
            .enumerate()
            .map(|(t, p)| std::array::from_fn(|j| f(t, j, p[j])))
            .collect();
        Motion::from_local(m.fps, m.skeleton.clone(), m.pelvis.clone(), &local)
    }

    /// `m` with a blend out of the rest pose over its first `len` frames (reference frames as
    /// the DAZ files have them: frame 0 the rest pose, then steps of 30, 30, 20, 12, 6 % of
    /// the way into the motion), or the same mirrored at the end.
    fn with_reference_frames(m: &Motion, at_end: bool) -> Motion {
        const BLEND: [f64; 6] = [0.0, 0.3, 0.6, 0.8, 0.92, 0.98];
        let n = m.frames();
        edit(m, |t, _, r| {
            let k = if at_end { n - 1 - t } else { t };
            match BLEND.get(k) {
                Some(&w) => slerp(&Mat3::identity(), &r, w),
                None => r,
            }
        })
    }

    /// Every case of the gate on synthetic motion, each with a bound on the gated result that
    /// the ungated motion breaks (checked too, so that every bound fails when the gate is
    /// removed).
    #[test]
    fn gate_cases_hold_bounds_the_raw_motion_breaks() {
        let base = clean(FPS, SECONDS);
        let base_rms = acc_rms(&base);
        let n = base.frames();
        struct Case {
            name: &'static str,
            motion: Motion,
            lowpass_hz: f64,
            /// Sensors whose acceleration RMS must stay within `tol` (relative) of the clean
            /// motion's.
            sensors: &'static [usize],
            tol: f64,
            /// Checks of the report of the pieces.
            check: fn(&[GatedPiece], usize),
        }
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        // (a) a teleport of 2 m in the middle, (a') one 0.2 s after the start.
        let teleport = |at: usize| {
            let mut m = base.clone();
            for p in &mut m.pelvis[at..] {
                p.x += 2.0;
            }
            m
        };
        // (c) white noise: 0.25° per axis on every joint's local rotation, 1.5 mm per axis on
        // the pelvis, independent per frame (at 120 Hz). Through the 60 Hz second difference
        // with n = 4 (a band-pass peaking at 3.75 Hz) the 0–10 Hz part of the noise stays:
        // the gated RMS lies within 35 % of the clean one, the raw one at 3–6 times it.
        const NOISE_ROT_RAD: f64 = 0.25 * std::f64::consts::PI / 180.0;
        const NOISE_POS_M: f64 = 0.0015;
        let mut noisy = edit(&base, |_, _, r| r);
        {
            let local: Vec<Pose> = noisy
                .local()
                .iter()
                .map(|p| {
                    std::array::from_fn(|j| {
                        let e = Vec3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng));
                        p[j] * axis_angle_to_matrix(e * NOISE_ROT_RAD)
                    })
                })
                .collect();
            let pelvis = noisy
                .pelvis
                .iter()
                .map(|p| {
                    p + Vec3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * NOISE_POS_M
                })
                .collect();
            noisy = Motion::from_local(FPS, noisy.skeleton.clone(), pelvis, &local);
        }
        // (d) a 40° single-frame spike on the left elbow, a 3-frame 60° excursion on the right.
        let spiky = edit(&base, |t, j, r| {
            let kick = |deg: f64| r * axis_angle_to_matrix(Vec3::new(0.0, 0.0, deg.to_radians()));
            match (j, t) {
                (18, 100) => kick(40.0),
                (19, 200..=202) => kick(60.0),
                _ => r,
            }
        });
        // (a'') a 170° flip of the right hip for 0.3 s, undone (the CC rig's thigh flips).
        let flipped = edit(&base, |t, j, r| match (j, t) {
            (2, 200..=235) => r * axis_angle_to_matrix(Vec3::new(0.0, 170f64.to_radians(), 0.0)),
            _ => r,
        });
        let cases = [
            Case {
                name: "a flip undone after 0.3 s: the excursion dropped",
                motion: flipped,
                lowpass_hz: 0.0,
                sensors: &[2, 3],
                tol: 0.1,
                check: |p, n| {
                    assert_eq!(p.len(), 2);
                    assert_eq!(p[0].report.splits, vec![200, 236]);
                    assert_eq!(p[0].report.excursions, vec![[200, 236]]);
                    assert_eq!((p[0].report.range, p[1].report.range), ([0, 200], [236, n]));
                    assert_eq!(p[1].report.dropped, 36);
                },
            },
            Case {
                name: "teleport in the middle: split in two",
                motion: teleport(n / 2),
                lowpass_hz: 0.0,
                sensors: &[PELVIS, 4],
                tol: 0.1,
                check: |p, n| {
                    assert_eq!(p.len(), 2);
                    assert_eq!(p[0].report.splits, vec![n / 2]);
                    assert_eq!(p[0].report.range, [0, n / 2]);
                    assert_eq!(p[1].report.range, [n / 2, n]);
                    assert_eq!(p[1].report.part, Some([2, 2]));
                },
            },
            Case {
                name: "teleport 0.2 s after the start: that end cut",
                motion: teleport(24),
                lowpass_hz: 0.0,
                sensors: &[PELVIS, 4],
                tol: 0.1,
                check: |p, n| {
                    assert_eq!(p.len(), 1);
                    assert_eq!(p[0].report.range, [24, n]);
                    assert_eq!((p[0].report.dropped, p[0].report.part), (24, Some([1, 1])));
                },
            },
            Case {
                name: "leading reference frames: trimmed",
                motion: with_reference_frames(&base, false),
                lowpass_hz: 0.0,
                sensors: &FOREARMS,
                tol: 0.1,
                check: |p, n| {
                    assert_eq!(p.len(), 1);
                    let r = &p[0].report;
                    // The blend's steps above 7.5°/frame end at step 3→4; then 5 margin frames.
                    assert_eq!((r.trimmed_start, r.trimmed_end), (9, 0));
                    assert_eq!(r.range, [9, n]);
                },
            },
            Case {
                name: "trailing reference frames: trimmed",
                motion: with_reference_frames(&base, true),
                lowpass_hz: 0.0,
                sensors: &FOREARMS,
                tol: 0.1,
                check: |p, n| {
                    assert_eq!((p[0].report.trimmed_start, p[0].report.trimmed_end), (0, 9));
                    assert_eq!(p[0].report.range, [0, n - 9]);
                },
            },
            Case {
                name: "white noise: low-passed back to the clean accelerations",
                motion: noisy,
                lowpass_hz: DEFAULT_LOWPASS_HZ,
                sensors: &[0, 1, 2, 3, 4, 5],
                tol: 0.35,
                check: |p, _| {
                    assert_eq!(p.len(), 1);
                    assert_eq!(p[0].report.lowpass_hz, Some(DEFAULT_LOWPASS_HZ));
                    assert_eq!(p[0].report.repaired, 0, "noise is not a glitch");
                },
            },
            Case {
                name: "single-frame spike and a short excursion: repaired",
                motion: spiky,
                lowpass_hz: 0.0,
                sensors: &FOREARMS,
                tol: 0.02,
                check: |p, _| {
                    assert_eq!(p.len(), 1);
                    assert_eq!((p[0].report.repaired, p[0].report.repaired_frames), (4, 4));
                },
            },
        ];
        for c in cases {
            let pieces = run(&c.motion, c.lowpass_hz);
            (c.check)(&pieces, n);
            let gated: Vec<Motion> = pieces.iter().map(|p| p.motion.clone()).collect();
            let within = |pieces: &[Motion]| {
                c.sensors.iter().all(|&k| {
                    let w = worst(pieces, &[k]);
                    (w - base_rms[k]).abs() <= c.tol * base_rms[k]
                })
            };
            let show = |pieces: &[Motion]| {
                c.sensors
                    .iter()
                    .map(|&k| {
                        format!(
                            "{} {:.2} (clean {:.2})",
                            SENSOR_NAMES[k],
                            worst(pieces, &[k]),
                            base_rms[k]
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            eprintln!(
                "{}: gated {} | raw {}",
                c.name,
                show(&gated),
                show(std::slice::from_ref(&c.motion))
            );
            assert!(within(&gated), "{}: gated {}", c.name, show(&gated));
            assert!(
                !within(std::slice::from_ref(&c.motion)),
                "{}: the bound holds without the gate too: {}",
                c.name,
                show(std::slice::from_ref(&c.motion))
            );
        }
    }

    /// The spike and the excursion are replaced by the slerp across them (within 0.1° of the
    /// clean motion); every other rotation stays bit for bit.
    #[test]
    fn repair_touches_only_the_glitch_frames() {
        let base = clean(FPS, SECONDS);
        let spiky = edit(&base, |t, j, r| match (j, t) {
            (18, 100) => r * axis_angle_to_matrix(Vec3::new(0.0, 0.0, 0.7)),
            _ => r,
        });
        let out = &run(&spiky, 0.0)[0].motion;
        let (a, b) = (out.local(), spiky.local());
        let clean = base.local();
        for t in 0..spiky.frames() {
            for j in 0..NUM_JOINTS {
                if (t, j) == (100, 18) {
                    assert!(geodesic_angle(&a[t][j], &clean[t][j]) < 0.1f64.to_radians());
                } else {
                    assert!(geodesic_angle(&a[t][j], &b[t][j]) < SAME_ROT, "{t} {j}");
                }
            }
        }
    }

    /// (e) A clean motion passes unchanged with the filter off (bit for bit) and within 1 % of
    /// its swing amplitude with it on (the swings are at 0.6–1.4 Hz, the cut-off 10 Hz); the
    /// same at 60 Hz (AIST++) and 30 fps (Bandai-Namco, filtered below their Nyquist).
    #[test]
    fn clean_motion_passes() {
        for fps in [120.0, 60.0, 30.0] {
            let base = clean(fps, SECONDS);
            let off = run(&base, 0.0);
            assert_eq!(off.len(), 1);
            assert_eq!(off[0].motion, base, "{fps} Hz, filter off");
            let r = &off[0].report;
            assert_eq!((r.trimmed_start, r.trimmed_end, r.repaired), (0, 0, 0));
            assert!(r.lowpass_hz.is_none() && r.lowpass_skipped.is_some());
            let on = run(&base, DEFAULT_LOWPASS_HZ);
            assert_eq!(on[0].report.lowpass_hz, Some(DEFAULT_LOWPASS_HZ));
            // Inside, 1 % of the smallest swing amplitude (8°); within 0.1 s of the ends, where
            // the reflected padding bends the curvature, 0.3°.
            let edge = frames_in(EDGE_WINDOW_S, fps);
            let n = base.frames();
            let inner = max_angle(
                &on[0].motion.slice(edge..n - edge),
                &base.slice(edge..n - edge),
            )
            .to_degrees();
            let all = max_angle(&on[0].motion, &base).to_degrees();
            assert!(
                inner < 0.08,
                "{fps} Hz: filtered motion {inner}° off the clean one"
            );
            assert!(
                all < 0.3,
                "{fps} Hz: filtered motion {all}° off at the ends"
            );
            let p = on[0]
                .motion
                .pelvis
                .iter()
                .zip(&base.pelvis)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            assert!(
                p < 0.02 * 0.01,
                "{fps} Hz: pelvis {p} m off (1 % of the 2 cm bob)"
            );
        }
        // A cut-off at or above Nyquist leaves the motion alone and says why.
        let m = clean(20.0, SECONDS);
        let p = run(&m, DEFAULT_LOWPASS_HZ);
        assert_eq!(p[0].motion, m);
        assert!(
            p[0].report
                .lowpass_skipped
                .as_deref()
                .unwrap()
                .contains("Nyquist")
        );
    }

    /// The filter itself: unit gain at 0 Hz, < 1 % loss at 1 Hz, −6 dB at the cut-off (the
    /// squared Butterworth), 96 % attenuation at twice the cut-off; no phase shift.
    #[test]
    fn filtfilt_response() {
        const AMP_TOL: f64 = 0.01;
        let fs = 120.0;
        let n = 1200;
        let amp = |f: f64| {
            let x: Vec<f64> = (0..n).map(|t| (TAU * f * t as f64 / fs).sin()).collect();
            let y = filtfilt(&x, DEFAULT_LOWPASS_HZ, fs);
            // Least-squares gain and phase over the middle (away from the ends).
            let (mut s, mut c) = (0.0, 0.0);
            for t in n / 4..3 * n / 4 {
                let w = TAU * f * t as f64 / fs;
                s += y[t] * w.sin();
                c += y[t] * w.cos();
            }
            let k = 2.0 / (n / 2) as f64;
            ((s * k).hypot(c * k), (c * k).atan2(s * k))
        };
        // The digital response: 1 / (1 + (tan(π f / fs) / tan(π fc / fs))⁴).
        let response = |f: f64| {
            let r = (std::f64::consts::PI * f / fs).tan()
                / (std::f64::consts::PI * DEFAULT_LOWPASS_HZ / fs).tan();
            1.0 / (1.0 + r.powi(4))
        };
        assert!(response(1.0) > 1.0 - 1e-4 && response(20.0) < 0.05);
        let cases = [
            (1.0, 1.0, AMP_TOL),
            (DEFAULT_LOWPASS_HZ, 0.5, AMP_TOL),
            (2.0 * DEFAULT_LOWPASS_HZ, response(20.0), AMP_TOL),
        ];
        for (f, want, tol) in cases {
            let (g, phase) = amp(f);
            assert!((g - want).abs() < tol, "{f} Hz: gain {g}, want {want}");
            assert!(phase.abs() < 1e-3 || g < 0.1, "{f} Hz: phase {phase}");
        }
        let flat = filtfilt(&[0.7; 50], DEFAULT_LOWPASS_HZ, fs);
        assert!(flat.iter().all(|v| (v - 0.7).abs() < 1e-12));
        // A ramp passes (odd reflection keeps the ends' slope).
        let ramp: Vec<f64> = (0..100).map(|t| t as f64 * 0.01).collect();
        let out = filtfilt(&ramp, DEFAULT_LOWPASS_HZ, fs);
        let err = out
            .iter()
            .zip(&ramp)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // What is left of the start transient after the 36 padded samples (1e-8 here).
        const RAMP_TOL: f64 = 1e-6;
        assert!(err < RAMP_TOL, "ramp off by {err}");
    }

    /// (5) Acceleration bounds: within passes; above names every sensor over, its RMS and the
    /// bound; and a pelvis shaking ±20 cm at 6 Hz (passed by the low-pass) is refused.
    #[test]
    fn implausible_acceleration_is_refused() {
        let cases: [([f64; NUM_SENSORS], &[&str]); 4] = [
            ([99.0, 99.0, 49.0, 49.0, 24.0, 24.0], &[]),
            (
                [10.0, 10.0, 10.0, 10.0, 44.8, 5.0],
                &["head acceleration RMS 44.8", "25 m/s²"],
            ),
            (
                [120.0, 1.0, 1.0, 1.0, 1.0, 26.0],
                &[
                    "left_forearm acceleration RMS 120.0",
                    "pelvis acceleration RMS 26.0",
                ],
            ),
            ([f64::NAN, 1.0, 1.0, 1.0, 1.0, 1.0], &["left_forearm"]),
        ];
        for (rms, want) in cases {
            let r = check_acceleration(path(), "seq", &rms);
            if want.is_empty() {
                assert!(r.is_ok(), "{rms:?}");
                continue;
            }
            let msg = r.expect_err("refused").to_string();
            assert!(
                msg.contains("synthetic.bvh") && msg.contains("sequence seq"),
                "{msg}"
            );
            for w in want {
                assert!(msg.contains(w), "{msg} lacks {w}");
            }
        }
        let mut m = clean(FPS, SECONDS);
        for (t, p) in m.pelvis.iter_mut().enumerate() {
            p.x += 0.2 * (TAU * 6.0 * t as f64 / FPS).sin();
        }
        let pieces = run(&m, DEFAULT_LOWPASS_HZ);
        let rms = acc_rms(&pieces[0].motion);
        let e = check_acceleration(path(), "shaking", &rms).unwrap_err();
        assert!(matches!(e, DataError::Refused { .. }) && e.to_string().contains("pelvis"));
        assert!(check_acceleration(path(), "clean", &acc_rms(&clean(FPS, SECONDS))).is_ok());
    }

    /// Real data: CMU 02_01 as cgspeed DAZ BVH starts with a reference pose and a blend out of
    /// it; as ASF/AMC it does not. The gate trims the DAZ lead-in (5–15 frames at 120 Hz),
    /// takes its forearm acceleration RMS from above 50 m/s² to within a factor
    /// [`TWIN_FACTOR`] of the AMC twin's, and trims nothing of the AMC file.
    #[test]
    fn daz_lead_in_is_trimmed_to_its_amc_twin() {
        use crate::formats::{asf, bvh};
        use crate::pipeline::jointmap;
        use crate::pipeline::retarget::{RetargetOptions, retarget};
        /// Forearm acceleration RMS of the two imports of one take agree within this factor
        /// after the gate (measured 10–20 % apart).
        const TWIN_FACTOR: f64 = 1.5;
        let Some(cmu) = aagc_testkit::shared_path("corpus/cmu") else {
            return;
        };
        let daz = cmu.join("przestr_daz/data/02/02_01.bvh.gz");
        let amc = cmu.join("cyun9601_asfamc/data/CMU/asfamc/subjects/02/02_01.amc.gz");
        let maps = jointmap::builtin();
        let asf_path = asf::find_asf_for_amc(&amc).expect("02.asf beside 02_01.amc");
        let sources = [
            (bvh::read_bvh(&daz).unwrap(), None),
            (
                asf::read_asf_amc(&asf_path, &amc).unwrap(),
                Some("cmu_asf_amc"),
            ),
        ];
        let mut got = Vec::new();
        for (src, name) in sources {
            let map = match name {
                Some(n) => maps.iter().find(|m| m.name == n),
                None => jointmap::detect(&src.skeleton, &maps),
            }
            .unwrap_or_else(|| panic!("no joint map for {}", src.path.display()));
            let (m, _) = retarget(&src, map, &RetargetOptions::default()).unwrap();
            let edge = source_edge_rest(&src, map);
            let raw = acc_rms(&m);
            let pieces = gate(&src.path, &m, edge, &GateOptions::default()).unwrap();
            assert_eq!(pieces.len(), 1, "{}", src.path.display());
            let gated = acc_rms(&pieces[0].motion);
            eprintln!(
                "{}: map {}, trimmed {}+{}, repaired {}, forearm acc RMS {:.1}/{:.1} -> {:.1}/{:.1} m/s²",
                src.path.display(),
                map.name,
                pieces[0].report.trimmed_start,
                pieces[0].report.trimmed_end,
                pieces[0].report.repaired,
                raw[0],
                raw[1],
                gated[0],
                gated[1]
            );
            got.push((raw, gated, pieces[0].report.clone()));
        }
        let (daz_raw, daz_gated, daz_rep) = &got[0];
        let (_, amc_gated, amc_rep) = &got[1];
        assert!((5..=15).contains(&daz_rep.trimmed_start), "{daz_rep:?}");
        assert_eq!((amc_rep.trimmed_start, amc_rep.trimmed_end), (0, 0));
        for k in FOREARMS {
            assert!(
                daz_raw[k] > 50.0,
                "{}: raw {:.1}",
                SENSOR_NAMES[k],
                daz_raw[k]
            );
            let ratio = daz_gated[k] / amc_gated[k];
            assert!(
                (1.0 / TWIN_FACTOR..=TWIN_FACTOR).contains(&ratio),
                "{}: DAZ {:.1} vs AMC {:.1} m/s²",
                SENSOR_NAMES[k],
                daz_gated[k],
                amc_gated[k]
            );
        }
    }

    /// Files that are nothing but reference frames, or glitches everywhere, are refused with a
    /// message naming the file and the frames.
    #[test]
    fn nothing_left_is_refused() {
        let base = clean(FPS, 1.2);
        let mut m = base.clone();
        for t in [30, 70, 110] {
            for p in &mut m.pelvis[t..] {
                p.y += 1.0;
            }
        }
        let e = gate(path(), &m, EdgeRest::MOVING, &GateOptions::default()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("synthetic.bvh") && msg.contains("30 (pelvis 1.00 m)"),
            "{msg}"
        );
        let off = GateOptions {
            enabled: false,
            ..GateOptions::default()
        };
        assert_eq!(
            gate(path(), &m, EdgeRest::MOVING, &off).unwrap()[0].motion,
            m
        );
    }
}
