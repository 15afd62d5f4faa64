//! A model with a root-motion head: the ONNX file's `contact` and `root_velocity` outputs run
//! by tract against the f64 reference (network trace and the head's plain loops), the
//! session's fused translation against the offline run, and graphs that differ refused.

use aagc_body::Mat3;
use aagc_body::rotation::axis_angle_to_matrix;
use aagc_body::sensors::NUM_SENSORS;
use aagc_model::root::{RootHead, forward_reference};
use aagc_model::{ModelConfig, Params, SeqShape, reference};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{LoadOptions, Model, SensorFrame, Session, run_frames};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

fn head(d: usize, k: usize, seed: u64) -> RootHead<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut head = RootHead::<f32>::zeros(d, k);
    for (name, t) in head.tensors_mut() {
        let fan_in = if name == "root.W1" { d } else { k };
        let s = 2.0 / (fan_in as f32).sqrt();
        t.data.iter_mut().for_each(|v| *v = rng.random_range(-s..s));
    }
    head
}

fn model_with_head(preset: &str, seed: u64) -> (Params<f32>, RootHead<f32>, Vec<u8>) {
    model_with_training(preset, seed, json!({"test": true}))
}

fn model_with_training(
    preset: &str,
    seed: u64,
    training: serde_json::Value,
) -> (Params<f32>, RootHead<f32>, Vec<u8>) {
    let config = ModelConfig::preset(preset).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let params = Params::<f32>::init(&config, seed)
        .unwrap()
        .map(|v| v + rng.random_range(-0.05..0.05));
    let head = head(15 * config.hidden, 9, seed);
    let meta = ModelMetadata::new(config, training);
    let proto = aagc_onnx::export::export_with_root(&params, Some(&head), &meta).unwrap();
    (params, head, aagc_onnx::export::encode(&proto))
}

fn random_frames(frames: usize, seed: u64) -> Vec<SensorFrame> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..frames)
        .map(|_| {
            let ori: [Mat3; NUM_SENSORS] = std::array::from_fn(|_| {
                axis_angle_to_matrix(aagc_body::Vec3::from_fn(|_, _| rng.random_range(-1.0..1.0)))
            });
            let acc = std::array::from_fn(|_| {
                aagc_body::Vec3::from_fn(|_, _| rng.random_range(-5.0..5.0))
            });
            (ori, acc)
        })
        .collect()
}

/// tract's `contact` and `root_velocity` against the head's f64 loops on the f64 reference
/// forward's last layer, < 1e-5; the pose output is unchanged by the head.
#[test]
fn head_outputs_match_the_reference() {
    let (params, head, bytes) = model_with_head("small", 3);
    let model = Model::from_bytes(&bytes, "head.onnx".as_ref(), LoadOptions::default()).unwrap();
    assert!(model.root_head().is_some());
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let frames = 17;
    let x: Vec<f32> = (0..frames * 180)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let out = model.run_all(&x).unwrap();
    let x64: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    let shape = SeqShape::padded(frames, vec![frames]).unwrap();
    let trace = reference::forward_trace(&params.cast::<f64>(), &x64, &shape, None).unwrap();
    let want = forward_reference(&head.cast::<f64>(), trace.seqs.last().unwrap()).unwrap();
    let (contact, velocity) = out.root.as_ref().unwrap();
    let worst = |a: &[f32], b: &[f64]| {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((f64::from(*x) - y).abs()))
    };
    let (ec, ev) = (
        worst(contact, &want.contact),
        worst(velocity, &want.velocity),
    );
    assert!(
        ec < 1e-5 && ev < 1e-5,
        "contact {ec:.1e}, velocity {ev:.1e}"
    );
    // Not a constant: the head's outputs vary over the frames.
    let spread = |v: &[f32]| {
        let (lo, hi) = v
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), &x| (l.min(x), h.max(x)));
        hi - lo
    };
    assert!(spread(contact) > 1e-3 && spread(velocity) > 1e-3);
    let pose_err = worst(&out.pose, &trace.pred);
    assert!(pose_err < 1e-5, "pose {pose_err:.1e}");
    // A model without a head has no root outputs.
    let config = ModelConfig::preset("small").unwrap();
    let plain = aagc_onnx::export::export(&params, &ModelMetadata::new(config, json!({}))).unwrap();
    let plain = Model::from_proto(&plain, "plain.onnx".as_ref(), LoadOptions::default()).unwrap();
    assert!(plain.root_head().is_none());
    let plain_out = plain.run_all(&x).unwrap();
    assert!(plain_out.root.is_none());
    assert_eq!(plain_out.pose, out.pose, "the head changes no pose");
}

/// A session whose lookahead covers the clip fuses the same trajectory as the offline run
/// (< 1e-5 m); with L = 5 every pose has a root; a reset starts again at the origin.
#[test]
fn sessions_fuse_the_offline_trajectory() {
    let (_, _, bytes) = model_with_head("small", 4);
    let model = Model::from_bytes(&bytes, "head.onnx".as_ref(), LoadOptions::default()).unwrap();
    let frames = random_frames(40, 2);
    let offline = run_frames(&model, &frames, None).unwrap();
    let mut s = Session::new(&model, frames.len()).unwrap();
    assert!(s.has_root());
    for (o, a) in &frames {
        assert!(s.push(o, a).unwrap().is_none());
    }
    let streamed = s.flush().unwrap();
    assert_eq!(streamed.len(), offline.len());
    let first = offline[0].root.unwrap();
    assert_eq!(first.translation, aagc_body::Vec3::zeros());
    let mut moved: f64 = 0.0;
    for (a, b) in streamed.iter().zip(&offline) {
        let (a, b) = (a.root.unwrap(), b.root.unwrap());
        assert!(
            (a.translation - b.translation).norm() < 1e-5,
            "{a:?} vs {b:?}"
        );
        assert!((a.velocity - b.velocity).norm() < 1e-4);
        moved = moved.max(b.translation.norm());
    }
    assert!(moved > 0.01, "the root moves ({moved} m)");
    let mut s5 = Session::new(&model, 5).unwrap();
    let mut got = Vec::new();
    for (o, a) in &frames {
        got.extend(s5.push(o, a).unwrap());
    }
    got.extend(s5.flush().unwrap());
    assert_eq!(got.len(), frames.len());
    assert!(got.iter().all(|p| p.root.is_some()));
    s5.reset();
    let mut again = Vec::new();
    for (o, a) in &frames {
        again.extend(s5.push(o, a).unwrap());
    }
    again.extend(s5.flush().unwrap());
    assert_eq!(
        again, got,
        "a reset starts the trajectory again at the origin"
    );
}

/// A head graph that is not the exporter's (a dropped Sigmoid) is refused, naming the
/// difference; a misshapen head tensor is named.
#[test]
fn altered_head_graphs_are_refused() {
    let (_, _, bytes) = model_with_head("small", 5);
    let proto = aagc_onnx::export::decode(&bytes, "h.onnx".as_ref()).unwrap();
    let mut no_sigmoid = proto.clone();
    let g = no_sigmoid.graph.as_mut().unwrap();
    g.node.retain(|n| n.op_type != "Sigmoid");
    g.node.last_mut().unwrap().output[0] = "contact".into();
    let e = Model::from_proto(&no_sigmoid, "h.onnx".as_ref(), LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("h.onnx") && e.contains("nodes"), "{e}");
    let mut bad = proto;
    let g = bad.graph.as_mut().unwrap();
    let t = g
        .initializer
        .iter_mut()
        .find(|t| t.name == "root.bv")
        .unwrap();
    t.dims = vec![2];
    t.float_data.truncate(2);
    t.raw_data.truncate(8);
    let e = Model::from_proto(&bad, "h.onnx".as_ref(), LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("root.bv"), "{e}");
}

/// The fusion thresholds stored in the file (`aagc.training.root.fusion`, as `aagc fit-root`
/// writes them) are the ones sessions use: the trajectory equals `fuse_translation` with them
/// on the poses' own contacts, feet and velocities, and differs from the defaults'; a file
/// without them, or with thresholds that are not a blend, uses the defaults.
#[test]
fn sessions_fuse_with_the_files_thresholds() {
    use aagc_body::translation::{FusionOptions, feet_of, fuse_translation};
    let frames = random_frames(40, 6);
    let fused = |training: serde_json::Value| {
        let (_, _, bytes) = model_with_training("small", 7, training);
        let model = Model::from_bytes(&bytes, "f.onnx".as_ref(), LoadOptions::default()).unwrap();
        (
            model.fusion_options(),
            run_frames(&model, &frames, None).unwrap(),
        )
    };
    let (opts, poses) =
        fused(json!({"root": {"fusion": {"lower": 0.2, "upper": 0.5, "floor": true}}}));
    assert_eq!(
        opts,
        FusionOptions {
            lower: 0.2,
            upper: 0.5,
            floor: true
        }
    );
    let contact: Vec<[f64; 2]> = poses.iter().map(|p| p.root.unwrap().contact).collect();
    let feet: Vec<_> = poses.iter().map(|p| feet_of(&p.positions)).collect();
    let velocity: Vec<_> = poses.iter().map(|p| p.root.unwrap().velocity).collect();
    let want = fuse_translation(
        &contact,
        &feet,
        &velocity,
        60.0,
        aagc_body::Vec3::zeros(),
        opts,
    )
    .unwrap();
    for (p, w) in poses.iter().zip(&want) {
        assert!((p.root.unwrap().translation - w).norm() < 1e-12);
    }
    let (default, plain) = fused(json!({}));
    assert_eq!(default, FusionOptions::default());
    let (bad, _) = fused(json!({"root": {"fusion": {"lower": 0.9, "upper": 0.5}}}));
    assert_eq!(bad, FusionOptions::default());
    let end = |p: &[aagc_runtime::PoseFrame]| p.last().unwrap().root.unwrap().translation;
    assert!(
        (end(&poses) - end(&plain)).norm() > 1e-6,
        "the thresholds matter here"
    );
}
