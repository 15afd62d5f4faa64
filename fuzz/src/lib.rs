//! The bodies of the fuzz targets (`fuzz_targets/<name>.rs` calls the function of the same
//! name), with their helpers: the in-memory form of `aagc prepare`'s mocap path, small exported
//! models, the interpreter of the `ffi_push` operations. `tests/tests/fuzz_regressions.rs`
//! includes this file (`#[path]`), so the replay of the saved crash inputs runs exactly this
//! code: keep it free of libFuzzer and of `crate::` paths.
//!
//! Each function returns nothing: an `Err` of the library is a fine answer to a bad input;
//! only a panic, an abort, a timeout or running out of memory is a bug.

use std::path::{Path, PathBuf};

use aagc_data::SourceMotion;
use aagc_data::pipeline::retarget::{RetargetOptions, retarget};
use aagc_data::pipeline::{gate, jointmap, resample};
use aagc_data::prepare::{PrepareOptions, prepare_motion};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;

/// Target `bvh`: BVH text (non-UTF-8 inputs are skipped), then the prepare path.
pub fn bvh(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(src) = aagc_data::formats::bvh::parse_bvh(Path::new("fuzz.bvh"), text) {
        prepare_source(&src, false);
    }
}

/// Target `asf_amc`: ASF and AMC text, split at the first NUL byte (no NUL: an empty AMC),
/// then the prepare path.
pub fn asf_amc(data: &[u8]) {
    let (asf, amc) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let (Ok(asf), Ok(amc)) = (std::str::from_utf8(asf), std::str::from_utf8(amc)) else {
        return;
    };
    if let Ok(src) = aagc_data::formats::asf::parse_asf_amc(
        Path::new("fuzz.asf"),
        asf,
        Path::new("fuzz.amc"),
        amc,
    ) {
        prepare_source(&src, true);
    }
}

/// Target `npy`: one `.npy` array, then its values as numbers.
pub fn npy(data: &[u8]) {
    if let Ok(a) = aagc_data::formats::npz::parse_npy(data) {
        let _ = a.to_f64();
    }
}

/// Target `npz`: an `.npz` (zip) archive, every entry as an array, the format detection.
pub fn npz(data: &[u8]) {
    let Ok(mut npz) =
        aagc_data::formats::npz::Npz::from_bytes(Path::new("fuzz.npz"), data.to_vec())
    else {
        return;
    };
    let keys = npz.keys().to_vec();
    for key in &keys {
        let _ = npz.array(key);
    }
    let _ = aagc_data::prepare::detect_npz(&npz);
}

/// Target `pickle`: the safe pickle reader, then the value's keys and numbers.
pub fn pickle(data: &[u8]) {
    if let Ok(v) = aagc_data::formats::pickle::load(data) {
        let _ = v.keys();
        let _ = v.to_f64_nested();
    }
}

/// Target `jointmap`: joint-map JSON (non-UTF-8 inputs are skipped).
pub fn jointmap(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = jointmap::from_json_str(Path::new("fuzz.json"), text);
}

/// Frames of the run of a model that loads (target `onnx_model`).
pub const ONNX_FRAMES: usize = 3;
/// Largest input (values) run: models declaring larger shapes are left to the loader's checks.
pub const ONNX_MAX_INPUT: usize = 1 << 20;

/// Target `onnx_model`: `bytes` as a model (default options); if it loads, an offline run of
/// [`ONNX_FRAMES`] frames of a fixed input (at most [`ONNX_MAX_INPUT`] values) and the same
/// number of frames streamed through a [`aagc_runtime::Session`].
pub fn onnx_model(bytes: &[u8]) {
    let Ok(model) = aagc_runtime::Model::from_bytes(
        bytes,
        Path::new("fuzz.onnx"),
        aagc_runtime::LoadOptions::default(),
    ) else {
        return;
    };
    let c = &model.metadata().config;
    let Some(n) = c
        .nodes
        .checked_mul(c.input_features)
        .and_then(|v| v.checked_mul(ONNX_FRAMES))
    else {
        return;
    };
    if n > ONNX_MAX_INPUT {
        return;
    }
    let imu: Vec<f32> = (0..n).map(|i| ((i % 7) as f32 - 3.0) * 0.1).collect();
    let _ = model.run(&imu);
    // The streaming path (`aagc infer`, the C ABI): a session with lookahead 1 on identity
    // orientations and small accelerations, then the flush.
    if let Ok(mut session) = aagc_runtime::Session::new(&model, usize::from(c.bidirectional)) {
        let ori = [aagc_body::Mat3::identity(); 6];
        for t in 0..ONNX_FRAMES {
            let acc = [aagc_body::Vec3::new(0.1 * t as f64, -0.2, 0.3); 6];
            if session.push(&ori, &acc).is_err() {
                return;
            }
        }
        let _ = session.flush();
    }
}

/// Target `ffi_push`: the C ABI driven by operations read from `data` ([`ffi::run`]).
pub fn ffi_push(data: &[u8]) {
    ffi::run(data);
}

/// What `aagc prepare` does with a parsed BVH or ASF/AMC motion (`prepare_mocap` in
/// `crates/aagc-data/src/prepare.rs`, minus reading the file): joint-map detection, retarget
/// to SMPL, the quality gate, 60 Hz, virtual IMUs, the acceleration check. Errors are fine;
/// this returns nothing. `asf` picks the `cmu_asf_amc` map first, as `prepare_mocap` does.
pub fn prepare_source(src: &SourceMotion, asf: bool) {
    let opts = PrepareOptions::default();
    let map = if asf {
        opts.joint_maps
            .iter()
            .find(|m| m.name == "cmu_asf_amc")
            .or_else(|| jointmap::detect(&src.skeleton, &opts.joint_maps))
    } else {
        jointmap::detect(&src.skeleton, &opts.joint_maps)
    };
    let Some(map) = map else { return };
    let ropts = RetargetOptions {
        body: opts.body,
        unit_m: opts.unit_m,
        up: opts.up,
    };
    let Ok((motion, _report)) = retarget(src, map, &ropts) else {
        return;
    };
    let edge = gate::source_edge_rest(src, map);
    let Ok(pieces) = gate::gate(&src.path, &motion, edge, &opts.gate) else {
        return;
    };
    for piece in pieces {
        let m = resample::to_target_fps(&piece.motion);
        if let Ok(p) = prepare_motion(
            "fuzz",
            &src.path,
            src.format,
            src.fps,
            opts.body,
            m,
            opts.smoothing,
            Vec::new(),
        ) {
            let _ = gate::check_acceleration(&src.path, "fuzz", &p.meta.acc_rms);
        }
    }
}

/// An exported network (ONNX bytes): 2 layers, `hidden` features per node, bidirectional or
/// causal, parameters from `seed` (perturbed so that outputs vary).
pub fn export_model(hidden: usize, bidirectional: bool, seed: u64) -> Vec<u8> {
    let config = ModelConfig {
        bidirectional,
        ..ModelConfig::with_hidden(if bidirectional { "fuzz" } else { "fuzz-causal" }, hidden)
    };
    let mut k = 0u64;
    let params = Params::<f32>::init(&config, seed).expect("init").map(|v| {
        k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        v + ((k >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.1
    });
    let meta = ModelMetadata::new(config, serde_json::json!({"test": "aagc-fuzz"}));
    let proto = aagc_onnx::export::export(&params, &meta).expect("export");
    aagc_onnx::export::encode(&proto)
}

/// Writes the seed models of the `onnx_model` target into `dir` (used by `tools/fuzz` through
/// the `AAGC_FUZZ_WRITE_SEEDS` variable of that target).
pub fn write_seed_models(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut out = Vec::new();
    for (hidden, bi, seed) in [(4, true, 1), (8, true, 2), (8, false, 3), (16, true, 4)] {
        let p = dir.join(format!(
            "exported-h{hidden}-{}.onnx",
            if bi { "bi" } else { "causal" }
        ));
        std::fs::write(&p, export_model(hidden, bi, seed))?;
        out.push(p);
    }
    Ok(out)
}

/// The C ABI driven by fuzz bytes (target `ffi_push`).
pub mod ffi {
    use std::ffi::c_char;
    use std::ptr::null_mut;
    use std::sync::OnceLock;

    use aagc::*;

    /// Most frames pushed for one input (keeps each run fast with large lookaheads).
    const MAX_PUSHES: usize = 128;

    /// Special values poked into frames.
    const SPECIAL: [f32; 16] = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MAX,
        f32::MIN,
        1e30,
        -1e30,
        f32::MIN_POSITIVE,
        1e-40,
        0.0,
        -0.0,
        1.0,
        -1.0,
        1.0005,
        0.9995,
        1e-3,
    ];

    /// Lookaheads tried (600 is the most a session takes).
    const LOOKAHEADS: [u32; 8] = [0, 1, 2, 3, 8, 30, 600, u32::MAX];

    /// The two models, loaded once through `aagc_model_load`: bidirectional and causal
    /// (handles kept as integers: raw pointers are not `Sync`).
    fn models() -> (usize, usize) {
        static MODELS: OnceLock<(usize, usize)> = OnceLock::new();
        *MODELS.get_or_init(|| {
            let load = |bi: bool| -> usize {
                let path = std::env::temp_dir().join(format!(
                    "aagc-fuzz-{}-{}.onnx",
                    std::process::id(),
                    if bi { "bi" } else { "causal" }
                ));
                std::fs::write(&path, super::export_model(8, bi, 7)).expect("write model");
                let c = std::ffi::CString::new(path.to_str().expect("utf-8 path")).expect("nul");
                let mut m = null_mut();
                // SAFETY: a valid C string and out-pointer.
                let s = unsafe { aagc_model_load(c.as_ptr(), &mut m) };
                let _ = std::fs::remove_file(&path);
                assert_eq!(s, AagcStatus::AAGC_OK, "model load: {}", last_error());
                m as usize
            };
            (load(true), load(false))
        })
    }

    /// The calling thread's last error message.
    pub fn last_error() -> String {
        let mut buf = vec![0u8; 1024];
        // SAFETY: `buf` has `buf.len()` writable bytes.
        let n = unsafe { aagc_last_error(buf.as_mut_ptr().cast::<c_char>(), buf.len()) };
        buf.truncate(n.min(buf.len() - 1));
        String::from_utf8_lossy(&buf).into_owned()
    }

    /// A status is fine unless it reports a bug in libaagc (a caught panic or an internal
    /// error); those panic here, with the message.
    fn check(call: &str, s: AagcStatus) {
        assert!(
            !matches!(s, AagcStatus::AAGC_PANIC | AagcStatus::AAGC_INTERNAL),
            "{call} returned {s:?}: {}",
            last_error()
        );
    }

    /// Bytes read in order; missing bytes read as 0.
    struct Bytes<'a> {
        data: &'a [u8],
        at: usize,
    }

    impl Bytes<'_> {
        fn done(&self) -> bool {
            self.at >= self.data.len()
        }
        fn u8(&mut self) -> u8 {
            let b = self.data.get(self.at).copied().unwrap_or(0);
            self.at += 1;
            b
        }
        fn i8f(&mut self) -> f32 {
            f32::from(self.u8() as i8)
        }
        fn f32(&mut self) -> f32 {
            f32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
        }
    }

    /// A unit quaternion (wxyz) from four bytes (identity for zeros).
    fn quat(b: &mut Bytes<'_>) -> [f32; 4] {
        let q = [b.i8f(), b.i8f(), b.i8f(), b.i8f()];
        let n = q.iter().map(|v| v * v).sum::<f32>().sqrt();
        if n < 1e-3 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            q.map(|v| v / n)
        }
    }

    /// The row-major rotation of a unit quaternion wxyz.
    fn matrix([w, x, y, z]: [f32; 4]) -> [f32; 9] {
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ]
    }

    /// A frame that passes the ABI's checks: orientations from bytes (quaternions or matrices),
    /// accelerations bytes × a scale from a byte.
    fn valid_frame(b: &mut Bytes<'_>, as_matrix: bool) -> AagcFrame {
        let scale = [0.01f32, 1.0, 30.0, 1e4][usize::from(b.u8() % 4)];
        let mut f = AagcFrame {
            orientation_kind: if as_matrix {
                AAGC_ORIENTATION_MATRIX
            } else {
                AAGC_ORIENTATION_QUAT_WXYZ
            },
            orientation: [[0.0; 9]; 6],
            acceleration: [[0.0; 3]; 6],
        };
        for k in 0..6 {
            let q = quat(b);
            if as_matrix {
                f.orientation[k] = matrix(q);
            } else {
                f.orientation[k][..4].copy_from_slice(&q);
            }
            for a in &mut f.acceleration[k] {
                *a = b.i8f() * scale;
            }
        }
        f
    }

    /// Any frame: kind and all 72 floats straight from the bytes.
    fn raw_frame(b: &mut Bytes<'_>) -> AagcFrame {
        let mut f = AagcFrame {
            orientation_kind: u32::from(b.u8() % 3),
            orientation: [[0.0; 9]; 6],
            acceleration: [[0.0; 3]; 6],
        };
        for v in f.orientation.iter_mut().flatten() {
            *v = b.f32();
        }
        for v in f.acceleration.iter_mut().flatten() {
            *v = b.f32();
        }
        f
    }

    /// Interprets `data` as operations on sessions of the C ABI. Panics only when a call
    /// reports a bug in libaagc (or crashes by itself).
    pub fn run(data: &[u8]) {
        let (bi, causal) = models();
        let mut b = Bytes { data, at: 0 };
        let mut live: Vec<*mut AagcSession> = Vec::new();
        let new_session = |b: &mut Bytes<'_>| -> *mut AagcSession {
            let sel = b.u8();
            let model = if sel & 0x80 == 0 { bi } else { causal } as *const AagcModel;
            let lookahead = LOOKAHEADS[usize::from(sel % 8)];
            let mut s = null_mut();
            // SAFETY: a model handle (checked by the library) and a valid out-pointer.
            check("aagc_session_new", unsafe {
                aagc_session_new(model, lookahead, &mut s)
            });
            s
        };
        let mut session = new_session(&mut b);
        live.push(session);
        let mut last = valid_frame(&mut Bytes { data: &[], at: 0 }, false);
        let mut pushes = 0usize;
        let mut pose = AagcPose::ZERO;
        let mut push = |s: *mut AagcSession, f: &AagcFrame, pushes: &mut usize| {
            if *pushes >= MAX_PUSHES {
                return;
            }
            *pushes += 1;
            let mut has = 0u8;
            // SAFETY: valid frame, pose and flag pointers; the handle is checked.
            check("aagc_session_push", unsafe {
                aagc_session_push(s, f, &mut pose, &mut has)
            });
        };
        let mut time = 0.0f64;
        while !b.done() {
            match b.u8() % 14 {
                0..=2 => {
                    last = valid_frame(&mut b, false);
                    push(session, &last, &mut pushes);
                }
                3 => {
                    last = raw_frame(&mut b);
                    push(session, &last, &mut pushes);
                }
                4 => {
                    let i = usize::from(b.u8()) % 72;
                    let sel = b.u8();
                    let v = if usize::from(sel) < SPECIAL.len() {
                        SPECIAL[usize::from(sel)]
                    } else {
                        b.f32()
                    };
                    if i < 54 {
                        last.orientation[i / 9][i % 9] = v;
                    } else {
                        last.acceleration[(i - 54) / 3][(i - 54) % 3] = v;
                    }
                    push(session, &last, &mut pushes);
                }
                5 => {
                    for _ in 0..=b.u8() % 16 {
                        push(session, &last, &mut pushes);
                    }
                }
                6 => {
                    // SAFETY: the handle is checked by the library.
                    check("aagc_session_reset", unsafe { aagc_session_reset(session) });
                }
                7 => {
                    let sel = b.u8();
                    let mut pending = 0usize;
                    // SAFETY: a valid out-pointer; the handle is checked.
                    check("aagc_session_pending", unsafe {
                        aagc_session_pending(session, &mut pending)
                    });
                    let capacity = match sel % 4 {
                        0 => pending,
                        1 => pending.saturating_sub(1),
                        2 => pending + 1,
                        _ => usize::from(sel >> 2),
                    };
                    let mut out = vec![AagcPose::ZERO; capacity.min(1024)];
                    let ptr = if sel & 0x40 != 0 || out.is_empty() {
                        null_mut()
                    } else {
                        out.as_mut_ptr()
                    };
                    let mut written = 0usize;
                    // SAFETY: `ptr` is NULL or has `out.len()` writable poses; the capacity
                    // passed is at most that.
                    check("aagc_session_flush", unsafe {
                        aagc_session_flush(session, ptr, capacity.min(out.len()), &mut written)
                    });
                }
                8 => {
                    let len = usize::from(b.u8() % 9);
                    let mut buf = [0 as c_char; 8];
                    let ptr = if len == 8 {
                        null_mut()
                    } else {
                        buf.as_mut_ptr()
                    };
                    // SAFETY: `ptr` is NULL or has `len` (< 8) writable bytes.
                    unsafe { aagc_last_error(ptr, len) };
                    // SAFETY: NULL with length 0 is allowed.
                    unsafe { aagc_last_error(null_mut(), 0) };
                }
                9 => {
                    let s = new_session(&mut b);
                    if !s.is_null() {
                        live.push(s);
                        session = s;
                    }
                }
                10 => {
                    // Free the current session but keep using its (now stale) handle, until the
                    // next op 9: every call must report AAGC_INVALID_HANDLE.
                    // SAFETY: the handle is checked (a double free is detected).
                    check("aagc_session_free", unsafe { aagc_session_free(session) });
                    let mut frames = 0u32;
                    let mut seconds = 0.0f64;
                    // SAFETY: valid out-pointers; the handle is checked.
                    check("aagc_session_latency", unsafe {
                        aagc_session_latency(session, &mut frames, &mut seconds)
                    });
                }
                12 => {
                    // A timestamped sample: time steps forward, repeats, goes back, jumps a gap
                    // or is not finite; the capacity is the one asked for, one less, or a byte.
                    let sel = b.u8();
                    let dt = [1.0 / 120.0, 1.0 / 60.0, 0.0, -0.01, 0.2, 0.3, 3.0, f64::NAN]
                        [usize::from(sel % 8)];
                    time += dt;
                    if !time.is_finite() {
                        time = f64::from(b.u8());
                    }
                    if pushes < MAX_PUSHES {
                        pushes += 1;
                        let mut cap = 0usize;
                        // SAFETY: a valid out-pointer; the handle is checked.
                        check("aagc_session_push_at_capacity", unsafe {
                            aagc_session_push_at_capacity(session, &mut cap)
                        });
                        let capacity = match (sel >> 3) % 3 {
                            0 => cap,
                            1 => cap.saturating_sub(1),
                            _ => usize::from(b.u8()),
                        };
                        let mut out = vec![AagcPose::ZERO; capacity.max(1)];
                        let mut written = 0usize;
                        let t = if dt.is_nan() { dt } else { time };
                        // SAFETY: `out` has at least `capacity` writable poses.
                        check("aagc_session_push_at", unsafe {
                            aagc_session_push_at(
                                session,
                                t,
                                &last,
                                out.as_mut_ptr(),
                                capacity,
                                &mut written,
                            )
                        });
                    }
                }
                13 => {
                    let gap =
                        [0.0, 0.05, 0.25, 1.0, 2.0, 2.5, f64::NAN, -1.0][usize::from(b.u8() % 8)];
                    // SAFETY: the handle is checked.
                    check("aagc_session_set_max_gap", unsafe {
                        aagc_session_set_max_gap(session, gap)
                    });
                }
                _ => {
                    last = valid_frame(&mut b, true);
                    push(session, &last, &mut pushes);
                }
            }
        }
        for s in live {
            // SAFETY: handles are checked; already freed ones give AAGC_INVALID_HANDLE.
            unsafe { aagc_session_free(s) };
        }
    }
}
