//! Sensors at other rates than 60 Hz: a session fed 120 Hz and 100 Hz streams with timestamp
//! jitter and dropped samples ([`Session::push_at`], `aagc_runtime::resample`) gives poses
//! close to the 60 Hz run of the same motion.
//!
//! The motion is a real capture recorded at 120 Hz (CMU 01_01, BVH), retargeted once. The 60
//! Hz stream is the pipeline's (every second frame, virtual IMUs with smoothing n = 4 frames);
//! the 120 Hz stream is the native capture and the 100 Hz one its resampling, each with virtual
//! IMUs over the same smoothing time (n = 8 and 7 frames, 67 and 70 ms), so they differ from
//! the 60 Hz data as real sensors at those rates would (accelerations over other finite
//! differences), not only by the resampling. Timestamps get uniform jitter of ±1.5 ms, 5 % of
//! the samples are dropped at random and one burst of 80 ms is lost; the session resamples
//! them onto its 60 Hz grid. The shipped model streams with lookahead 5.

use aagc_body::Motion;
use aagc_body::imu::{self, DEFAULT_SMOOTHING, Imu};
use aagc_body::rotation::geodesic_angle;
use aagc_data::formats::bvh::read_bvh;
use aagc_data::pipeline::jointmap;
use aagc_data::pipeline::resample::{resample, to_target_fps};
use aagc_data::pipeline::retarget::{RetargetOptions, retarget};
use aagc_runtime::{LoadOptions, Model, PoseFrame, Session};
use aagc_tests::shared_data;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Frames of the 60 Hz run compared (20 s).
const FRAMES_60: usize = 1200;
/// Lookahead of the sessions, frames.
const LOOKAHEAD: usize = 5;
/// Timestamp jitter, seconds (uniform, ±).
const JITTER: f64 = 1.5e-3;
/// Fraction of samples dropped at random.
const DROP: f64 = 0.05;
/// A burst of lost samples, seconds (bridged: below the default max gap of 0.25 s).
const BURST: (f64, f64) = (7.0, 7.08);
/// Bounds on the node rotations' difference from the 60 Hz run, degrees: mean over every
/// node and frame, and the 99th percentile.
/// Measured: mean 0.13–0.16°, p99 1.1–1.9° (jittered 60 Hz, 120 Hz, 100 Hz).
const MEAN_BOUND_DEG: f64 = 0.5;
const P99_BOUND_DEG: f64 = 4.0;
/// The same metric tells a stream fed without timestamps apart: 120 Hz samples pushed as if
/// they were 60 Hz frames (slow motion) are more than this far from the 60 Hz run, on average.
const UNTIMED_MEAN_MIN_DEG: f64 = 5.0;

fn motion_120() -> Option<Motion> {
    let data = shared_data()?;
    let src = read_bvh(&data.join("mocap/cmu/01_01.bvh")).unwrap();
    let maps = jointmap::builtin();
    let map = jointmap::detect(&src.skeleton, &maps).unwrap();
    let opts = RetargetOptions {
        body: aagc_body::Body::Neutral,
        unit_m: None,
        up: None,
    };
    let (m, _) = retarget(&src, map, &opts).unwrap();
    assert!(
        (m.fps - 120.0).abs() < 0.01,
        "CMU BVH is 120 Hz, got {}",
        m.fps
    );
    Some(m)
}

/// Virtual IMUs of `m` over the pipeline's smoothing time (4 frames at 60 Hz).
fn imu_at_rate(m: &Motion) -> Imu {
    let n = (DEFAULT_SMOOTHING as f64 * m.fps / 60.0).round() as usize;
    imu::synthesize(m, n)
}

/// `imu` streamed untimed (the 60 Hz reference).
fn untimed(model: &Model, imu: &Imu) -> Vec<PoseFrame> {
    let mut s = Session::new(model, LOOKAHEAD).unwrap();
    let mut out = Vec::new();
    for (o, a) in imu.ori.iter().zip(&imu.acc) {
        out.extend(s.push(o, a).unwrap());
    }
    out.extend(s.flush().unwrap());
    out
}

/// `imu` with jittered timestamps, random drops and a lost burst, through `push_at`.
fn timed(model: &Model, imu: &Imu, seed: u64) -> (Vec<PoseFrame>, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = Session::new(model, LOOKAHEAD).unwrap();
    let mut out = Vec::new();
    let mut pushed = 0;
    for (i, (o, a)) in imu.ori.iter().zip(&imu.acc).enumerate() {
        let nominal = i as f64 / imu.fps;
        let t = if i == 0 {
            0.0
        } else {
            nominal + rng.random_range(-JITTER..JITTER)
        };
        let lost = (BURST.0..BURST.1).contains(&nominal);
        if i > 0 && (lost || rng.random_bool(DROP)) {
            continue;
        }
        out.extend(s.push_at(t, o, a).unwrap());
        pushed += 1;
    }
    out.extend(s.flush().unwrap());
    (out, pushed)
}

/// Mean and 99th percentile of the node rotations' angle between two runs, degrees, frame
/// by frame over the first `frames` frames.
fn compare(a: &[PoseFrame], b: &[PoseFrame], frames: usize) -> (f64, f64) {
    let mut angles: Vec<f64> = Vec::new();
    for (p, q) in a.iter().zip(b).take(frames) {
        assert_eq!(p.frame, q.frame);
        for (x, y) in p.nodes.iter().zip(&q.nodes) {
            angles.push(geodesic_angle(x, y).to_degrees());
        }
    }
    angles.sort_by(f64::total_cmp);
    let mean = angles.iter().sum::<f64>() / angles.len() as f64;
    (mean, angles[angles.len() * 99 / 100])
}

#[test]
fn streams_at_120_and_100_hz_with_jitter_and_drops_stay_near_the_60_hz_run() {
    let Some(m120) = motion_120() else { return };
    let model = Model::load(
        &aagc_testkit::workspace_root().join("models/aagc-medium.onnx"),
        LoadOptions::default(),
    )
    .unwrap();
    let m60 = to_target_fps(&m120);
    assert!(m60.frames() > FRAMES_60, "{} frames", m60.frames());
    let cut = |m: &Motion, seconds: f64| -> Motion {
        let n = (seconds * m.fps).round() as usize + 1;
        let mut m = m.clone();
        m.global.truncate(n);
        m.pelvis.truncate(n);
        m
    };
    let seconds = FRAMES_60 as f64 / 60.0;
    let reference = untimed(&model, &imu_at_rate(&cut(&m60, seconds)));
    for (rate, motion) in [
        (60.0, cut(&m60, seconds)),
        (120.0, cut(&m120, seconds)),
        (100.0, cut(&resample(&m120, 100.0), seconds)),
    ] {
        let imu = imu_at_rate(&motion);
        let (poses, pushed) = timed(&model, &imu, rate as u64);
        assert!(
            pushed < imu.ori.len() * 97 / 100,
            "{pushed} of {}",
            imu.ori.len()
        );
        assert!(
            poses.len() + 2 >= reference.len(),
            "{rate} Hz: {} poses for {} frames",
            poses.len(),
            reference.len()
        );
        assert!(poses.iter().enumerate().all(|(i, p)| p.frame == i as u64));
        let (mean, p99) = compare(&poses, &reference, FRAMES_60);
        println!(
            "{rate} Hz: {pushed} samples, node angle to the 60 Hz run: mean {mean:.3}°, p99 {p99:.3}°"
        );
        assert!(mean < MEAN_BOUND_DEG, "{rate} Hz: mean {mean}°");
        assert!(p99 < P99_BOUND_DEG, "{rate} Hz: p99 {p99}°");
    }
    let naive = untimed(&model, &imu_at_rate(&cut(&m120, seconds)));
    let (mean, p99) = compare(&naive, &reference, FRAMES_60);
    println!("120 Hz pushed untimed: mean {mean:.3}°, p99 {p99:.3}°");
    assert!(mean > UNTIMED_MEAN_MIN_DEG, "untimed 120 Hz: mean {mean}°");
}
