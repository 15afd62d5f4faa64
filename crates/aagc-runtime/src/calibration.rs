//! Calibration of real IMUs: heading alignment, sensor-to-bone offsets from a held T-pose
//! (and N-pose), acceleration offsets and gravity removal.
//!
//! The network was trained on virtual sensors whose orientation *is* the global rotation of an
//! SMPL joint and whose acceleration is the joint's free acceleration in the SMPL world frame
//! (see `aagc_body::imu`). A real sensor reports its orientation in its own inertial frame,
//! sits on the limb at some unknown angle, and may report gravity. This module turns real
//! readings into what `aagc_body::normalize::normalize_frame` / `network_input` and the
//! streaming session expect. The procedure is the field's standard one (the TransPose and PIP
//! live demos); this implementation adds an N-pose, a heading from the up axis, and checks
//! that the calibration data make sense.
//!
//! # Frames and conventions
//!
//! `R_XY` maps coordinates in frame Y to frame X: `v_X = R_XY · v_Y` (rotation matrices act on
//! column vectors; flattened matrices are row-major; quaternions are **wxyz**).
//! - **I**: the sensors' inertial ("global", "world") frame, the frame their sensor fusion
//!   reports orientations in. All six sensors must share it (one vendor SDK, one
//!   synchronised set; drifting headings between sensors cannot be calibrated away).
//! - **S_k**: sensor k's own axes (the case of the device).
//! - **M**: the SMPL world frame: +Y up, +Z the direction the subject faces during
//!   calibration, +X the subject's left; metres, m/s².
//! - **B_k**: the bone frame of sensor k: the rest-pose frame of SMPL joint
//!   `SENSOR_JOINTS[k]` (`[18, 19, 4, 5, 15, 0]`: left elbow = left forearm, right elbow,
//!   left knee = left shank, right knee, head, pelvis). `R_MB_k` is that joint's global
//!   rotation, which is what the network input is made of.
//!
//! Sensors are in DESIGN order: left forearm, right forearm, left shank, right shank, head,
//! pelvis ([`aagc_body::sensors::SENSOR_NAMES`]).
//!
//! **Orientation input** `R_IS_k` maps sensor coordinates to inertial coordinates
//! (`v_I = R_IS v_S`): this is "the orientation of the sensor in the global frame" as Xsens
//! (`q_GS`), most AHRS and phone APIs report it. If your SDK reports the inverse (global →
//! sensor), pass the transpose (the conjugate quaternion); if it uses xyzw quaternions,
//! reorder them to wxyz.
//!
//! **Acceleration input**, m/s², in the inertial frame I by default ([`AccFrame::Inertial`]:
//! Xsens "free acceleration" and most SDKs' "global" acceleration), or in the sensor's own
//! frame ([`AccFrame::Sensor`], a raw accelerometer; it is rotated by `R_IS_k` first). When
//! the reading contains gravity (`gravity_included`), the assumed sign is that of a real
//! accelerometer (specific force): **a sensor at rest reads `+g` along up**, so the free
//! acceleration is `a_free_I = a_I − g · up_I`, with `g` = [`STANDARD_GRAVITY`] by default.
//! An SDK that reports `−g · up` at rest must have its accelerations negated first (otherwise
//! the rest check below fails with an error, it does not silently double gravity).
//!
//! **The up axis** `up_I` is the inertial frame's vertical, stated in [`CalibrationOptions::up`]
//! (any non-zero vector; it is normalised). Default `+Z` (`(0, 0, 1)`): Xsens (ENU), and most
//! AHRS and phone "world" frames. State another like this:
//! - NED frames (many aerospace AHRS, VectorNav, PX4): `up = (0, 0, −1)`;
//! - Y-up frames (Unity, ARKit, OpenXR, an SMPL-aligned rig): `up = (0, 1, 0)`;
//! - anything else: the inertial coordinates of a vector pointing away from the floor.
//!
//! `up` is used to remove gravity and, for [`Heading::Facing`] and
//! [`Calibration::from_tpose_npose`], to level the SMPL frame. [`Heading::AlignedSensor`] and
//! [`Heading::Known`] take the whole of `R_MI` (tilt included) from the caller.
//!
//! # What calibration computes
//!
//! 1. **Heading alignment** `R_MI` (inertial → SMPL world), one of [`Heading`]:
//!    - [`Heading::AlignedSensor`] (TransPose's procedure): one sensor is held still for
//!      about 3 s with its axes on the SMPL axes of the room: its x to the subject's left,
//!      y up, z forward (the direction the subject will face in the T-pose). Then
//!      `R_IS = R_IM` and `R_MI = mean(R_IS)ᵀ`. TransPose uses its first sensor, the left
//!      forearm one, [`DEFAULT_ALIGN_SENSOR`]; any sensor works, since only its readings in
//!      those frames are used (the others may do anything meanwhile).
//!    - [`Heading::Facing`]`(f_I)`: the subject faces horizontal direction `f_I` (inertial
//!      coordinates, e.g. magnetic north `(0, 1, 0)` in ENU) during the held pose. `R_MI` has
//!      rows `(up_I × f_I, up_I, f_I)` after `f_I` is made horizontal and unit.
//!    - [`Calibration::from_tpose_npose`] needs no aligned sensor and no known facing: the
//!      subject holds a T-pose and then an N-pose facing the same way. Between the two poses
//!      each forearm turns by `R_MB_N` (a rotation about the SMPL facing axis +Z, see
//!      [`HeldPose::NPose`]), so its sensor turns by `R_IS_N R_IS_Tᵀ = R_IM R_MB_N R_MI`
//!      whatever its mounting: the rotation axis of that turn *is* the facing direction in I.
//!      The two forearms' estimates are combined, made horizontal with `up_I`, and checked
//!      (each forearm must turn by its expected angle within [`MAX_SWING_ERROR_DEG`] and
//!      about an axis within that angle of the common facing).
//!    - [`Heading::Known`]`(R_MI)`: the caller has it already.
//! 2. **Sensor-to-bone offsets** `R_SB_k` from a held pose whose bone rotations `R_MB_k` are
//!    known ([`HeldPose::bone_rotations`]): `R_MB = R_MI R_IS R_SB`, so per frame
//!    `R_SB_k = (R_MI R_IS_k)ᵀ R_MB_k`; the frames (of both poses, for T+N) are averaged as
//!    the projection onto SO(3) of their sum (the chordal mean).
//! 3. **Acceleration offsets** (option `acc_offset`, default on, as TransPose): the mean
//!    free acceleration of each sensor during the held pose(s), in M, `R_MI · mean(a_free_I)`,
//!    which should be about zero, is subtracted afterwards. It removes a constant
//!    inertial-frame bias (e.g. a small tilt error of the sensor fusion).
//! 4. **Checks**: each held pose needs at least `min_held_frames` frames; every sensor's
//!    orientation must stay within `max_spread_deg` of its mean (geodesic angle); every
//!    sensor's mean free acceleration during a held pose must be below `max_rest_acc`
//!    (catches a wrong `up`, a wrong `gravity_included`, or a subject who moved).
//!
//! Applying ([`Calibration::apply`]), per frame and sensor:
//! `R_MB_k = R_MI R_IS_k R_SB_k`, `a_M_k = R_MI (a_I_k − g·up_I [if gravity_included]) −
//! offset_k`. The result is what a virtual IMU gives: `aagc_body::imu::Imu` (see
//! [`Calibration::apply_all`]).
//!
//! # Procedure with real IMUs
//!
//! 1. Find out your SDK's conventions: quaternion order (pass wxyz), direction (sensor →
//!    global), the inertial up axis (set `up`), whether acceleration contains gravity (set
//!    `gravity_included`) and whether it is in the global or the sensor frame (set
//!    `acc_frame`). Stream at 60 Hz (the network's rate).
//! 2. Heading, one of:
//!    (a) hold one sensor (default the left forearm one) with x left, y up, z forward, still,
//!    for ~3 s; keep those frames for [`Heading::AlignedSensor`]; or
//!    (b) know the direction the subject will face in inertial coordinates
//!    ([`Heading::Facing`]); or
//!    (c) plan a T-pose followed by an N-pose ([`Calibration::from_tpose_npose`]).
//! 3. Strap the sensors on (forearms just above the wrists, shanks below the knees, head,
//!    back of the pelvis; any mounting angle). The straps must not slip later.
//! 4. Stand upright facing the forward direction of step 2 in a **T-pose**: feet together,
//!    legs straight, head level, looking forward, arms straight out to the sides and
//!    horizontal, palms down. Hold still ~3 s (TransPose: 3 s; at least `min_held_frames`
//!    frames) and keep those frames.
//! 5. For (c), or instead of a T-pose with (a)/(b): an **N-pose**: the same, but arms hanging
//!    straight down at the sides, palms facing the thighs. Hold ~3 s.
//! 6. Build the [`Calibration`]; then convert every frame with [`Calibration::apply`] and feed
//!    the result to the network (via `normalize_frame` / a streaming session).
//!
//! The T-pose is taken to be the SMPL rest pose (every joint's global rotation the identity);
//! a subject's imperfect T-pose becomes a constant error of that size in the affected bones,
//! which no calibration from one pose can remove.
//!
//! # Decisions
//! - The aligned sensor is a field of [`Heading::AlignedSensor`] (not an option), default
//!   sensor 0 (left forearm) as TransPose.
//! - N-pose forearm rotations are exact rotations about +Z that make the SMPL neutral rest
//!   forearm (elbow → wrist) point straight down (about ∓92°, not ∓90°, because the rest
//!   forearm rises about 2° towards the wrist); every other sensor's bone is at rest.
//! - Averages are chordal means (SO(3) projection of the summed matrices); the spread check
//!   is the largest geodesic angle from that mean.
//! - Defaults: `up = +Z`, free acceleration in I (`gravity_included = false`, as TransPose's
//!   Xsens free acceleration), `g = 9.80665 m/s²`, acceleration offsets on, at least 30 held
//!   frames (0.5 s at 60 Hz; 3 s recommended), spread ≤ 5°, rest acceleration ≤ 2 m/s².
//! - Unit-quaternion and orthonormality tolerance 1e-3 ([`UNIT_TOL`]); accepted input is
//!   renormalised / projected onto SO(3).

use crate::error::{Result, RuntimeError};
use aagc_body::imu::Imu;
use aagc_body::rotation::{
    Axis, axis_rotation, geodesic_angle, is_rotation, matrix_to_axis_angle, project_so3,
    quat_wxyz_to_matrix,
};
use aagc_body::sensors::{NUM_SENSORS, SENSOR_JOINTS, SENSOR_NAMES};
use aagc_body::skeleton::{Body, Skeleton};
use aagc_body::{Mat3, Vec3};

/// Standard gravity, m/s² (the default of [`CalibrationOptions::gravity`]).
pub const STANDARD_GRAVITY: f64 = 9.80665;
/// Tolerance of input quaternions' norm (`|‖q‖ − 1|`) and of input matrices' orthonormality
/// (max abs entry of `RᵀR − I`).
pub const UNIT_TOL: f64 = 1e-3;
/// The sensor TransPose holds aligned with the SMPL axes: 0, the left forearm sensor.
pub const DEFAULT_ALIGN_SENSOR: usize = 0;
/// Default minimum number of frames of a held pose (0.5 s at 60 Hz).
pub const DEFAULT_MIN_HELD_FRAMES: usize = 30;
/// Default largest angle of any sensor from its mean orientation during a held pose, degrees.
pub const DEFAULT_MAX_SPREAD_DEG: f64 = 5.0;
/// Default largest mean free acceleration of a sensor during a held pose, m/s².
pub const DEFAULT_MAX_REST_ACC: f64 = 2.0;
/// [`Calibration::from_tpose_npose`]: largest error of a forearm's turn angle between the
/// poses, and of its turn axis from the common facing, degrees.
pub const MAX_SWING_ERROR_DEG: f64 = 30.0;
/// Largest angle between a facing direction and the horizontal plane, degrees.
pub const MAX_FACING_TILT_DEG: f64 = 30.0;

fn sensor_what(label: &str, frame: usize, k: usize) -> String {
    format!("{label} frame {frame}, sensor {k} ({})", SENSOR_NAMES[k])
}

/// One frame of raw readings of the six sensors, validated.
///
/// # Shapes and frames
/// `ori: [6]` rotations `R_IS_k` (sensor k → inertial frame I), `acc: [6]` accelerations in
/// m/s², in the frame and with the gravity convention the [`CalibrationOptions`] state
/// (default: inertial frame, gravity removed). Sensor order: left forearm, right forearm, left
/// shank, right shank, head, pelvis.
///
/// Every constructor checks that all values are finite, quaternions are unit within
/// [`UNIT_TOL`] (then renormalises them) and matrices are rotations within [`UNIT_TOL`] (then
/// projects them onto SO(3)). The `frame` argument is only used in error messages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawFrame {
    ori: [Mat3; NUM_SENSORS],
    acc: [Vec3; NUM_SENSORS],
}

fn check_len(what: &str, frame: usize, got: usize, want: usize, layout: &str) -> Result<()> {
    if got == want {
        Ok(())
    } else {
        Err(RuntimeError::input(
            format!("raw frame {frame} {what}"),
            format!("expected {want} values ({layout}), got {got}"),
        ))
    }
}

fn accs_from<T: Copy + Into<f64>>(frame: usize, acc: &[T]) -> Result<[Vec3; NUM_SENSORS]> {
    check_len(
        "acc",
        frame,
        acc.len(),
        3 * NUM_SENSORS,
        "6 sensors × xyz, m/s²",
    )?;
    let mut out = [Vec3::zeros(); NUM_SENSORS];
    for (k, a) in out.iter_mut().enumerate() {
        *a = Vec3::from_fn(|i, _| acc[3 * k + i].into());
    }
    Ok(out)
}

impl RawFrame {
    /// A frame from rotation matrices (`R_IS_k`, sensor → inertial) and accelerations (m/s²).
    /// Errors name the frame and sensor of a non-finite value or a matrix that is not a
    /// rotation within [`UNIT_TOL`].
    pub fn from_matrices(
        frame: usize,
        ori: [Mat3; NUM_SENSORS],
        acc: [Vec3; NUM_SENSORS],
    ) -> Result<Self> {
        let mut out = RawFrame { ori, acc };
        for k in 0..NUM_SENSORS {
            let r = &ori[k];
            if r.iter().any(|v| !v.is_finite()) {
                return Err(RuntimeError::input(
                    sensor_what("raw", frame, k),
                    format!("orientation matrix is not finite: {:?}", r.as_slice()),
                ));
            }
            if !is_rotation(r, UNIT_TOL) {
                let dev = (r.transpose() * r - Mat3::identity()).amax();
                return Err(RuntimeError::input(
                    sensor_what("raw", frame, k),
                    format!(
                        "orientation matrix is not a rotation within {UNIT_TOL}: \
                         max |RᵀR − I| = {dev:.3e}, det = {:.6}",
                        r.determinant()
                    ),
                ));
            }
            out.ori[k] = project_so3(r);
            if acc[k].iter().any(|v| !v.is_finite()) {
                return Err(RuntimeError::input(
                    sensor_what("raw", frame, k),
                    format!(
                        "acceleration is not finite: ({}, {}, {})",
                        acc[k].x, acc[k].y, acc[k].z
                    ),
                ));
            }
        }
        Ok(out)
    }

    /// A frame from **wxyz** quaternions (`[24]` = 6 sensors × `w, x, y, z`, sensor →
    /// inertial) and accelerations (`[18]` = 6 sensors × `x, y, z`, m/s²), f32 or f64.
    /// Quaternions must have unit norm within [`UNIT_TOL`] (they are renormalised).
    pub fn from_quat_wxyz<T: Copy + Into<f64>>(
        frame: usize,
        quat: &[T],
        acc: &[T],
    ) -> Result<Self> {
        check_len(
            "quat",
            frame,
            quat.len(),
            4 * NUM_SENSORS,
            "6 sensors × wxyz",
        )?;
        let acc = accs_from(frame, acc)?;
        let mut ori = [Mat3::identity(); NUM_SENSORS];
        for (k, r) in ori.iter_mut().enumerate() {
            let q: [f64; 4] = std::array::from_fn(|i| quat[4 * k + i].into());
            if q.iter().any(|v| !v.is_finite()) {
                return Err(RuntimeError::input(
                    sensor_what("raw", frame, k),
                    format!("quaternion (w, x, y, z) = {q:?} is not finite"),
                ));
            }
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (n - 1.0).abs() > UNIT_TOL {
                return Err(RuntimeError::input(
                    sensor_what("raw", frame, k),
                    format!(
                        "quaternion (w, x, y, z) = {q:?} has norm {n:.6}, expected 1 within \
                         {UNIT_TOL}"
                    ),
                ));
            }
            *r = quat_wxyz_to_matrix(q);
        }
        Self::from_matrices(frame, ori, acc)
    }

    /// A frame from row-major 3×3 matrices (`[54]` = 6 sensors × 9, `R_IS_k`, sensor →
    /// inertial) and accelerations (`[18]`, m/s²), f32 or f64.
    pub fn from_row_major<T: Copy + Into<f64>>(
        frame: usize,
        mats: &[T],
        acc: &[T],
    ) -> Result<Self> {
        check_len(
            "ori",
            frame,
            mats.len(),
            9 * NUM_SENSORS,
            "6 sensors × 3×3 row-major",
        )?;
        let acc = accs_from(frame, acc)?;
        let ori = std::array::from_fn(|k| Mat3::from_fn(|i, j| mats[9 * k + 3 * i + j].into()));
        Self::from_matrices(frame, ori, acc)
    }

    /// The orientations `R_IS_k`, `[6]`, sensor → inertial (rotations).
    pub fn ori(&self) -> &[Mat3; NUM_SENSORS] {
        &self.ori
    }

    /// The accelerations as given, `[6]`, m/s² (frame and gravity per the options).
    pub fn acc(&self) -> &[Vec3; NUM_SENSORS] {
        &self.acc
    }
}

/// A pose the subject holds during calibration, with known bone rotations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HeldPose {
    /// The SMPL rest pose: upright, arms straight out to the sides, palms down. Every bone's
    /// global rotation is the identity.
    TPose,
    /// Arms hanging straight down, palms facing the thighs; everything else as the T-pose.
    /// The forearm bones are rotated about the facing axis +Z so that the SMPL neutral rest
    /// forearm (elbow → wrist) points straight down: left forearm `Rz(θ_L)`, θ_L ≈ −92.06°,
    /// right `Rz(θ_R)`, θ_R ≈ +91.74° (the rest forearm rises ~2° towards the wrist). The
    /// other four sensors' bones are at rest (identity).
    NPose,
}

/// Rotation angle about +Z that makes the rest direction `d` (projected on the XY plane)
/// point along −Y, wrapped to (−π, π].
fn hang_down_angle(d: Vec3) -> f64 {
    let a = -std::f64::consts::FRAC_PI_2 - d.y.atan2(d.x);
    a.sin().atan2(a.cos())
}

impl HeldPose {
    /// The global rotations `R_MB_k` of the six sensors' bones (SMPL joints
    /// `[18, 19, 4, 5, 15, 0]`) in this pose, SMPL world frame.
    pub fn bone_rotations(self) -> [Mat3; NUM_SENSORS] {
        let mut r = [Mat3::identity(); NUM_SENSORS];
        if self == HeldPose::NPose {
            let rest = Skeleton::smpl(Body::Neutral).rest_joints;
            // Forearm bone: elbow (sensor joint) → wrist (its child, joint + 2).
            for k in 0..2 {
                let j = SENSOR_JOINTS[k];
                r[k] = axis_rotation(Axis::Z, hang_down_angle(rest[j + 2] - rest[j]));
            }
        }
        r
    }

    /// `"tpose"` or `"npose"` (used in error messages).
    pub fn name(self) -> &'static str {
        match self {
            HeldPose::TPose => "tpose",
            HeldPose::NPose => "npose",
        }
    }
}

/// The frame the acceleration input is expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum AccFrame {
    /// The inertial frame I, like the orientations (Xsens free acceleration, SDK "global"
    /// acceleration).
    #[default]
    Inertial,
    /// The sensor's own frame S (a raw accelerometer); rotated by `R_IS` before use.
    Sensor,
}

/// Options of calibration (see the module doc for the conventions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// The inertial frame's up direction, inertial coordinates (any non-zero length).
    /// Default `+Z` (ENU: Xsens, most AHRS); NED: `(0, 0, −1)`; Y-up: `(0, 1, 0)`.
    pub up: Vec3,
    /// The acceleration input contains gravity (a resting sensor reads `+g·up`). Default
    /// `false` (free acceleration).
    pub gravity_included: bool,
    /// Magnitude of gravity, m/s² (default [`STANDARD_GRAVITY`]); used when
    /// `gravity_included`.
    pub gravity: f64,
    /// Frame of the acceleration input (default [`AccFrame::Inertial`]).
    pub acc_frame: AccFrame,
    /// Subtract each sensor's mean free acceleration during the held pose(s) (default `true`).
    pub acc_offset: bool,
    /// Fewest frames of a held pose (and of the aligned-sensor recording), default
    /// [`DEFAULT_MIN_HELD_FRAMES`].
    pub min_held_frames: usize,
    /// Largest angle of a sensor from its mean orientation while a pose is held, degrees
    /// (default [`DEFAULT_MAX_SPREAD_DEG`]).
    pub max_spread_deg: f64,
    /// Largest mean free acceleration of a sensor during a held pose, m/s² (default
    /// [`DEFAULT_MAX_REST_ACC`]; `f64::INFINITY` disables the check).
    pub max_rest_acc: f64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            up: Vec3::z(),
            gravity_included: false,
            gravity: STANDARD_GRAVITY,
            acc_frame: AccFrame::Inertial,
            acc_offset: true,
            min_held_frames: DEFAULT_MIN_HELD_FRAMES,
            max_spread_deg: DEFAULT_MAX_SPREAD_DEG,
            max_rest_acc: DEFAULT_MAX_REST_ACC,
        }
    }
}

impl CalibrationOptions {
    /// Checks the options and returns them with `up` normalised.
    pub fn validated(&self) -> Result<Self> {
        let bad =
            |what: &str, msg: String| Err(RuntimeError::input(format!("options.{what}"), msg));
        let Some(up) = self
            .up
            .try_normalize(1e-9)
            .filter(|u| u.iter().all(|v| v.is_finite()))
        else {
            return bad(
                "up",
                format!(
                    "must be a finite non-zero vector, got {:?}",
                    self.up.as_slice()
                ),
            );
        };
        if !(self.gravity.is_finite() && self.gravity >= 0.0) {
            return bad(
                "gravity",
                format!("must be finite and ≥ 0 m/s², got {}", self.gravity),
            );
        }
        if self.min_held_frames == 0 {
            return bad("min_held_frames", "must be at least 1".into());
        }
        if !(self.max_spread_deg.is_finite() && self.max_spread_deg > 0.0) {
            return bad(
                "max_spread_deg",
                format!("must be finite and > 0, got {}", self.max_spread_deg),
            );
        }
        if self.max_rest_acc.is_nan() || self.max_rest_acc <= 0.0 {
            return bad(
                "max_rest_acc",
                format!("must be > 0, got {}", self.max_rest_acc),
            );
        }
        Ok(CalibrationOptions { up, ..*self })
    }

    /// The free acceleration of sensor `k` of `raw` in the inertial frame, m/s²: rotated to I
    /// if given in the sensor frame, minus `g·up` if gravity is included. `self.up` must be
    /// unit (see [`CalibrationOptions::validated`]).
    fn free_acc_inertial(&self, raw: &RawFrame, k: usize) -> Vec3 {
        let a = match self.acc_frame {
            AccFrame::Inertial => raw.acc[k],
            AccFrame::Sensor => raw.ori[k] * raw.acc[k],
        };
        if self.gravity_included {
            a - self.gravity * self.up
        } else {
            a
        }
    }
}

/// How the heading alignment `R_MI` (inertial → SMPL world) is found, for
/// [`Calibration::from_held_pose`]. ([`Calibration::from_tpose_npose`] finds it from the
/// poses themselves.)
#[derive(Clone, Copy, Debug)]
pub enum Heading<'a> {
    /// TransPose: in these frames, sensor `sensor` is held still with its axes on the SMPL
    /// axes (x = the subject's left, y = up, z = the direction the subject will face in the
    /// held pose); `R_MI = mean(R_IS)ᵀ`. The other sensors' readings are ignored.
    AlignedSensor {
        /// The frames of the aligned recording (at least `min_held_frames`).
        frames: &'a [RawFrame],
        /// The aligned sensor's index (default [`DEFAULT_ALIGN_SENSOR`]).
        sensor: usize,
    },
    /// The subject faces this direction during the held pose, inertial coordinates (made
    /// horizontal with `up`; must be within [`MAX_FACING_TILT_DEG`] of horizontal).
    Facing(Vec3),
    /// `R_MI` known by the caller (a rotation within [`UNIT_TOL`]).
    Known(Mat3),
}

/// A sensor calibration: heading alignment, sensor-to-bone offsets, acceleration offsets.
///
/// Apply it with [`Calibration::apply`]: `R_MB_k = R_MI R_IS_k R_SB_k`,
/// `a_M_k = R_MI a_free_I_k − offset_k` (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    r_mi: Mat3,
    r_sb: [Mat3; NUM_SENSORS],
    acc_offset: [Vec3; NUM_SENSORS],
    options: CalibrationOptions,
}

/// Chordal mean of sensor `k`'s orientations over `frames`, with the spread check.
fn mean_orientation(
    frames: &[RawFrame],
    k: usize,
    label: &str,
    opts: &CalibrationOptions,
) -> Result<Mat3> {
    let sum: Mat3 = frames.iter().map(|f| f.ori[k]).sum();
    let mean = project_so3(&sum);
    let (worst_t, worst) = frames
        .iter()
        .enumerate()
        .map(|(t, f)| (t, geodesic_angle(&mean, &f.ori[k]).to_degrees()))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    if worst > opts.max_spread_deg {
        return Err(RuntimeError::input(
            sensor_what(label, worst_t, k),
            format!(
                "orientation is {worst:.2}° from the sensor's mean over the {} held frames \
                 (limit max_spread_deg = {}°): hold the pose still",
                frames.len(),
                opts.max_spread_deg
            ),
        ));
    }
    Ok(mean)
}

fn check_count(frames: &[RawFrame], label: &str, opts: &CalibrationOptions) -> Result<()> {
    if frames.len() < opts.min_held_frames {
        return Err(RuntimeError::input(
            format!("{label} frames"),
            format!(
                "{} frames, need at least min_held_frames = {} (hold the pose ~3 s)",
                frames.len(),
                opts.min_held_frames
            ),
        ));
    }
    Ok(())
}

/// Per-sensor statistics of one held pose: mean orientation `R_IS` and mean free
/// acceleration in I.
struct HeldStats {
    frames: usize,
    ori_sum: [Mat3; NUM_SENSORS],
    mean_ori: [Mat3; NUM_SENSORS],
    mean_acc_i: [Vec3; NUM_SENSORS],
}

fn held_stats(frames: &[RawFrame], label: &str, opts: &CalibrationOptions) -> Result<HeldStats> {
    check_count(frames, label, opts)?;
    let mut mean_ori = [Mat3::identity(); NUM_SENSORS];
    let mut ori_sum = [Mat3::zeros(); NUM_SENSORS];
    let mut mean_acc_i = [Vec3::zeros(); NUM_SENSORS];
    let n = frames.len() as f64;
    for k in 0..NUM_SENSORS {
        mean_ori[k] = mean_orientation(frames, k, label, opts)?;
        ori_sum[k] = frames.iter().map(|f| f.ori[k]).sum();
        mean_acc_i[k] = frames
            .iter()
            .map(|f| opts.free_acc_inertial(f, k))
            .sum::<Vec3>()
            / n;
    }
    Ok(HeldStats {
        frames: frames.len(),
        ori_sum,
        mean_ori,
        mean_acc_i,
    })
}

/// `R_MI` with rows `(up × f, up, f)`, `f` the horizontal part of `facing`. `up` is unit.
fn r_mi_from_up_facing(up: &Vec3, facing: &Vec3, what: &str) -> Result<Mat3> {
    let norm = facing.norm();
    let h = facing - up * up.dot(facing);
    let tilt = if norm.is_finite() && norm > 0.0 {
        (up.dot(facing) / norm).clamp(-1.0, 1.0).asin().to_degrees()
    } else {
        f64::NAN
    };
    let Some(f) = h
        .try_normalize(1e-9)
        .filter(|_| tilt.abs() <= MAX_FACING_TILT_DEG)
    else {
        return Err(RuntimeError::input(
            what,
            format!(
                "facing direction {:?} is {tilt:.1}° from the horizontal plane of up = {:?} \
                 (limit {MAX_FACING_TILT_DEG}°): check `up` and the facing",
                facing.as_slice(),
                up.as_slice()
            ),
        ));
    };
    let x = up.cross(&f);
    Ok(Mat3::from_rows(&[
        x.transpose(),
        up.transpose(),
        f.transpose(),
    ]))
}

impl Calibration {
    /// Calibrates from one held pose (`held`, at least `min_held_frames` frames of the subject
    /// holding `pose`) with the heading from `heading`.
    ///
    /// Errors (with the recording, frame and sensor): invalid options, too few frames, a
    /// sensor moving more than `max_spread_deg`, a mean free acceleration above
    /// `max_rest_acc`, an aligned sensor index ≥ 6, a facing that is not horizontal, a
    /// `Known` matrix that is not a rotation.
    pub fn from_held_pose(
        heading: Heading<'_>,
        held: &[RawFrame],
        pose: HeldPose,
        opts: &CalibrationOptions,
    ) -> Result<Self> {
        let opts = opts.validated()?;
        let r_mi = match heading {
            Heading::AlignedSensor { frames, sensor } => {
                if sensor >= NUM_SENSORS {
                    return Err(RuntimeError::input(
                        "heading.sensor",
                        format!("sensor index {sensor} out of range 0..{NUM_SENSORS}"),
                    ));
                }
                check_count(frames, "align", &opts)?;
                mean_orientation(frames, sensor, "align", &opts)?.transpose()
            }
            Heading::Facing(f) => r_mi_from_up_facing(&opts.up, &f, "heading.facing")?,
            Heading::Known(r) => {
                if r.iter().any(|v| !v.is_finite()) || !is_rotation(&r, UNIT_TOL) {
                    return Err(RuntimeError::input(
                        "heading.known",
                        format!(
                            "R_MI is not a rotation within {UNIT_TOL}: {:?}",
                            r.as_slice()
                        ),
                    ));
                }
                project_so3(&r)
            }
        };
        let stats = held_stats(held, pose.name(), &opts)?;
        Self::from_stats(r_mi, &[(pose, stats)], opts)
    }

    /// Calibrates from a held T-pose followed by a held N-pose, facing the same way, with the
    /// heading found from the forearms' turn between the two poses and `up` (module doc). The
    /// offsets and acceleration offsets average both poses.
    ///
    /// Errors as [`Calibration::from_held_pose`], and when a forearm's turn between the poses
    /// differs from the expected ~92° by more than [`MAX_SWING_ERROR_DEG`], or its axis is more
    /// than that angle from the common horizontal facing.
    pub fn from_tpose_npose(
        tpose: &[RawFrame],
        npose: &[RawFrame],
        opts: &CalibrationOptions,
    ) -> Result<Self> {
        let opts = opts.validated()?;
        let t = held_stats(tpose, HeldPose::TPose.name(), &opts)?;
        let n = held_stats(npose, HeldPose::NPose.name(), &opts)?;
        let bones_n = HeldPose::NPose.bone_rotations();
        // Per forearm: the turn in I is R_IM Rz(θ_k) R_MI, whose axis-angle is θ_k · f_I.
        let mut facing = [Vec3::zeros(); 2];
        let mut expected = [0.0; 2];
        for k in 0..2 {
            let theta = matrix_to_axis_angle(&bones_n[k]).z;
            expected[k] = theta.abs().to_degrees();
            let aa = matrix_to_axis_angle(&(n.mean_ori[k] * t.mean_ori[k].transpose()));
            let angle = aa.norm().to_degrees();
            let err = (angle - expected[k]).abs();
            if err.is_nan() || err > MAX_SWING_ERROR_DEG {
                return Err(RuntimeError::input(
                    format!("tpose/npose sensor {k} ({})", SENSOR_NAMES[k]),
                    format!(
                        "the forearm turned by {angle:.1}° between the T-pose and the N-pose, \
                         expected {:.1}° ± {MAX_SWING_ERROR_DEG}°: arms straight out to the \
                         sides, then straight down with palms facing the thighs",
                        expected[k]
                    ),
                ));
            }
            facing[k] = aa * theta.signum() / aa.norm();
        }
        let r_mi = r_mi_from_up_facing(&opts.up, &(facing[0] + facing[1]), "tpose/npose facing")?;
        let f_common = r_mi.row(2).transpose();
        for k in 0..2 {
            let off = facing[k].angle(&f_common).to_degrees();
            if off.is_nan() || off > MAX_SWING_ERROR_DEG {
                return Err(RuntimeError::input(
                    format!("tpose/npose sensor {k} ({})", SENSOR_NAMES[k]),
                    format!(
                        "the forearm turned about an axis {off:.1}° from the common facing \
                         direction (limit {MAX_SWING_ERROR_DEG}°): keep the arm in the body's \
                         side plane, palms down then facing the thighs; check `up`"
                    ),
                ));
            }
        }
        Self::from_stats(r_mi, &[(HeldPose::TPose, t), (HeldPose::NPose, n)], opts)
    }

    fn from_stats(
        r_mi: Mat3,
        poses: &[(HeldPose, HeldStats)],
        opts: CalibrationOptions,
    ) -> Result<Self> {
        let mut r_sb = [Mat3::identity(); NUM_SENSORS];
        let mut acc_offset = [Vec3::zeros(); NUM_SENSORS];
        for k in 0..NUM_SENSORS {
            // Σ_t R_SB_t = Σ_pose (Σ_t R_IS_t)ᵀ R_MIᵀ R_MB_pose.
            let mut sum = Mat3::zeros();
            let mut acc = Vec3::zeros();
            let mut frames = 0usize;
            for (pose, s) in poses {
                sum += s.ori_sum[k].transpose() * r_mi.transpose() * pose.bone_rotations()[k];
                let mean_m = r_mi * s.mean_acc_i[k];
                if mean_m.norm() > opts.max_rest_acc {
                    return Err(RuntimeError::input(
                        format!("{} frames, sensor {k} ({})", pose.name(), SENSOR_NAMES[k]),
                        format!(
                            "mean free acceleration during the held pose is {:.2} m/s² \
                             (limit max_rest_acc = {} m/s²): hold still, and check \
                             `gravity_included` (now {}), `up` (now {:?}) and `acc_frame`",
                            mean_m.norm(),
                            opts.max_rest_acc,
                            opts.gravity_included,
                            opts.up.as_slice()
                        ),
                    ));
                }
                acc += mean_m * s.frames as f64;
                frames += s.frames;
            }
            r_sb[k] = project_so3(&sum);
            if opts.acc_offset {
                acc_offset[k] = acc / frames as f64;
            }
        }
        Ok(Calibration {
            r_mi,
            r_sb,
            acc_offset,
            options: opts,
        })
    }

    /// A calibration from its parts (e.g. stored from an earlier session): `r_mi` inertial →
    /// SMPL world, `r_sb[6]` sensor → bone, `acc_offset[6]` m/s² in the SMPL world frame.
    /// Identity rotations and zero offsets with default options pass virtual (already
    /// calibrated) sensors through unchanged. Errors on non-rotations or non-finite values.
    pub fn from_parts(
        r_mi: Mat3,
        r_sb: [Mat3; NUM_SENSORS],
        acc_offset: [Vec3; NUM_SENSORS],
        opts: &CalibrationOptions,
    ) -> Result<Self> {
        let opts = opts.validated()?;
        let rot = |what: String, r: &Mat3| {
            if r.iter().all(|v| v.is_finite()) && is_rotation(r, UNIT_TOL) {
                Ok(project_so3(r))
            } else {
                Err(RuntimeError::input(
                    what,
                    format!("not a rotation within {UNIT_TOL}: {:?}", r.as_slice()),
                ))
            }
        };
        let r_mi = rot("r_mi".into(), &r_mi)?;
        let mut out_sb = r_sb;
        for k in 0..NUM_SENSORS {
            out_sb[k] = rot(format!("r_sb sensor {k} ({})", SENSOR_NAMES[k]), &r_sb[k])?;
            if acc_offset[k].iter().any(|v| !v.is_finite()) {
                return Err(RuntimeError::input(
                    format!("acc_offset sensor {k} ({})", SENSOR_NAMES[k]),
                    "not finite",
                ));
            }
        }
        Ok(Calibration {
            r_mi,
            r_sb: out_sb,
            acc_offset,
            options: opts,
        })
    }

    /// The heading alignment `R_MI`, inertial → SMPL world.
    pub fn r_mi(&self) -> &Mat3 {
        &self.r_mi
    }

    /// The sensor-to-bone offsets `R_SB_k`, `[6]` (bone frame → sensor frame: `R_MB = R_MS
    /// R_SB`).
    pub fn r_sb(&self) -> &[Mat3; NUM_SENSORS] {
        &self.r_sb
    }

    /// The acceleration offsets, `[6]`, SMPL world frame, m/s² (zeros when `acc_offset` is
    /// off).
    pub fn acc_offset(&self) -> &[Vec3; NUM_SENSORS] {
        &self.acc_offset
    }

    /// The options used (with `up` normalised).
    pub fn options(&self) -> &CalibrationOptions {
        &self.options
    }

    /// One raw frame to calibrated sensors: bone global rotations `R_MB_k = R_MI R_IS_k
    /// R_SB_k` (`[6]`, SMPL world frame) and free accelerations `R_MI a_free_I_k − offset_k`
    /// (`[6]`, SMPL world frame, m/s²), as `aagc_body::normalize::normalize_frame` takes them.
    pub fn apply(&self, raw: &RawFrame) -> ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]) {
        let ori = std::array::from_fn(|k| self.r_mi * raw.ori[k] * self.r_sb[k]);
        let acc = std::array::from_fn(|k| {
            self.r_mi * self.options.free_acc_inertial(raw, k) - self.acc_offset[k]
        });
        (ori, acc)
    }

    /// [`Calibration::apply`] over a recording sampled at `fps`, as an [`Imu`] (`[T][6]`).
    pub fn apply_all(&self, frames: &[RawFrame], fps: f64) -> Imu {
        let (ori, acc) = frames.iter().map(|f| self.apply(f)).unzip();
        Imu { fps, ori, acc }
    }
}

/// Most frames one recording of a [`Recorder`] (alignment, T-pose or N-pose) holds: ten
/// minutes at 60 Hz, which bounds its memory (about 15 MB).
pub const MAX_CALIBRATION_FRAMES: usize = 36_000;

/// The recordings a [`Recorder`] keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recording {
    /// The aligned-sensor frames of [`HeadingMethod::AlignedSensor`].
    Alignment,
    /// The subject holding a pose.
    Held(HeldPose),
}

impl Recording {
    /// `"alignment"`, `"T-pose"` or `"N-pose"`.
    pub fn name(self) -> &'static str {
        match self {
            Recording::Alignment => "alignment",
            Recording::Held(p) => p.name(),
        }
    }
}

/// How [`Recorder::finish`] finds the heading alignment `R_MI`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HeadingMethod {
    /// [`Heading::AlignedSensor`] with the [`Recording::Alignment`] frames and one held pose.
    AlignedSensor {
        /// The aligned sensor's index 0..5 ([`DEFAULT_ALIGN_SENSOR`] in TransPose).
        sensor: usize,
    },
    /// [`Heading::Facing`] (inertial coordinates) with one held pose.
    Facing(Vec3),
    /// [`Heading::Known`] with one held pose.
    Known(Mat3),
    /// [`Calibration::from_tpose_npose`]: a held T-pose and a held N-pose, facing the same way.
    TPoseNPose,
}

/// A calibration being recorded frame by frame, then finished: the state a live capture
/// needs (and what the C ABI's `AagcCalibration` handle holds).
///
/// Frames are added per recording ([`Recording`]): an optional aligned-sensor recording and
/// held T-pose and/or N-pose frames. [`Recorder::finish`] computes the [`Calibration`] with a
/// [`HeadingMethod`] and frees the recordings; a finished recorder accepts no more frames.
///
/// # Errors
/// [`RuntimeError::State`] for a call in the wrong order (frames after finishing, finishing
/// twice or without the frames a method needs, frames of both poses for a one-pose method, the
/// calibration of an unfinished recorder); [`RuntimeError::Capacity`] past
/// [`MAX_CALIBRATION_FRAMES`]; [`RuntimeError::Input`] for bad frames or a calibration that
/// fails its checks (the recording is kept then: add frames or try another method).
#[derive(Clone, Debug)]
pub struct Recorder {
    opts: CalibrationOptions,
    align: Vec<RawFrame>,
    /// Held frames per pose (T-pose, N-pose).
    held: [Vec<RawFrame>; 2],
    done: Option<Calibration>,
}

fn held_index(p: HeldPose) -> usize {
    match p {
        HeldPose::TPose => 0,
        HeldPose::NPose => 1,
    }
}

impl Recorder {
    /// An empty recording with validated options.
    pub fn new(opts: &CalibrationOptions) -> Result<Self> {
        Ok(Recorder {
            opts: opts.validated()?,
            align: Vec::new(),
            held: [Vec::new(), Vec::new()],
            done: None,
        })
    }

    /// A finished recorder holding `calibration` (e.g. one restored with
    /// [`Calibration::from_parts`]).
    pub fn finished(calibration: Calibration) -> Self {
        Recorder {
            opts: *calibration.options(),
            align: Vec::new(),
            held: [Vec::new(), Vec::new()],
            done: Some(calibration),
        }
    }

    fn frames_of(&mut self, rec: Recording) -> &mut Vec<RawFrame> {
        match rec {
            Recording::Alignment => &mut self.align,
            Recording::Held(p) => &mut self.held[held_index(p)],
        }
    }

    /// Frames in a recording so far (0 once finished).
    pub fn frames(&self, rec: Recording) -> usize {
        match rec {
            Recording::Alignment => self.align.len(),
            Recording::Held(p) => self.held[held_index(p)].len(),
        }
    }

    /// Appends one raw frame (`R_IS_k` sensor → inertial, accelerations as the options say) to
    /// a recording; checked as [`RawFrame::from_matrices`] (its index in the recording names it
    /// in errors). For [`Recording::Alignment`] only the aligned sensor's orientation is used,
    /// but every value must be valid.
    pub fn add_frame(
        &mut self,
        rec: Recording,
        ori: &[Mat3; NUM_SENSORS],
        acc: &[Vec3; NUM_SENSORS],
    ) -> Result<()> {
        if self.done.is_some() {
            return Err(RuntimeError::state(
                "the calibration is finished: frames can no longer be added (start a new one)",
            ));
        }
        let frames = self.frames_of(rec);
        if frames.len() >= MAX_CALIBRATION_FRAMES {
            return Err(RuntimeError::Capacity {
                what: format!("the {} recording", rec.name()),
                msg: format!("already holds the most frames, {MAX_CALIBRATION_FRAMES}"),
            });
        }
        let frame = RawFrame::from_matrices(frames.len(), *ori, *acc)?;
        frames.push(frame);
        Ok(())
    }

    /// Whether [`Recorder::finish`] has succeeded.
    pub fn is_finished(&self) -> bool {
        self.done.is_some()
    }

    /// The finished calibration, or [`RuntimeError::State`] before [`Recorder::finish`].
    pub fn calibration(&self) -> Result<&Calibration> {
        self.done.as_ref().ok_or_else(|| {
            RuntimeError::state(
                "the calibration is not finished: finish it with a heading method first",
            )
        })
    }

    /// The one held pose a one-pose method uses.
    fn one_pose(&self) -> Result<(&[RawFrame], HeldPose)> {
        let [t, n] = &self.held;
        match (t.is_empty(), n.is_empty()) {
            (false, true) => Ok((t, HeldPose::TPose)),
            (true, false) => Ok((n, HeldPose::NPose)),
            (true, true) => Err(RuntimeError::state(
                "no held frames: add frames of the held pose first",
            )),
            (false, false) => Err(RuntimeError::state(
                "held frames of both the T-pose and the N-pose were added; this heading method \
                 uses one pose (the T-pose + N-pose method uses both)",
            )),
        }
    }

    /// Computes the calibration from the recorded frames with `method` and keeps it; the
    /// recordings are freed. On error nothing changes.
    pub fn finish(&mut self, method: HeadingMethod) -> Result<&Calibration> {
        if self.done.is_some() {
            return Err(RuntimeError::state("the calibration is already finished"));
        }
        let heading = match method {
            HeadingMethod::TPoseNPose => None,
            HeadingMethod::AlignedSensor { sensor } => {
                if self.align.is_empty() {
                    return Err(RuntimeError::state(
                        "no alignment frames: add the aligned-sensor recording first",
                    ));
                }
                Some(Heading::AlignedSensor {
                    frames: &self.align,
                    sensor,
                })
            }
            HeadingMethod::Facing(f) => Some(Heading::Facing(f)),
            HeadingMethod::Known(r) => Some(Heading::Known(r)),
        };
        let cal = match heading {
            Some(heading) => {
                let (frames, pose) = self.one_pose()?;
                Calibration::from_held_pose(heading, frames, pose, &self.opts)?
            }
            None => {
                let [t, n] = &self.held;
                if t.is_empty() || n.is_empty() {
                    return Err(RuntimeError::state(format!(
                        "the T-pose + N-pose method needs frames of both poses; have {} T-pose \
                         and {} N-pose frames",
                        t.len(),
                        n.len()
                    )));
                }
                Calibration::from_tpose_npose(t, n, &self.opts)?
            }
        };
        self.align = Vec::new();
        self.held = [Vec::new(), Vec::new()];
        Ok(self.done.insert(cal))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::Motion;
    use aagc_body::fk::Pose;
    use aagc_body::graph::NUM_NODES;
    use aagc_body::imu::{DEFAULT_SMOOTHING, synthesize};
    use aagc_body::normalize::{INPUT_FEATURES, mat_from_row_major, network_input};
    use aagc_body::rotation::{axis_angle_to_matrix, matrix_to_quat_wxyz};
    use aagc_body::sensors::{PELVIS_SENSOR, SENSOR_NODES};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The acceptance: calibrated vs perfectly mounted network input, degrees.
    const ACCEPT_ANGLE_DEG: f64 = 0.5;
    /// Acceleration tolerance with noisy calibration data, relative part (≈ sin 0.5°: an
    /// orientation error of the acceptance size turns an acceleration by that fraction).
    const NOISY_ACC_REL: f64 = 0.0088;
    /// Acceleration tolerance with noisy calibration data, absolute part, m/s² (the held
    /// frames carry ±0.05 m/s² noise; its mean over 60 frames is far smaller).
    const NOISY_ACC_ABS: f64 = 0.05;
    /// Noise-free calibration: only the f32 rounding of the network input remains, degrees.
    const EXACT_ANGLE_DEG: f64 = 1e-3;
    /// Noise-free calibration, acceleration, m/s² (f32 rounding of values up to ~100 m/s²).
    const EXACT_ACC_TOL: f64 = 1e-4;
    /// Static gravity removal, m/s² (f64 rounding of 9.81 m/s² rotated).
    const GRAVITY_TOL: f64 = 1e-9;
    /// Held frames per pose in the synthetic recordings.
    const HELD_FRAMES: usize = 60;
    /// Jitter of held frames (orientation, degrees; acceleration, m/s² per axis).
    const JITTER_DEG: f64 = 1.0;
    const JITTER_ACC: f64 = 0.05;

    fn random_rotation(rng: &mut ChaCha8Rng) -> Mat3 {
        loop {
            let q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (0.1..=1.0).contains(&n) {
                return quat_wxyz_to_matrix(q);
            }
        }
    }

    fn small_rotation(rng: &mut ChaCha8Rng, max_deg: f64) -> Mat3 {
        let axis = random_rotation(rng) * Vec3::x();
        axis_angle_to_matrix(axis * rng.random_range(0.0..=max_deg).to_radians())
    }

    /// A moving motion: every joint swings about a random axis (< 0.8 rad, < 1.5 Hz), the
    /// pelvis turns about the vertical and wanders.
    fn test_motion(rng: &mut ChaCha8Rng, frames: usize) -> Motion {
        let fps = 60.0;
        let params: Vec<(Vec3, f64, f64, f64)> = (0..24)
            .map(|_| {
                (
                    random_rotation(rng) * Vec3::x(),
                    rng.random_range(0.0..0.8),
                    rng.random_range(0.2..1.5),
                    rng.random_range(0.0..6.3),
                )
            })
            .collect();
        let turn = rng.random_range(-1.5..1.5);
        let drift = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.2..0.2),
            rng.random_range(-1.0..1.0),
        );
        let local: Vec<Pose> = (0..frames)
            .map(|t| {
                let tt = t as f64 / fps;
                std::array::from_fn(|j| {
                    let (a, amp, f, ph) = params[j];
                    let swing =
                        axis_angle_to_matrix(a * amp * (std::f64::consts::TAU * f * tt + ph).sin());
                    if j == 0 {
                        axis_rotation(Axis::Y, turn * tt) * swing
                    } else {
                        swing
                    }
                })
            })
            .collect();
        let pelvis = (0..frames)
            .map(|t| Vec3::new(0.0, 0.9, 0.0) + drift * (0.9 * t as f64 / fps).sin())
            .collect();
        Motion::from_local(fps, Skeleton::smpl(Body::Neutral), pelvis, &local)
    }

    /// The true (unknown to calibration) sensor setup.
    struct Rig {
        /// SMPL world → inertial.
        r_im: Mat3,
        /// Sensor → bone mounting of each sensor.
        r_sb: [Mat3; NUM_SENSORS],
        /// Constant inertial-frame acceleration bias of each sensor, m/s².
        bias_i: [Vec3; NUM_SENSORS],
        gravity_included: bool,
        acc_frame: AccFrame,
        /// State `up` as the default (+Z) instead of the true inertial up (the two are equal
        /// for the ENU-style rigs that set this).
        default_up: bool,
    }

    impl Rig {
        fn random(
            rng: &mut ChaCha8Rng,
            r_im: Mat3,
            gravity_included: bool,
            acc_frame: AccFrame,
        ) -> Self {
            Rig {
                r_im,
                r_sb: std::array::from_fn(|_| random_rotation(rng)),
                bias_i: std::array::from_fn(|_| Vec3::from_fn(|_, _| rng.random_range(-0.3..0.3))),
                gravity_included,
                acc_frame,
                default_up: false,
            }
        }

        fn up_i(&self) -> Vec3 {
            self.r_im * Vec3::y()
        }

        fn options(&self) -> CalibrationOptions {
            CalibrationOptions {
                up: if self.default_up {
                    CalibrationOptions::default().up
                } else {
                    self.up_i()
                },
                gravity_included: self.gravity_included,
                acc_frame: self.acc_frame,
                ..CalibrationOptions::default()
            }
        }

        /// What the real sensors report when the bones are at `r_mb` with free acceleration
        /// `a_m` (SMPL world frame).
        fn raw(&self, r_mb: &[Mat3; NUM_SENSORS], a_m: &[Vec3; NUM_SENSORS]) -> RawFrame {
            let ori: [Mat3; NUM_SENSORS] =
                std::array::from_fn(|k| self.r_im * r_mb[k] * self.r_sb[k].transpose());
            let acc = std::array::from_fn(|k| {
                let mut a = self.r_im * a_m[k] + self.bias_i[k];
                if self.gravity_included {
                    a += STANDARD_GRAVITY * self.up_i();
                }
                match self.acc_frame {
                    AccFrame::Inertial => a,
                    AccFrame::Sensor => ori[k].transpose() * a,
                }
            });
            RawFrame::from_matrices(0, ori, acc).unwrap()
        }

        fn held(&self, pose: HeldPose, jitter: bool, rng: &mut ChaCha8Rng) -> Vec<RawFrame> {
            let bones = pose.bone_rotations();
            (0..HELD_FRAMES)
                .map(|_| {
                    let (r, a) = if jitter {
                        (
                            std::array::from_fn(|k| bones[k] * small_rotation(rng, JITTER_DEG)),
                            std::array::from_fn(|_| {
                                Vec3::from_fn(|_, _| rng.random_range(-JITTER_ACC..JITTER_ACC))
                            }),
                        )
                    } else {
                        (bones, [Vec3::zeros(); NUM_SENSORS])
                    };
                    self.raw(&r, &a)
                })
                .collect()
        }

        /// Sensor `sensor` held with its axes on the SMPL axes (`R_IS = R_IM`); the others
        /// lie around anyhow.
        fn aligned(&self, sensor: usize, jitter: bool, rng: &mut ChaCha8Rng) -> Vec<RawFrame> {
            (0..HELD_FRAMES)
                .map(|_| {
                    let ori: [Mat3; NUM_SENSORS] = std::array::from_fn(|k| {
                        if k != sensor {
                            random_rotation(rng)
                        } else if jitter {
                            self.r_im * small_rotation(rng, JITTER_DEG)
                        } else {
                            self.r_im
                        }
                    });
                    RawFrame::from_matrices(0, ori, [Vec3::zeros(); NUM_SENSORS]).unwrap()
                })
                .collect()
        }
    }

    #[derive(Clone, Copy, Debug)]
    enum Method {
        AlignedT,
        AlignedN,
        FacingT,
        TThenN,
    }
    const METHODS: [Method; 4] = [
        Method::AlignedT,
        Method::AlignedN,
        Method::FacingT,
        Method::TThenN,
    ];

    fn calibrate(rig: &Rig, method: Method, jitter: bool, rng: &mut ChaCha8Rng) -> Calibration {
        let opts = rig.options();
        let sensor = rng.random_range(0..NUM_SENSORS);
        match method {
            Method::AlignedT | Method::AlignedN => {
                let pose = if matches!(method, Method::AlignedT) {
                    HeldPose::TPose
                } else {
                    HeldPose::NPose
                };
                let frames = rig.aligned(sensor, jitter, rng);
                let held = rig.held(pose, jitter, rng);
                Calibration::from_held_pose(
                    Heading::AlignedSensor {
                        frames: &frames,
                        sensor,
                    },
                    &held,
                    pose,
                    &opts,
                )
            }
            Method::FacingT => {
                let held = rig.held(HeldPose::TPose, jitter, rng);
                // The stated facing need not be unit or exactly horizontal.
                let facing = 2.5 * (rig.r_im * Vec3::z()) + 0.1 * rig.up_i();
                Calibration::from_held_pose(Heading::Facing(facing), &held, HeldPose::TPose, &opts)
            }
            Method::TThenN => {
                let t = rig.held(HeldPose::TPose, jitter, rng);
                let n = rig.held(HeldPose::NPose, jitter, rng);
                Calibration::from_tpose_npose(&t, &n, &opts)
            }
        }
        .unwrap_or_else(|e| panic!("{method:?}: {e}"))
    }

    /// Largest differences between the ideal and the calibrated IMUs.
    struct Diff {
        /// Network input, node rotations (geodesic), degrees.
        angle_deg: f64,
        /// Network input, accelerations, m/s².
        acc_err: f64,
        /// Network input, acceleration error minus its tolerance, m/s² (≤ 0 passes).
        acc_excess: f64,
        /// Global sensor orientations (`R_MB_k` before normalisation), degrees.
        global_deg: f64,
    }

    fn compare(ideal: &Imu, cal: &Imu, acc_rel: f64, acc_abs: f64) -> Diff {
        let (xi, xc) = (network_input(ideal), network_input(cal));
        let mut d = Diff {
            angle_deg: 0.0,
            acc_err: 0.0,
            acc_excess: f64::NEG_INFINITY,
            global_deg: 0.0,
        };
        for t in 0..ideal.frames() {
            for &node in &SENSOR_NODES {
                let b = (t * NUM_NODES + node) * INPUT_FEATURES;
                let ang = geodesic_angle(
                    &mat_from_row_major(&xi[b..b + 9]),
                    &mat_from_row_major(&xc[b..b + 9]),
                );
                d.angle_deg = d.angle_deg.max(ang.to_degrees());
                let ai = Vec3::from_fn(|i, _| f64::from(xi[b + 9 + i]));
                let ac = Vec3::from_fn(|i, _| f64::from(xc[b + 9 + i]));
                let err = (ai - ac).norm();
                d.acc_err = d.acc_err.max(err);
                d.acc_excess = d.acc_excess.max(err - (acc_rel * ai.norm() + acc_abs));
            }
            for k in 0..NUM_SENSORS {
                d.global_deg = d
                    .global_deg
                    .max(geodesic_angle(&ideal.ori[t][k], &cal.ori[t][k]).to_degrees());
            }
        }
        d
    }

    /// One acceptance case: random mounting, random heading (and inertial up), a moving
    /// motion, calibration by `method`; returns the differences of the network inputs.
    fn acceptance_case(seed: u64, method: Method, jitter: bool, z_up: bool) -> Diff {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let motion = test_motion(&mut rng, 120);
        let ideal = synthesize(&motion, DEFAULT_SMOOTHING);
        let r_im = if z_up {
            // ENU-style inertial frame (+Z up), random heading about it: SMPL +Y → inertial +Z.
            let c = Mat3::from_columns(&[-Vec3::x(), Vec3::z(), Vec3::y()]);
            axis_rotation(Axis::Z, rng.random_range(-3.2..3.2)) * c
        } else {
            random_rotation(&mut rng)
        };
        let gravity = rng.random_bool(0.5);
        let acc_frame = if rng.random_bool(0.5) {
            AccFrame::Sensor
        } else {
            AccFrame::Inertial
        };
        let mut rig = Rig::random(&mut rng, r_im, gravity, acc_frame);
        rig.default_up = z_up;
        let cal = calibrate(&rig, method, jitter, &mut rng);
        let raw: Vec<RawFrame> = ideal
            .ori
            .iter()
            .zip(&ideal.acc)
            .map(|(r, a)| rig.raw(r, a))
            .collect();
        let calibrated = cal.apply_all(&raw, ideal.fps);
        let (rel, abs) = if jitter {
            (NOISY_ACC_REL, NOISY_ACC_ABS)
        } else {
            (0.0, EXACT_ACC_TOL)
        };
        compare(&ideal, &calibrated, rel, abs)
    }

    /// Acceptance (issue 5): sensors with random mounting rotations and a random heading,
    /// calibrated from a synthetic T-pose (and N-pose) held with 1° jitter, give the same
    /// network input as perfectly mounted sensors within 0.5°. Prints the worst case per
    /// method (`--nocapture`).
    #[test]
    fn calibrated_sensors_match_perfect_mounting() {
        for method in METHODS {
            for z_up in [false, true] {
                let (mut ang, mut glob, mut acc, mut excess) =
                    (0.0f64, 0.0f64, 0.0f64, f64::NEG_INFINITY);
                for seed in 0..12 {
                    let d = acceptance_case(seed, method, true, z_up);
                    ang = ang.max(d.angle_deg);
                    glob = glob.max(d.global_deg);
                    acc = acc.max(d.acc_err);
                    excess = excess.max(d.acc_excess);
                }
                eprintln!(
                    "{method:?} (z_up {z_up}), jitter {JITTER_DEG}°: network input max angle \
                     {ang:.4}°, global {glob:.4}°, max acc err {acc:.4} m/s²"
                );
                assert!(ang <= ACCEPT_ANGLE_DEG, "{method:?}: {ang}°");
                assert!(glob <= ACCEPT_ANGLE_DEG, "{method:?}: global {glob}°");
                assert!(
                    excess <= 0.0,
                    "{method:?}: acc error exceeds tolerance by {excess}"
                );
                let (mut ang0, mut acc0) = (0.0f64, 0.0f64);
                for seed in 0..12 {
                    let d = acceptance_case(seed, method, false, z_up);
                    ang0 = ang0.max(d.angle_deg.max(d.global_deg));
                    acc0 = acc0.max(d.acc_err);
                }
                eprintln!(
                    "{method:?} (z_up {z_up}), noise-free: max angle {ang0:.2e}°, max acc err \
                     {acc0:.2e} m/s²"
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]

        /// Noise-free calibration data reproduce the perfectly mounted input exactly (up to
        /// the f32 rounding of the network input), for every method and random setup.
        #[test]
        fn noise_free_calibration_is_exact(seed in any::<u64>(), m in 0usize..4, z_up in any::<bool>()) {
            let d = acceptance_case(seed, METHODS[m], false, z_up);
            prop_assert!(d.angle_deg <= EXACT_ANGLE_DEG, "{:?}: {}°", METHODS[m], d.angle_deg);
            prop_assert!(d.global_deg <= EXACT_ANGLE_DEG, "{:?}: global {}°", METHODS[m], d.global_deg);
            prop_assert!(d.acc_excess <= 0.0, "{:?}: acc err {}", METHODS[m], d.acc_err);
        }
    }

    /// A wrong heading must be visible in the network input: calibrating with the facing
    /// rotated by 30° about up changes it by far more than the acceptance (so the
    /// acceptance test can fail).
    #[test]
    fn wrong_heading_is_detected_by_the_comparison() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let motion = test_motion(&mut rng, 120);
        let ideal = synthesize(&motion, DEFAULT_SMOOTHING);
        let r_im = random_rotation(&mut rng);
        let rig = Rig::random(&mut rng, r_im, true, AccFrame::Inertial);
        let held = rig.held(HeldPose::TPose, false, &mut rng);
        let wrong = axis_angle_to_matrix(rig.up_i() * 30f64.to_radians()) * (rig.r_im * Vec3::z());
        let cal = Calibration::from_held_pose(
            Heading::Facing(wrong),
            &held,
            HeldPose::TPose,
            &rig.options(),
        )
        .unwrap();
        let raw: Vec<RawFrame> = ideal
            .ori
            .iter()
            .zip(&ideal.acc)
            .map(|(r, a)| rig.raw(r, a))
            .collect();
        let d = compare(&ideal, &cal.apply_all(&raw, 60.0), 0.0, EXACT_ACC_TOL);
        eprintln!(
            "30° heading error: network input max angle {:.2}°",
            d.angle_deg
        );
        assert!(d.angle_deg > 10.0 * ACCEPT_ANGLE_DEG, "{}", d.angle_deg);
    }

    /// The N-pose bone rotations, checked against their definition: about +Z, the rest
    /// forearm then points straight down, palms (rest −Y) face the body (−X for the left arm,
    /// +X for the right), and the angles are about ∓90°.
    #[test]
    fn npose_bones_hang_the_forearms_down() {
        const DIR_TOL: f64 = 1e-12;
        const NEAR_90_DEG: f64 = 5.0;
        let rest = Skeleton::smpl(Body::Neutral).rest_joints;
        let bones = HeldPose::NPose.bone_rotations();
        for (k, wrist, sign) in [(0usize, 20usize, -1.0), (1, 21, 1.0)] {
            let d = bones[k] * (rest[wrist] - rest[SENSOR_JOINTS[k]]);
            let horizontal = Vec3::new(d.x, 0.0, 0.0).norm();
            assert!(horizontal < DIR_TOL && d.y < 0.0, "sensor {k}: {d:?}");
            let aa = matrix_to_axis_angle(&bones[k]);
            assert!(aa.x.abs() < DIR_TOL && aa.y.abs() < DIR_TOL, "{aa:?}");
            assert!(
                (aa.z.to_degrees() - sign * 90.0).abs() < NEAR_90_DEG,
                "{aa:?}"
            );
            let palm = bones[k] * -Vec3::y();
            assert!((palm - Vec3::new(sign, 0.0, 0.0)).norm() < 0.1, "{palm:?}");
        }
        for k in 2..NUM_SENSORS {
            assert_eq!(bones[k], Mat3::identity());
        }
        assert_eq!(
            HeldPose::TPose.bone_rotations(),
            [Mat3::identity(); NUM_SENSORS]
        );
    }

    /// Gravity removal: a static sensor whose acceleration contains gravity gives zero free
    /// acceleration, given in the inertial frame or in the sensor frame, for every stated up
    /// convention (ENU +Z, NED −Z, Y-up) — with the acceleration offset off, so it is the
    /// gravity term that cancels.
    #[test]
    fn gravity_is_removed_from_static_sensors() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for up in [Vec3::z(), -Vec3::z(), Vec3::y(), Vec3::new(0.3, -0.2, 0.9)] {
            for acc_frame in [AccFrame::Inertial, AccFrame::Sensor] {
                let opts = CalibrationOptions {
                    up,
                    gravity_included: true,
                    acc_frame,
                    acc_offset: false,
                    ..CalibrationOptions::default()
                };
                let cal = Calibration::from_parts(
                    Mat3::identity(),
                    [Mat3::identity(); 6],
                    [Vec3::zeros(); 6],
                    &opts,
                )
                .unwrap();
                let ori: [Mat3; 6] = std::array::from_fn(|_| random_rotation(&mut rng));
                let g_i = STANDARD_GRAVITY * up.normalize();
                let acc = std::array::from_fn(|k| match acc_frame {
                    AccFrame::Inertial => g_i,
                    AccFrame::Sensor => ori[k].transpose() * g_i,
                });
                let (_, free) = cal.apply(&RawFrame::from_matrices(0, ori, acc).unwrap());
                for a in free {
                    assert!(a.norm() < GRAVITY_TOL, "up {up:?} {acc_frame:?}: {a:?}");
                }
            }
        }
    }

    /// The acceleration offset removes a constant inertial bias; without it the bias stays.
    #[test]
    fn acc_offset_removes_constant_bias() {
        const BIAS_TOL: f64 = 1e-9;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let r_im = random_rotation(&mut rng);
        let rig = Rig::random(&mut rng, r_im, false, AccFrame::Inertial);
        let held = rig.held(HeldPose::TPose, false, &mut rng);
        let a_m: [Vec3; 6] = std::array::from_fn(|k| Vec3::new(k as f64, 1.0, -2.0));
        let frame = rig.raw(&HeldPose::TPose.bone_rotations(), &a_m);
        for acc_offset in [true, false] {
            let opts = CalibrationOptions {
                acc_offset,
                ..rig.options()
            };
            let cal = Calibration::from_held_pose(
                Heading::Known(rig.r_im.transpose()),
                &held,
                HeldPose::TPose,
                &opts,
            )
            .unwrap();
            let (_, acc) = cal.apply(&frame);
            for k in 0..NUM_SENSORS {
                let bias_m = rig.r_im.transpose() * rig.bias_i[k];
                let expect = if acc_offset { a_m[k] } else { a_m[k] + bias_m };
                assert!(
                    (acc[k] - expect).norm() < BIAS_TOL,
                    "offset {acc_offset} sensor {k}"
                );
            }
        }
    }

    /// `matrix_to_axis_angle` inverts `axis_angle_to_matrix` at every angle, including the
    /// rounding-level rotations where nalgebra's log gives NaN, and near π.
    #[test]
    fn rotation_vector_is_a_robust_log() {
        const LOG_TOL: f64 = 1e-9;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for angle in [
            0.0,
            1e-12,
            1e-6,
            0.3,
            1.6,
            2.4,
            2.6,
            3.0,
            3.1,
            std::f64::consts::PI - 1e-7,
        ] {
            for _ in 0..50 {
                let axis = random_rotation(&mut rng) * Vec3::x();
                let r = axis_angle_to_matrix(axis * angle);
                let v = matrix_to_axis_angle(&r);
                assert!(v.iter().all(|x| x.is_finite()), "{angle}: {v:?}");
                assert!(
                    (axis_angle_to_matrix(v) - r).amax() < LOG_TOL,
                    "{angle}: {v:?}"
                );
                // r·rᵀ is the identity up to rounding.
                let id = matrix_to_axis_angle(&(r * r.transpose()));
                assert!(id.norm() < LOG_TOL, "{id:?}");
            }
        }
    }

    /// The wxyz quaternion and row-major constructors agree with the matrix constructor, in
    /// f32 and f64.
    #[test]
    fn constructors_agree() {
        const F32_TOL: f64 = 1e-6;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let ori: [Mat3; 6] = std::array::from_fn(|_| random_rotation(&mut rng));
        let acc: [Vec3; 6] = std::array::from_fn(|k| Vec3::new(k as f64, -1.0, 0.5));
        let m = RawFrame::from_matrices(0, ori, acc).unwrap();
        let quat: Vec<f64> = ori.iter().flat_map(matrix_to_quat_wxyz).collect();
        let rows: Vec<f64> = ori
            .iter()
            .flat_map(|r| (0..9).map(move |i| r[(i / 3, i % 3)]))
            .collect();
        let flat_acc: Vec<f64> = acc.iter().flat_map(|a| a.iter().copied()).collect();
        let q64 = RawFrame::from_quat_wxyz(0, &quat, &flat_acc).unwrap();
        let r64 = RawFrame::from_row_major(0, &rows, &flat_acc).unwrap();
        let q32 = RawFrame::from_quat_wxyz(
            0,
            &quat.iter().map(|&v| v as f32).collect::<Vec<_>>(),
            &flat_acc.iter().map(|&v| v as f32).collect::<Vec<_>>(),
        )
        .unwrap();
        for f in [&q64, &r64, &q32] {
            for k in 0..NUM_SENSORS {
                assert!((f.ori()[k] - m.ori()[k]).amax() < F32_TOL, "sensor {k}");
                assert!((f.acc()[k] - m.acc()[k]).amax() < F32_TOL, "sensor {k}");
            }
        }
    }

    /// Bad raw input: every case is an error naming the frame and (where it applies) the
    /// sensor.
    #[test]
    fn bad_raw_input_is_an_error() {
        let mut quat = [1.0, 0.0, 0.0, 0.0].repeat(6);
        let acc = vec![0.0; 18];
        let rows: Vec<f64> = (0..6)
            .flat_map(|_| [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
            .collect();
        assert!(RawFrame::from_quat_wxyz(0, &quat, &acc).is_ok());
        assert!(RawFrame::from_row_major(0, &rows, &acc).is_ok());
        // Within tolerance: renormalised.
        quat[0] = 1.0005;
        let ok = RawFrame::from_quat_wxyz(0, &quat, &acc).unwrap();
        assert!(is_rotation(&ok.ori()[0], 1e-12));
        let set = |v: &[f64], i: usize, x: f64| {
            let mut v = v.to_vec();
            v[i] = x;
            v
        };
        let quat = [1.0, 0.0, 0.0, 0.0].repeat(6);
        let cases: Vec<(&str, Result<RawFrame>, &str)> = vec![
            (
                "NaN quaternion",
                RawFrame::from_quat_wxyz(7, &set(&quat, 9, f64::NAN), &acc),
                "sensor 2",
            ),
            (
                "non-unit quaternion",
                RawFrame::from_quat_wxyz(7, &set(&quat, 12, 1.01), &acc),
                "sensor 3",
            ),
            (
                "zero quaternion",
                RawFrame::from_quat_wxyz(7, &set(&quat, 0, 0.0), &acc),
                "sensor 0",
            ),
            (
                "Inf acceleration",
                RawFrame::from_quat_wxyz(7, &quat, &set(&acc, 16, f64::INFINITY)),
                "sensor 5",
            ),
            (
                "NaN acceleration",
                RawFrame::from_row_major(7, &rows, &set(&acc, 3, f64::NAN)),
                "sensor 1",
            ),
            (
                "short quaternions",
                RawFrame::from_quat_wxyz(7, &quat[..23], &acc),
                "24",
            ),
            (
                "short accelerations",
                RawFrame::from_quat_wxyz(7, &quat, &acc[..17]),
                "18",
            ),
            (
                "short matrices",
                RawFrame::from_row_major(7, &rows[..53], &acc),
                "54",
            ),
            (
                "scaled matrix",
                RawFrame::from_row_major(7, &set(&rows, 36, 1.01), &acc),
                "sensor 4",
            ),
            (
                "reflection",
                RawFrame::from_row_major(7, &set(&rows, 9, -1.0), &acc),
                "sensor 1",
            ),
            (
                "NaN matrix",
                RawFrame::from_row_major(7, &set(&rows, 50, f64::NAN), &acc),
                "sensor 5",
            ),
        ];
        for (name, r, needle) in cases {
            let msg = match r {
                Err(e @ RuntimeError::Input { .. }) => e.to_string(),
                other => panic!("{name}: expected an input error, got {other:?}"),
            };
            assert!(
                msg.contains("frame 7") && msg.contains(needle),
                "{name}: {msg}"
            );
        }
    }

    /// Bad calibration data: each is an error with a message naming what is wrong.
    #[test]
    fn bad_calibration_data_is_an_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let r_im = random_rotation(&mut rng);
        let rig = Rig::random(&mut rng, r_im, true, AccFrame::Inertial);
        let opts = rig.options();
        let t = rig.held(HeldPose::TPose, true, &mut rng);
        let n = rig.held(HeldPose::NPose, true, &mut rng);
        let known = Heading::Known(rig.r_im.transpose());
        let tpose = |held: &[RawFrame], o: &CalibrationOptions| {
            Calibration::from_held_pose(known, held, HeldPose::TPose, o)
        };
        assert!(tpose(&t, &opts).is_ok());
        assert!(Calibration::from_tpose_npose(&t, &n, &opts).is_ok());

        // One frame with the right shank turned by 10°: spread beyond 5°.
        let mut moved = t.clone();
        let mut ori = *moved[17].ori();
        ori[3] *= axis_rotation(Axis::X, 10f64.to_radians());
        moved[17] = RawFrame::from_matrices(17, ori, *moved[17].acc()).unwrap();
        // The subject walks off: the pelvis accelerates by 3 m/s² throughout.
        let walking: Vec<RawFrame> = t
            .iter()
            .map(|f| {
                let mut acc = *f.acc();
                acc[PELVIS_SENSOR] += 3.0 * (rig.r_im * Vec3::z());
                RawFrame::from_matrices(0, *f.ori(), acc).unwrap()
            })
            .collect();
        let aligned = rig.aligned(0, false, &mut rng);
        // N-poses with the right forearm still as in the T-pose, or turned 90° about X.
        let with_right = |r: Mat3| -> Vec<RawFrame> {
            n.iter()
                .map(|f| {
                    let mut ori = *f.ori();
                    ori[1] = rig.r_im * r * rig.r_sb[1].transpose();
                    RawFrame::from_matrices(0, ori, *f.acc()).unwrap()
                })
                .collect()
        };
        let right_up = with_right(Mat3::identity());
        let right_x = with_right(axis_rotation(Axis::X, 90f64.to_radians()));
        let cases: Vec<(&str, Result<Calibration>, &[&str])> = vec![
            (
                "too few frames",
                tpose(&t[..29], &opts),
                &["tpose frames", "29 frames"],
            ),
            (
                "held pose moves",
                tpose(&moved, &opts),
                &["frame 17", "sensor 3 (right_shank)", "max_spread_deg"],
            ),
            (
                "gravity not declared",
                tpose(
                    &t,
                    &CalibrationOptions {
                        gravity_included: false,
                        ..opts
                    },
                ),
                &["gravity_included", "m/s²"],
            ),
            (
                "wrong up (NED stated for a +up frame)",
                tpose(
                    &t,
                    &CalibrationOptions {
                        up: -opts.up,
                        ..opts
                    },
                ),
                &["`up` (now"],
            ),
            (
                "subject moves",
                tpose(&walking, &opts),
                &["sensor 5 (pelvis)", "max_rest_acc"],
            ),
            (
                "align sensor out of range",
                Calibration::from_held_pose(
                    Heading::AlignedSensor {
                        frames: &aligned,
                        sensor: 6,
                    },
                    &t,
                    HeldPose::TPose,
                    &opts,
                ),
                &["heading.sensor"],
            ),
            (
                "aligned sensor moves",
                Calibration::from_held_pose(
                    Heading::AlignedSensor {
                        frames: &aligned,
                        sensor: 1,
                    },
                    &t,
                    HeldPose::TPose,
                    &opts,
                ),
                &["align frame", "sensor 1"],
            ),
            (
                "vertical facing",
                Calibration::from_held_pose(Heading::Facing(opts.up), &t, HeldPose::TPose, &opts),
                &["heading.facing"],
            ),
            (
                "known not a rotation",
                Calibration::from_held_pose(
                    Heading::Known(2.0 * Mat3::identity()),
                    &t,
                    HeldPose::TPose,
                    &opts,
                ),
                &["heading.known"],
            ),
            (
                "no N-pose (T twice)",
                Calibration::from_tpose_npose(&t, &t, &opts),
                &["sensor 0 (left_forearm)", "turned by 0.0°"],
            ),
            (
                "right arm not lowered",
                Calibration::from_tpose_npose(&t, &right_up, &opts),
                &["right_forearm", "turned by"],
            ),
            (
                "right arm turned about X",
                Calibration::from_tpose_npose(&t, &right_x, &opts),
                &["turned about an axis"],
            ),
            (
                "NaN gravity",
                tpose(
                    &t,
                    &CalibrationOptions {
                        gravity: f64::NAN,
                        ..opts
                    },
                ),
                &["options.gravity"],
            ),
            (
                "zero up",
                tpose(
                    &t,
                    &CalibrationOptions {
                        up: Vec3::zeros(),
                        ..opts
                    },
                ),
                &["options.up"],
            ),
            (
                "zero spread",
                tpose(
                    &t,
                    &CalibrationOptions {
                        max_spread_deg: 0.0,
                        ..opts
                    },
                ),
                &["options.max_spread_deg"],
            ),
        ];
        for (name, r, needles) in cases {
            let msg = match r {
                Err(e @ RuntimeError::Input { .. }) => e.to_string(),
                other => panic!("{name}: expected an input error, got {other:?}"),
            };
            for needle in needles {
                assert!(msg.contains(needle), "{name}: `{needle}` not in: {msg}");
            }
        }
    }
}
