//! The bindings scenario (CONVENTIONS.md item 13): one model file, one fixed sequence of
//! frames, and the poses the Rust runtime streams from them, written for the C, C++, Python and
//! C# bindings, which run the same scenario through `libaagc` and compare within 1e-5
//! (`bindings/README.md`). Also one prepared real clip with its ground truth, which every
//! `examples/<language>` program streams.
//!
//! Written to `$CARGO_TARGET_TMPDIR/bindings-scenario/` (`target/tmp/bindings-scenario/`):
//! - `model.onnx`: the `small` preset, init perturbed by U(±0.05) (seed [`MODEL_SEED`]), with
//!   a root-motion head (Glorot init, seed [`MODEL_SEED`], biases U(±0.5)), so poses carry
//!   contacts, root velocity and translation;
//! - `frames.bin`: [`FRAMES`] frames of six sensors, quaternions (a sequence file, below);
//! - `expected.bin`: the poses of [`aagc_runtime::Session`] with lookahead [`LOOKAHEAD`] for
//!   `frames.bin`, in push order then flush order (a pose file, below);
//! - calibration: `calib_align.bin` ([`CALIB_FRAMES`] raw frames in which sensor 0 is held
//!   with its axes on the SMPL axes, TransPose's heading alignment), `calib_held.bin`
//!   ([`CALIB_FRAMES`] raw frames of a held T-pose), `calib_raw.bin` (the scenario motion as
//!   raw readings) and `expected_calibrated.bin` (the poses of a session with lookahead
//!   [`LOOKAHEAD`] fed `calib_raw.bin` through the calibration the runtime computes from the
//!   first two with default options: `C API: calibration_new(NULL)`, every alignment frame,
//!   every held frame, `finish(AAGC_TPOSE)`, `session_set_calibration`). The raw sensors sit
//!   on the bones at random angles, report orientations in a Z-up inertial frame turned by a
//!   heading of 2.2 rad, and free accelerations with a constant bias of 0.1 m/s² (removed by
//!   the acceleration offset);
//! - `clip.bin` (only with `../shared/data`): the prepared real clip [`CLIP`] (60 Hz, virtual
//!   IMUs), orientations as matrices, with ground truth.
//!
//! # File layouts (all little-endian; `f32` is IEEE 754 binary32)
//! Sequence file (`frames.bin`, `clip.bin`): 24-byte header, magic `b"AAGCSEQ1"`, then `u32`
//! frames `T`, `u32` orientation kind (0 = quaternion wxyz, 4 floats per sensor; 1 = rotation
//! matrix, 9 floats row-major; the values of `AAGC_ORIENTATION_*`), `u32` has-truth (0 or 1),
//! `u32` reserved (0). Then `f32 orientation[T][6][4 or 9]` (sensor → world, SMPL axes),
//! `f32 acceleration[T][6][3]` (free acceleration, world, m/s²) and, when has-truth is 1,
//! `f32 nodes[T][15][9]` (true pelvis-relative node rotations `R_pᵀ R_j`, row-major, as
//! `AagcPose.nodes`) and `f32 positions[T][24][3]` (true joint positions as
//! `AagcPose.positions` gives them: FK on the SMPL neutral skeleton of the pelvis sensor's
//! rotation times the 24-joint pose of the true nodes, non-node joints identity local rotation,
//! pelvis at the origin, world axes, metres). Sensor order: left forearm, right forearm, left
//! shank, right shank, head, pelvis.
//!
//! Pose file (`expected.bin`): 24-byte header, magic `b"AAGCPOS2"`, then `u32` poses `N`, `u32`
//! lookahead, `u32` frames pushed, `u32` poses returned by the pushes (the rest came from
//! flush). Then `N` records of 743 `f32`, the float fields of `AagcPose` in its order:
//! `nodes[15][9]`, `global[24][9]`, `local[24][9]`, `local_quat_wxyz[24][4]` (w ≥ 0; compare up
//! to sign), `positions[24][3]`, `contact[2]`, `root_velocity[3]`, `translation[3]` (zeros for
//! a model without a root-motion head). Record `i` is frame `i`.
//!
//! The runtime reads the sequence exactly as the bindings pass it: each `f32` widened to `f64`,
//! quaternions normalised and turned into matrices ([`quat_wxyz_to_matrix`]).

use std::path::{Path, PathBuf};

use aagc_body::graph::{NODE_JOINTS, NUM_NODES};
use aagc_body::metrics::paper_errors;
use aagc_body::rotation::{Axis, axis_angle_to_matrix, axis_rotation};
use aagc_body::rotation::{geodesic_angle, matrix_to_quat_wxyz, quat_wxyz_to_matrix};
use aagc_body::sensors::{NUM_SENSORS, PELVIS_SENSOR};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Body, Mat3, Skeleton, Vec3};
use aagc_data::formats::stream_file::{StreamFile, truth_positions};
use aagc_data::prepare::{self, PrepareOptions};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::calibration::{Calibration, CalibrationOptions, Heading, HeldPose, RawFrame};
use aagc_runtime::{LoadOptions, Model, PoseFrame, Session};
use aagc_tests::shared_data;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Frames of the scenario sequence.
const FRAMES: usize = 48;
/// Lookahead of the scenario session and of the examples' default.
const LOOKAHEAD: usize = 5;
/// Seed of the scenario model's parameters.
const MODEL_SEED: u64 = 13;
/// The real clip the examples stream (131_01: walk, 497 frames at 60 Hz).
const CLIP: &str = "cmu/131_01";
/// Frames of each calibration recording (the runtime's minimum is 30).
const CALIB_FRAMES: usize = 40;
/// Seed of the sensors' mounting rotations in the calibration scenario.
const MOUNT_SEED: u64 = 7;
/// Poses from the calibrated raw stream vs from the calibrated input, degrees (f32 inputs).
const CALIB_RECOVER_DEG: f64 = 0.01;
/// Floats per pose record of `expected.bin`.
const POSE_FLOATS: usize = 15 * 9 + 24 * 9 + 24 * 9 + 24 * 4 + 24 * 3 + 2 + 3 + 3;
/// Orientation kinds (the C API's `AAGC_ORIENTATION_QUAT_WXYZ`, `AAGC_ORIENTATION_MATRIX`).
const KIND_QUAT: u32 = 0;
const KIND_MATRIX: u32 = 1;
/// Ang Err computed from the clip file's truth vs `aagc_body::metrics` (degrees; the file
/// rounds the truth to f32).
const ANG_AGREE_DEG: f64 = 1e-3;
/// Pos Err computed from the clip file's world positions vs `aagc_body::metrics` (cm).
const POS_AGREE_CM: f64 = 1e-3;

fn out_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("bindings-scenario")
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_f32s(out: &mut Vec<u8>, v: impl IntoIterator<Item = f32>) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn mat_f32(r: &Mat3) -> impl Iterator<Item = f32> + '_ {
    (0..9).map(move |e| r[(e / 3, e % 3)] as f32)
}

fn mat_of(v: &[f32]) -> Mat3 {
    Mat3::from_fn(|i, j| f64::from(v[3 * i + j]))
}

/// Sensor data as the bindings pass it: `f32` orientations (4 or 9 floats per sensor) and
/// accelerations.
struct Sequence {
    kind: u32,
    ori: Vec<f32>,
    acc: Vec<f32>,
}

impl Sequence {
    fn per_sensor(&self) -> usize {
        if self.kind == KIND_QUAT { 4 } else { 9 }
    }

    fn frames(&self) -> usize {
        self.acc.len() / (NUM_SENSORS * 3)
    }

    /// Frame `t` as the runtime takes it (f32 widened to f64; quaternions normalised).
    fn frame(&self, t: usize) -> ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]) {
        let w = self.per_sensor();
        let ori = std::array::from_fn(|k| {
            let v = &self.ori[(t * NUM_SENSORS + k) * w..][..w];
            if self.kind == KIND_QUAT {
                quat_wxyz_to_matrix(std::array::from_fn(|i| f64::from(v[i])))
            } else {
                mat_of(v)
            }
        });
        let acc = std::array::from_fn(|k| {
            let v = &self.acc[(t * NUM_SENSORS + k) * 3..][..3];
            Vec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
        });
        (ori, acc)
    }

    /// Writes the sequence as a stream file (`aagc_data::formats::stream_file`).
    fn write(&self, path: &Path, truth: Option<(&[f32], &[f32])>) {
        StreamFile {
            kind: self.kind,
            ori: self.ori.clone(),
            acc: self.acc.clone(),
            truth: truth.map(|(n, p)| (n.to_vec(), p.to_vec())),
        }
        .write(path)
        .unwrap();
    }
}

/// The scenario frames: each sensor turns about its own fixed axis by a smooth angle (up to
/// 2.4 rad, so some quaternions have w < 0), with accelerations of a few m/s².
fn scenario_frames() -> Sequence {
    let (mut ori, mut acc) = (Vec::new(), Vec::new());
    for t in 0..FRAMES {
        let s = t as f64 / 60.0;
        for k in 0..NUM_SENSORS {
            let kf = k as f64;
            let axis = Vec3::new(
                (1.3 * kf + 0.5).sin(),
                (0.7 * kf + 0.2).cos(),
                (2.1 * kf + 1.1).sin(),
            )
            .normalize();
            let angle = 0.4 + 2.0 * (3.0 * s + 0.9 * kf).sin();
            let (h, c) = ((angle / 2.0).sin(), (angle / 2.0).cos());
            ori.extend([c, h * axis.x, h * axis.y, h * axis.z].map(|v| v as f32));
            let a = Vec3::new(
                (3.0 * s + kf).sin(),
                (2.0 * s + 0.5 * kf).cos(),
                (s + 2.0 * kf).sin(),
            ) * 3.0;
            acc.extend(a.iter().map(|&v| v as f32));
        }
    }
    Sequence {
        kind: KIND_QUAT,
        ori,
        acc,
    }
}

fn quat_f32(r: &Mat3) -> [f32; 4] {
    matrix_to_quat_wxyz(r).map(|v| v as f32)
}

/// Raw readings `R_IS = R_IM R_MB R_SBᵀ`, `a_I = R_IM a_M + bias` as a quaternion sequence.
fn raw_sequence(
    frames: &[([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS])],
    r_im: &Mat3,
    r_sb: &[Mat3; NUM_SENSORS],
    bias: &Vec3,
) -> Sequence {
    let (mut ori, mut acc) = (Vec::new(), Vec::new());
    for (o, a) in frames {
        for k in 0..NUM_SENSORS {
            ori.extend(quat_f32(&(r_im * o[k] * r_sb[k].transpose())));
            acc.extend((r_im * a[k] + bias).iter().map(|&v| v as f32));
        }
    }
    Sequence {
        kind: KIND_QUAT,
        ori,
        acc,
    }
}

fn raw_frames(seq: &Sequence) -> Vec<RawFrame> {
    (0..seq.frames())
        .map(|t| {
            let o = &seq.ori[t * NUM_SENSORS * 4..][..NUM_SENSORS * 4];
            let a = &seq.acc[t * NUM_SENSORS * 3..][..NUM_SENSORS * 3];
            RawFrame::from_quat_wxyz(t, o, a).unwrap()
        })
        .collect()
}

fn write_poses(
    path: &Path,
    poses: &[PoseFrame],
    lookahead: usize,
    pushed: usize,
    from_push: usize,
) {
    let mut b = b"AAGCPOS2".to_vec();
    for v in [poses.len(), lookahead, pushed, from_push] {
        put_u32(&mut b, v as u32);
    }
    for p in poses {
        let rec = pose_record(p);
        assert_eq!(rec.len(), POSE_FLOATS);
        put_f32s(&mut b, rec);
    }
    std::fs::write(path, &b).unwrap();
}

fn stream(model: &Model, seq: &Sequence, lookahead: usize) -> (Vec<PoseFrame>, usize) {
    let mut session = Session::new(model, lookahead).unwrap();
    let mut poses = Vec::new();
    for t in 0..seq.frames() {
        let (ori, acc) = seq.frame(t);
        poses.extend(session.push(&ori, &acc).unwrap());
    }
    let from_push = poses.len();
    poses.extend(session.flush().unwrap());
    (poses, from_push)
}

fn pose_record(p: &PoseFrame) -> Vec<f32> {
    let mut v = Vec::with_capacity(POSE_FLOATS);
    p.nodes.iter().for_each(|r| v.extend(mat_f32(r)));
    p.global.iter().for_each(|r| v.extend(mat_f32(r)));
    p.local.iter().for_each(|r| v.extend(mat_f32(r)));
    for r in &p.local {
        v.extend(matrix_to_quat_wxyz(r).map(|x| x as f32));
    }
    for q in &p.positions {
        v.extend(q.iter().map(|&x| x as f32));
    }
    match &p.root {
        Some(r) => {
            v.extend(r.contact.map(|x| x as f32));
            v.extend(r.velocity.iter().map(|&x| x as f32));
            v.extend(r.translation.iter().map(|&x| x as f32));
        }
        None => v.extend([0.0; 8]),
    }
    v
}

/// The scenario model; written to `path` when given (the clip test runs in parallel with the
/// scenario test and does not write it again).
fn scenario_model(path: Option<&Path>) -> Model {
    let config = ModelConfig::preset("small").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(MODEL_SEED);
    let params = Params::<f32>::init(&config, MODEL_SEED)
        .unwrap()
        .map(|v| v + rng.random_range(-0.05..0.05));
    let mut head = aagc_train::root_fit::init_head(15 * config.hidden, 16, MODEL_SEED);
    for b in [&mut head.b1, &mut head.bc, &mut head.bv] {
        b.data
            .iter_mut()
            .for_each(|v| *v = rng.random_range(-0.5..0.5));
    }
    let meta = ModelMetadata::new(config, serde_json::json!({"bindings_scenario": true}));
    let proto = aagc_onnx::export::export_with_root(&params, Some(&head), &meta).unwrap();
    match path {
        Some(path) => {
            aagc_onnx::export::write(path, &proto).unwrap();
            Model::load(path, LoadOptions::default()).unwrap()
        }
        None => {
            Model::from_proto(&proto, Path::new("scenario.onnx"), LoadOptions::default()).unwrap()
        }
    }
}

#[test]
fn scenario_files() {
    let dir = out_dir();
    std::fs::create_dir_all(&dir).unwrap();
    let model = scenario_model(Some(&dir.join("model.onnx")));
    let seq = scenario_frames();
    seq.write(&dir.join("frames.bin"), None);
    let (poses, from_push) = stream(&model, &seq, LOOKAHEAD);
    assert_eq!(poses.len(), FRAMES);
    assert_eq!(from_push, FRAMES - LOOKAHEAD);
    assert!(poses.iter().enumerate().all(|(t, p)| p.frame == t as u64));
    // The root moves, so the bindings' translations are compared on something.
    let end = poses
        .last()
        .and_then(|p| p.root)
        .expect("a root-motion head");
    assert!(end.translation.norm() > 0.05, "{end:?}");
    write_poses(
        &dir.join("expected.bin"),
        &poses,
        LOOKAHEAD,
        FRAMES,
        from_push,
    );
    println!(
        "wrote {}: {FRAMES} frames, lookahead {LOOKAHEAD}, {} poses ({from_push} from push)",
        dir.display(),
        poses.len()
    );

    // Calibration: the same motion seen by badly mounted sensors in a Z-up inertial frame.
    let mut rng = ChaCha8Rng::seed_from_u64(MOUNT_SEED);
    let r_sb: [Mat3; NUM_SENSORS] = std::array::from_fn(|_| {
        let v = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        axis_angle_to_matrix(v.normalize() * rng.random_range(0.3..2.5))
    });
    // SMPL +Y up -> inertial +Z up, then a heading about the inertial up.
    let y_up_to_z_up = axis_rotation(Axis::X, std::f64::consts::FRAC_PI_2);
    let r_im = axis_rotation(Axis::Z, 2.2) * y_up_to_z_up;
    assert!((r_im * Vec3::y() - Vec3::z()).norm() < 1e-12);
    let bias = Vec3::new(0.1, -0.05, 0.08);
    let motion: Vec<_> = (0..FRAMES).map(|t| seq.frame(t)).collect();
    let tpose = (
        HeldPose::TPose.bone_rotations(),
        [Vec3::zeros(); NUM_SENSORS],
    );
    let held = raw_sequence(&vec![tpose; CALIB_FRAMES], &r_im, &r_sb, &bias);
    // Sensor 0 held with its axes on the SMPL axes (R_IS = R_IM); the others as in the T-pose.
    let mut aligned_ori = tpose.0;
    aligned_ori[0] = r_sb[0];
    let align = raw_sequence(
        &vec![(aligned_ori, tpose.1); CALIB_FRAMES],
        &r_im,
        &r_sb,
        &bias,
    );
    let raw = raw_sequence(&motion, &r_im, &r_sb, &bias);
    align.write(&dir.join("calib_align.bin"), None);
    held.write(&dir.join("calib_held.bin"), None);
    raw.write(&dir.join("calib_raw.bin"), None);
    let align_frames = raw_frames(&align);
    let cal = Calibration::from_held_pose(
        Heading::AlignedSensor {
            frames: &align_frames,
            sensor: 0,
        },
        &raw_frames(&held),
        HeldPose::TPose,
        &CalibrationOptions::default(),
    )
    .unwrap();
    let mut session = Session::new(&model, LOOKAHEAD).unwrap();
    let mut calibrated = Vec::new();
    for f in raw_frames(&raw) {
        let (o, a) = cal.apply(&f);
        calibrated.extend(session.push(&o, &a).unwrap());
    }
    let from_push = calibrated.len();
    calibrated.extend(session.flush().unwrap());
    write_poses(
        &dir.join("expected_calibrated.bin"),
        &calibrated,
        LOOKAHEAD,
        FRAMES,
        from_push,
    );
    // The calibration recovers the mounting: the poses are those of the calibrated input.
    let worst = calibrated
        .iter()
        .zip(&poses)
        .flat_map(|(a, b)| {
            a.nodes
                .iter()
                .zip(&b.nodes)
                .map(|(x, y)| geodesic_angle(x, y))
        })
        .fold(0.0, f64::max);
    println!(
        "calibrated raw stream vs calibrated input: max node angle {:.2e} deg",
        worst.to_degrees()
    );
    assert!(worst.to_degrees() < CALIB_RECOVER_DEG, "{worst}");
}

#[test]
fn real_clip_file() {
    let Some(data) = shared_data() else { return };
    let found = prepare::discover(&[data.join("mocap")]);
    let file = found
        .files
        .iter()
        .find(|f| f.name == CLIP)
        .unwrap_or_else(|| panic!("clip {CLIP} not in {}", data.display()));
    let p = prepare::prepare_file(file, &PrepareOptions::default()).unwrap();
    let frames = p.imu.frames();
    let seq = Sequence {
        kind: KIND_MATRIX,
        ori: p.imu.ori.iter().flatten().flat_map(mat_f32).collect(),
        acc: p
            .imu
            .acc
            .iter()
            .flatten()
            .flat_map(|a| a.iter().map(|&v| v as f32))
            .collect(),
    };
    let skeleton = Skeleton::smpl(Body::Neutral);
    let truth: Vec<[Mat3; NUM_NODES]> = aagc_body::normalize::node_rotations(&p.motion);
    let nodes: Vec<f32> = truth.iter().flatten().flat_map(mat_f32).collect();
    assert_eq!(nodes, p.data.y, "truth nodes are the dataset's target Y");
    let positions: Vec<f32> = (0..frames)
        .flat_map(|t| truth_positions(&p.imu.ori[t][PELVIS_SENSOR], &truth[t], &skeleton))
        .flat_map(|q| q.iter().map(|&v| v as f32).collect::<Vec<_>>())
        .collect();
    let dir = out_dir();
    std::fs::create_dir_all(&dir).unwrap();
    seq.write(&dir.join("clip.bin"), Some((&nodes, &positions)));

    // The examples' errors, computed as they compute them (from the file), agree with
    // aagc_body::metrics on the same stream.
    let model = scenario_model(None);
    let (poses, _) = stream(&model, &seq, LOOKAHEAD);
    assert_eq!(poses.len(), frames);
    let file_truth: Vec<[Mat3; NUM_NODES]> = nodes
        .chunks_exact(NUM_NODES * 9)
        .map(|f| std::array::from_fn(|n| mat_of(&f[9 * n..9 * n + 9])))
        .collect();
    let pred: Vec<[Mat3; NUM_NODES]> = poses.iter().map(|q| q.nodes).collect();
    let metrics = paper_errors(&pred, &truth, &skeleton, 60.0);
    for (t, q) in poses.iter().enumerate() {
        let ang = (0..NUM_NODES)
            .map(|n| geodesic_angle(&q.nodes[n], &file_truth[t][n]).to_degrees())
            .sum::<f64>()
            / NUM_NODES as f64;
        let pos = NODE_JOINTS
            .iter()
            .map(|&j| {
                let g = &positions[(t * NUM_JOINTS + j) * 3..][..3];
                (q.positions[j] - Vec3::new(g[0].into(), g[1].into(), g[2].into())).norm()
            })
            .sum::<f64>()
            * 100.0
            / NUM_NODES as f64;
        assert!(
            (ang - metrics.ang_err_deg[t]).abs() < ANG_AGREE_DEG,
            "frame {t}: {ang} vs {}",
            metrics.ang_err_deg[t]
        );
        assert!(
            (pos - metrics.pos_err_cm[t]).abs() < POS_AGREE_CM,
            "frame {t}: {pos} vs {}",
            metrics.pos_err_cm[t]
        );
    }
    let m = metrics.means();
    println!(
        "wrote {}: {frames} frames; untrained scenario model, L = {LOOKAHEAD}: mean Ang Err {:.3} deg, Pos Err {:.3} cm",
        dir.join("clip.bin").display(),
        m.ang_err_deg,
        m.pos_err_cm
    );
}
