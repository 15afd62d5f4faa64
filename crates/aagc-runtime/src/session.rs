//! Stateful per-frame inference: push one frame of six sensors, get the pose of frame `t − L`.
//!
//! # How a bidirectional network streams (DESIGN.md, "Streaming a bidirectional network")
//! With lookahead `L`, the pose of frame `t` is emitted when frame `t + L` arrives, from the
//! window `W = [t, t + L]`:
//! - the input AAGC and layer 1's forward direction run once per frame as it arrives, carrying
//!   their state;
//! - layer 1's backward direction runs over `W` from a zero state at `t + L`; layer 1's output
//!   on `W` is the sum of both;
//! - each later layer's forward direction steps from its carried state (after `t − 1`) over
//!   the window's inputs (only frame `t`'s step is kept), its backward direction runs over the
//!   window from zero, and so on up to the output AAGC, which gives frame `t`.
//!
//! A TransPose-style pipeline (`aagc_model::tp`: three networks) streams as one deeper
//! network: stage 1 as above, except that its last layer gives the whole window; each later
//! stage reads the frames' scaled inputs with the previous stage's output on the window, and
//! every one of its layers runs as a later layer (forward from the carried state over the
//! window, backward from zero). Only stage 1's first layer runs incrementally.
//!
//! [`Session::flush`] ends the stream: the frames still waiting are emitted with the shorter
//! windows `[t, T − 1]`, and the session refuses further pushes until [`Session::reset`]. With `L ≥ T − 1` every window reaches the end of the sequence, and the
//! result equals the offline model (tested to 1e-5). The causal variant has no backward
//! direction and streams with `L = 0` exactly.
//!
//! Every recurrent step is the kernel of the `AagcLstm` op (`aagc_model::packed::PackedCell`) with
//! an explicit initial state, on the model's parameters packed once ([`Model::packed`], shared
//! by its sessions); the session holds no tract plan. Layer 1's backward input projection
//! `u_0 W_x` of a frame is computed once, when the frame is pushed, and reused by every window
//! the frame is in. No GEMM of a session keeps thread-local scratch, so pushing from many
//! threads costs no memory per thread.
//!
//! # Frames and units
//! Inputs are calibrated sensor data in the SMPL world frame (+Y up, +Z facing, +X the
//! subject's left, metres): per sensor (order left forearm, right forearm, left shank, right
//! shank, head, pelvis) the global rotation of the bone it is attached to (sensor → world) and
//! its free acceleration (gravity removed) in m/s², world frame. Raw sensors go through a
//! [`crate::calibration::Calibration`] first: attach one with [`Session::set_calibration`] and
//! [`Session::push`] takes raw readings and calibrates each frame (as `aagc_session_push` does
//! after `aagc_session_set_calibration`).

use std::collections::VecDeque;
use std::sync::Arc;

use aagc_body::fk::{self, Pose};
use aagc_body::graph::{NODE_JOINTS, NUM_NODES};
use aagc_body::imu::Imu;
use aagc_body::normalize::network_input;
use aagc_body::rotation::is_rotation;
use aagc_body::sensors::{NUM_SENSORS, PELVIS_SENSOR};
use aagc_body::skeleton::{NUM_JOINTS, PARENTS};
use aagc_body::translation::{FusionOptions, RootFusion, feet_of};
use aagc_body::{Body, Mat3, Skeleton, Vec3};
use aagc_model::packed::{Isa, PackedCell, PackedNet};

use crate::calibration::{Calibration, RawFrame};
use crate::error::{Result, RuntimeError};
use crate::model::Model;
use crate::resample::{DEFAULT_MAX_GAP, Resampler};

/// Input features per node (9 rotation entries, 3 accelerations).
const FEATURES: usize = 12;
/// Tolerance of the orthonormality check on input rotations (|R Rᵀ − I| entries).
pub const ROTATION_TOL: f64 = 1e-3;

/// The pose of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseFrame {
    /// Index of the frame this pose belongs to (0 = the first frame pushed since creation or
    /// [`Session::reset`]; with [`Session::push_at`], the grid frame counted from the first
    /// sample, across restarts).
    pub frame: u64,
    /// The 15 graph nodes' global rotations relative to the pelvis sensor (`R_pᵀ R_j`), the
    /// network output projected to SO(3); node order of `aagc_body::graph::NODE_JOINTS`.
    pub nodes: [Mat3; NUM_NODES],
    /// World-frame global rotations of the 24 SMPL joints: the root is the pelvis sensor's
    /// bone rotation, node joints are `R_p · nodes`, the other joints (ankles, feet, wrists,
    /// hands) follow their parent (identity local rotation).
    pub global: Pose,
    /// SMPL local rotations (child relative to parent; the root's is its global rotation):
    /// ready to drive an SMPL-style rig. Non-predicted joints are identity.
    pub local: Pose,
    /// The 24 joint positions by forward kinematics on the SMPL neutral skeleton, world axes,
    /// metres, pelvis at the origin (the root's own motion is [`PoseFrame::root`]).
    pub positions: [Vec3; NUM_JOINTS],
    /// The root's motion, when the model has a root-motion head (`aagc fit-root`); `None`
    /// otherwise.
    pub root: Option<RootMotion>,
}

/// The root's motion at one frame (a model with a root-motion head, `aagc_model::root`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RootMotion {
    /// Probability that SMPL `L_Foot` (0) and `R_Foot` (1) are planted.
    pub contact: [f64; 2],
    /// The regressed root velocity, world axes, m/s (the head's pelvis-frame velocity turned
    /// by the pelvis rotation).
    pub velocity: Vec3,
    /// The root (pelvis) position, world axes, metres: the planted foot's motion fused with
    /// the regressed velocity (`aagc_body::translation::RootFusion`), from the origin at the
    /// first frame since the session was made or reset (a timestamped stream's restart keeps
    /// the position and starts the fusion again).
    pub translation: Vec3,
}

/// A carried recurrent state `(h, c)`, each `[N, H]`; `None` = zero.
type State = Option<(Vec<f32>, Vec<f32>)>;

/// A frame waiting for its window to fill.
#[derive(Clone, Debug)]
struct Pending {
    /// `[N, 4H]` layer 1's backward input projection of this frame (`u_0 W_x`, computed once
    /// at push and reused by every window the frame is in); empty for a causal model.
    zb1: Vec<f32>,
    /// `[N, H]` layer-1 forward output `tanh(h)` (carried state).
    f1: Vec<f32>,
    /// `[N, 12]` the frame's input with the accelerations scaled, which every later stage of
    /// a TransPose-style pipeline reads (`aagc_model::tp`); empty for a standalone network.
    xs: Vec<f32>,
    /// The pelvis sensor's rotation (for world-frame outputs).
    pelvis: Mat3,
}

/// One stream of frames through a model. Independent of other sessions of the same model;
/// `Send`, not shared between threads (make one per stream).
#[derive(Clone, Debug)]
pub struct Session {
    /// The model's parameters packed for the kernels (shared by the model's sessions).
    net: Arc<PackedNet>,
    n: usize,
    h: usize,
    lookahead: usize,
    acc_scale: f32,
    skeleton: Skeleton,
    /// Frames pushed since creation or reset.
    pushed: u64,
    /// Frames emitted.
    emitted: u64,
    pending: VecDeque<Pending>,
    /// Carried forward state `(h, c)` per layer (layer 1: after the last pushed frame; later
    /// layers: after the last emitted frame); `None` = zero.
    fwd_state: Vec<State>,
    /// The calibration raw frames go through, if one is attached.
    calibration: Option<Calibration>,
    /// [`Session::flush`] was called: the stream has ended until [`Session::reset`].
    ended: bool,
    /// Threads each large GEMM of this session may use ([`Session::set_threads`]).
    threads: usize,
    /// The model's frame rate (the grid of [`Session::push_at`]).
    fps: f64,
    /// Longest gap [`Session::push_at`] bridges, seconds.
    max_gap: f64,
    /// The timestamped stream's grid, once [`Session::push_at`] was called (until reset).
    resampler: Option<Resampler>,
    /// The root trajectory so far (a model with a root-motion head).
    fusion: RootFusion,
}

/// A root trajectory at the origin of a stream at `fps`, with `opts`.
fn new_fusion(fps: f64, opts: FusionOptions) -> Result<RootFusion> {
    RootFusion::new(fps, Vec3::zeros(), opts).map_err(|e| RuntimeError::input("fps", e.to_string()))
}

/// Largest lookahead a session takes, frames (10 s at 60 Hz). A session buffers `L` frames and
/// runs each window of `L + 1`, so memory and time per frame grow with `L`; past a few
/// seconds offline inference ([`Model::run`]) is the better tool.
pub const MAX_LOOKAHEAD: usize = 600;

/// Most threads one session takes ([`Session::set_threads`]).
pub const MAX_SESSION_THREADS: usize = 16;

/// Largest free acceleration a session takes, m/s² (about 1000 g, beyond any IMU's range:
/// consumer sensors saturate at 16 g, impact sensors at 200–400 g). A larger value is a unit
/// or parsing error upstream, refused rather than fed to the network.
pub const MAX_ACCELERATION: f64 = 1e4;

impl Session {
    /// A session on `model` with lookahead `lookahead` frames (latency `lookahead / 60` s).
    ///
    /// # Errors
    /// A causal model (forward directions only) with `lookahead > 0`: it has nothing to look
    /// ahead with; a lookahead above [`MAX_LOOKAHEAD`].
    pub fn new(model: &Model, lookahead: usize) -> Result<Session> {
        let meta = model.metadata();
        let c = &meta.config;
        if lookahead > MAX_LOOKAHEAD {
            return Err(RuntimeError::input(
                "lookahead",
                format!(
                    "{lookahead} frames is more than the {MAX_LOOKAHEAD} (10 s) a session takes \
                     (aagc_runtime::session::MAX_LOOKAHEAD); run the model offline instead"
                ),
            ));
        }
        if !c.bidirectional && lookahead > 0 {
            return Err(RuntimeError::input(
                "lookahead",
                format!(
                    "{lookahead}, but model `{}` is causal (forward only): use 0",
                    c.name
                ),
            ));
        }
        let net = model.packed()?;
        // Every layer of every stage carries a forward state.
        let layers = net.stages().map(|s| s.layers.len()).sum();
        Ok(Session {
            net,
            n: c.nodes,
            h: c.hidden,
            lookahead,
            acc_scale: meta.acc_scale as f32,
            skeleton: Skeleton::smpl(Body::Neutral),
            pushed: 0,
            emitted: 0,
            pending: VecDeque::new(),
            fwd_state: vec![None; layers],
            calibration: None,
            ended: false,
            threads: 1,
            fps: meta.fps,
            max_gap: DEFAULT_MAX_GAP,
            resampler: None,
            fusion: new_fusion(meta.fps, model.fusion_options())?,
        })
    }

    /// Whether poses carry [`PoseFrame::root`] (the model has a root-motion head).
    pub fn has_root(&self) -> bool {
        self.net.root.is_some()
    }

    /// Lets this session's large products use up to `threads` threads (1, the default: the
    /// calling thread only). Each recurrent and projection GEMM of at least
    /// `aagc_model::packed::PAR_MIN_FLOPS` (every one at paper size, a window's projection at
    /// `medium`, none at `small`) is split over scoped threads that end before the push
    /// returns: a recurrent layer's steps by features (threads started once per layer and
    /// window, `PackedCell::run_projected_batch`), other products by output columns. Poses
    /// are bitwise those of one thread.
    ///
    /// # Errors
    /// `threads` of 0 or above [`MAX_SESSION_THREADS`].
    pub fn set_threads(&mut self, threads: usize) -> Result<()> {
        if threads == 0 || threads > MAX_SESSION_THREADS {
            return Err(RuntimeError::input(
                "threads",
                format!("{threads}: a session takes 1 to {MAX_SESSION_THREADS} threads"),
            ));
        }
        self.threads = threads;
        Ok(())
    }

    /// The threads set by [`Session::set_threads`].
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The lookahead L in frames.
    pub fn lookahead(&self) -> usize {
        self.lookahead
    }

    /// The latency in seconds (`L / 60`).
    pub fn latency_seconds(&self) -> f64 {
        self.lookahead as f64 / 60.0
    }

    /// Frames pushed since creation or the last reset.
    pub fn frames_pushed(&self) -> u64 {
        self.pushed
    }

    /// Frames pushed but not yet emitted: what [`Session::flush`] will return (at most `L`).
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Whether the stream has ended ([`Session::flush`] was called, no reset since).
    pub fn is_ended(&self) -> bool {
        self.ended
    }

    /// The attached calibration, if any.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// Attaches a calibration (or, with `None`, detaches it): from then on [`Session::push`]
    /// takes raw sensor readings (`R_IS_k` and accelerations as the calibration's options say)
    /// and calibrates each frame. Replaces an earlier calibration.
    ///
    /// # Errors
    /// [`RuntimeError::State`] once frames have been pushed: attach before the first push or
    /// right after [`Session::reset`] (a stream is calibrated throughout or not at all).
    pub fn set_calibration(&mut self, calibration: Option<Calibration>) -> Result<()> {
        if self.pushed > 0 {
            return Err(RuntimeError::state(format!(
                "the session has had {} frames pushed: attach the calibration before the \
                 first push or right after a reset",
                self.pushed
            )));
        }
        self.calibration = calibration;
        Ok(())
    }

    /// Forgets every frame and state: the next push is frame 0 of a new stream. Keeps the
    /// lookahead and the attached calibration.
    pub fn reset(&mut self) {
        self.pushed = 0;
        self.emitted = 0;
        self.pending.clear();
        self.fwd_state.iter_mut().for_each(|s| *s = None);
        self.ended = false;
        self.resampler = None;
        self.fusion = self.fusion.restarted_at(Vec3::zeros());
    }

    /// Sets the longest gap between two timestamped samples that [`Session::push_at`]
    /// bridges by interpolation, seconds (default [`DEFAULT_MAX_GAP`], 0.25 s); a longer gap
    /// restarts the stream (`crate::resample`).
    ///
    /// # Errors
    /// A value that is not finite, below two frame intervals or above
    /// [`crate::resample::MAX_MAX_GAP`].
    pub fn set_max_gap(&mut self, seconds: f64) -> Result<()> {
        Resampler::check_max_gap(self.fps, seconds)?;
        self.max_gap = seconds;
        Ok(())
    }

    /// The longest gap [`Session::push_at`] bridges, seconds.
    pub fn max_gap(&self) -> f64 {
        self.max_gap
    }

    /// The most poses one [`Session::push_at`] returns: `L + 1 + floor(max_gap · fps)` (a
    /// gap's interpolated frames, or a restart's pending poses and the new frame).
    pub fn max_poses_per_push_at(&self) -> usize {
        self.lookahead + Resampler::max_frames_per_sample(self.fps, self.max_gap)
    }

    /// Pushes one sample taken at time `timestamp` (seconds, any origin, increasing) at any
    /// rate, resampled onto the model's 60 Hz grid (`crate::resample`: slerp and linear
    /// interpolation, duplicates ignored, gaps up to [`Session::max_gap`] bridged, a longer gap
    /// restarts the stream after emitting its pending poses). Returns the poses that became
    /// ready, in frame order (zero, one, or several); [`PoseFrame::frame`] counts grid
    /// frames from the first sample, so `frame / 60` s after it.
    ///
    /// A session takes either timestamped samples or untimed frames ([`Session::push`]) until
    /// [`Session::reset`]. The sample is raw when a calibration is attached, as for
    /// [`Session::push`] (raw readings are interpolated, then calibrated).
    ///
    /// # Errors
    /// A timestamp that is not finite or goes back, anything [`Session::push`] refuses in the
    /// sample, untimed frames pushed before; the session is unchanged then.
    pub fn push_at(
        &mut self,
        timestamp: f64,
        ori: &[Mat3; NUM_SENSORS],
        acc: &[Vec3; NUM_SENSORS],
    ) -> Result<Vec<PoseFrame>> {
        if self.resampler.is_none() && self.pushed > 0 {
            return Err(RuntimeError::state(format!(
                "{} untimed frames were pushed (push): reset the session before pushing \
                 timestamped samples (push_at)",
                self.pushed
            )));
        }
        // Check the sample as a frame (and its calibration) before anything changes.
        self.prepare(ori, acc)?;
        let mut resampler = self
            .resampler
            .clone()
            .unwrap_or_else(|| Resampler::new(self.fps));
        let step = resampler.push(timestamp, &(*ori, *acc), self.max_gap)?;
        let mut out = Vec::new();
        if step.restart {
            out = self.flush()?;
            let at = self.fusion.position();
            self.reset();
            self.fusion = self.fusion.restarted_at(at);
            self.pushed = step.first;
            self.emitted = step.first;
        }
        self.resampler = Some(resampler);
        for f in &step.frames {
            if let Some(p) = push_batch(&mut [self], std::slice::from_ref(f))?
                .pop()
                .flatten()
            {
                out.push(p);
            }
        }
        Ok(out)
    }

    /// Pushes one frame and returns the pose of frame `pushed − L` once `L + 1` frames are in,
    /// else `None`.
    ///
    /// Without a calibration, the frame is calibrated sensor data (module doc: `ori[k]` the
    /// bone's global rotation, `acc[k]` free acceleration in m/s², world frame); with one
    /// ([`Session::set_calibration`]), raw readings that it converts first.
    ///
    /// # Errors
    /// A non-finite value or a matrix that is not a rotation (named by sensor and frame), or
    /// [`RuntimeError::State`] after [`Session::flush`]; the session is unchanged then.
    pub fn push(
        &mut self,
        ori: &[Mat3; NUM_SENSORS],
        acc: &[Vec3; NUM_SENSORS],
    ) -> Result<Option<PoseFrame>> {
        Ok(push_sessions(&mut [self], &[(*ori, *acc)])?.pop().flatten())
    }

    /// Ends the stream: emits every frame still waiting, with the windows that remain (frame
    /// order). Afterwards [`Session::push`] is refused until [`Session::reset`]; flushing again
    /// returns nothing.
    pub fn flush(&mut self) -> Result<Vec<PoseFrame>> {
        let mut out = Vec::with_capacity(self.pending.len());
        while !self.pending.is_empty() {
            let window: Vec<&Pending> = self.pending.iter().collect();
            let states = [&self.fwd_state[..]];
            let emitted = emit_windows(&self.net, self.threads, &[window], &states)?;
            let e = emitted
                .into_iter()
                .next()
                .expect("one window, one emission");
            self.pending.pop_front();
            out.push(self.commit_emission(e));
        }
        self.ended = true;
        Ok(out)
    }

    /// Checks one frame (and calibrates it when a calibration is attached) without changing
    /// the session: the network input and the pelvis rotation.
    fn prepare(&self, ori: &[Mat3; NUM_SENSORS], acc: &[Vec3; NUM_SENSORS]) -> Result<Prepared> {
        if self.ended {
            return Err(RuntimeError::state(
                "the stream has ended (flush was called): reset the session to start a new one",
            ));
        }
        let calibrated;
        let (ori, acc) = match &self.calibration {
            Some(c) => {
                let index = usize::try_from(self.pushed).unwrap_or(usize::MAX);
                calibrated = c.apply(&RawFrame::from_matrices(index, *ori, *acc)?);
                (&calibrated.0, &calibrated.1)
            }
            None => (ori, acc),
        };
        for k in 0..NUM_SENSORS {
            if ori[k].iter().any(|v| !v.is_finite()) || !is_rotation(&ori[k], ROTATION_TOL) {
                return Err(RuntimeError::input(
                    format!("orientation of sensor {k}"),
                    format!("frame {}: not a finite rotation matrix", self.pushed),
                ));
            }
            if acc[k].iter().any(|v| !v.is_finite()) {
                return Err(RuntimeError::input(
                    format!("acceleration of sensor {k}"),
                    format!("frame {}: not finite", self.pushed),
                ));
            }
            if let Some(v) = acc[k].iter().find(|v| v.abs() > MAX_ACCELERATION) {
                return Err(RuntimeError::input(
                    format!("acceleration of sensor {k}"),
                    format!(
                        "frame {}: {v} m/s² is beyond the {MAX_ACCELERATION} m/s² a session \
                         takes (aagc_runtime::session::MAX_ACCELERATION): check the unit",
                        self.pushed
                    ),
                ));
            }
        }
        Ok(Prepared {
            x: self.features(ori, acc),
            pelvis: ori[PELVIS_SENSOR],
        })
    }

    /// The network input of one frame, `[N, 12]` (the layout of
    /// `aagc_body::normalize::network_input`, accelerations times the model's `acc_scale`).
    fn features(&self, ori: &[Mat3; NUM_SENSORS], acc: &[Vec3; NUM_SENSORS]) -> Vec<f32> {
        let frame = Imu {
            fps: 60.0,
            ori: vec![*ori],
            acc: vec![*acc],
        };
        let mut x = network_input(&frame);
        if self.acc_scale != 1.0 {
            for node in x.chunks_exact_mut(FEATURES) {
                node[9..].iter_mut().for_each(|a| *a *= self.acc_scale);
            }
        }
        x
    }

    /// Applies an emission of the oldest pending frame (already popped by the caller): the
    /// later layers' carried states, the frame count, the pose.
    fn commit_emission(&mut self, e: Emission) -> PoseFrame {
        for (l, state) in e.states.into_iter().enumerate() {
            self.fwd_state[l + 1] = Some(state);
        }
        let frame = self.emitted;
        self.emitted += 1;
        let mut pose = self.pose(frame, &e.out, e.pelvis);
        if let Some((contact, velocity)) = e.root {
            self.fuse(&mut pose, contact, velocity, e.pelvis);
        }
        pose
    }

    /// Steps the root trajectory with one frame's head outputs (`contact` probabilities,
    /// pelvis-frame `velocity`, checked finite by the emission) and fills [`PoseFrame::root`].
    fn fuse(&mut self, pose: &mut PoseFrame, contact: [f32; 2], velocity: [f32; 3], pelvis: Mat3) {
        let contact = contact.map(f64::from);
        let velocity = pelvis * Vec3::from(velocity.map(f64::from));
        let feet = feet_of(&pose.positions);
        // The emission checked the head's outputs (finite; σ is in [0, 1]) and the feet come
        // from rotations, so the step cannot fail; were it to, the root would stay put.
        let translation = self
            .fusion
            .step(contact, feet, velocity)
            .unwrap_or_else(|_| self.fusion.position());
        pose.root = Some(RootMotion {
            contact,
            velocity,
            translation,
        });
    }

    fn pose(&self, frame: u64, out: &[f32], pelvis: Mat3) -> PoseFrame {
        let nodes = aagc_body::normalize::output_frame_rotations(out, true);
        let mut global = fk::identity_pose();
        for j in 0..NUM_JOINTS {
            global[j] = match (NODE_JOINTS.iter().position(|&q| q == j), PARENTS[j]) {
                (Some(k), _) => pelvis * nodes[k],
                (None, None) => pelvis,
                (None, Some(parent)) => global[parent],
            };
        }
        let local = fk::global_to_local(&global);
        let positions = fk::joint_positions(&global, Vec3::zeros(), &self.skeleton);
        PoseFrame {
            frame,
            nodes,
            global,
            local,
            positions,
            root: None,
        }
    }
}

/// Runs a whole sequence offline through `model`'s tract plan (every direction over all frames,
/// as [`Model::run`]) and returns one pose per frame, each as a session gives it (projected node
/// rotations, SMPL globals and locals, positions): what a session with a lookahead covering the
/// sequence emits, computed once instead of frame by frame. With `calibration`, the frames are
/// raw readings it converts (as after [`Session::set_calibration`]).
///
/// # Errors
/// Anything [`Session::push`] refuses in a frame, naming the frame; the model's errors.
pub fn run_frames(
    model: &Model,
    frames: &[SensorFrame],
    calibration: Option<&Calibration>,
) -> Result<Vec<PoseFrame>> {
    let mut s = Session::new(model, 0)?;
    s.calibration = calibration.cloned();
    let mut x = Vec::with_capacity(frames.len() * s.n * FEATURES);
    let mut pelvis = Vec::with_capacity(frames.len());
    for (t, (o, a)) in frames.iter().enumerate() {
        // The frame index in error messages (and of the calibration's frames).
        s.pushed = t as u64;
        let p = s.prepare(o, a)?;
        x.extend_from_slice(&p.x);
        pelvis.push(p.pelvis);
    }
    if frames.is_empty() {
        return Ok(Vec::new());
    }
    let out = model.run_all(&x)?;
    let per = out.pose.len() / frames.len();
    let mut poses = Vec::with_capacity(frames.len());
    for (t, (o, p)) in out.pose.chunks_exact(per).zip(pelvis).enumerate() {
        let mut pose = s.pose(t as u64, o, p);
        if let Some((contact, velocity)) = &out.root {
            let c = [contact[2 * t], contact[2 * t + 1]];
            let v = [velocity[3 * t], velocity[3 * t + 1], velocity[3 * t + 2]];
            s.fuse(&mut pose, c, v, p);
        }
        poses.push(pose);
    }
    Ok(poses)
}

/// One frame of six sensors as [`Session::push`] takes it: rotations, then accelerations.
pub use crate::resample::SensorFrame;

/// Largest number of sessions one [`push_sessions`] call takes.
pub const MAX_BATCH_SESSIONS: usize = 4096;

/// Pushes one frame into each of several sessions of one model at once (`frames[k]` into
/// `sessions[k]`) and returns what each [`Session::push`] would return, in the same order.
///
/// The products of all sessions run together: the input AAGC and layer 1's forward step as
/// one GEMM of `B · 15` rows, and the windows of the sessions that emit (grouped by window
/// length) step their cells side by side
/// (`aagc_model::packed::PackedCell::run_projected_batch`). Every pose is **bitwise** the one
/// the session would give on its own. The sessions may have different lookaheads,
/// calibrations and histories; their products use the most threads set on any of them
/// ([`Session::set_threads`]).
///
/// # Errors
/// A frame count that is not the session count, more than [`MAX_BATCH_SESSIONS`] sessions,
/// sessions of different models (the same [`Model`] value or its clones: each load packs its
/// own weights), a session that takes timestamped samples ([`Session::push_at`]), or any
/// error [`Session::push`] gives, prefixed with the session's index. On any error no session
/// changes.
pub fn push_sessions(
    sessions: &mut [&mut Session],
    frames: &[SensorFrame],
) -> Result<Vec<Option<PoseFrame>>> {
    if let Some(k) = sessions.iter().position(|s| s.resampler.is_some()) {
        let e = RuntimeError::state(
            "this session takes timestamped samples (push_at was called): reset it before \
             pushing untimed frames",
        );
        return Err(if sessions.len() == 1 {
            e
        } else {
            e.in_session(k)
        });
    }
    push_batch(sessions, frames)
}

/// [`push_sessions`] without the check that no session is timestamped (the frames are on
/// the grid already: [`Session::push_at`] pushes through here).
fn push_batch(
    sessions: &mut [&mut Session],
    frames: &[SensorFrame],
) -> Result<Vec<Option<PoseFrame>>> {
    let count = sessions.len();
    if frames.len() != count {
        return Err(RuntimeError::input(
            "frames",
            format!("{} frames for {count} sessions (one each)", frames.len()),
        ));
    }
    if count > MAX_BATCH_SESSIONS {
        return Err(RuntimeError::input(
            "sessions",
            format!("{count}: a batched push takes at most {MAX_BATCH_SESSIONS} sessions"),
        ));
    }
    let Some(first) = sessions.first() else {
        return Ok(Vec::new());
    };
    let net = Arc::clone(&first.net);
    let (n, h) = (first.n, first.h);
    let nh = n * h;
    if let Some(k) = sessions.iter().position(|s| !Arc::ptr_eq(&s.net, &net)) {
        return Err(RuntimeError::input(
            "sessions",
            format!(
                "session {k} is of another model than session 0: a batched push takes \
                 sessions of one loaded model"
            ),
        ));
    }
    let in_session = |k: usize, e: RuntimeError| if count == 1 { e } else { e.in_session(k) };
    let prepared = sessions
        .iter()
        .zip(frames)
        .enumerate()
        .map(|(k, (s, (o, a)))| s.prepare(o, a).map_err(|e| in_session(k, e)))
        .collect::<Result<Vec<_>>>()?;
    let threads = sessions.iter().map(|s| s.threads).max().unwrap_or(1);

    // The input AAGC, layer 1's forward step and backward projection of every frame at once.
    let mut x = Vec::with_capacity(count * n * FEATURES);
    for p in &prepared {
        x.extend_from_slice(&p.x);
    }
    // A TransPose-style pipeline scales the accelerations (in its ONNX graph too) and keeps
    // the scaled frame for its later stages.
    let pipeline = !net.next.is_empty();
    if pipeline {
        x = aagc_model::tp::scaled_input(&x);
    }
    let u0 = net.inp.run(Isa::Best, &x)?;
    let (fwd, bwd) = &net.layers[0];
    let init: Vec<_> = sessions
        .iter()
        .map(|s| s.fwd_state[0].as_ref().map(|(a, b)| (&a[..], &b[..])))
        .collect();
    let z = fwd.project_par(Isa::Best, threads, &u0)?;
    let run = fwd.run_projected_batch(Isa::Best, threads, z, count, false, &init)?;
    let zb1 = match bwd {
        Some(b) => b.project_par(Isa::Best, threads, &u0)?,
        None => Vec::new(),
    };
    let g4n = 4 * nh;
    let fresh: Vec<Pending> = prepared
        .iter()
        .enumerate()
        .map(|(k, p)| Pending {
            zb1: zb1.get(k * g4n..(k + 1) * g4n).unwrap_or(&[]).to_vec(),
            f1: run.out[k * nh..(k + 1) * nh].to_vec(),
            xs: if pipeline {
                x[k * n * FEATURES..(k + 1) * n * FEATURES].to_vec()
            } else {
                Vec::new()
            },
            pelvis: p.pelvis,
        })
        .collect();

    // The sessions that emit, grouped by window length; each group's windows run together.
    let mut emissions: Vec<Option<Emission>> = (0..count).map(|_| None).collect();
    let mut lengths: Vec<usize> = sessions
        .iter()
        .filter(|s| s.pending.len() >= s.lookahead)
        .map(|s| s.pending.len() + 1)
        .collect();
    lengths.sort_unstable();
    lengths.dedup();
    for w in lengths {
        let members: Vec<usize> = (0..count)
            .filter(|&k| {
                let s = &sessions[k];
                s.pending.len() >= s.lookahead && s.pending.len() + 1 == w
            })
            .collect();
        let windows: Vec<Vec<&Pending>> = members
            .iter()
            .map(|&k| sessions[k].pending.iter().chain([&fresh[k]]).collect())
            .collect();
        let states: Vec<&[State]> = members
            .iter()
            .map(|&k| &sessions[k].fwd_state[..])
            .collect();
        let emitted = emit_windows(&net, threads, &windows, &states)
            .map_err(|e| in_session(members[0], e))?;
        for (k, e) in members.into_iter().zip(emitted) {
            emissions[k] = Some(e);
        }
    }

    // Nothing has failed: commit.
    let layer1 = run.h_last.chunks_exact(nh).zip(run.c_last.chunks_exact(nh));
    let mut out = Vec::with_capacity(count);
    for (((s, p), (h1, c1)), e) in sessions.iter_mut().zip(fresh).zip(layer1).zip(emissions) {
        s.fwd_state[0] = Some((h1.to_vec(), c1.to_vec()));
        s.pending.push_back(p);
        s.pushed += 1;
        out.push(e.map(|e| {
            s.pending.pop_front();
            s.commit_emission(e)
        }));
    }
    Ok(out)
}

/// A frame checked and turned into the network input ([`Session::prepare`]).
struct Prepared {
    /// `[N, 12]` network input.
    x: Vec<f32>,
    pelvis: Mat3,
}

/// What emitting the oldest frame of a window computes, before any session changes.
struct Emission {
    /// `[N, F_out]` network output of the window's first frame.
    out: Vec<f32>,
    /// Carried forward state `(h, c)` of layers `1..` after that frame.
    states: Vec<(Vec<f32>, Vec<f32>)>,
    /// The frame's pelvis rotation.
    pelvis: Mat3,
    /// The root-motion head's contact probabilities and pelvis-frame velocity of the frame.
    root: Option<([f32; 2], [f32; 3])>,
}

/// The emission of each window's first frame, the windows (of equal length, one per
/// session, each with its sessions' carried states `states[b]`) stepped together: layer 1
/// from the per-frame buffers (backward over the window from zero), each later layer forward
/// from the carried state (keeping the state after the first frame) and backward from zero,
/// then the output AAGC; a pipeline's later stages after it, as the module doc says. Buffers
/// are time-major `[w, B, N, ·]`.
fn emit_windows(
    net: &PackedNet,
    threads: usize,
    windows: &[Vec<&Pending>],
    states: &[&[State]],
) -> Result<Vec<Emission>> {
    let g = windows.len();
    let w = windows.first().map_or(0, Vec::len);
    let (fwd1, bwd1) = &net.layers[0];
    let (n, h) = (fwd1.nodes(), fwd1.hidden());
    let gnh = g * n * h;
    // The window's frames of one per-frame buffer, time-major (slice copies: a `flat_map`
    // collect was an eighth of a `small` push).
    let gather = |f: &dyn Fn(&Pending) -> &[f32]| -> Vec<f32> {
        let mut v = Vec::with_capacity(w * g * f(windows[0][0]).len());
        for t in 0..w {
            for win in windows {
                v.extend_from_slice(f(win[t]));
            }
        }
        v
    };
    let cell = |c: &PackedCell, x: &[f32], backward, init: &[Option<(&[f32], &[f32])>]| {
        let z = c.project_par(Isa::Best, threads, x)?;
        c.run_projected_batch(Isa::Best, threads, z, g, backward, init)
    };
    let zeros = vec![None; g];
    let mut y = gather(&|q| &q.f1);
    if let Some(bwd) = bwd1 {
        let b =
            bwd.run_projected_batch(Isa::Best, threads, gather(&|q| &q.zb1), g, true, &zeros)?;
        y.iter_mut().zip(&b.out).for_each(|(a, b)| *a += b);
    }
    let stages: Vec<&PackedNet> = net.stages().collect();
    let mut carried: Vec<Vec<(Vec<f32>, Vec<f32>)>> = vec![Vec::new(); g];
    // Index of the layer in the carried states (all stages' layers in order).
    let mut global = 0;
    for (k, stage) in stages.iter().enumerate() {
        let skip = if k == 0 {
            1
        } else {
            // A later stage reads the scaled input and the previous stage's output on the
            // whole window; every one of its layers runs as a later layer.
            let prev = stages[k - 1].out.run(Isa::Best, &y)?;
            let input = aagc_model::tp::stage_input(&gather(&|q| &q.xs), &prev, k);
            y = stage.inp.run(Isa::Best, &input)?;
            0
        };
        global += skip;
        let layers = stage.layers.len();
        let final_stage = k + 1 == stages.len();
        for l in skip..layers {
            let (fwd, bwd) = &stage.layers[l];
            // The last layer's forward output is needed at the first frame only.
            let span = if final_stage && l + 1 == layers { 1 } else { w };
            let init: Vec<_> = states
                .iter()
                .map(|st| st[global].as_ref().map(|(a, b)| (&a[..], &b[..])))
                .collect();
            let first = cell(fwd, &y[..gnh], false, &init)?;
            let mut next = first.out.clone();
            let per = first
                .h_last
                .chunks_exact(n * h)
                .zip(first.c_last.chunks_exact(n * h));
            if span > 1 {
                let init: Vec<_> = per.clone().map(|(a, b)| Some((a, b))).collect();
                let rest = cell(fwd, &y[gnh..span * gnh], false, &init)?;
                next.extend_from_slice(&rest.out);
            }
            for (c, (a, b)) in carried.iter_mut().zip(per) {
                c.push((a.to_vec(), b.to_vec()));
            }
            if let Some(bwd) = bwd {
                let b = cell(bwd, &y, true, &zeros)?;
                next.iter_mut().zip(&b.out).for_each(|(a, b)| *a += b);
            }
            y = next;
            global += 1;
        }
    }
    let last = stages.last().expect("one network at least");
    let out = last.out.run(Isa::Best, &y[..gnh])?;
    let session = std::path::Path::new("<session>");
    let root = match &net.root {
        Some(head) => {
            let (c, v) = head.run(Isa::Best, &y[..gnh])?;
            crate::model::check_output(&c, 2, session)?;
            crate::model::check_output(&v, 3, session)?;
            Some((c, v))
        }
        None => None,
    };
    let per_out = out.len() / g.max(1);
    let mut emitted = Vec::with_capacity(g);
    for (k, ((o, states), win)) in out
        .chunks_exact(per_out)
        .zip(carried)
        .zip(windows)
        .enumerate()
    {
        crate::model::check_output(o, o.len(), session)?;
        emitted.push(Emission {
            out: o.to_vec(),
            states,
            pelvis: win[0].pelvis,
            root: root.as_ref().map(|(c, v)| {
                (
                    [c[2 * k], c[2 * k + 1]],
                    [v[3 * k], v[3 * k + 1], v[3 * k + 2]],
                )
            }),
        });
    }
    Ok(emitted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LoadOptions, Model};
    use aagc_body::rotation::{axis_angle_to_matrix, geodesic_angle, project_so3};
    use aagc_model::{ModelConfig, Params};
    use aagc_onnx::ModelMetadata;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::path::Path;

    /// Streaming with a window that reaches the end vs the offline tract model, per rotation
    /// entry (both projected to SO(3)).
    const STREAM_ABS_TOL: f64 = 1e-5;

    fn model(preset: &str, seed: u64) -> Model {
        let config = ModelConfig::preset(preset).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let params = Params::<f32>::init(&config, seed)
            .unwrap()
            .map(|v| v + rng.random_range(-0.05..0.05));
        let meta = ModelMetadata::new(config, serde_json::json!({}));
        let proto = aagc_onnx::export::export(&params, &meta).unwrap();
        Model::from_proto(&proto, Path::new("mem.onnx"), LoadOptions::default()).unwrap()
    }

    /// A smooth random sensor stream: rotations about slowly turning axes, accelerations
    /// of a few m/s².
    fn stream(frames: usize, seed: u64) -> Imu {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let axes: Vec<Vec3> = (0..NUM_SENSORS)
            .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5))
            .collect();
        let (ori, acc) = (0..frames)
            .map(|t| {
                let s = t as f64 / 60.0;
                let ori = std::array::from_fn(|k| {
                    axis_angle_to_matrix(axes[k] * (2.0 * s + k as f64).sin())
                });
                let acc = std::array::from_fn(|k| axes[k] * 8.0 * (3.0 * s + k as f64).cos());
                (ori, acc)
            })
            .unzip();
        Imu {
            fps: 60.0,
            ori,
            acc,
        }
    }

    fn offline_nodes(model: &Model, imu: &Imu) -> Vec<[Mat3; NUM_NODES]> {
        let pose = model
            .run(&aagc_body::normalize::network_input(imu))
            .unwrap();
        aagc_body::normalize::output_rotations(&pose, true)
    }

    fn streamed(model: &Model, imu: &Imu, lookahead: usize) -> Vec<PoseFrame> {
        let mut s = Session::new(model, lookahead).unwrap();
        let mut out = Vec::new();
        for (o, a) in imu.ori.iter().zip(&imu.acc) {
            out.extend(s.push(o, a).unwrap());
        }
        out.extend(s.flush().unwrap());
        out
    }

    fn max_diff(a: &[PoseFrame], b: &[[Mat3; NUM_NODES]]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .flat_map(|(p, q)| p.nodes.iter().zip(q).map(|(x, y)| (x - y).abs().max()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_window_to_the_end_equals_offline() {
        for (preset, frames, lookahead) in
            [("small", 30, 29), ("small", 30, 100), ("causal", 25, 0)]
        {
            let m = model(preset, 3);
            let imu = stream(frames, 9);
            let e = max_diff(&streamed(&m, &imu, lookahead), &offline_nodes(&m, &imu));
            assert!(e < STREAM_ABS_TOL, "{preset} L = {lookahead}: {e:e}");
        }
    }

    #[test]
    fn short_lookahead_differs_but_emits_every_frame_in_order() {
        let m = model("small", 4);
        let imu = stream(40, 2);
        let offline = offline_nodes(&m, &imu);
        let mut s = Session::new(&m, 3).unwrap();
        for t in 0..3 {
            assert!(s.push(&imu.ori[t], &imu.acc[t]).unwrap().is_none());
        }
        let first = s.push(&imu.ori[3], &imu.acc[3]).unwrap().unwrap();
        assert_eq!(first.frame, 0);
        let out = streamed(&m, &imu, 3);
        assert!(out.iter().enumerate().all(|(t, p)| p.frame == t as u64));
        // Windows shorter than the sequence see less future than the offline model (even the
        // last frames: layer 2's carried forward state saw earlier, shorter windows).
        assert_eq!(out.len(), 40);
        assert!(max_diff(&out, &offline) > 100.0 * STREAM_ABS_TOL);
    }

    #[test]
    fn threads_give_bitwise_the_same_poses() {
        // Paper size: its products are above PAR_MIN_FLOPS, so they are split.
        let model = model("paper", 4);
        let imu = stream(9, 2);
        let mut one = Session::new(&model, 3).unwrap();
        let mut two = Session::new(&model, 3).unwrap();
        two.set_threads(2).unwrap();
        assert_eq!(two.threads(), 2);
        for t in 0..imu.ori.len() {
            let a = one.push(&imu.ori[t], &imu.acc[t]).unwrap();
            let b = two.push(&imu.ori[t], &imu.acc[t]).unwrap();
            assert_eq!(a, b, "frame {t}");
        }
        assert_eq!(one.flush().unwrap(), two.flush().unwrap());
        for bad in [0, MAX_SESSION_THREADS + 1] {
            let e = two.set_threads(bad).unwrap_err().to_string();
            assert!(e.contains("threads") && e.contains(&bad.to_string()), "{e}");
        }
        assert_eq!(two.threads(), 2);
    }

    /// Sessions pushed together, with different lookaheads, histories and streams, give
    /// bitwise the poses each gives alone (the ends flushed on their own).
    #[test]
    fn batched_pushes_are_bitwise_separate_sessions() {
        for (preset, lookaheads) in [("small", &[0, 1, 3, 5, 5, 2][..]), ("causal", &[0, 0, 0])] {
            let m = model(preset, 12);
            let streams: Vec<Imu> = (0..lookaheads.len() as u64)
                .map(|k| stream(14, 20 + k))
                .collect();
            // Session k starts k frames late (the others are mid-stream by then), and
            // session 1 is reset at frame 6, so windows of several lengths and sessions with
            // and without carried state meet in one push.
            let start = |k: usize| k.min(4);
            let mut alone: Vec<Session> = lookaheads
                .iter()
                .map(|&l| Session::new(&m, l).unwrap())
                .collect();
            let mut together = alone.clone();
            let (mut want, mut got) =
                (vec![Vec::new(); alone.len()], vec![Vec::new(); alone.len()]);
            for t in 0..14 {
                let active: Vec<usize> = (0..alone.len()).filter(|&k| t >= start(k)).collect();
                if t == 6 {
                    alone[1].reset();
                    together[1].reset();
                }
                let frames: Vec<SensorFrame> = active
                    .iter()
                    .map(|&k| (streams[k].ori[t - start(k)], streams[k].acc[t - start(k)]))
                    .collect();
                for (&k, (o, a)) in active.iter().zip(&frames) {
                    want[k].extend(alone[k].push(o, a).unwrap());
                }
                let mut refs: Vec<&mut Session> = together
                    .iter_mut()
                    .enumerate()
                    .filter(|(k, _)| active.contains(k))
                    .map(|(_, s)| s)
                    .collect();
                for (&k, pose) in active
                    .iter()
                    .zip(push_sessions(&mut refs, &frames).unwrap())
                {
                    got[k].extend(pose);
                }
            }
            for k in 0..alone.len() {
                want[k].extend(alone[k].flush().unwrap());
                got[k].extend(together[k].flush().unwrap());
                assert!(!want[k].is_empty());
                assert_eq!(got[k], want[k], "{preset}: session {k}");
            }
        }
    }

    #[test]
    fn a_bad_batch_is_refused_whole_and_names_the_session() {
        let m = model("small", 13);
        let imu = stream(4, 9);
        let mut a = Session::new(&m, 1).unwrap();
        let mut b = Session::new(&m, 1).unwrap();
        let good = (imu.ori[0], imu.acc[0]);
        let mut bad = good;
        bad.1[3].y = f64::NAN;
        let e = push_sessions(&mut [&mut a, &mut b], &[good, bad])
            .unwrap_err()
            .to_string();
        assert!(e.contains("session 1: acceleration of sensor 3"), "{e}");
        assert_eq!((a.frames_pushed(), b.frames_pushed()), (0, 0));
        let e = push_sessions(&mut [&mut a, &mut b], &[good])
            .unwrap_err()
            .to_string();
        assert!(e.contains("1 frames for 2 sessions"), "{e}");
        let other = model("small", 13);
        let mut c = Session::new(&other, 1).unwrap();
        let e = push_sessions(&mut [&mut a, &mut c], &[good, good])
            .unwrap_err()
            .to_string();
        assert!(e.contains("session 1 is of another model"), "{e}");
        b.flush().unwrap();
        let e = push_sessions(&mut [&mut a, &mut b], &[good, good])
            .unwrap_err()
            .to_string();
        assert!(e.contains("session 1: the stream has ended"), "{e}");
        assert_eq!(a.frames_pushed(), 0);
        assert!(push_sessions(&mut [], &[]).unwrap().is_empty());
    }

    #[test]
    fn outputs_are_consistent_rigs() {
        let m = model("small", 5);
        let imu = stream(6, 1);
        for p in streamed(&m, &imu, 2) {
            let pelvis = imu.ori[p.frame as usize][PELVIS_SENSOR];
            assert!(geodesic_angle(&p.global[0], &pelvis) < 1e-9);
            for (k, &j) in NODE_JOINTS.iter().enumerate() {
                assert!(geodesic_angle(&p.global[j], &(pelvis * p.nodes[k])) < 1e-9);
            }
            // Wrists keep their parent's rotation; locals compose back to globals.
            assert!(geodesic_angle(&p.local[20], &Mat3::identity()) < 1e-9);
            let back = fk::local_to_global(&p.local);
            assert!(
                back.iter()
                    .zip(&p.global)
                    .all(|(a, b)| geodesic_angle(a, b) < 1e-9)
            );
            assert!(p.positions[0].norm() < 1e-12);
        }
    }

    #[test]
    fn reset_starts_a_new_stream_and_sessions_are_independent() {
        let m = model("small", 6);
        let imu = stream(12, 3);
        let once = streamed(&m, &imu, 2);
        let mut s = Session::new(&m, 2).unwrap();
        let other = stream(5, 8);
        for (o, a) in other.ori.iter().zip(&other.acc) {
            s.push(o, a).unwrap();
        }
        s.reset();
        let mut again = Vec::new();
        for (o, a) in imu.ori.iter().zip(&imu.acc) {
            again.extend(s.push(o, a).unwrap());
        }
        again.extend(s.flush().unwrap());
        assert_eq!(again, once);
        let threads: Vec<Vec<PoseFrame>> = std::thread::scope(|sc| {
            let hs: Vec<_> = (0..4).map(|_| sc.spawn(|| streamed(&m, &imu, 2))).collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert!(threads.iter().all(|t| *t == once));
    }

    #[test]
    fn bad_frames_are_refused_and_leave_the_session_unchanged() {
        let m = model("small", 7);
        let imu = stream(3, 4);
        let mut s = Session::new(&m, 0).unwrap();
        let mut ori = imu.ori[0];
        ori[2][(0, 0)] = f64::NAN;
        let e = s.push(&ori, &imu.acc[0]).unwrap_err().to_string();
        assert!(e.contains("sensor 2") && e.contains("frame 0"), "{e}");
        let mut ori = imu.ori[0];
        ori[4] *= 2.0;
        assert!(
            s.push(&ori, &imu.acc[0])
                .unwrap_err()
                .to_string()
                .contains("sensor 4")
        );
        let mut acc = imu.acc[0];
        acc[5].x = f64::INFINITY;
        assert!(
            s.push(&imu.ori[0], &acc)
                .unwrap_err()
                .to_string()
                .contains("acceleration of sensor 5")
        );
        assert_eq!(s.frames_pushed(), 0);
        let e = Session::new(&model("causal", 1), 5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("causal"), "{e}");
    }

    #[test]
    fn flush_ends_the_stream_until_a_reset() {
        let m = model("small", 3);
        let imu = stream(8, 5);
        let mut s = Session::new(&m, 3).unwrap();
        let mut emitted = 0;
        for (t, (o, a)) in imu.ori.iter().zip(&imu.acc).enumerate() {
            emitted += usize::from(s.push(o, a).unwrap().is_some());
            assert_eq!(s.pending(), (t + 1).min(3), "after frame {t}");
        }
        assert_eq!(emitted, 5);
        assert!(!s.is_ended());
        assert_eq!(s.flush().unwrap().len(), 3);
        assert!(s.is_ended());
        assert_eq!(s.pending(), 0);
        let e = s.push(&imu.ori[0], &imu.acc[0]).unwrap_err();
        assert!(matches!(e, RuntimeError::State { .. }), "{e}");
        assert!(e.to_string().contains("flush"), "{e}");
        assert_eq!(s.frames_pushed(), 8, "a refused push changes nothing");
        assert!(
            s.flush().unwrap().is_empty(),
            "a second flush writes nothing"
        );
        s.reset();
        assert!(!s.is_ended());
        assert!(s.push(&imu.ori[0], &imu.acc[0]).unwrap().is_none());
        assert_eq!(s.pending(), 1);
    }

    #[test]
    fn an_attached_calibration_converts_raw_frames() {
        use crate::calibration::CalibrationOptions;
        let m = model("small", 11);
        let imu = stream(12, 6);
        let r_mi = axis_angle_to_matrix(Vec3::new(0.3, -1.1, 0.4));
        let r_sb =
            std::array::from_fn(|k| axis_angle_to_matrix(Vec3::new(0.1 * k as f64, 0.2, -0.3)));
        let offset = std::array::from_fn(|k| Vec3::new(0.05 * k as f64, -0.1, 0.2));
        let opts = CalibrationOptions::default();
        let cal = Calibration::from_parts(r_mi, r_sb, offset, &opts).unwrap();
        // Raw readings that the calibration maps back onto `imu`: R_IS = R_MIᵀ R_MB R_SBᵀ and
        // a_I = R_MIᵀ (a_M + offset) (inertial frame, free acceleration: the default options).
        let raw: Vec<_> = (0..imu.frames())
            .map(|t| {
                let ori = std::array::from_fn(|k| {
                    project_so3(&(r_mi.transpose() * imu.ori[t][k] * r_sb[k].transpose()))
                });
                let acc = std::array::from_fn(|k| r_mi.transpose() * (imu.acc[t][k] + offset[k]));
                (ori, acc)
            })
            .collect();
        let mut plain = Session::new(&m, 2).unwrap();
        let mut calibrated = Session::new(&m, 2).unwrap();
        calibrated.set_calibration(Some(cal.clone())).unwrap();
        assert_eq!(calibrated.calibration(), Some(&cal));
        let (mut want, mut got) = (Vec::new(), Vec::new());
        for t in 0..imu.frames() {
            want.extend(plain.push(&imu.ori[t], &imu.acc[t]).unwrap());
            got.extend(calibrated.push(&raw[t].0, &raw[t].1).unwrap());
        }
        want.extend(plain.flush().unwrap());
        got.extend(calibrated.flush().unwrap());
        assert_eq!(want.len(), imu.frames());
        let worst = want
            .iter()
            .zip(&got)
            .flat_map(|(a, b)| {
                a.nodes
                    .iter()
                    .zip(&b.nodes)
                    .map(|(x, y)| (x - y).abs().max())
            })
            .fold(0.0, f64::max);
        assert!(
            worst < STREAM_ABS_TOL,
            "calibrated stream differs by {worst:.3e}"
        );
        let e = calibrated.set_calibration(None).unwrap_err();
        assert!(matches!(e, RuntimeError::State { .. }), "{e}");
        calibrated.reset();
        calibrated.set_calibration(None).unwrap();
        assert!(calibrated.calibration().is_none());
    }

    /// `imu`'s frames pushed with timestamps `t0 + i / 60` (exactly on the grid), flushed.
    fn streamed_at(s: &mut Session, imu: &Imu, t0: f64) -> Vec<PoseFrame> {
        let mut out = Vec::new();
        for (i, (o, a)) in imu.ori.iter().zip(&imu.acc).enumerate() {
            out.extend(s.push_at(t0 + i as f64 / 60.0, o, a).unwrap());
        }
        out.extend(s.flush().unwrap());
        out
    }

    #[test]
    fn timestamps_on_the_grid_give_the_untimed_poses_bitwise() {
        let m = model("small", 21);
        let imu = stream(40, 4);
        for lookahead in [0, 3] {
            let want = streamed(&m, &imu, lookahead);
            let mut s = Session::new(&m, lookahead).unwrap();
            assert_eq!(streamed_at(&mut s, &imu, 1234.5), want, "L = {lookahead}");
        }
    }

    #[test]
    fn a_long_gap_flushes_restarts_and_keeps_counting_frames() {
        let m = model("small", 22);
        let imu = stream(30, 5);
        let mut s = Session::new(&m, 2).unwrap();
        let mut got = Vec::new();
        for i in 0..10 {
            got.extend(
                s.push_at(i as f64 / 60.0, &imu.ori[i], &imu.acc[i])
                    .unwrap(),
            );
        }
        assert_eq!(got.len(), 8);
        // 1 s without data: frames 0..10 are emitted (flush), frame 69 starts a new stream.
        let t = 9.0 / 60.0 + 1.0;
        got.extend(s.push_at(t, &imu.ori[10], &imu.acc[10]).unwrap());
        assert_eq!(got.len(), 10);
        assert_eq!(got.last().unwrap().frame, 9);
        assert!(got.iter().enumerate().all(|(i, p)| p.frame == i as u64));
        for j in 1..5 {
            got.extend(
                s.push_at(t + j as f64 / 60.0, &imu.ori[10 + j], &imu.acc[10 + j])
                    .unwrap(),
            );
        }
        got.extend(s.flush().unwrap());
        let restarted: Vec<u64> = got[10..].iter().map(|p| p.frame).collect();
        assert_eq!(restarted, vec![69, 70, 71, 72, 73]);
        // The new stream is a fresh one: its poses are those of a new session fed frames 10...
        let mut fresh = Session::new(&m, 2).unwrap();
        let mut want = Vec::new();
        for i in 10..15 {
            want.extend(fresh.push(&imu.ori[i], &imu.acc[i]).unwrap());
        }
        want.extend(fresh.flush().unwrap());
        for (a, b) in got[10..].iter().zip(&want) {
            assert_eq!(a.nodes, b.nodes);
        }
    }

    #[test]
    fn timed_and_untimed_pushes_do_not_mix_and_bad_samples_change_nothing() {
        let m = model("small", 23);
        let imu = stream(5, 6);
        let mut s = Session::new(&m, 0).unwrap();
        s.push(&imu.ori[0], &imu.acc[0]).unwrap();
        let e = s.push_at(0.0, &imu.ori[1], &imu.acc[1]).unwrap_err();
        assert!(e.to_string().contains("reset the session"), "{e}");
        s.reset();
        s.push_at(0.0, &imu.ori[0], &imu.acc[0]).unwrap();
        let e = s.push(&imu.ori[1], &imu.acc[1]).unwrap_err();
        assert!(e.to_string().contains("timestamped"), "{e}");
        let mut other = Session::new(&m, 0).unwrap();
        let e =
            push_sessions(&mut [&mut other, &mut s], &[(imu.ori[1], imu.acc[1]); 2]).unwrap_err();
        assert!(e.to_string().contains("session 1"), "{e}");
        let mut bad = imu.acc[1];
        bad[2].x = f64::NAN;
        assert!(s.push_at(1.0 / 60.0, &imu.ori[1], &bad).is_err());
        assert!(s.push_at(-1.0, &imu.ori[1], &imu.acc[1]).is_err());
        let p = s.push_at(1.0 / 60.0, &imu.ori[1], &imu.acc[1]).unwrap();
        assert_eq!(p.iter().map(|p| p.frame).collect::<Vec<_>>(), vec![1]);
        assert!(s.set_max_gap(0.0).is_err());
        s.set_max_gap(0.5).unwrap();
        assert_eq!(s.max_poses_per_push_at(), 31);
    }

    #[test]
    fn an_offline_run_equals_a_window_to_the_end_and_names_a_bad_frame() {
        let m = model("small", 24);
        let imu = stream(30, 7);
        let frames: Vec<SensorFrame> = imu
            .ori
            .iter()
            .copied()
            .zip(imu.acc.iter().copied())
            .collect();
        let offline = run_frames(&m, &frames, None).unwrap();
        let streamed = streamed(&m, &imu, 29);
        assert_eq!(offline.len(), 30);
        let nodes: Vec<[Mat3; NUM_NODES]> = offline.iter().map(|p| p.nodes).collect();
        assert!(max_diff(&streamed, &nodes) < STREAM_ABS_TOL);
        assert!(offline.iter().enumerate().all(|(i, p)| p.frame == i as u64));
        for (a, b) in offline.iter().zip(&streamed) {
            let d = a
                .positions
                .iter()
                .zip(&b.positions)
                .map(|(x, y)| (x - y).norm())
                .fold(0.0, f64::max);
            assert!(d < 1e-4, "positions differ by {d} m");
        }
        let mut bad = frames.clone();
        bad[17].1[2].y = f64::NAN;
        let e = run_frames(&m, &bad, None).unwrap_err();
        assert!(e.to_string().contains("frame 17"), "{e}");
        assert!(run_frames(&m, &[], None).unwrap().is_empty());
    }
}
