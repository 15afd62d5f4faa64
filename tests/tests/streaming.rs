//! Streaming on a prepared real clip: a session whose lookahead covers the clip equals the
//! offline tract model, and every shorter lookahead emits every frame once, in order.

use std::path::Path;

use aagc_body::normalize::mat_from_row_major;
use aagc_body::rotation::project_so3;
use aagc_body::{Mat3, Vec3};
use aagc_data::prepare::{self, PrepareOptions};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{LoadOptions, Model, Session};
use aagc_tests::shared_data;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Streaming with a window to the end vs offline, per entry of the projected rotations.
const STREAM_ABS_TOL: f64 = 1e-5;
/// Frames of the clip used (the session's cost grows with lookahead × frames).
const FRAMES: usize = 90;

#[test]
fn streaming_a_real_clip_with_full_lookahead_equals_offline() {
    let Some(data) = shared_data() else { return };
    let found = prepare::discover(&[data.join("mocap/fair")]);
    let file = found.files.iter().find(|f| f.name == "dab").unwrap();
    let d = prepare::prepare_file(file, &PrepareOptions::default())
        .unwrap()
        .data;
    let config = ModelConfig::preset("small").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let params = Params::<f32>::init(&config, 8)
        .unwrap()
        .map(|v| v + rng.random_range(-0.05..0.05));
    let proto =
        aagc_onnx::export::export(&params, &ModelMetadata::new(config, serde_json::json!({})))
            .unwrap();
    let model = Model::from_proto(&proto, Path::new("mem.onnx"), LoadOptions::default()).unwrap();

    let start = 200;
    let x = &d.x[start * 180..(start + FRAMES) * 180];
    let offline: Vec<Mat3> = model
        .run(x)
        .unwrap()
        .chunks_exact(9)
        .map(|m| project_so3(&mat_from_row_major(m)))
        .collect();
    for lookahead in [0, 3, 5, 10, FRAMES] {
        let mut s = Session::new(&model, lookahead).unwrap();
        let mut poses = Vec::new();
        for t in start..start + FRAMES {
            let ori: [Mat3; 6] =
                std::array::from_fn(|k| mat_from_row_major(&d.imu_ori[(t * 6 + k) * 9..][..9]));
            let acc: [Vec3; 6] = std::array::from_fn(|k| {
                let a = &d.imu_acc[(t * 6 + k) * 3..][..3];
                Vec3::new(a[0].into(), a[1].into(), a[2].into())
            });
            poses.extend(s.push(&ori, &acc).unwrap());
        }
        poses.extend(s.flush().unwrap());
        assert_eq!(poses.len(), FRAMES);
        assert!(poses.iter().enumerate().all(|(t, p)| p.frame == t as u64));
        let err = poses
            .iter()
            .flat_map(|p| p.nodes.iter())
            .zip(&offline)
            .map(|(a, b)| (a - b).abs().max())
            .fold(0.0, f64::max);
        println!("lookahead {lookahead}: max |stream − offline| = {err:.2e}");
        if lookahead >= FRAMES - 1 {
            assert!(err < STREAM_ABS_TOL, "{err:e}");
        }
    }
}
