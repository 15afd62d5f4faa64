//! bf16 weights (`LoadOptions::precision`) against f32 on real motion: the shipped model on
//! real captures of `../shared/data` (virtual IMUs at 60 Hz, as `aagc prepare` makes them),
//! offline and streamed, the difference measured in degrees of the predicted node rotations.

use aagc_data::prepare::{InputFile, InputKind, PrepareOptions, prepare_file};
use aagc_model::packed::Precision;
use aagc_runtime::{Kernel, LoadOptions, Model, Session};

/// bf16 against f32 on the real clips, over nodes and frames: the bound on the mean and on
/// the largest geodesic angle (°). What a user may expect of the reduced-precision path; a
/// wrong weight layout or rounding gives tens of degrees.
const MEAN_DEG_TOL: f64 = 0.1;
const MAX_DEG_TOL: f64 = 1.0;

/// Real captures of two sources (CMU and FAIR BVH).
const CLIPS: [&str; 3] = [
    "mocap/cmu/01_01.bvh",
    "mocap/cmu/131_02.bvh",
    "mocap/fair/jumping.bvh",
];

/// Frames streamed per clip (10 s at 60 Hz).
const STREAM_FRAMES: usize = 600;

fn shipped(precision: Precision, kernel: Kernel) -> aagc_runtime::Result<Model> {
    let path = aagc_testkit::workspace_root().join("models/aagc-medium.onnx");
    let options = LoadOptions {
        precision,
        kernel,
        ..aagc_eval::predict::runtime_options()
    };
    Model::load(&path, options)
}

/// Mean and max geodesic angle (°) between two equally long lists of node rotations.
fn angles<'a>(
    a: impl IntoIterator<Item = &'a [aagc_body::Mat3; 15]>,
    b: impl IntoIterator<Item = &'a [aagc_body::Mat3; 15]>,
) -> (f64, f64) {
    let all: Vec<f64> = a
        .into_iter()
        .zip(b)
        .flat_map(|(x, y)| {
            x.iter()
                .zip(y)
                .map(|(p, q)| aagc_body::rotation::geodesic_angle(p, q).to_degrees())
        })
        .collect();
    assert!(!all.is_empty());
    (
        all.iter().sum::<f64>() / all.len() as f64,
        all.iter().copied().fold(0.0, f64::max),
    )
}

#[test]
fn bf16_weights_stay_within_a_tenth_of_a_degree_on_real_clips() {
    let Some(dir) = aagc_testkit::shared_data() else {
        return;
    };
    let full = shipped(Precision::F32, Kernel::Native).unwrap();
    let half = shipped(Precision::Bf16, Kernel::Native).unwrap();
    assert_eq!(half.packed().unwrap().precision(), Precision::Bf16);
    assert_eq!(full.packed().unwrap().precision(), Precision::F32);
    for rel in CLIPS {
        let file = InputFile {
            path: dir.join(rel),
            kind: InputKind::Bvh,
            name: rel.into(),
        };
        let seq = prepare_file(&file, &PrepareOptions::default()).unwrap();
        let x = aagc_body::normalize::network_input(&seq.imu);
        let a = aagc_body::normalize::output_rotations(&full.run(&x).unwrap(), true);
        let b = aagc_body::normalize::output_rotations(&half.run(&x).unwrap(), true);
        let (mean, max) = angles(&b, &a);
        println!(
            "{rel}: {} frames, bf16 vs f32 offline: {mean:.4}° mean, {max:.4}° max",
            a.len()
        );
        assert!(max > 0.0, "{rel}: bf16 gave exactly the f32 poses");
        assert!(mean < MEAN_DEG_TOL, "{rel}: {mean}° mean");
        assert!(max < MAX_DEG_TOL, "{rel}: {max}° max");
        // Streamed at L = 5: the bf16 session against the f32 session, pose by pose.
        let mut sessions = [
            Session::new(&full, 5).unwrap(),
            Session::new(&half, 5).unwrap(),
        ];
        let mut poses = [Vec::new(), Vec::new()];
        for (o, acc) in seq.imu.ori.iter().zip(&seq.imu.acc).take(STREAM_FRAMES) {
            for (s, p) in sessions.iter_mut().zip(&mut poses) {
                p.extend(s.push(o, acc).unwrap().map(|f| f.nodes));
            }
        }
        assert_eq!(poses[0].len(), STREAM_FRAMES.min(a.len()) - 5);
        let (mean_s, max_s) = angles(&poses[1], &poses[0]);
        println!(
            "{rel}: streamed at L = 5, {} poses: {mean_s:.4}° mean, {max_s:.4}° max",
            poses[0].len()
        );
        assert!(mean_s < MEAN_DEG_TOL, "{rel} streamed: {mean_s}° mean");
        assert!(max_s < MAX_DEG_TOL, "{rel} streamed: {max_s}° max");
    }
}

/// The function bodies run tract's own f32 ops: bf16 is refused there, naming the option.
#[test]
fn bf16_needs_the_native_kernel() {
    let err = shipped(Precision::Bf16, Kernel::Function)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bf16") && err.contains("native kernel"),
        "{err}"
    );
    assert!(shipped(Precision::F32, Kernel::Function).is_ok());
}
