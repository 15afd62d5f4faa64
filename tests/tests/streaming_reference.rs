//! Streaming with a finite lookahead against an independent windowed forward.
//!
//! `aagc_model::reference::windowed_stream` computes, with the f64 reference cells and plain
//! loops, what a session with lookahead `L` must emit for frame `t` (the scheme of DESIGN.md,
//! "Streaming a bidirectional network", as `aagc_runtime::session` documents it): the window
//! is `W = [t, min(t + L, T − 1)]`; layer 1's forward direction runs over the whole stream from
//! zero; every backward direction runs over `W` from zero; each later layer's forward direction
//! runs over `W` from its carried state, which after frame `t` is the state after the window's
//! first frame; the output AAGC gives frame `t`. It shares no code with the session beyond the
//! input features and the SO(3) projection.
//!
//! Sessions (one push at a time, and batched with [`push_sessions`]) must match it at
//! L ∈ {0, 1, 3, 5} on random networks of 2 and 3 layers, on a TransPose-style pipeline and on
//! a real recording through the shipped model.

use std::path::Path;

use aagc_body::graph::NUM_NODES;
use aagc_body::imu::Imu;
use aagc_body::normalize::{network_input, output_frame_rotations};
use aagc_body::rotation::axis_angle_to_matrix;
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_model::reference::windowed_stream;
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{LoadOptions, Model, PoseFrame, SensorFrame, Session, push_sessions};
use aagc_tests::shared_data;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Session (f32) against the f64 reference, per entry of the projected node rotations.
const STREAM_REF_ABS_TOL: f64 = 1e-5;
/// The lookaheads checked.
const LOOKAHEADS: [usize; 4] = [0, 1, 3, 5];

/// The reference's node rotations (projected as the session projects).
fn reference_nodes(p: &Params<f64>, x: &[f32], lookahead: usize) -> Vec<[Mat3; NUM_NODES]> {
    let x: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    let out: Vec<f32> = windowed_stream(p, &x, lookahead)
        .unwrap()
        .iter()
        .map(|&v| v as f32)
        .collect();
    out.chunks_exact(out.len() / (x.len() / (NUM_NODES * 12)))
        .map(|o| output_frame_rotations(o, true))
        .collect()
}

/// Largest entry difference of the sessions' poses from the reference, frame by frame.
fn max_diff(got: &[PoseFrame], want: &[[Mat3; NUM_NODES]]) -> f64 {
    assert_eq!(got.len(), want.len(), "every frame emitted once");
    got.iter()
        .zip(want)
        .enumerate()
        .flat_map(|(t, (p, q))| {
            assert_eq!(p.frame, t as u64, "frame order");
            p.nodes.iter().zip(q).map(|(a, b)| (a - b).abs().max())
        })
        .fold(0.0, f64::max)
}

/// Streams `frames` through one session per lookahead, pushed one by one, and through a second
/// set pushed as one batch; returns both sets' poses per lookahead.
fn stream(model: &Model, frames: &[SensorFrame]) -> (Vec<Vec<PoseFrame>>, Vec<Vec<PoseFrame>>) {
    let fresh = || -> Vec<Session> {
        LOOKAHEADS
            .iter()
            .map(|&l| Session::new(model, l).unwrap())
            .collect()
    };
    let (mut alone, mut batched) = (fresh(), fresh());
    let mut got = (
        vec![Vec::new(); LOOKAHEADS.len()],
        vec![Vec::new(); LOOKAHEADS.len()],
    );
    for f in frames {
        for (k, s) in alone.iter_mut().enumerate() {
            got.0[k].extend(s.push(&f.0, &f.1).unwrap());
        }
        let mut refs: Vec<&mut Session> = batched.iter_mut().collect();
        let same = vec![*f; LOOKAHEADS.len()];
        for (k, p) in push_sessions(&mut refs, &same)
            .unwrap()
            .into_iter()
            .enumerate()
        {
            got.1[k].extend(p);
        }
    }
    for k in 0..LOOKAHEADS.len() {
        got.0[k].extend(alone[k].flush().unwrap());
        got.1[k].extend(batched[k].flush().unwrap());
    }
    got
}

/// Checks every lookahead's sessions against the reference; returns the largest difference.
fn check(model: &Model, p: &Params<f64>, frames: &[SensorFrame], what: &str) -> f64 {
    let imu = Imu {
        fps: 60.0,
        ori: frames.iter().map(|f| f.0).collect(),
        acc: frames.iter().map(|f| f.1).collect(),
    };
    let mut x = network_input(&imu);
    let scale = model.metadata().acc_scale as f32;
    for node in x.chunks_exact_mut(12) {
        node[9..].iter_mut().for_each(|a| *a *= scale);
    }
    let (alone, batched) = stream(model, frames);
    let mut worst: f64 = 0.0;
    for (k, &l) in LOOKAHEADS.iter().enumerate() {
        let want = reference_nodes(p, &x, l);
        let (d1, d2) = (max_diff(&alone[k], &want), max_diff(&batched[k], &want));
        println!("{what}, L = {l}: max |session − reference| {d1:.2e} (batched {d2:.2e})");
        assert!(
            d1 <= STREAM_REF_ABS_TOL && d2 <= STREAM_REF_ABS_TOL,
            "{what}, L = {l}: {d1:.2e} / {d2:.2e} > {STREAM_REF_ABS_TOL:.0e}"
        );
        worst = worst.max(d1).max(d2);
    }
    // The check can tell lookaheads apart: L = 0 and L = 5 differ somewhere.
    let (l0, l5) = (&alone[0], &alone[LOOKAHEADS.len() - 1]);
    let apart = l0
        .iter()
        .zip(l5)
        .flat_map(|(a, b)| {
            a.nodes
                .iter()
                .zip(&b.nodes)
                .map(|(x, y)| (x - y).abs().max())
        })
        .fold(0.0, f64::max);
    assert!(
        apart > 100.0 * STREAM_REF_ABS_TOL,
        "{what}: L = 0 and 5 agree ({apart:.2e})"
    );
    worst
}

/// A smooth random sensor stream: rotations about slowly turning axes, a few m/s².
fn random_frames(frames: usize, seed: u64) -> Vec<SensorFrame> {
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

#[test]
fn finite_lookahead_matches_the_windowed_reference_on_random_networks() {
    for (hidden, layers, seed) in [(7, 2, 1), (5, 3, 2), (64, 2, 3)] {
        let config = ModelConfig {
            layers,
            ..ModelConfig::with_hidden("k", hidden)
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let params = Params::<f32>::init(&config, seed)
            .unwrap()
            .map(|v| v + rng.random_range(-0.3..0.3));
        let meta = ModelMetadata::new(config, serde_json::json!({}));
        let proto = aagc_onnx::export::export(&params, &meta).unwrap();
        let model =
            Model::from_proto(&proto, Path::new("mem.onnx"), LoadOptions::default()).unwrap();
        let what = format!("H = {hidden}, {layers} layers");
        check(
            &model,
            &params.cast::<f64>(),
            &random_frames(13, seed),
            &what,
        );
    }
}

/// The TransPose-style pipeline (three networks, each later stage reading the previous
/// stage's output on the window), and a window to the end equals the offline tract model.
#[test]
fn finite_lookahead_matches_the_windowed_reference_for_the_transpose_pipeline() {
    let config = ModelConfig {
        pipeline: aagc_model::config::Pipeline::TransPose,
        ..ModelConfig::with_hidden("k-tp", 6)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let params = Params::<f32>::init(&config, 4)
        .unwrap()
        .map(|v| v + rng.random_range(-0.3..0.3));
    let meta = ModelMetadata::new(config, serde_json::json!({}));
    let proto = aagc_onnx::export::export(&params, &meta).unwrap();
    let model = Model::from_proto(&proto, Path::new("mem.onnx"), LoadOptions::default()).unwrap();
    let frames = random_frames(13, 4);
    check(
        &model,
        &params.cast::<f64>(),
        &frames,
        "transpose pipeline, H = 6",
    );
    // A window to the end of the stream is the offline model (tract, all three stages).
    let offline = aagc_runtime::run_frames(&model, &frames, None).unwrap();
    let mut s = Session::new(&model, frames.len()).unwrap();
    let mut streamed = Vec::new();
    for f in &frames {
        streamed.extend(s.push(&f.0, &f.1).unwrap());
    }
    streamed.extend(s.flush().unwrap());
    let want: Vec<[Mat3; NUM_NODES]> = offline.iter().map(|p| p.nodes).collect();
    let d = max_diff(&streamed, &want);
    println!("transpose pipeline, L = T: max |session − offline| {d:.2e}");
    assert!(d <= STREAM_REF_ABS_TOL, "{d:e}");
}

#[test]
fn finite_lookahead_matches_the_windowed_reference_on_a_real_recording() {
    let Some(data) = shared_data() else { return };
    let rec = aagc_data::formats::recording::read_dir(&data.join("imu/transpose_example")).unwrap();
    let path = aagc_testkit::workspace_root().join("models/aagc-medium.onnx");
    let model = Model::load(&path, LoadOptions::default()).unwrap();
    // 40 frames from the middle of the recording (the reference is plain f64 loops).
    let frames: Vec<SensorFrame> = (600..640)
        .map(|t| (rec.imu.ori[t], rec.imu.acc[t]))
        .collect();
    let p = model.params().cast::<f64>();
    check(
        &model,
        &p,
        &frames,
        "shipped model, TransPose example recording",
    );
}
