//! Per-frame streaming latency of a session: `cargo bench -p aagc-runtime --bench session`.
//!
//! For `small` and `paper` (untrained parameters: latency does not depend on their values) and
//! lookahead 0 and 5, one thread: pushes a smooth synthetic sensor stream and prints the time of
//! one `Session::push` (mean, median, 99th percentile) and the frames per second one core
//! sustains, beside the offline tract throughput of the same model.

use std::path::Path;
use std::time::Instant;

use aagc_body::rotation::axis_angle_to_matrix;
use aagc_body::{Mat3, Vec3};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{LoadOptions, Model, Session};

fn frame(t: usize) -> ([Mat3; 6], [Vec3; 6]) {
    let s = t as f64 / 60.0;
    let ori = std::array::from_fn(|k| {
        axis_angle_to_matrix(
            Vec3::new(0.3, 0.5 + k as f64 * 0.1, -0.2) * (2.0 * s + k as f64).sin(),
        )
    });
    let acc = std::array::from_fn(|k| Vec3::new(1.0, -2.0, 0.5) * (3.0 * s + k as f64).cos());
    (ori, acc)
}

fn main() {
    println!("streaming latency per pushed frame, 1 thread (synthetic stream)");
    println!(
        "{:<7} {:>3} {:>10} {:>10} {:>10} {:>12} {:>16}",
        "config", "L", "mean ms", "p50 ms", "p99 ms", "frames/s", "offline frames/s"
    );
    for preset in ["small", "paper"] {
        let config = ModelConfig::preset(preset).unwrap();
        let params = Params::<f32>::init(&config, 1).unwrap();
        let meta = ModelMetadata::new(config, serde_json::json!({"bench": true}));
        let proto = aagc_onnx::export::export(&params, &meta).unwrap();
        let model =
            Model::from_proto(&proto, Path::new("mem.onnx"), LoadOptions::default()).unwrap();
        let frames = if preset == "paper" { 300 } else { 3000 };
        let x: Vec<f32> = (0..600 * 180)
            .map(|i| ((i % 97) as f32 / 48.5) - 1.0)
            .collect();
        model.run(&x).unwrap();
        let t0 = Instant::now();
        model.run(&x).unwrap();
        let offline = 600.0 / t0.elapsed().as_secs_f64();
        for lookahead in [0, 5] {
            let mut s = Session::new(&model, lookahead).unwrap();
            for t in 0..20 {
                let (o, a) = frame(t);
                s.push(&o, &a).unwrap();
            }
            let mut times = Vec::with_capacity(frames);
            for t in 0..frames {
                let (o, a) = frame(t + 20);
                let t0 = Instant::now();
                let p = s.push(&o, &a).unwrap();
                times.push(t0.elapsed().as_secs_f64() * 1e3);
                assert!(p.is_some());
            }
            let mean = times.iter().sum::<f64>() / times.len() as f64;
            times.sort_by(f64::total_cmp);
            let q = |f: f64| times[((times.len() - 1) as f64 * f) as usize];
            println!(
                "{preset:<7} {lookahead:>3} {mean:>10.3} {:>10.3} {:>10.3} {:>12.0} {offline:>16.0}",
                q(0.5),
                q(0.99),
                1e3 / mean
            );
        }
    }
}
