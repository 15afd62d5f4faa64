//! `aagc_session_*`: streaming frames through a model.

use std::sync::{Arc, Mutex, MutexGuard};

use aagc_runtime::Session;

use crate::calibration::{AagcCalibration, finished_of};
use crate::error::{AagcStatus, FfiError, FfiResult, guard};
use crate::handles::{Registry, lock};
use crate::model::{AagcModel, model_of};
use crate::ptr::{Out, clear_handle_out, handle, read_in, token};
use crate::types::{AagcFrame, AagcPose, frame_inputs, pose_out};

/// One stream of frames through a model (opaque), with a fixed lookahead.
///
/// Calls on one session are serialised by an internal lock: a session may be used from any
/// thread, and two threads calling it at once wait for each other (safe, but one stream per
/// session: make one session per thread for throughput).
pub struct AagcSession {
    _opaque: [u8; 0],
}

/// The live sessions: each handle holds a runtime session (which keeps the stream's state and
/// its calibration).
pub(crate) static SESSIONS: Registry<Mutex<Session>> = Registry::new("AagcSession", 2);

/// The session behind a handle argument.
pub(crate) fn session_of(s: *const AagcSession) -> FfiResult<Arc<Mutex<Session>>> {
    SESSIONS.get(token(s), "session")
}

/// Creates a session on `model` with lookahead `lookahead` frames: the pose of frame `t`
/// comes out when frame `t + lookahead` is pushed (latency `lookahead / fps` seconds).
///
/// - `model`: a live model handle (not NULL), borrowed: the session keeps what it needs, so
///   the model may be freed before the session.
/// - `lookahead`: 0 for a causal model; 0 to 600 (10 s at 60 Hz) for a bidirectional one (a
///   lookahead of at least the stream's length gives exactly the offline result). A session
///   buffers at most `lookahead` frames (about 3 KB each), so its memory stays bounded however
///   long the stream runs.
/// - `out`: receives the new handle, owned by the caller (release with `aagc_session_free`);
///   NULL on failure. Must not be NULL.
///
/// Returns `AAGC_BAD_VALUE` for a lookahead > 0 on a causal model or above 600. Thread-safe.
///
/// # Safety
/// `out` is NULL or points to a writable `AagcSession *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_new(
    model: *const AagcModel,
    lookahead: u32,
    out: *mut *mut AagcSession,
) -> AagcStatus {
    guard("aagc_session_new", || {
        // SAFETY: `out` is NULL or writable (the caller's contract).
        unsafe { clear_handle_out(out) };
        let out = Out::new(out, "out")?;
        let m = model_of(model, "model")?;
        let lookahead = usize::try_from(lookahead)
            .map_err(|_| FfiError::value(format!("lookahead {lookahead} exceeds usize")))?;
        let t = SESSIONS.insert(Mutex::new(Session::new(&m, lookahead)?));
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(handle(t)) };
        Ok(())
    })
}

/// Releases a session (and its copy of a calibration). NULL is allowed (no-op, `AAGC_OK`); a
/// freed or foreign handle gives `AAGC_INVALID_HANDLE` and changes nothing. Thread-safe.
///
/// # Safety
/// None beyond passing a value received from `aagc_session_new` (any other value is detected).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_free(session: *mut AagcSession) -> AagcStatus {
    guard("aagc_session_free", || {
        if !session.is_null() {
            drop(SESSIONS.remove(token(session), "session")?);
        }
        Ok(())
    })
}

/// Forgets every frame and recurrent state: the next push is frame 0 of a new stream. Keeps
/// the lookahead and the attached calibration. Also clears the state left by a panic in an
/// earlier call. `session` must be a live handle.
///
/// # Safety
/// None (the handle is checked).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_reset(session: *mut AagcSession) -> AagcStatus {
    guard("aagc_session_reset", || {
        let s = session_of(session)?;
        s.clear_poison();
        lock(&s, "session")?.reset();
        Ok(())
    })
}

/// Lets the session's large matrix products use up to `threads` threads (1, the default: the
/// calling thread only; at most 16). A product of at least 4 million floating-point
/// operations (every one at paper size, a window's projection at `medium`, none at `small`)
/// is split over threads started for it and ended before the push returns: a recurrent
/// layer's steps by features (threads started once per layer and window), other products
/// by output columns. Poses are bitwise those of one thread. `AAGC_BAD_VALUE` for 0 or above
/// 16.
///
/// # Safety
/// None (the handle is checked).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_set_threads(
    session: *mut AagcSession,
    threads: u32,
) -> AagcStatus {
    guard("aagc_session_set_threads", || {
        let s = session_of(session)?;
        let threads = usize::try_from(threads).unwrap_or(usize::MAX);
        lock(&s, "session")?.set_threads(threads)?;
        Ok(())
    })
}

/// Writes the lookahead in frames to `*frames` and the latency in seconds
/// (`lookahead / 60`) to `*seconds`; both caller-owned, neither may be NULL.
///
/// # Safety
/// `frames` and `seconds` are NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_latency(
    session: *const AagcSession,
    frames: *mut u32,
    seconds: *mut f64,
) -> AagcStatus {
    guard("aagc_session_latency", || {
        let frames = Out::new(frames, "frames")?;
        let seconds = Out::new(seconds, "seconds")?;
        let s = session_of(session)?;
        let st = lock(&s, "session")?;
        let l = u32::try_from(st.lookahead()).map_err(|_| {
            FfiError::new(
                AagcStatus::AAGC_INTERNAL,
                "lookahead exceeds u32".to_string(),
            )
        })?;
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe {
            frames.write(l);
            seconds.write(st.latency_seconds());
        }
        Ok(())
    })
}

/// Writes to `*pending` (caller-owned, not NULL) the number of frames pushed but not yet
/// emitted: what `aagc_session_flush` will write (at most `lookahead`).
///
/// # Safety
/// `pending` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_pending(
    session: *const AagcSession,
    pending: *mut usize,
) -> AagcStatus {
    guard("aagc_session_pending", || {
        let pending = Out::new(pending, "pending")?;
        let s = session_of(session)?;
        let st = lock(&s, "session")?;
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { pending.write(st.pending()) };
        Ok(())
    })
}

/// Pushes one frame; when the frame `lookahead` frames back is complete, writes its pose.
///
/// - `frame`: caller-owned, read during the call, not NULL. Calibrated data in the SMPL world
///   frame, or raw sensor data when a calibration is attached (`aagc_session_set_calibration`).
///   NaN or infinite values, quaternions whose norm is not 1 within 1e-3, matrices that are
///   not rotations within 1e-3, (calibrated) accelerations beyond ±10,000 m/s² (about
///   1000 g: a unit error) and unknown `orientation_kind`s give `AAGC_BAD_VALUE`, naming the
///   sensor.
/// - `out`: caller-owned, not NULL; filled when `*has_pose` is 1 (the pose of frame
///   `pushed − 1 − lookahead`), untouched otherwise.
/// - `has_pose`: caller-owned, not NULL; set to 1 or 0.
///
/// On any error nothing changes: the frame is not consumed, `*out` and `*has_pose` are
/// untouched. After `aagc_session_flush`, pushing gives `AAGC_WRONG_STATE` until
/// `aagc_session_reset`. Not for two threads at once on one session (serialised, see
/// `AagcSession`).
///
/// # Safety
/// `frame` is NULL or readable; `out` and `has_pose` are NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_push(
    session: *mut AagcSession,
    frame: *const AagcFrame,
    out: *mut AagcPose,
    has_pose: *mut u8,
) -> AagcStatus {
    guard("aagc_session_push", || {
        let out = Out::new(out, "out")?;
        let has_pose = Out::new(has_pose, "has_pose")?;
        // SAFETY: NULL or readable (the caller's contract).
        let frame = unsafe { read_in(frame, "frame")? };
        let (ori, acc) = frame_inputs(&frame, "frame")?;
        let s = session_of(session)?;
        let pose = lock(&s, "session")?
            .push(&ori, &acc)
            .map_err(|e| FfiError::from(e).hint_state("aagc_session_reset"))?;
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe {
            match pose {
                Some(p) => {
                    out.write(pose_out(&p));
                    has_pose.write(1);
                }
                None => has_pose.write(0),
            }
        }
        Ok(())
    })
}

/// Pushes one sample taken at time `timestamp` (seconds, any origin, increasing), for sensors
/// at any rate (100, 120, 400 Hz, jittery Bluetooth streams): the session resamples onto the
/// model's 60 Hz grid and writes the poses that became ready to `out[0 .. *written]`, in frame
/// order (zero, one or several per sample).
///
/// Policy (the runtime's `aagc_runtime::resample`):
/// - the first sample is frame 0 at its timestamp; frame `k` is at `timestamp_0 + k / 60`;
/// - a grid frame between two samples is interpolated (slerp per orientation, linear per
///   acceleration); a grid frame on a sample's time (within 1 µs) is that sample, so exact
///   60 Hz timestamps give what `aagc_session_push` gives;
/// - a sample at the previous sample's time (within 1 µs) is ignored (a repeated packet); one
///   before it gives `AAGC_BAD_VALUE` and changes nothing (drop it and go on);
/// - a gap up to the session's max gap (`aagc_session_set_max_gap`, default 0.25 s) is
///   bridged by interpolation (dropped packets); after a longer gap the stream restarts: the
///   poses still pending are written first (as a flush would), the network starts afresh at the
///   sample, and frame numbers go on counting 60 Hz frames from the first sample (the gap's
///   frames are skipped, so `AagcPose::frame / 60` stays the time since the first sample).
///
/// - `frame`: as for `aagc_session_push` (raw data when a calibration is attached; raw readings
///   are interpolated, then calibrated), caller-owned, not NULL.
/// - `out`: caller-owned array of `capacity` poses, not NULL. `capacity` must be at least
///   `aagc_session_push_at_capacity` (`lookahead + 1 + floor(max_gap × 60)`, 21 for
///   lookahead 5 at the default max gap), else `AAGC_BAD_LENGTH` and nothing changes.
/// - `written`: caller-owned, not NULL; the number of poses written.
///
/// A session takes timestamped samples or untimed frames (`aagc_session_push`,
/// `aagc_sessions_push`), not both, until `aagc_session_reset` (`AAGC_WRONG_STATE`). On any
/// error nothing changes and nothing is written.
///
/// # Safety
/// `frame` is NULL or readable; `out` is NULL or points to `capacity` writable poses;
/// `written` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_push_at(
    session: *mut AagcSession,
    timestamp: f64,
    frame: *const AagcFrame,
    out: *mut AagcPose,
    capacity: usize,
    written: *mut usize,
) -> AagcStatus {
    guard("aagc_session_push_at", || {
        let written = Out::new(written, "written")?;
        let out = Out::new(out, "out")?;
        // SAFETY: NULL or readable (the caller's contract).
        let frame = unsafe { read_in(frame, "frame")? };
        let (ori, acc) = frame_inputs(&frame, "frame")?;
        let s = session_of(session)?;
        let mut st = lock(&s, "session")?;
        let need = st.max_poses_per_push_at();
        if capacity < need {
            return Err(FfiError::new(
                AagcStatus::AAGC_BAD_LENGTH,
                format!(
                    "capacity {capacity} is less than the {need} poses one timestamped push can \
                     write (aagc_session_push_at_capacity)"
                ),
            ));
        }
        let poses = st
            .push_at(timestamp, &ori, &acc)
            .map_err(|e| FfiError::from(e).hint_state("aagc_session_reset"))?;
        if poses.len() > capacity {
            // The bound above is proven in aagc_runtime::resample; never write past `out`.
            return Err(FfiError::new(
                AagcStatus::AAGC_INTERNAL,
                format!(
                    "{} poses for a capacity of {capacity} (a bug in libaagc's bound)",
                    poses.len()
                ),
            ));
        }
        for (i, p) in poses.iter().enumerate() {
            // SAFETY: `i < poses.len() <= need <= capacity` elements are writable by the
            // caller's contract.
            unsafe { out.write_at(i, pose_out(p)) };
        }
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { written.write(poses.len()) };
        Ok(())
    })
}

/// Writes to `*capacity` (caller-owned, not NULL) the most poses one `aagc_session_push_at`
/// can write with the session's lookahead and max gap: the `capacity` it needs.
///
/// # Safety
/// `capacity` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_push_at_capacity(
    session: *const AagcSession,
    capacity: *mut usize,
) -> AagcStatus {
    guard("aagc_session_push_at_capacity", || {
        let capacity = Out::new(capacity, "capacity")?;
        let s = session_of(session)?;
        let need = lock(&s, "session")?.max_poses_per_push_at();
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { capacity.write(need) };
        Ok(())
    })
}

/// Sets the longest gap between two timestamped samples (`aagc_session_push_at`) that is
/// bridged by interpolation, in seconds: default 0.25, from 2 / 60 to 2 (`AAGC_BAD_VALUE`
/// otherwise, and for NaN). A longer gap restarts the stream. Raising it raises
/// `aagc_session_push_at_capacity`.
///
/// # Safety
/// None (the handle is checked).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_set_max_gap(
    session: *mut AagcSession,
    seconds: f64,
) -> AagcStatus {
    guard("aagc_session_set_max_gap", || {
        let s = session_of(session)?;
        lock(&s, "session")?.set_max_gap(seconds)?;
        Ok(())
    })
}

/// Pushes one frame into each of `count` sessions of one model in one call: `frames[k]` into
/// `sessions[k]`, as `count` calls of `aagc_session_push` would, but with the matrix products
/// of all sessions run together (a game with 16 avatars runs one product of 16 × 15 rows
/// instead of 16 small ones). Poses are bitwise those of separate pushes.
///
/// - `sessions`: caller-owned array of `count` live session handles, all created on the same
///   model handle, none repeated; read during the call. The sessions may differ in lookahead,
///   calibration and history. Their products use the most threads set on any of them
///   (`aagc_session_set_threads`).
/// - `frames`: caller-owned array of `count` frames, read during the call (as
///   `aagc_session_push` takes them).
/// - `out`: caller-owned array of `count` poses; `out[k]` is written when `has_pose[k]` is 1,
///   untouched otherwise.
/// - `has_pose`: caller-owned array of `count` bytes, each set to 1 or 0.
///
/// With `count` 0 nothing happens and the pointers may be NULL; otherwise none may be NULL.
/// More than 4096 sessions, a repeated handle or sessions of different models give
/// `AAGC_BAD_VALUE`. Any error (its message names the session's index) leaves every session
/// unchanged and writes no pose. Sessions are locked in a fixed order, so batches from
/// several threads that share sessions wait for each other without deadlock.
///
/// # Safety
/// `sessions` and `frames` are NULL or point to `count` readable elements; `out` and
/// `has_pose` are NULL or point to `count` writable elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_sessions_push(
    sessions: *const *mut AagcSession,
    count: usize,
    frames: *const AagcFrame,
    out: *mut AagcPose,
    has_pose: *mut u8,
) -> AagcStatus {
    guard("aagc_sessions_push", || {
        if count == 0 {
            return Ok(());
        }
        if count > aagc_runtime::session::MAX_BATCH_SESSIONS {
            return Err(FfiError::value(format!(
                "count {count}: a batched push takes at most {} sessions",
                aagc_runtime::session::MAX_BATCH_SESSIONS
            )));
        }
        let out = Out::new(out, "out")?;
        let has_pose = Out::new(has_pose, "has_pose")?;
        if sessions.is_null() {
            return Err(FfiError::null("sessions"));
        }
        if frames.is_null() {
            return Err(FfiError::null("frames"));
        }
        let mut inputs = Vec::with_capacity(count);
        let mut handles = Vec::with_capacity(count);
        for k in 0..count {
            // SAFETY: `k < count` elements are readable by the caller's contract.
            let h = unsafe { read_in(sessions.add(k), "sessions")? };
            handles.push(SESSIONS.get(token(h), &format!("sessions[{k}]"))?);
            // SAFETY: non-NULL (checked above), `k < count` readable frames by the caller's
            // contract.
            let f = unsafe { read_in(frames.add(k), "frames")? };
            inputs.push(frame_inputs(&f, &format!("frames[{k}]"))?);
        }
        // Lock in address order (a fixed order for every caller), refusing repeats.
        let mut order: Vec<usize> = (0..count).collect();
        order.sort_by_key(|&k| Arc::as_ptr(&handles[k]).addr());
        for pair in order.windows(2) {
            if Arc::ptr_eq(&handles[pair[0]], &handles[pair[1]]) {
                let (a, b) = (pair[0].min(pair[1]), pair[0].max(pair[1]));
                return Err(FfiError::value(format!(
                    "sessions[{b}] is the same session as sessions[{a}]: each session once"
                )));
            }
        }
        let mut guards: Vec<Option<MutexGuard<'_, Session>>> = (0..count).map(|_| None).collect();
        for &k in &order {
            guards[k] = Some(lock(&handles[k], "session")?);
        }
        let mut refs: Vec<&mut Session> = guards
            .iter_mut()
            .map(|g| &mut **g.as_mut().expect("every session locked"))
            .collect();
        let poses = aagc_runtime::push_sessions(&mut refs, &inputs)
            .map_err(|e| FfiError::from(e).hint_state("aagc_session_reset"))?;
        for (k, pose) in poses.iter().enumerate() {
            // SAFETY: `k < count` elements are writable by the caller's contract.
            unsafe {
                match pose {
                    Some(p) => {
                        out.write_at(k, pose_out(p));
                        has_pose.write_at(k, 1);
                    }
                    None => has_pose.write_at(k, 0),
                }
            }
        }
        Ok(())
    })
}

/// Most frames one `aagc_model_run` takes (4.6 hours at 60 Hz).
pub const AAGC_MAX_RUN_FRAMES: usize = 1_000_000;

/// Runs a whole recording offline: `frames[0 .. count]` through the model at once (every
/// recurrent direction over all frames, as onnxruntime runs the file), writing one pose per
/// frame to `out[0 .. count]`, each as a session gives it. The same poses as a session whose
/// lookahead covers the recording (within 1e-5), computed once instead of frame by frame.
///
/// - `model`: a live model handle.
/// - `frames`: caller-owned array of `count` frames (as `aagc_session_push` takes them), read
///   during the call.
/// - `count`: 0 to 1,000,000 (`AAGC_MAX_RUN_FRAMES`); with 0 nothing happens and `frames` and
///   `out` may be NULL.
/// - `calibration`: NULL for calibrated frames, or a finished calibration that converts raw
///   frames (as after `aagc_session_set_calibration`); borrowed for the call.
/// - `out`: caller-owned array of `count` poses; `out[t].frame` is `t`.
///
/// A bad frame gives `AAGC_BAD_VALUE` naming its index, and nothing is written. Thread-safe.
///
/// # Safety
/// `frames` is NULL or points to `count` readable frames; `out` is NULL or points to `count`
/// writable poses.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_run(
    model: *const AagcModel,
    frames: *const AagcFrame,
    count: usize,
    calibration: *const AagcCalibration,
    out: *mut AagcPose,
) -> AagcStatus {
    guard("aagc_model_run", || {
        let m = model_of(model, "model")?;
        if count == 0 {
            return Ok(());
        }
        if count > AAGC_MAX_RUN_FRAMES {
            return Err(FfiError::value(format!(
                "count {count}: one run takes at most {AAGC_MAX_RUN_FRAMES} frames (split the \
                 recording, or stream it through a session)"
            )));
        }
        let out = Out::new(out, "out")?;
        if frames.is_null() {
            return Err(FfiError::null("frames"));
        }
        let cal = if calibration.is_null() {
            None
        } else {
            Some(finished_of(calibration)?)
        };
        let inputs = (0..count)
            .map(|t| {
                // SAFETY: non-NULL (checked above), `t < count` readable frames by the
                // caller's contract.
                let f = unsafe { read_in(frames.add(t), "frames")? };
                frame_inputs(&f, &format!("frames[{t}]"))
            })
            .collect::<FfiResult<Vec<_>>>()?;
        let poses = aagc_runtime::run_frames(&m, &inputs, cal.as_ref())?;
        if poses.len() != count {
            return Err(FfiError::new(
                AagcStatus::AAGC_INTERNAL,
                format!("{} poses for {count} frames", poses.len()),
            ));
        }
        for (t, p) in poses.iter().enumerate() {
            // SAFETY: `t < count` elements are writable by the caller's contract.
            unsafe { out.write_at(t, pose_out(p)) };
        }
        Ok(())
    })
}

/// Ends the stream: writes the poses of every frame still pending, in frame order, to
/// `out[0 .. *written]`.
///
/// - `out`: caller-owned array of `capacity` poses; may be NULL only when `capacity` is 0.
/// - `written`: caller-owned, not NULL; receives the number of poses written.
///
/// If `capacity` is smaller than the number pending (`aagc_session_pending`), nothing is
/// written or consumed, `*written` is set to the number needed and `AAGC_BAD_LENGTH` is
/// returned. After a successful flush the session is ended: `aagc_session_push` needs an
/// `aagc_session_reset` first (flushing again writes nothing).
///
/// # Safety
/// `out` is NULL or points to `capacity` writable `AagcPose`s; `written` is NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_flush(
    session: *mut AagcSession,
    out: *mut AagcPose,
    capacity: usize,
    written: *mut usize,
) -> AagcStatus {
    guard("aagc_session_flush", || {
        let written = Out::new(written, "written")?;
        let s = session_of(session)?;
        let mut st = lock(&s, "session")?;
        let need = st.pending();
        if capacity < need {
            // SAFETY: checked non-NULL, writable by the caller's contract.
            unsafe { written.write(need) };
            return Err(FfiError::new(
                AagcStatus::AAGC_BAD_LENGTH,
                format!("capacity {capacity} is less than the {need} pending poses"),
            ));
        }
        if need > 0 && out.is_null() {
            return Err(FfiError::null("out"));
        }
        let out = Out::nullable(out);
        let poses = st.flush()?;
        if poses.len() != need {
            return Err(FfiError::new(
                AagcStatus::AAGC_INTERNAL,
                format!("flushed {} poses, {need} were pending", poses.len()),
            ));
        }
        for (i, p) in poses.iter().enumerate() {
            // SAFETY: `i < need <= capacity` elements are writable by the caller's contract.
            unsafe { out.write_at(i, pose_out(p)) };
        }
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { written.write(poses.len()) };
        Ok(())
    })
}

/// Attaches a copy of a finished calibration to a session: from then on
/// `aagc_session_push` takes raw sensor data and calibrates each frame. Must be called before
/// the first push or right after `aagc_session_reset` (`AAGC_WRONG_STATE` otherwise, and when
/// the calibration is not finished). Replaces an earlier calibration; the calibration handle
/// stays owned by the caller (it may be freed at once).
///
/// # Safety
/// None (both handles are checked).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_session_set_calibration(
    session: *mut AagcSession,
    calibration: *const AagcCalibration,
) -> AagcStatus {
    guard("aagc_session_set_calibration", || {
        let s = session_of(session)?;
        let cal = finished_of(calibration)?;
        lock(&s, "session")?
            .set_calibration(Some(cal))
            .map_err(|e| FfiError::from(e).hint_state("aagc_session_reset"))?;
        Ok(())
    })
}
