//! `aagc_calibration_*`: calibrating real sensors (`aagc_runtime::calibration`) over the ABI.
//!
//! A calibration handle holds the runtime's `aagc_runtime::calibration::Recorder`: it collects
//! raw frames — an optional aligned-sensor recording and the held T-pose and/or N-pose — and is
//! then finished with a heading method ([`AagcHeading`], the runtime's `HeadingMethod`). A
//! finished calibration is immutable; it is copied into sessions
//! (`aagc_session_set_calibration`), can convert single frames (`aagc_calibration_apply`) and
//! be stored and restored as its parts (`aagc_calibration_parts` /
//! `aagc_calibration_from_parts`).
//!
//! Raw frames: orientations `R_IS_k` sensor → the sensors' inertial frame, accelerations in
//! m/s² in the frame and gravity convention of the options; see the runtime's
//! `calibration` module doc for the axis conventions (default: +Z up, free acceleration in the
//! inertial frame) and how to state others ([`AagcCalibrationOptions::up`] etc.).
//!
//! # Decisions
//! - Held frames are added per pose (`held_pose` argument), so one handle can hold a T-pose
//!   and an N-pose; a one-pose heading method with frames of both poses is
//!   `AAGC_WRONG_STATE` (the runtime's one-pose calibration uses one pose).
//! - Finishing with no frames where the method needs some is `AAGC_WRONG_STATE` (a call in
//!   the wrong order); too few frames is the runtime's error, `AAGC_BAD_VALUE`.
//! - Each recording (alignment, T-pose, N-pose) holds at most [`AAGC_MAX_CALIBRATION_FRAMES`]
//!   frames (`AAGC_BAD_LENGTH` past that), bounding the handle's memory.

use std::sync::{Arc, Mutex};

use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_runtime::calibration::{
    AccFrame, Calibration, CalibrationOptions, DEFAULT_MAX_REST_ACC, DEFAULT_MAX_SPREAD_DEG,
    DEFAULT_MIN_HELD_FRAMES, HeadingMethod, HeldPose, MAX_CALIBRATION_FRAMES, RawFrame, Recorder,
    Recording, STANDARD_GRAVITY,
};

use crate::error::{AagcStatus, FfiError, FfiResult, guard};
use crate::handles::{Registry, lock};
use crate::ptr::{Out, clear_handle_out, handle, read_in, token};
use crate::types::{AAGC_ORIENTATION_MATRIX, AagcFrame, frame_inputs};

/// `held_pose`: the T-pose (SMPL rest pose: arms straight out to the sides, palms down).
pub const AAGC_TPOSE: u32 = 0;
/// `held_pose`: the N-pose (arms hanging straight down, palms facing the thighs).
pub const AAGC_NPOSE: u32 = 1;
/// `AagcCalibrationOptions::acc_frame`: accelerations in the inertial frame (default).
pub const AAGC_ACC_INERTIAL: u32 = 0;
/// `AagcCalibrationOptions::acc_frame`: accelerations in the sensor's own frame (raw
/// accelerometer), rotated by the sensor's orientation first.
pub const AAGC_ACC_SENSOR: u32 = 1;
/// `AagcHeading::kind`: one sensor (`AagcHeading::sensor`) was held still with its axes on
/// the SMPL axes (x left, y up, z forward) in the alignment frames (TransPose's method).
pub const AAGC_HEADING_ALIGNED_SENSOR: u32 = 0;
/// `AagcHeading::kind`: the subject faced `AagcHeading::facing` (inertial coordinates) in the
/// held pose.
pub const AAGC_HEADING_FACING: u32 = 1;
/// `AagcHeading::kind`: `AagcHeading::r_mi` (inertial → SMPL world, row-major) is known.
pub const AAGC_HEADING_KNOWN: u32 = 2;
/// `AagcHeading::kind`: heading from a held T-pose followed by a held N-pose facing the same
/// way (needs frames of both; no alignment frames).
pub const AAGC_HEADING_TPOSE_NPOSE: u32 = 3;
/// Most frames one recording of a calibration (alignment, T-pose or N-pose) holds (the
/// runtime's `MAX_CALIBRATION_FRAMES`).
pub const AAGC_MAX_CALIBRATION_FRAMES: u32 = 36_000;
// A literal for cbindgen, checked against the runtime's limit at compile time.
const _: () = assert!(AAGC_MAX_CALIBRATION_FRAMES as usize == MAX_CALIBRATION_FRAMES);

/// Options of a calibration (`aagc_calibration_default_options` fills the defaults).
///
/// The booleans are `uint32_t` 0 or 1 (other values are `AAGC_BAD_VALUE`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AagcCalibrationOptions {
    /// The inertial frame's up direction in inertial coordinates (any non-zero length).
    /// Default (0, 0, 1) (ENU: Xsens, most AHRS); NED: (0, 0, −1); Y-up frames: (0, 1, 0).
    pub up: [f64; 3],
    /// Magnitude of gravity in m/s² (default 9.80665), removed when `gravity_included`.
    pub gravity: f64,
    /// Largest angle of a sensor from its mean orientation while a pose is held, degrees
    /// (default 5).
    pub max_spread_deg: f64,
    /// Largest mean free acceleration of a sensor during a held pose, m/s² (default 2;
    /// infinity disables the check).
    pub max_rest_acc: f64,
    /// 1: accelerations contain gravity (a resting sensor reads +g along up); 0 (default):
    /// free acceleration.
    pub gravity_included: u32,
    /// `AAGC_ACC_INERTIAL` (default) or `AAGC_ACC_SENSOR`.
    pub acc_frame: u32,
    /// 1 (default): subtract each sensor's mean free acceleration during the held pose(s).
    pub acc_offset: u32,
    /// Fewest frames of a held pose and of the alignment recording (default 30).
    pub min_held_frames: u32,
}

/// How a calibration finds its heading (`aagc_calibration_finish`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AagcHeading {
    /// `AAGC_HEADING_ALIGNED_SENSOR`, `AAGC_HEADING_FACING`, `AAGC_HEADING_KNOWN` or
    /// `AAGC_HEADING_TPOSE_NPOSE`.
    pub kind: u32,
    /// The aligned sensor's index 0..5 (kind `AAGC_HEADING_ALIGNED_SENSOR`; TransPose uses 0,
    /// the left forearm).
    pub sensor: u32,
    /// The facing direction, inertial coordinates (kind `AAGC_HEADING_FACING`).
    pub facing: [f64; 3],
    /// `R_MI`, inertial → SMPL world, row-major (kind `AAGC_HEADING_KNOWN`).
    pub r_mi: [f64; 9],
}

/// The numbers of a finished calibration (to store and restore it).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AagcCalibrationParts {
    /// `R_MI`, inertial → SMPL world, row-major.
    pub r_mi: [f64; 9],
    /// Per sensor `R_SB_k`, bone frame → sensor frame, row-major.
    pub r_sb: [[f64; 9]; 6],
    /// Per sensor acceleration offset, SMPL world frame, m/s².
    pub acc_offset: [[f64; 3]; 6],
}

/// A sensor calibration being recorded, or finished (opaque).
///
/// Calls on one calibration are serialised by an internal lock (safe from any thread). A
/// finished calibration is immutable and may be attached to any number of sessions (each
/// gets a copy).
pub struct AagcCalibration {
    _opaque: [u8; 0],
}

/// The live calibrations: each handle holds the runtime's recorder (recording, then finished).
pub(crate) static CALIBRATIONS: Registry<Mutex<Recorder>> = Registry::new("AagcCalibration", 3);

fn calibration_of(c: *const AagcCalibration) -> FfiResult<Arc<Mutex<Recorder>>> {
    CALIBRATIONS.get(token(c), "calibration")
}

fn flag(v: u32, what: &str) -> FfiResult<bool> {
    match v {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(FfiError::value(format!(
            "options.{what} = {v}, must be 0 or 1"
        ))),
    }
}

/// The runtime's options from the C struct, validated.
fn options_in(o: &AagcCalibrationOptions) -> FfiResult<CalibrationOptions> {
    let acc_frame = match o.acc_frame {
        AAGC_ACC_INERTIAL => AccFrame::Inertial,
        AAGC_ACC_SENSOR => AccFrame::Sensor,
        v => {
            return Err(FfiError::value(format!(
                "options.acc_frame = {v}, must be AAGC_ACC_INERTIAL (0) or AAGC_ACC_SENSOR (1)"
            )));
        }
    };
    let opts = CalibrationOptions {
        up: Vec3::from(o.up),
        gravity_included: flag(o.gravity_included, "gravity_included")?,
        gravity: o.gravity,
        acc_frame,
        acc_offset: flag(o.acc_offset, "acc_offset")?,
        min_held_frames: o.min_held_frames as usize,
        max_spread_deg: o.max_spread_deg,
        max_rest_acc: o.max_rest_acc,
    };
    Ok(opts.validated()?)
}

/// The default options as the C struct.
fn default_options() -> AagcCalibrationOptions {
    AagcCalibrationOptions {
        up: [0.0, 0.0, 1.0],
        gravity: STANDARD_GRAVITY,
        max_spread_deg: DEFAULT_MAX_SPREAD_DEG,
        max_rest_acc: DEFAULT_MAX_REST_ACC,
        gravity_included: 0,
        acc_frame: AAGC_ACC_INERTIAL,
        acc_offset: 1,
        min_held_frames: DEFAULT_MIN_HELD_FRAMES as u32,
    }
}

/// A caller's raw frame (frame index `index` for messages) as a runtime [`RawFrame`].
fn raw_in(f: &AagcFrame, what: &str, index: usize) -> FfiResult<RawFrame> {
    let (ori, acc) = frame_inputs(f, what)?;
    Ok(RawFrame::from_matrices(index, ori, acc)?)
}

fn row_major(m: &Mat3) -> [f64; 9] {
    std::array::from_fn(|i| m[(i / 3, i % 3)])
}

fn mat_in(v: &[f64; 9]) -> Mat3 {
    Mat3::from_fn(|i, j| v[3 * i + j])
}

/// Writes the default options to `*out` (caller-owned, not NULL): +Z up, free acceleration in
/// the inertial frame, g = 9.80665 m/s², acceleration offsets on, at least 30 held frames,
/// spread ≤ 5°, rest acceleration ≤ 2 m/s². Thread-safe.
///
/// # Safety
/// `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_default_options(
    out: *mut AagcCalibrationOptions,
) -> AagcStatus {
    guard("aagc_calibration_default_options", || {
        let out = Out::new(out, "out")?;
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(default_options()) };
        Ok(())
    })
}

/// Starts recording a calibration.
///
/// - `opts`: caller-owned, read during the call; NULL means the defaults. Invalid options
///   (zero `up`, negative gravity, flags other than 0/1, ...) are `AAGC_BAD_VALUE`.
/// - `out`: receives the new handle, owned by the caller (`aagc_calibration_free`); NULL on
///   failure. Must not be NULL.
///
/// Thread-safe.
///
/// # Safety
/// `opts` is NULL or readable; `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_new(
    opts: *const AagcCalibrationOptions,
    out: *mut *mut AagcCalibration,
) -> AagcStatus {
    guard("aagc_calibration_new", || {
        // SAFETY: `out` is NULL or writable (the caller's contract).
        unsafe { clear_handle_out(out) };
        let out = Out::new(out, "out")?;
        let o = if opts.is_null() {
            default_options()
        } else {
            // SAFETY: non-NULL and readable by the caller's contract.
            unsafe { read_in(opts, "opts")? }
        };
        let t = CALIBRATIONS.insert(Mutex::new(Recorder::new(&options_in(&o)?)?));
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(handle(t)) };
        Ok(())
    })
}

/// Releases a calibration. NULL is allowed (no-op, `AAGC_OK`); a freed or foreign handle is
/// `AAGC_INVALID_HANDLE`. Sessions that were given it keep their copy. Thread-safe.
///
/// # Safety
/// None beyond passing a value received from libaagc (any other value is detected).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_free(calibration: *mut AagcCalibration) -> AagcStatus {
    guard("aagc_calibration_free", || {
        if !calibration.is_null() {
            drop(CALIBRATIONS.remove(token(calibration), "calibration")?);
        }
        Ok(())
    })
}

/// Appends one raw frame to a recording.
fn add_frame(
    calibration: *mut AagcCalibration,
    raw: *const AagcFrame,
    rec: Recording,
) -> FfiResult {
    // SAFETY: NULL or readable (the caller's contract, stated on the entry points).
    let f = unsafe { read_in(raw, "raw")? };
    let c = calibration_of(calibration)?;
    let mut st = lock(&c, "calibration")?;
    let what = format!("{} frame {}", rec.name(), st.frames(rec));
    let (ori, acc) = frame_inputs(&f, &what)?;
    Ok(st.add_frame(rec, &ori, &acc)?)
}

/// Adds one raw frame of the aligned-sensor recording (for `AAGC_HEADING_ALIGNED_SENSOR`:
/// only the aligned sensor's orientation is used, the other sensors' values must still be
/// valid). `raw`: caller-owned, read during the call, not NULL; checked as in
/// `aagc_session_push`. `AAGC_WRONG_STATE` once finished.
///
/// # Safety
/// `raw` is NULL or readable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_add_alignment_frame(
    calibration: *mut AagcCalibration,
    raw: *const AagcFrame,
) -> AagcStatus {
    guard("aagc_calibration_add_alignment_frame", || {
        add_frame(calibration, raw, Recording::Alignment)
    })
}

/// Adds one raw frame of the subject holding `held_pose` (`AAGC_TPOSE` or `AAGC_NPOSE`, other
/// values `AAGC_BAD_VALUE`). `raw`: caller-owned, read during the call, not NULL.
/// `AAGC_WRONG_STATE` once finished.
///
/// # Safety
/// `raw` is NULL or readable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_add_held_frame(
    calibration: *mut AagcCalibration,
    held_pose: u32,
    raw: *const AagcFrame,
) -> AagcStatus {
    guard("aagc_calibration_add_held_frame", || {
        let pose = match held_pose {
            AAGC_TPOSE => HeldPose::TPose,
            AAGC_NPOSE => HeldPose::NPose,
            v => {
                return Err(FfiError::value(format!(
                    "held_pose = {v}, must be AAGC_TPOSE (0) or AAGC_NPOSE (1)"
                )));
            }
        };
        add_frame(calibration, raw, Recording::Held(pose))
    })
}

/// Computes the calibration from the recorded frames with the heading method `*heading`
/// (caller-owned, read during the call, not NULL). Afterwards the calibration is finished:
/// it can be attached to sessions and no more frames are accepted.
///
/// - `AAGC_HEADING_ALIGNED_SENSOR`, `AAGC_HEADING_FACING`, `AAGC_HEADING_KNOWN`: held frames of
///   exactly one pose (T or N); the aligned-sensor method also needs alignment frames.
/// - `AAGC_HEADING_TPOSE_NPOSE`: held frames of both poses.
///
/// `AAGC_WRONG_STATE`: already finished, or the frames the method needs were not added (or
/// frames of both poses for a one-pose method). `AAGC_BAD_VALUE`: unknown kind, sensor ≥ 6,
/// too few frames, a sensor moving or accelerating during a held pose, a facing that is not
/// horizontal, a `r_mi` that is not a rotation, arms that did not turn as expected between
/// T- and N-pose (the message says which frame and sensor). On error the recording is kept
/// (add frames or try another method).
///
/// # Safety
/// `heading` is NULL or readable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_finish(
    calibration: *mut AagcCalibration,
    heading: *const AagcHeading,
) -> AagcStatus {
    guard("aagc_calibration_finish", || {
        // SAFETY: NULL or readable (the caller's contract).
        let h = unsafe { read_in(heading, "heading")? };
        let method = match h.kind {
            AAGC_HEADING_ALIGNED_SENSOR => HeadingMethod::AlignedSensor {
                sensor: h.sensor as usize,
            },
            AAGC_HEADING_FACING => HeadingMethod::Facing(Vec3::from(h.facing)),
            AAGC_HEADING_KNOWN => HeadingMethod::Known(mat_in(&h.r_mi)),
            AAGC_HEADING_TPOSE_NPOSE => HeadingMethod::TPoseNPose,
            v => {
                return Err(FfiError::value(format!(
                    "heading.kind = {v}, must be one of AAGC_HEADING_ALIGNED_SENSOR (0), \
                     AAGC_HEADING_FACING (1), AAGC_HEADING_KNOWN (2), AAGC_HEADING_TPOSE_NPOSE (3)"
                )));
            }
        };
        let c = calibration_of(calibration)?;
        let mut st = lock(&c, "calibration")?;
        st.finish(method)?;
        Ok(())
    })
}

/// Writes 1 to `*finished` if the calibration is finished, else 0 (caller-owned, not NULL).
///
/// # Safety
/// `finished` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_is_finished(
    calibration: *const AagcCalibration,
    finished: *mut u8,
) -> AagcStatus {
    guard("aagc_calibration_is_finished", || {
        let finished = Out::new(finished, "finished")?;
        let c = calibration_of(calibration)?;
        let st = lock(&c, "calibration")?;
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { finished.write(u8::from(st.is_finished())) };
        Ok(())
    })
}

/// The finished calibration behind a handle (a copy), or `AAGC_WRONG_STATE`.
pub(crate) fn finished_of(calibration: *const AagcCalibration) -> FfiResult<Calibration> {
    let c = calibration_of(calibration)?;
    let st = lock(&c, "calibration")?;
    st.calibration()
        .cloned()
        .map_err(|e| FfiError::from(e).hint_state("aagc_calibration_finish"))
}

/// Writes a finished calibration's numbers to `*out` (caller-owned, not NULL), to store it
/// and restore it later with `aagc_calibration_from_parts` (with the same options).
/// `AAGC_WRONG_STATE` if not finished.
///
/// # Safety
/// `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_parts(
    calibration: *const AagcCalibration,
    out: *mut AagcCalibrationParts,
) -> AagcStatus {
    guard("aagc_calibration_parts", || {
        let out = Out::new(out, "out")?;
        let cal = finished_of(calibration)?;
        let parts = AagcCalibrationParts {
            r_mi: row_major(cal.r_mi()),
            r_sb: std::array::from_fn(|k| row_major(&cal.r_sb()[k])),
            acc_offset: std::array::from_fn(|k| cal.acc_offset()[k].into()),
        };
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(parts) };
        Ok(())
    })
}

/// A finished calibration from its numbers (`*parts`, caller-owned, not NULL; rotations
/// within 1e-3, finite offsets) and options (`opts`, NULL = defaults: they say how raw
/// accelerations are read). Identity rotations and zero offsets with the default options pass
/// calibrated data through unchanged. `out` as in `aagc_calibration_new`.
///
/// # Safety
/// `opts` is NULL or readable; `parts` is NULL or readable; `out` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_from_parts(
    opts: *const AagcCalibrationOptions,
    parts: *const AagcCalibrationParts,
    out: *mut *mut AagcCalibration,
) -> AagcStatus {
    guard("aagc_calibration_from_parts", || {
        // SAFETY: `out` is NULL or writable (the caller's contract).
        unsafe { clear_handle_out(out) };
        let out = Out::new(out, "out")?;
        // SAFETY: NULL or readable (the caller's contract).
        let p = unsafe { read_in(parts, "parts")? };
        let o = if opts.is_null() {
            default_options()
        } else {
            // SAFETY: non-NULL and readable by the caller's contract.
            unsafe { read_in(opts, "opts")? }
        };
        let opts = options_in(&o)?;
        let r_sb: [Mat3; NUM_SENSORS] = std::array::from_fn(|k| mat_in(&p.r_sb[k]));
        let acc: [Vec3; NUM_SENSORS] = std::array::from_fn(|k| Vec3::from(p.acc_offset[k]));
        let cal = Calibration::from_parts(mat_in(&p.r_mi), r_sb, acc, &opts)?;
        let t = CALIBRATIONS.insert(Mutex::new(Recorder::finished(cal)));
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(handle(t)) };
        Ok(())
    })
}

/// Converts one raw frame (`*raw`, caller-owned, not NULL) with a finished calibration into
/// calibrated data (`*calibrated`, caller-owned, not NULL, written with
/// `AAGC_ORIENTATION_MATRIX`): bone rotations and free accelerations in the SMPL world frame,
/// what `aagc_session_push` takes without a calibration. `AAGC_WRONG_STATE` if not finished.
///
/// # Safety
/// `raw` is NULL or readable; `calibrated` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_calibration_apply(
    calibration: *const AagcCalibration,
    raw: *const AagcFrame,
    calibrated: *mut AagcFrame,
) -> AagcStatus {
    guard("aagc_calibration_apply", || {
        let out = Out::new(calibrated, "calibrated")?;
        // SAFETY: NULL or readable (the caller's contract).
        let f = unsafe { read_in(raw, "raw")? };
        let cal = finished_of(calibration)?;
        let (ori, acc) = cal.apply(&raw_in(&f, "raw", 0)?);
        let frame = AagcFrame::from_matrices(&ori, &acc);
        debug_assert_eq!(frame.orientation_kind, AAGC_ORIENTATION_MATRIX);
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(frame) };
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_options_are_the_runtimes() {
        let c = options_in(&default_options()).unwrap();
        assert_eq!(c, CalibrationOptions::default());
    }

    #[test]
    fn bad_options_are_refused() {
        let d = default_options();
        let cases: [(AagcCalibrationOptions, &str); 6] = [
            (AagcCalibrationOptions { up: [0.0; 3], ..d }, "options.up"),
            (
                AagcCalibrationOptions { gravity: -1.0, ..d },
                "options.gravity",
            ),
            (
                AagcCalibrationOptions {
                    gravity_included: 2,
                    ..d
                },
                "gravity_included = 2",
            ),
            (
                AagcCalibrationOptions { acc_frame: 7, ..d },
                "acc_frame = 7",
            ),
            (
                AagcCalibrationOptions {
                    min_held_frames: 0,
                    ..d
                },
                "min_held_frames",
            ),
            (
                AagcCalibrationOptions {
                    max_spread_deg: f64::NAN,
                    ..d
                },
                "max_spread_deg",
            ),
        ];
        for (o, want) in cases {
            let e = options_in(&o).unwrap_err();
            assert_eq!(e.status, AagcStatus::AAGC_BAD_VALUE);
            assert!(e.msg.contains(want), "{} / {want}", e.msg);
        }
    }
}
