//! The C ABI called from Rust: results equal the runtime's `Session` (and the offline model),
//! and misuse gets a status and a message.

// Calling the C ABI from Rust needs `unsafe`; each block states what it passes.
#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char};
use std::path::{Path, PathBuf};
use std::ptr::{null, null_mut};

use aagc::*;
use aagc_body::rotation::{axis_angle_to_matrix, geodesic_angle, quat_wxyz_to_matrix};
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::calibration::HeldPose;
use aagc_runtime::{LoadOptions, Model, PoseFrame, Session};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use AagcStatus::*;

/// FFI vs the runtime's session on the same f32 inputs (every pose entry).
const FFI_ABS_TOL: f64 = 1e-5;
/// A window reaching the end vs the offline tract model (node rotation entries).
const OFFLINE_ABS_TOL: f64 = 1e-5;
/// Raw sensors through a noise-free calibration vs perfectly mounted sensors (node rotation
/// entries): only the f32 rounding of the raw frames differs.
const CALIBRATED_ABS_TOL: f64 = 1e-4;

/// Exports an untrained `preset` network with perturbed parameters (so outputs vary) to
/// `dir/<preset>.onnx`.
fn export(dir: &Path, preset: &str, seed: u64) -> PathBuf {
    export_with(dir, preset, seed, false)
}

/// [`export`], with a root-motion head (Glorot init, seed `seed`) when `root`, to
/// `dir/<preset>-root.onnx`.
fn export_with(dir: &Path, preset: &str, seed: u64, root: bool) -> PathBuf {
    let config = ModelConfig::preset(preset).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let params = Params::<f32>::init(&config, seed)
        .unwrap()
        .map(|v| v + rng.random_range(-0.05..0.05));
    let head = root.then(|| aagc_train::root_fit::init_head(15 * config.hidden, 8, seed));
    let meta = ModelMetadata::new(config, serde_json::json!({"test": "aagc-ffi abi"}));
    let proto = aagc_onnx::export::export_with_root(&params, head.as_ref(), &meta).unwrap();
    let path = dir.join(format!("{preset}{}.onnx", if root { "-root" } else { "" }));
    aagc_onnx::export::write(&path, &proto).unwrap();
    path
}

fn c_path(p: &Path) -> CString {
    CString::new(p.to_str().unwrap()).unwrap()
}

fn load(path: &Path) -> *mut AagcModel {
    let mut m = null_mut();
    // SAFETY: valid C string and out-pointer.
    let s = unsafe { aagc_model_load(c_path(path).as_ptr(), &mut m) };
    assert_eq!(s, AAGC_OK, "{}", last_error());
    m
}

fn new_session(model: *const AagcModel, lookahead: u32) -> *mut AagcSession {
    let mut s = null_mut();
    // SAFETY: valid out-pointer.
    assert_eq!(
        unsafe { aagc_session_new(model, lookahead, &mut s) },
        AAGC_OK,
        "{}",
        last_error()
    );
    s
}

fn last_error() -> String {
    let mut buf = vec![0 as c_char; 1024];
    // SAFETY: 1024 writable bytes.
    unsafe { aagc_last_error(buf.as_mut_ptr(), buf.len()) };
    // SAFETY: NUL-terminated by aagc_last_error.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

/// Asserts `status == want` and that the call left a message naming `func` and holding
/// `needle`.
#[track_caller]
fn expect(status: AagcStatus, want: AagcStatus, func: &str, needle: &str) {
    let msg = last_error();
    assert_eq!(status, want, "{msg}");
    assert!(
        msg.starts_with(func) && msg.contains(needle),
        "`{msg}` lacks `{func}` / `{needle}`"
    );
    aagc_clear_last_error();
}

/// A smooth random sensor stream: rotations about slowly turning axes, accelerations of a
/// few m/s².
fn stream(frames: usize, seed: u64) -> Vec<([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS])> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let axes: Vec<Vec3> = (0..NUM_SENSORS)
        .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5))
        .collect();
    (0..frames)
        .map(|t| {
            let s = t as f64 / 60.0;
            let ori = std::array::from_fn(|k| {
                axis_angle_to_matrix(axes[k] * 2.0 * (2.0 * s + k as f64).sin())
            });
            let acc = std::array::from_fn(|k| axes[k] * 8.0 * (3.0 * s + k as f64).cos());
            (ori, acc)
        })
        .collect()
}

/// What the library should see of a frame: the f32 values back in f64, quaternions
/// normalised (an independent re-statement of the ABI's reading rules).
fn as_seen(f: &AagcFrame) -> ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]) {
    let ori = std::array::from_fn(|k| {
        let r = &f.orientation[k];
        if f.orientation_kind == AAGC_ORIENTATION_QUAT_WXYZ {
            let q = [r[0], r[1], r[2], r[3]].map(f64::from);
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            quat_wxyz_to_matrix(q.map(|v| v / n))
        } else {
            Mat3::from_fn(|i, j| f64::from(r[3 * i + j]))
        }
    });
    let acc = std::array::from_fn(|k| Vec3::from(f.acceleration[k].map(f64::from)));
    (ori, acc)
}

/// Pushes every frame and flushes; returns the poses in order.
fn run_ffi(session: *mut AagcSession, frames: &[AagcFrame]) -> Vec<AagcPose> {
    let mut out = Vec::new();
    for f in frames {
        let mut pose = AagcPose::ZERO;
        let mut has = 9u8;
        // SAFETY: valid pointers.
        let s = unsafe { aagc_session_push(session, f, &mut pose, &mut has) };
        assert_eq!(s, AAGC_OK, "{}", last_error());
        assert!(has <= 1);
        if has == 1 {
            out.push(pose);
        }
    }
    let mut pending = 0usize;
    // SAFETY: valid pointers.
    assert_eq!(
        unsafe { aagc_session_pending(session, &mut pending) },
        AAGC_OK
    );
    let mut rest = vec![AagcPose::ZERO; pending];
    let mut written = usize::MAX;
    // SAFETY: `pending` writable poses.
    let s = unsafe { aagc_session_flush(session, rest.as_mut_ptr(), rest.len(), &mut written) };
    assert_eq!((s, written), (AAGC_OK, pending), "{}", last_error());
    out.extend(rest);
    out
}

fn run_rust(model: &Model, lookahead: usize, frames: &[AagcFrame]) -> Vec<PoseFrame> {
    let mut s = Session::new(model, lookahead).unwrap();
    let mut out = Vec::new();
    for f in frames {
        let (o, a) = as_seen(f);
        out.extend(s.push(&o, &a).unwrap());
    }
    out.extend(s.flush().unwrap());
    out
}

/// Largest absolute difference of two equally long sequences of equally long rows.
fn max_abs<'a>(
    a: impl IntoIterator<Item = &'a [f32]>,
    b: impl IntoIterator<Item = Vec<f64>>,
) -> f64 {
    let a: Vec<&[f32]> = a.into_iter().collect();
    let b: Vec<Vec<f64>> = b.into_iter().collect();
    assert_eq!(a.len(), b.len(), "row counts");
    assert!(!a.is_empty(), "nothing to compare");
    a.iter()
        .zip(&b)
        .flat_map(|(x, y)| {
            assert_eq!(x.len(), y.len(), "row lengths");
            x.iter().zip(y).map(|(p, q)| (f64::from(*p) - q).abs())
        })
        .fold(0.0, f64::max)
}

fn rows(m: &Mat3) -> Vec<f64> {
    (0..9).map(|i| m[(i / 3, i % 3)]).collect()
}

/// Largest difference between FFI poses and runtime poses over every field.
fn pose_diff(ffi: &[AagcPose], rust: &[PoseFrame]) -> f64 {
    assert_eq!(ffi.len(), rust.len());
    let mut e: f64 = 0.0;
    for (p, q) in ffi.iter().zip(rust) {
        assert_eq!(p.frame, q.frame);
        e = e.max(max_abs(
            p.nodes.iter().map(|r| &r[..]),
            q.nodes.iter().map(rows),
        ));
        e = e.max(max_abs(
            p.global.iter().map(|r| &r[..]),
            q.global.iter().map(rows),
        ));
        e = e.max(max_abs(
            p.local.iter().map(|r| &r[..]),
            q.local.iter().map(rows),
        ));
        e = e.max(max_abs(
            p.positions.iter().map(|r| &r[..]),
            q.positions.iter().map(|v| vec![v.x, v.y, v.z]),
        ));
        // The root motion: present exactly when the runtime has it, the same values.
        assert_eq!(p.has_root, u32::from(q.root.is_some()));
        match &q.root {
            Some(r) => {
                let root = [
                    r.contact.to_vec(),
                    vec![r.velocity.x, r.velocity.y, r.velocity.z],
                    vec![r.translation.x, r.translation.y, r.translation.z],
                ];
                e = e.max(max_abs(
                    [&p.contact[..], &p.root_velocity[..], &p.translation[..]],
                    root,
                ));
            }
            None => {
                assert_eq!(
                    (p.contact, p.root_velocity, p.translation),
                    ([0.0; 2], [0.0; 3], [0.0; 3])
                );
            }
        }
        // The quaternions are the same rotations as the local matrices.
        for (qu, m) in p.local_quat_wxyz.iter().zip(&q.local) {
            assert!(qu[0] >= 0.0);
            let r = quat_wxyz_to_matrix(qu.map(f64::from));
            e = e.max(geodesic_angle(&r, m));
        }
    }
    e
}

/// A TransPose-style pipeline file (three networks) loads and streams through the C ABI as
/// any model does, pose for pose the runtime's (offline and L = 5), and has no root.
#[test]
fn a_transpose_pipeline_streams_through_the_abi() {
    let dir = tempfile::tempdir().unwrap();
    let path = export_with(dir.path(), "small-tp", 13, false);
    let model = load(&path);
    let rust_model = Model::load(&path, LoadOptions::default()).unwrap();
    let frames: Vec<AagcFrame> = stream(20, 9)
        .iter()
        .map(|(o, a)| AagcFrame::from_matrices(o, a))
        .collect();
    for lookahead in [0, 5] {
        let s = new_session(model, lookahead);
        let ffi = run_ffi(s, &frames);
        let rust = run_rust(&rust_model, lookahead as usize, &frames);
        assert_eq!(ffi.len(), frames.len());
        assert!(ffi.iter().all(|p| p.has_root == 0));
        let e = pose_diff(&ffi, &rust);
        assert!(e < FFI_ABS_TOL, "L = {lookahead}: {e:e}");
        // SAFETY: live handle.
        assert_eq!(unsafe { aagc_session_free(s) }, AAGC_OK);
    }
    // SAFETY: live handle.
    assert_eq!(unsafe { aagc_model_free(model) }, AAGC_OK);
}

/// A model with a root-motion head: the ABI reports it in the model info and every pose
/// carries the runtime's contacts, velocity and translation (offline and streamed).
#[test]
fn the_root_motion_reaches_the_abi() {
    let dir = tempfile::tempdir().unwrap();
    let path = export_with(dir.path(), "small", 12, true);
    let model = load(&path);
    let rust_model = Model::load(&path, LoadOptions::default()).unwrap();
    let mut info = AagcModelInfo {
        hidden: 0,
        layers: 0,
        nodes: 0,
        bidirectional: 0,
        fps: 0.0,
        has_root: 0,
        reserved: 9,
    };
    // SAFETY: valid pointers.
    assert_eq!(unsafe { aagc_model_info(model, &mut info) }, AAGC_OK);
    assert_eq!((info.has_root, info.reserved), (1, 0));
    let frames: Vec<AagcFrame> = stream(30, 8)
        .iter()
        .map(|(o, a)| AagcFrame::from_matrices(o, a))
        .collect();
    for lookahead in [0, 5] {
        let s = new_session(model, lookahead);
        let ffi = run_ffi(s, &frames);
        let rust = run_rust(&rust_model, lookahead as usize, &frames);
        assert!(rust.iter().all(|p| p.root.is_some()));
        let e = pose_diff(&ffi, &rust);
        assert!(e < FFI_ABS_TOL, "L = {lookahead}: {e:e}");
        let end = ffi.last().unwrap().translation;
        assert!(
            end.iter().any(|v| v.abs() > 1e-3),
            "the root moves: {end:?}"
        );
        // SAFETY: live handle.
        assert_eq!(unsafe { aagc_session_free(s) }, AAGC_OK);
    }
    // SAFETY: live handle.
    assert_eq!(unsafe { aagc_model_free(model) }, AAGC_OK);
}

#[test]
fn streaming_through_the_abi_equals_the_runtime_session() {
    let dir = tempfile::tempdir().unwrap();
    let path = export(dir.path(), "small", 11);
    let model = load(&path);
    let rust_model = Model::load(&path, LoadOptions::default()).unwrap();
    let mut info = AagcModelInfo {
        hidden: 0,
        layers: 0,
        nodes: 0,
        bidirectional: 9,
        fps: 0.0,
        has_root: 9,
        reserved: 9,
    };
    // SAFETY: valid pointers.
    assert_eq!(unsafe { aagc_model_info(model, &mut info) }, AAGC_OK);
    let want = AagcModelInfo {
        hidden: 64,
        layers: 2,
        nodes: 15,
        bidirectional: 1,
        fps: 60.0,
        has_root: 0,
        reserved: 0,
    };
    assert_eq!(info, want);
    let data = stream(24, 5);
    for (kind, lookahead) in [
        ("matrix", 0),
        ("quat", 0),
        ("matrix", 3),
        ("quat", 5),
        ("matrix", 40),
    ] {
        let frames: Vec<AagcFrame> = data
            .iter()
            .map(|(o, a)| match kind {
                "quat" => AagcFrame::from_quaternions(o, a),
                _ => AagcFrame::from_matrices(o, a),
            })
            .collect();
        let s = new_session(model, lookahead);
        let (mut l, mut secs) = (0u32, 0.0f64);
        // SAFETY: valid pointers.
        assert_eq!(
            unsafe { aagc_session_latency(s, &mut l, &mut secs) },
            AAGC_OK
        );
        assert_eq!((l, secs), (lookahead, lookahead as f64 / 60.0));
        let ffi = run_ffi(s, &frames);
        assert_eq!(ffi.len(), data.len());
        let rust = run_rust(&rust_model, lookahead as usize, &frames);
        let e = pose_diff(&ffi, &rust);
        println!("{kind} L = {lookahead}: max |ffi - runtime| = {e:.2e}");
        assert!(e < FFI_ABS_TOL, "{kind} L = {lookahead}: {e:e}");
        // Reset replays the same stream.
        // SAFETY: live handle.
        assert_eq!(unsafe { aagc_session_reset(s) }, AAGC_OK);
        let again = run_ffi(s, &frames);
        assert_eq!(again, ffi);
        // SAFETY: live handle.
        assert_eq!(unsafe { aagc_session_free(s) }, AAGC_OK);
    }
    // An independent path: L >= T equals the offline tract model.
    let frames: Vec<AagcFrame> = data
        .iter()
        .map(|(o, a)| AagcFrame::from_matrices(o, a))
        .collect();
    let s = new_session(model, 100);
    let ffi = run_ffi(s, &frames);
    let imu = aagc_body::imu::Imu {
        fps: 60.0,
        ori: frames.iter().map(|f| as_seen(f).0).collect(),
        acc: frames.iter().map(|f| as_seen(f).1).collect(),
    };
    let mut offline = rust_model
        .run(&aagc_body::normalize::network_input(&imu))
        .unwrap();
    aagc_runtime::project_so3(&mut offline);
    let e = max_abs(
        ffi.iter().flat_map(|p| p.nodes.iter().map(|r| &r[..])),
        offline
            .chunks_exact(9)
            .map(|c| c.iter().map(|v| f64::from(*v)).collect()),
    );
    println!("L = 100 over 24 frames: max |ffi - offline| = {e:.2e}");
    assert!(e < OFFLINE_ABS_TOL, "{e:e}");
    // The comparison can fail: a short lookahead sees less future than the offline model.
    let s3 = new_session(model, 3);
    let short = run_ffi(s3, &frames);
    let e3 = max_abs(
        short.iter().flat_map(|p| p.nodes.iter().map(|r| &r[..])),
        offline
            .chunks_exact(9)
            .map(|c| c.iter().map(|v| f64::from(*v)).collect()),
    );
    println!("L = 3 over 24 frames: max |ffi - offline| = {e3:.2e}");
    assert!(e3 > 100.0 * OFFLINE_ABS_TOL, "{e3:e}");
    // SAFETY: live handles.
    unsafe {
        assert_eq!(aagc_session_free(s3), AAGC_OK);
        assert_eq!(aagc_session_free(s), AAGC_OK);
        assert_eq!(aagc_model_free(model), AAGC_OK);
    }
}

#[test]
fn sessions_on_many_threads_share_one_model_and_outlive_it() {
    let dir = tempfile::tempdir().unwrap();
    let model = load(&export(dir.path(), "causal", 3));
    let frames: Vec<AagcFrame> = stream(12, 8)
        .iter()
        .map(|(o, a)| AagcFrame::from_matrices(o, a))
        .collect();
    let s = new_session(model, 0);
    let once = run_ffi(s, &frames);
    // SAFETY: live handle.
    assert_eq!(unsafe { aagc_session_free(s) }, AAGC_OK);
    // Raw pointers are not Send: pass the handle as its integer value.
    let m = model as usize;
    let results: Vec<Vec<AagcPose>> = std::thread::scope(|sc| {
        let hs: Vec<_> = (0..6)
            .map(|_| {
                sc.spawn(|| {
                    let s = new_session(m as *const AagcModel, 0);
                    let out = run_ffi(s, &frames);
                    // SAFETY: live handle.
                    assert_eq!(unsafe { aagc_session_free(s) }, AAGC_OK);
                    out
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(results.iter().all(|r| *r == once));
    // Freeing the model leaves its sessions working.
    let s = new_session(model, 0);
    // SAFETY: live handles.
    unsafe {
        assert_eq!(aagc_model_free(model), AAGC_OK);
        assert_eq!(aagc_session_reset(s), AAGC_OK);
    }
    assert_eq!(run_ffi(s, &frames), once);
    // SAFETY: live handle.
    assert_eq!(unsafe { aagc_session_free(s) }, AAGC_OK);
}

#[test]
fn misuse_gets_a_status_and_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = export(dir.path(), "causal", 4);
    let model = load(&path);
    let good = AagcFrame::from_matrices(&stream(1, 1)[0].0, &stream(1, 1)[0].1);
    let mut pose = AagcPose::ZERO;
    let mut has = 0u8;
    let mut m_out: *mut AagcModel = 0x1234 as *mut AagcModel;
    // SAFETY (whole block): every pointer passed is NULL, valid, or a handle value that the
    // library must detect without dereferencing.
    unsafe {
        // Loading.
        expect(
            aagc_model_load(null(), &mut m_out),
            AAGC_NULL_ARGUMENT,
            "aagc_model_load",
            "`path`",
        );
        assert!(m_out.is_null(), "*out is NULL after a failure");
        let p = c_path(&path);
        expect(
            aagc_model_load(p.as_ptr(), null_mut()),
            AAGC_NULL_ARGUMENT,
            "aagc_model_load",
            "`out`",
        );
        let missing = c_path(&dir.path().join("missing.onnx"));
        expect(
            aagc_model_load(missing.as_ptr(), &mut m_out),
            AAGC_IO,
            "aagc_model_load",
            "missing.onnx",
        );
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.onnx");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        expect(
            aagc_model_load(c_path(&cut).as_ptr(), &mut m_out),
            AAGC_BAD_MODEL,
            "aagc_model_load",
            "cut.onnx",
        );
        std::fs::write(&cut, b"").unwrap();
        expect(
            aagc_model_load(c_path(&cut).as_ptr(), &mut m_out),
            AAGC_BAD_MODEL,
            "aagc_model_load",
            "cut.onnx",
        );
        // Sessions: causal lookahead, NULL and foreign handles.
        let mut s = null_mut();
        expect(
            aagc_session_new(model, 2, &mut s),
            AAGC_BAD_VALUE,
            "aagc_session_new",
            "causal",
        );
        expect(
            aagc_session_new(null(), 0, &mut s),
            AAGC_NULL_ARGUMENT,
            "aagc_session_new",
            "`model`",
        );
        let foreign = &good as *const AagcFrame as *const AagcModel;
        expect(
            aagc_session_new(foreign, 0, &mut s),
            AAGC_INVALID_HANDLE,
            "aagc_session_new",
            "not a live AagcModel",
        );
        let s = new_session(model, 0);
        expect(
            aagc_model_info(
                s as *const AagcModel,
                &mut AagcModelInfo {
                    hidden: 0,
                    layers: 0,
                    nodes: 0,
                    bidirectional: 0,
                    fps: 0.0,
                    has_root: 0,
                    reserved: 0,
                },
            ),
            AAGC_INVALID_HANDLE,
            "aagc_model_info",
            "AagcSession handle",
        );
        // Push: NULLs, bad values; nothing consumed on error.
        expect(
            aagc_session_push(null_mut(), &good, &mut pose, &mut has),
            AAGC_NULL_ARGUMENT,
            "aagc_session_push",
            "`session`",
        );
        expect(
            aagc_session_push(s, null(), &mut pose, &mut has),
            AAGC_NULL_ARGUMENT,
            "aagc_session_push",
            "`frame`",
        );
        expect(
            aagc_session_push(s, &good, null_mut(), &mut has),
            AAGC_NULL_ARGUMENT,
            "aagc_session_push",
            "`out`",
        );
        expect(
            aagc_session_push(s, &good, &mut pose, null_mut()),
            AAGC_NULL_ARGUMENT,
            "aagc_session_push",
            "`has_pose`",
        );
        let mut bad = good;
        bad.acceleration[1][0] = f32::NAN;
        expect(
            aagc_session_push(s, &bad, &mut pose, &mut has),
            AAGC_BAD_VALUE,
            "aagc_session_push",
            "sensor 1",
        );
        let mut bad = AagcFrame::from_quaternions(&stream(1, 1)[0].0, &stream(1, 1)[0].1);
        bad.orientation[3][..4].copy_from_slice(&[0.5, 0.5, 0.5, 0.6]);
        expect(
            aagc_session_push(s, &bad, &mut pose, &mut has),
            AAGC_BAD_VALUE,
            "aagc_session_push",
            "norm",
        );
        let mut pending = 7usize;
        assert_eq!(aagc_session_pending(s, &mut pending), AAGC_OK);
        assert_eq!(pending, 0);
        // Flush capacity; push after flush.
        let bi = load(&export(dir.path(), "small", 9));
        let s3 = new_session(bi, 3);
        // The session keeps what it needs.
        assert_eq!(aagc_model_free(bi), AAGC_OK);
        for _ in 0..3 {
            assert_eq!(aagc_session_push(s3, &good, &mut pose, &mut has), AAGC_OK);
            assert_eq!(has, 0);
        }
        let mut written = 0usize;
        let mut two = [AagcPose::ZERO; 2];
        expect(
            aagc_session_flush(s3, two.as_mut_ptr(), 2, &mut written),
            AAGC_BAD_LENGTH,
            "aagc_session_flush",
            "capacity 2",
        );
        assert_eq!(written, 3);
        expect(
            aagc_session_flush(s3, null_mut(), 3, &mut written),
            AAGC_NULL_ARGUMENT,
            "aagc_session_flush",
            "`out`",
        );
        let mut three = [AagcPose::ZERO; 3];
        assert_eq!(
            aagc_session_flush(s3, three.as_mut_ptr(), 3, &mut written),
            AAGC_OK
        );
        assert_eq!((written, three[2].frame), (3, 2));
        expect(
            aagc_session_push(s3, &good, &mut pose, &mut has),
            AAGC_WRONG_STATE,
            "aagc_session_push",
            "aagc_session_reset",
        );
        assert_eq!(aagc_session_flush(s3, null_mut(), 0, &mut written), AAGC_OK);
        assert_eq!(written, 0);
        assert_eq!(aagc_session_reset(s3), AAGC_OK);
        assert_eq!(aagc_session_push(s3, &good, &mut pose, &mut has), AAGC_OK);
        // Use after free and double free.
        assert_eq!(aagc_session_free(s3), AAGC_OK);
        expect(
            aagc_session_push(s3, &good, &mut pose, &mut has),
            AAGC_INVALID_HANDLE,
            "aagc_session_push",
            "already freed",
        );
        expect(
            aagc_session_free(s3),
            AAGC_INVALID_HANDLE,
            "aagc_session_free",
            "not a live AagcSession",
        );
        assert_eq!(aagc_session_free(null_mut()), AAGC_OK);
        assert_eq!(aagc_model_free(null_mut()), AAGC_OK);
        assert_eq!(aagc_calibration_free(null_mut()), AAGC_OK);
        assert_eq!(aagc_session_free(s), AAGC_OK);
        assert_eq!(aagc_model_free(model), AAGC_OK);
        expect(
            aagc_model_free(model),
            AAGC_INVALID_HANDLE,
            "aagc_model_free",
            "already freed",
        );
        expect(
            aagc_session_new(model, 0, &mut null_mut()),
            AAGC_INVALID_HANDLE,
            "aagc_session_new",
            "`model`",
        );
    }
}

/// What sensors mounted at `r_sb` report (`R_IS = R_IM R_MB R_SBᵀ`, acceleration in I) for
/// bones at `r_mb` with free acceleration `a_m` (an independent statement of the calibration
/// model of the runtime's module doc).
fn raw_frame(r_im: &Mat3, r_sb: &[Mat3; 6], r_mb: &[Mat3; 6], a_m: &[Vec3; 6]) -> AagcFrame {
    let ori: [Mat3; 6] = std::array::from_fn(|k| r_im * r_mb[k] * r_sb[k].transpose());
    let acc: [Vec3; 6] = std::array::from_fn(|k| r_im * a_m[k]);
    AagcFrame::from_quaternions(&ori, &acc)
}

#[test]
fn raw_sensors_through_a_calibration_equal_perfect_mounting() {
    let dir = tempfile::tempdir().unwrap();
    let model = load(&export(dir.path(), "small", 21));
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let rot = |rng: &mut ChaCha8Rng| {
        axis_angle_to_matrix(
            Vec3::new(rng.random(), rng.random(), rng.random()) * 2.0 - Vec3::repeat(1.0),
        )
    };
    // A random heading about the vertical and random mountings; the inertial frame is Z-up.
    let yaw = rng.random_range(-3.0..3.0);
    let r_im = Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
        * axis_angle_to_matrix(Vec3::y() * yaw);
    let r_sb: [Mat3; 6] = std::array::from_fn(|_| rot(&mut rng));
    let zero = [Vec3::zeros(); 6];
    // SAFETY (whole block): valid pointers and live handles.
    unsafe {
        let mut opts = std::mem::zeroed::<AagcCalibrationOptions>();
        assert_eq!(aagc_calibration_default_options(&mut opts), AAGC_OK);
        assert_eq!(opts.up, [0.0, 0.0, 1.0]);
        let mut cal = null_mut();
        assert_eq!(aagc_calibration_new(&opts, &mut cal), AAGC_OK);
        let heading = AagcHeading {
            kind: AAGC_HEADING_TPOSE_NPOSE,
            sensor: 0,
            facing: [0.0; 3],
            r_mi: [0.0; 9],
        };
        expect(
            aagc_calibration_finish(cal, &heading),
            AAGC_WRONG_STATE,
            "aagc_calibration_finish",
            "both poses",
        );
        let s = new_session(model, 2);
        expect(
            aagc_session_set_calibration(s, cal),
            AAGC_WRONG_STATE,
            "aagc_session_set_calibration",
            "not finished",
        );
        let mut dummy = AagcFrame::ZERO;
        expect(
            aagc_calibration_apply(cal, &dummy, &mut dummy),
            AAGC_WRONG_STATE,
            "aagc_calibration_apply",
            "not finished",
        );
        expect(
            aagc_calibration_add_held_frame(cal, 2, &dummy),
            AAGC_BAD_VALUE,
            "aagc_calibration_add_held_frame",
            "held_pose = 2",
        );
        for (pose, code) in [(HeldPose::TPose, AAGC_TPOSE), (HeldPose::NPose, AAGC_NPOSE)] {
            let f = raw_frame(&r_im, &r_sb, &pose.bone_rotations(), &zero);
            for _ in 0..40 {
                assert_eq!(
                    aagc_calibration_add_held_frame(cal, code, &f),
                    AAGC_OK,
                    "{}",
                    last_error()
                );
            }
        }
        assert_eq!(
            aagc_calibration_finish(cal, &heading),
            AAGC_OK,
            "{}",
            last_error()
        );
        let mut finished = 0u8;
        assert_eq!(aagc_calibration_is_finished(cal, &mut finished), AAGC_OK);
        assert_eq!(finished, 1);
        expect(
            aagc_calibration_finish(cal, &heading),
            AAGC_WRONG_STATE,
            "aagc_calibration_finish",
            "already finished",
        );
        let t = raw_frame(&r_im, &r_sb, &HeldPose::TPose.bone_rotations(), &zero);
        expect(
            aagc_calibration_add_held_frame(cal, AAGC_TPOSE, &t),
            AAGC_WRONG_STATE,
            "aagc_calibration_add_held_frame",
            "finished",
        );
        // The recovered heading is the true one.
        let mut parts = std::mem::zeroed::<AagcCalibrationParts>();
        assert_eq!(aagc_calibration_parts(cal, &mut parts), AAGC_OK);
        let r_mi = Mat3::from_fn(|i, j| parts.r_mi[3 * i + j]);
        assert!(geodesic_angle(&r_mi, &r_im.transpose()).to_degrees() < 0.01);
        // Stream a motion: raw through the calibrated session vs ideal through a plain one.
        let motion = stream(20, 3);
        let ideal: Vec<AagcFrame> = motion
            .iter()
            .map(|(o, a)| AagcFrame::from_matrices(o, a))
            .collect();
        let raw: Vec<AagcFrame> = motion
            .iter()
            .map(|(o, a)| raw_frame(&r_im, &r_sb, o, a))
            .collect();
        assert_eq!(aagc_session_set_calibration(s, cal), AAGC_OK);
        // The session keeps a copy: the calibration handle may go.
        assert_eq!(aagc_calibration_free(cal), AAGC_OK);
        let got = run_ffi(s, &raw);
        expect(
            aagc_session_set_calibration(s, cal),
            AAGC_INVALID_HANDLE,
            "aagc_session_set_calibration",
            "calibration",
        );
        let plain = new_session(model, 2);
        let want = run_ffi(plain, &ideal);
        let e = max_abs(
            got.iter().flat_map(|p| p.nodes.iter().map(|r| &r[..])),
            want.iter().flat_map(|p| {
                p.nodes
                    .iter()
                    .map(|r| r.iter().map(|v| f64::from(*v)).collect())
            }),
        );
        println!("calibrated raw vs perfect mounting, L = 2: max node entry diff {e:.2e}");
        assert!(e < CALIBRATED_ABS_TOL, "{e:e}");
        // Mid-stream attach is refused; after reset it is fine. Identity parts pass through.
        let mut ident = std::mem::zeroed::<AagcCalibrationParts>();
        let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        ident.r_mi = eye;
        ident.r_sb = [eye; 6];
        let mut idc = null_mut();
        assert_eq!(
            aagc_calibration_from_parts(null(), &ident, &mut idc),
            AAGC_OK,
            "{}",
            last_error()
        );
        let mut applied = AagcFrame::ZERO;
        assert_eq!(
            aagc_calibration_apply(idc, &ideal[0], &mut applied),
            AAGC_OK
        );
        let d = max_abs(
            applied.orientation.iter().map(|r| &r[..]),
            ideal[0]
                .orientation
                .iter()
                .map(|r| r.iter().map(|v| f64::from(*v)).collect()),
        );
        assert!(d < 1e-6, "{d}");
        expect(
            aagc_session_set_calibration(plain, idc),
            AAGC_WRONG_STATE,
            "aagc_session_set_calibration",
            "first push",
        );
        assert_eq!(aagc_session_reset(plain), AAGC_OK);
        assert_eq!(aagc_session_set_calibration(plain, idc), AAGC_OK);
        let again = run_ffi(plain, &ideal);
        let e = max_abs(
            again.iter().flat_map(|p| p.nodes.iter().map(|r| &r[..])),
            want.iter().flat_map(|p| {
                p.nodes
                    .iter()
                    .map(|r| r.iter().map(|v| f64::from(*v)).collect())
            }),
        );
        assert!(e < FFI_ABS_TOL, "identity calibration: {e:e}");
        let mut bad_parts = ident;
        bad_parts.r_sb[4][0] = 3.0;
        let mut c2 = null_mut();
        expect(
            aagc_calibration_from_parts(null(), &bad_parts, &mut c2),
            AAGC_BAD_VALUE,
            "aagc_calibration_from_parts",
            "sensor 4",
        );
        for h in [s, plain] {
            assert_eq!(aagc_session_free(h), AAGC_OK);
        }
        assert_eq!(aagc_calibration_free(idc), AAGC_OK);
        assert_eq!(aagc_model_free(model), AAGC_OK);
    }
}

/// Every byte of a pose is defined (no padding: `has_root` fills the 4 bytes after the
/// positions and the root fields end on the 8-byte boundary), so
/// two sessions fed the same frames give byte-identical poses; and the lookahead is capped.
#[test]
fn poses_are_byte_identical_and_lookahead_is_capped() {
    let dir = tempfile::tempdir().unwrap();
    let model = load(&export(dir.path(), "small", 21));
    let mut s = null_mut();
    // SAFETY: a live model and a valid out-pointer.
    let st = unsafe { aagc_session_new(model, u32::MAX, &mut s) };
    assert_eq!(st, AAGC_BAD_VALUE);
    assert!(
        s.is_null() && last_error().contains("MAX_LOOKAHEAD"),
        "{}",
        last_error()
    );
    let (a, b) = (new_session(model, 2), new_session(model, 2));
    let mut bytes: [Vec<u8>; 2] = [Vec::new(), Vec::new()];
    for (o, acc) in stream(12, 5) {
        let frame = AagcFrame::from_matrices(&o, &acc);
        for (k, session) in [a, b].into_iter().enumerate() {
            // Different garbage in the two output buffers before the call.
            let mut pose = std::mem::MaybeUninit::<AagcPose>::uninit();
            // SAFETY: writing bytes into a MaybeUninit buffer of the right size.
            unsafe {
                std::ptr::write_bytes(pose.as_mut_ptr(), 0x55 + k as u8 * 0x22, 1);
            }
            let mut has = 0u8;
            // SAFETY: live handles, valid pointers.
            let st = unsafe { aagc_session_push(session, &frame, pose.as_mut_ptr(), &mut has) };
            assert_eq!(st, AAGC_OK, "{}", last_error());
            if has == 1 {
                // SAFETY: the call wrote the whole pose; `AagcPose` has no padding, so every
                // byte is initialised.
                let raw = unsafe {
                    std::slice::from_raw_parts(
                        pose.as_ptr().cast::<u8>(),
                        std::mem::size_of::<AagcPose>(),
                    )
                };
                bytes[k].extend_from_slice(raw);
            }
        }
    }
    assert!(!bytes[0].is_empty());
    assert!(bytes[0] == bytes[1], "poses differ byte for byte");
    // SAFETY: live handles.
    unsafe {
        aagc_session_free(a);
        aagc_session_free(b);
        aagc_model_free(model);
    }
}

#[test]
fn a_session_takes_a_thread_count() {
    // The products of `small` stay on the calling thread; the split itself (paper size) is
    // tested bitwise in aagc_runtime::session. Here: the call, its checks and its effect.
    let dir = tempfile::tempdir().unwrap();
    let model = load(&export(dir.path(), "small", 23));
    let (one, two) = (new_session(model, 3), new_session(model, 3));
    // SAFETY: live handles; NULL is detected.
    unsafe {
        assert_eq!(
            aagc_session_set_threads(two, 2),
            AAGC_OK,
            "{}",
            last_error()
        );
        for bad in [0, 17, u32::MAX] {
            expect(
                aagc_session_set_threads(two, bad),
                AAGC_BAD_VALUE,
                "aagc_session_set_threads",
                "1 to 16 threads",
            );
        }
        expect(
            aagc_session_set_threads(null_mut(), 2),
            AAGC_NULL_ARGUMENT,
            "aagc_session_set_threads",
            "`session` is NULL",
        );
    }
    let frames: Vec<AagcFrame> = stream(10, 8)
        .iter()
        .map(|(o, a)| AagcFrame::from_matrices(o, a))
        .collect();
    let (a, b) = (run_ffi(one, &frames), run_ffi(two, &frames));
    assert_eq!(a.len(), b.len());
    assert!(a.iter().zip(&b).all(|(x, y)| x == y), "poses differ");
    // SAFETY: live handles.
    unsafe {
        aagc_session_free(one);
        aagc_session_free(two);
        aagc_model_free(model);
    }
}

#[test]
fn batched_pushes_equal_separate_sessions_and_refuse_misuse() {
    let dir = tempfile::tempdir().unwrap();
    let path = export(dir.path(), "small", 24);
    let model = load(&path);
    let lookaheads = [0u32, 2, 5, 5];
    let alone: Vec<_> = lookaheads.iter().map(|&l| new_session(model, l)).collect();
    let batch: Vec<_> = lookaheads.iter().map(|&l| new_session(model, l)).collect();
    let streams: Vec<Vec<AagcFrame>> = (0..4)
        .map(|k| {
            stream(9, 30 + k)
                .iter()
                .map(|(o, a)| AagcFrame::from_quaternions(o, a))
                .collect()
        })
        .collect();
    let mut want: Vec<Vec<AagcPose>> = vec![Vec::new(); 4];
    let mut got: Vec<Vec<AagcPose>> = vec![Vec::new(); 4];
    for t in 0..9 {
        let frames: Vec<AagcFrame> = streams.iter().map(|s| s[t]).collect();
        for k in 0..4 {
            let (mut pose, mut has) = (AagcPose::ZERO, 0u8);
            // SAFETY: live handle, valid pointers.
            let st = unsafe { aagc_session_push(alone[k], &frames[k], &mut pose, &mut has) };
            assert_eq!(st, AAGC_OK, "{}", last_error());
            if has == 1 {
                want[k].push(pose);
            }
        }
        let mut poses = vec![AagcPose::ZERO; 4];
        let mut has = [7u8; 4];
        // SAFETY: 4 live handles, 4 frames, 4 writable poses and flags.
        let st = unsafe {
            aagc_sessions_push(
                batch.as_ptr(),
                4,
                frames.as_ptr(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            )
        };
        assert_eq!(st, AAGC_OK, "{}", last_error());
        for k in 0..4 {
            assert!(has[k] <= 1);
            if has[k] == 1 {
                got[k].push(poses[k]);
            }
        }
    }
    for k in 0..4 {
        assert_eq!(got[k].len(), 9 - lookaheads[k] as usize);
        assert!(got[k] == want[k], "session {k}: batched poses differ");
    }
    let frames: Vec<AagcFrame> = streams.iter().map(|s| s[0]).collect();
    let mut poses = vec![AagcPose::ZERO; 4];
    let mut has = [7u8; 4];
    let mut bad = frames.clone();
    bad[2].acceleration[1][0] = f32::NAN;
    let other = load(&path);
    let stranger = new_session(other, 0);
    // SAFETY: the pointers are valid for the counts given; handles live (or detected).
    unsafe {
        expect(
            aagc_sessions_push(
                batch.as_ptr(),
                4,
                bad.as_ptr(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            ),
            AAGC_BAD_VALUE,
            "aagc_sessions_push",
            "frames[2]: sensor 1",
        );
        let twice = [batch[0], batch[1], batch[0]];
        expect(
            aagc_sessions_push(
                twice.as_ptr(),
                3,
                frames.as_ptr(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            ),
            AAGC_BAD_VALUE,
            "aagc_sessions_push",
            "sessions[2] is the same session as sessions[0]",
        );
        let mixed = [batch[0], stranger];
        expect(
            aagc_sessions_push(
                mixed.as_ptr(),
                2,
                frames.as_ptr(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            ),
            AAGC_BAD_VALUE,
            "aagc_sessions_push",
            "session 1 is of another model",
        );
        let freed = new_session(model, 0);
        aagc_session_free(freed);
        let gone = [batch[0], freed];
        expect(
            aagc_sessions_push(
                gone.as_ptr(),
                2,
                frames.as_ptr(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            ),
            AAGC_INVALID_HANDLE,
            "aagc_sessions_push",
            "sessions[1]",
        );
        expect(
            aagc_sessions_push(
                batch.as_ptr(),
                4,
                frames.as_ptr(),
                null_mut(),
                has.as_mut_ptr(),
            ),
            AAGC_NULL_ARGUMENT,
            "aagc_sessions_push",
            "`out` is NULL",
        );
        expect(
            aagc_sessions_push(
                batch.as_ptr(),
                4,
                null(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            ),
            AAGC_NULL_ARGUMENT,
            "aagc_sessions_push",
            "`frames` is NULL",
        );
        expect(
            aagc_sessions_push(
                batch.as_ptr(),
                5000,
                frames.as_ptr(),
                poses.as_mut_ptr(),
                has.as_mut_ptr(),
            ),
            AAGC_BAD_VALUE,
            "aagc_sessions_push",
            "at most 4096",
        );
        assert_eq!(
            aagc_sessions_push(null(), 0, null(), null_mut(), null_mut()),
            AAGC_OK
        );
        // Nothing above changed a session: the flushed ends equal the separate sessions'.
        assert!(has.iter().all(|&h| h == 7), "a refused batch wrote flags");
        for k in 0..4 {
            let (a, b) = (run_ffi(alone[k], &[]), run_ffi(batch[k], &[]));
            assert_eq!(a.len(), lookaheads[k] as usize);
            assert!(a == b, "session {k}: flushed ends differ");
        }
        for s in alone.into_iter().chain(batch).chain([stranger]) {
            aagc_session_free(s);
        }
        aagc_model_free(model);
        aagc_model_free(other);
    }
}

#[test]
fn a_model_loads_from_memory_as_from_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = export(dir.path(), "small", 25);
    let mut bytes = std::fs::read(&path).unwrap();
    let from_file = load(&path);
    let mut from_memory = null_mut();
    // SAFETY: `bytes.len()` readable bytes and a valid out-pointer.
    let st = unsafe { aagc_model_load_bytes(bytes.as_ptr(), bytes.len(), &mut from_memory) };
    assert_eq!(st, AAGC_OK, "{}", last_error());
    // The library kept no pointer into the buffer: overwrite it before using the model.
    bytes.iter_mut().for_each(|b| *b = 0xAA);
    drop(bytes);
    let frames: Vec<AagcFrame> = stream(12, 26)
        .iter()
        .map(|(o, a)| AagcFrame::from_quaternions(o, a))
        .collect();
    let (a, b) = (new_session(from_file, 3), new_session(from_memory, 3));
    let (pa, pb) = (run_ffi(a, &frames), run_ffi(b, &frames));
    assert_eq!(pa.len(), 12);
    assert!(
        pa == pb,
        "poses of the model from memory differ from its file's"
    );
    let garbage = [7u8; 100];
    // SAFETY: the pointers are valid for the lengths given, or NULL as documented.
    unsafe {
        let mut m = std::ptr::dangling_mut::<AagcModel>();
        expect(
            aagc_model_load_bytes(garbage.as_ptr(), garbage.len(), &mut m),
            AAGC_BAD_MODEL,
            "aagc_model_load_bytes",
            "<memory>",
        );
        assert!(m.is_null(), "*out is NULL after a failure");
        expect(
            aagc_model_load_bytes(null(), 10, &mut m),
            AAGC_NULL_ARGUMENT,
            "aagc_model_load_bytes",
            "`bytes` is NULL",
        );
        expect(
            aagc_model_load_bytes(null(), 0, &mut m),
            AAGC_BAD_MODEL,
            "aagc_model_load_bytes",
            "<memory>",
        );
        expect(
            aagc_model_load_bytes(garbage.as_ptr(), garbage.len(), null_mut()),
            AAGC_NULL_ARGUMENT,
            "aagc_model_load_bytes",
            "`out` is NULL",
        );
        aagc_session_free(a);
        aagc_session_free(b);
        aagc_model_free(from_file);
        aagc_model_free(from_memory);
    }
}

#[test]
fn timestamped_pushes_resample_and_refuse_misuse() {
    let dir = tempfile::tempdir().unwrap();
    let model = load(&export(dir.path(), "small", 27));
    let frames: Vec<AagcFrame> = stream(20, 28)
        .iter()
        .map(|(o, a)| AagcFrame::from_quaternions(o, a))
        .collect();
    // Exact 60 Hz timestamps: the poses of untimed pushes, byte for byte.
    let untimed = run_ffi(new_session(model, 3), &frames);
    let timed = new_session(model, 3);
    let mut cap = 0usize;
    // SAFETY: valid pointers throughout; `out` holds `cap` poses.
    unsafe {
        assert_eq!(aagc_session_push_at_capacity(timed, &mut cap), AAGC_OK);
        assert_eq!(cap, 3 + 1 + 15);
        let mut out = vec![AagcPose::ZERO; cap];
        let mut got = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let mut n = usize::MAX;
            let st = aagc_session_push_at(
                timed,
                5.0 + i as f64 / 60.0,
                f,
                out.as_mut_ptr(),
                cap,
                &mut n,
            );
            assert_eq!(st, AAGC_OK, "{}", last_error());
            got.extend_from_slice(&out[..n]);
        }
        let mut rest = vec![AagcPose::ZERO; 3];
        let mut n = 0;
        assert_eq!(
            aagc_session_flush(timed, rest.as_mut_ptr(), 3, &mut n),
            AAGC_OK
        );
        got.extend_from_slice(&rest[..n]);
        assert!(got == untimed, "timed poses differ from untimed ones");

        // Misuse: each gets a status and a message, and changes nothing.
        let s = new_session(model, 0);
        let mut n = 7usize;
        expect(
            aagc_session_push_at(s, 0.0, &frames[0], out.as_mut_ptr(), 5, &mut n),
            AAGC_BAD_LENGTH,
            "aagc_session_push_at",
            "capacity 5 is less than the 16",
        );
        assert_eq!(n, 7, "*written untouched on failure");
        expect(
            aagc_session_push_at(s, 0.0, null(), out.as_mut_ptr(), cap, &mut n),
            AAGC_NULL_ARGUMENT,
            "aagc_session_push_at",
            "`frame` is NULL",
        );
        expect(
            aagc_session_push_at(s, f64::NAN, &frames[0], out.as_mut_ptr(), cap, &mut n),
            AAGC_BAD_VALUE,
            "aagc_session_push_at",
            "timestamp",
        );
        assert_eq!(
            aagc_session_push_at(s, 1.0, &frames[0], out.as_mut_ptr(), cap, &mut n),
            AAGC_OK
        );
        assert_eq!(n, 1);
        expect(
            aagc_session_push_at(s, 0.5, &frames[1], out.as_mut_ptr(), cap, &mut n),
            AAGC_BAD_VALUE,
            "aagc_session_push_at",
            "before the previous sample",
        );
        let mut pose = AagcPose::ZERO;
        let mut has = 0u8;
        expect(
            aagc_session_push(s, &frames[1], &mut pose, &mut has),
            AAGC_WRONG_STATE,
            "aagc_session_push",
            "timestamped",
        );
        expect(
            aagc_session_set_max_gap(s, 10.0),
            AAGC_BAD_VALUE,
            "aagc_session_set_max_gap",
            "max_gap",
        );
        // A 1 s gap restarts the stream; frame numbers go on counting 60 Hz frames.
        assert_eq!(aagc_session_set_max_gap(s, 0.5), AAGC_OK);
        assert_eq!(aagc_session_push_at_capacity(s, &mut cap), AAGC_OK);
        assert_eq!(cap, 1 + 30, "a longer max gap needs room for more poses");
        out.resize(cap, AagcPose::ZERO);
        assert_eq!(
            aagc_session_push_at(s, 2.0, &frames[1], out.as_mut_ptr(), cap, &mut n),
            AAGC_OK
        );
        assert_eq!((n, out[0].frame), (1, 60));
        assert_eq!(aagc_session_reset(s), AAGC_OK);
        assert_eq!(
            aagc_session_push(s, &frames[1], &mut pose, &mut has),
            AAGC_OK
        );
        aagc_session_free(s);
        aagc_session_free(timed);
        aagc_model_free(model);
    }
}

#[test]
fn an_offline_run_equals_the_runtime_and_refuses_misuse() {
    let dir = tempfile::tempdir().unwrap();
    let path = export(dir.path(), "small", 29);
    let model = load(&path);
    let frames: Vec<AagcFrame> = stream(25, 30)
        .iter()
        .map(|(o, a)| AagcFrame::from_quaternions(o, a))
        .collect();
    let rust = Model::load(&path, LoadOptions::default()).unwrap();
    let seen: Vec<_> = frames.iter().map(as_seen).collect();
    let want = aagc_runtime::run_frames(&rust, &seen, None).unwrap();
    let mut out = vec![AagcPose::ZERO; frames.len()];
    // SAFETY: `frames.len()` readable frames and writable poses; NULL where documented.
    unsafe {
        let st = aagc_model_run(
            model,
            frames.as_ptr(),
            frames.len(),
            null(),
            out.as_mut_ptr(),
        );
        assert_eq!(st, AAGC_OK, "{}", last_error());
        assert!(pose_diff(&out, &want) < FFI_ABS_TOL);
        assert!(out.iter().enumerate().all(|(t, p)| p.frame == t as u64));
        // The same as a session whose lookahead covers the recording.
        let streamed = run_ffi(new_session(model, 24), &frames);
        let worst = out
            .iter()
            .zip(&streamed)
            .flat_map(|(a, b)| a.nodes.iter().flatten().zip(b.nodes.iter().flatten()))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(f64::from(worst) < OFFLINE_ABS_TOL, "{worst}");
        let mut bad = frames.clone();
        bad[11].acceleration[4][0] = f32::NAN;
        let mut untouched = vec![AagcPose::ZERO; frames.len()];
        expect(
            aagc_model_run(
                model,
                bad.as_ptr(),
                bad.len(),
                null(),
                untouched.as_mut_ptr(),
            ),
            AAGC_BAD_VALUE,
            "aagc_model_run",
            "frames[11]",
        );
        assert!(
            untouched.iter().all(|p| *p == AagcPose::ZERO),
            "nothing written"
        );
        expect(
            aagc_model_run(model, null(), 3, null(), out.as_mut_ptr()),
            AAGC_NULL_ARGUMENT,
            "aagc_model_run",
            "`frames` is NULL",
        );
        expect(
            aagc_model_run(model, frames.as_ptr(), 3, null(), null_mut()),
            AAGC_NULL_ARGUMENT,
            "aagc_model_run",
            "`out` is NULL",
        );
        assert_eq!(
            aagc_model_run(model, null(), 0, null(), null_mut()),
            AAGC_OK
        );
        expect(
            aagc_model_run(
                model,
                frames.as_ptr(),
                AAGC_MAX_RUN_FRAMES + 1,
                null(),
                out.as_mut_ptr(),
            ),
            AAGC_BAD_VALUE,
            "aagc_model_run",
            "at most 1000000 frames",
        );
        let unfinished = {
            let mut c = null_mut();
            assert_eq!(aagc_calibration_new(null(), &mut c), AAGC_OK);
            c
        };
        expect(
            aagc_model_run(
                model,
                frames.as_ptr(),
                frames.len(),
                unfinished,
                out.as_mut_ptr(),
            ),
            AAGC_WRONG_STATE,
            "aagc_model_run",
            "",
        );
        aagc_calibration_free(unfinished);
        aagc_model_free(model);
    }
}

#[test]
fn a_model_loads_with_bf16_weights_as_the_runtime_does() {
    let dir = tempfile::tempdir().unwrap();
    let path = export(dir.path(), "small", 27);
    let bytes = std::fs::read(&path).unwrap();
    let frames: Vec<AagcFrame> = stream(14, 28)
        .iter()
        .map(|(o, a)| AagcFrame::from_quaternions(o, a))
        .collect();
    let runtime = |precision| {
        let options = LoadOptions {
            precision,
            ..LoadOptions::default()
        };
        run_rust(&Model::load(&path, options).unwrap(), 3, &frames)
    };
    let (want_half, want_full) = (
        runtime(aagc_runtime::Precision::Bf16),
        runtime(aagc_runtime::Precision::F32),
    );
    let cpath = c_path(&path);
    let (mut by_path, mut by_bytes) = (null_mut(), null_mut());
    // SAFETY: a NUL-terminated path, `bytes.len()` readable bytes and valid out-pointers.
    unsafe {
        let st = aagc_model_load_with_precision(cpath.as_ptr(), AAGC_PRECISION_BF16, &mut by_path);
        assert_eq!(st, AAGC_OK, "{}", last_error());
        let st = aagc_model_load_bytes_with_precision(
            bytes.as_ptr(),
            bytes.len(),
            AAGC_PRECISION_BF16,
            &mut by_bytes,
        );
        assert_eq!(st, AAGC_OK, "{}", last_error());
    }
    let full = load(&path);
    for model in [by_path, by_bytes] {
        let s = new_session(model, 3);
        let got = run_ffi(s, &frames);
        // The ABI's poses are the runtime's rounded to f32 (FFI_ABS_TOL); bf16 against f32
        // differs by far more than that rounding, and by little.
        let same = pose_diff(&got, &want_half);
        assert!(same < FFI_ABS_TOL, "bf16 through the ABI: {same:e}");
        let off = pose_diff(&got, &want_full);
        assert!(
            off > 10.0 * FFI_ABS_TOL && off < 1e-2,
            "bf16 against f32: {off:e}"
        );
        // SAFETY: a session made above.
        unsafe { aagc_session_free(s) };
    }
    let s = new_session(full, 3);
    assert!(pose_diff(&run_ffi(s, &frames), &want_full) < FFI_ABS_TOL);
    // SAFETY: valid pointers, or a bad value as documented.
    unsafe {
        let mut m = std::ptr::dangling_mut::<AagcModel>();
        expect(
            aagc_model_load_with_precision(cpath.as_ptr(), 7, &mut m),
            AAGC_BAD_VALUE,
            "aagc_model_load_with_precision",
            "`precision` = 7",
        );
        assert!(m.is_null(), "*out is NULL after a failure");
        expect(
            aagc_model_load_bytes_with_precision(bytes.as_ptr(), bytes.len(), 2, &mut m),
            AAGC_BAD_VALUE,
            "aagc_model_load_bytes_with_precision",
            "AAGC_PRECISION_BF16",
        );
        expect(
            aagc_model_load_with_precision(null(), AAGC_PRECISION_F32, &mut m),
            AAGC_NULL_ARGUMENT,
            "aagc_model_load_with_precision",
            "`path` is NULL",
        );
        aagc_session_free(s);
        aagc_model_free(by_path);
        aagc_model_free(by_bytes);
        aagc_model_free(full);
    }
}
