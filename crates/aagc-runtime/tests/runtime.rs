//! The exported graph run by tract (native op and inlined function bodies; plain, decluttered,
//! optimised) against the f64 reference forward of `aagc_model`, and the load errors.

use std::path::Path;

use aagc_model::{ModelConfig, Params, SeqShape, reference};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization, RuntimeError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// tract (f32) vs the f64 reference forward, max abs error (issue 4's bound).
const TRACT_ABS_TOL: f64 = 1e-5;

const KERNELS: [Kernel; 2] = [Kernel::Native, Kernel::Function];
const OPTIMIZATIONS: [Optimization; 3] = [
    Optimization::Plain,
    Optimization::Decluttered,
    Optimization::Optimized,
];

/// Parameters of `config` with the init perturbed (so that no adjacency or bias is at its
/// symmetric init value), and the exported file's bytes.
fn exported(config: &ModelConfig, seed: u64) -> (Params<f32>, Vec<u8>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let params = Params::<f32>::init(config, seed)
        .unwrap()
        .map(|v| v + rng.random_range(-0.05..0.05));
    let meta = ModelMetadata::new(config.clone(), json!({"test": true}));
    let model = aagc_onnx::export::export(&params, &meta).unwrap();
    (params, aagc_onnx::export::encode(&model))
}

fn random_input(frames: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..frames * 15 * 12)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

fn reference64(params: &Params<f32>, x: &[f32]) -> Vec<f64> {
    let frames = x.len() / 180;
    let x64: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    let shape = SeqShape::padded(frames, vec![frames]).unwrap();
    reference::forward(&params.cast::<f64>(), &x64, &shape, None).unwrap()
}

fn max_abs(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0.0, |m, (x, y)| m.max((f64::from(*x) - y).abs()))
}

#[test]
fn every_kernel_and_optimisation_matches_the_reference() {
    for (preset, frames) in [("small", 23), ("causal", 17)] {
        let config = ModelConfig::preset(preset).unwrap();
        let (params, bytes) = exported(&config, 11);
        let x = random_input(frames, 5);
        let want = reference64(&params, &x);
        for kernel in KERNELS {
            for optimization in OPTIMIZATIONS {
                let opts = LoadOptions {
                    kernel,
                    optimization,
                    ..LoadOptions::default()
                };
                let model = Model::from_bytes(&bytes, Path::new("mem.onnx"), opts).unwrap();
                assert_eq!(model.params().as_ref(), &params);
                let got = model.run(&x).unwrap();
                let e = max_abs(&got, &want);
                eprintln!("{preset} {kernel:?} {optimization:?}: max abs err {e:.2e}");
                assert!(e < TRACT_ABS_TOL, "{preset} {opts:?}: {e:e}");
                // Another length through the same plan (symbolic T).
                let x2 = random_input(4, 6);
                let e2 = max_abs(&model.run(&x2).unwrap(), &reference64(&params, &x2));
                assert!(e2 < TRACT_ABS_TOL, "{preset} {opts:?}, T = 4: {e2:e}");
            }
        }
    }
}

#[test]
fn parallel_directions_are_bitwise_one_thread() {
    for (preset, pairs) in [("small", 2), ("causal", 0)] {
        let config = ModelConfig::preset(preset).unwrap();
        let (_, bytes) = exported(&config, 3);
        let x = random_input(19, 8);
        for optimization in OPTIMIZATIONS {
            let one = LoadOptions {
                optimization,
                ..LoadOptions::default()
            };
            let two = LoadOptions {
                parallel_directions: true,
                ..one
            };
            let a = Model::from_bytes(&bytes, Path::new("mem.onnx"), one).unwrap();
            let b = Model::from_bytes(&bytes, Path::new("mem.onnx"), two).unwrap();
            assert_eq!(
                b.plan_ops("AagcLstmPair"),
                pairs,
                "{preset} {optimization:?}"
            );
            assert_eq!(a.plan_ops("AagcLstmPair"), 0);
            let (ya, yb) = (a.run(&x).unwrap(), b.run(&x).unwrap());
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&ya), bits(&yb), "{preset} {optimization:?}");
        }
    }
}

#[test]
fn load_errors_are_clear() {
    let config = ModelConfig::preset("small").unwrap();
    let (params, bytes) = exported(&config, 1);
    let opts = LoadOptions::default();
    let load = |b: &[u8]| Model::from_bytes(b, Path::new("bad.onnx"), opts).unwrap_err();
    let e = load(&bytes[..bytes.len() - 1000]);
    assert!(matches!(e, RuntimeError::Load { .. }), "{e}");
    assert!(
        e.to_string().contains("bad.onnx") && e.to_string().contains("truncated"),
        "{e}"
    );

    let meta = ModelMetadata::new(config.clone(), json!({}));
    let good = aagc_onnx::export::export(&params, &meta).unwrap();
    type Edit = fn(&mut aagc_onnx::pb::ModelProto);
    let cases: [(Edit, &str); 4] = [
        (
            |m| {
                let g = m.graph.as_mut().unwrap();
                let n = g.node.iter_mut().find(|n| n.op_type == "AagcLstm").unwrap();
                n.domain = "com.other".into();
            },
            "com.other",
        ),
        (
            |m| m.metadata_props.retain(|p| p.key != "aagc.config"),
            "aagc.config",
        ),
        (
            |m| {
                let g = m.graph.as_mut().unwrap();
                let t = g.input[0].r#type.as_mut().unwrap();
                let Some(aagc_onnx::pb::type_proto::Value::TensorType(t)) = t.value.as_mut() else {
                    unreachable!()
                };
                let d = &mut t.shape.as_mut().unwrap().dim[2];
                d.value = Some(aagc_onnx::pb::tensor_shape_proto::dimension::Value::DimValue(11));
            },
            "imu",
        ),
        (
            |m| {
                m.graph
                    .as_mut()
                    .unwrap()
                    .initializer
                    .retain(|t| t.name != "l2b.A")
            },
            "l2b.A",
        ),
    ];
    for (edit, needle) in cases {
        let mut m = good.clone();
        edit(&mut m);
        let e = Model::from_proto(&m, Path::new("bad.onnx"), opts).unwrap_err();
        assert!(e.to_string().contains(needle), "{needle}: {e}");
        assert!(e.to_string().contains("bad.onnx"), "{e}");
    }
    let e = Model::load(Path::new("/nonexistent/model.onnx"), opts).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/model.onnx"), "{e}");
}

#[test]
fn run_rejects_bad_input() {
    let config = ModelConfig::preset("small").unwrap();
    let (_, bytes) = exported(&config, 1);
    let model = Model::from_bytes(&bytes, Path::new("m.onnx"), LoadOptions::default()).unwrap();
    let e = model.run(&[0.0; 181]).unwrap_err();
    assert!(e.to_string().contains("[T, 15, 12]"), "{e}");
    let mut x = random_input(3, 1);
    x[2 * 180 + 7 * 12 + 4] = f32::NAN;
    let e = model.run(&x).unwrap_err();
    assert!(e.to_string().contains("frame 2, node 7, feature 4"), "{e}");
    assert!(model.run(&[]).unwrap().is_empty());
}
