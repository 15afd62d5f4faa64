//! Malformed or poisoned ONNX files are refused with an error at load, never a panic, and a
//! network whose output is not finite is refused on output; sessions refuse absurd inputs.

use std::path::Path;

use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_onnx::pb::ModelProto;
use aagc_runtime::{Kernel, LoadOptions, Model, Session};
use serde_json::json;

fn small_proto() -> ModelProto {
    let config = ModelConfig::preset("small").unwrap();
    let params = Params::<f32>::init(&config, 4).unwrap();
    let meta = ModelMetadata::new(config, json!({}));
    aagc_onnx::export::export(&params, &meta).unwrap()
}

fn options() -> [LoadOptions; 2] {
    [
        LoadOptions::default(),
        LoadOptions {
            kernel: Kernel::Function,
            ..LoadOptions::default()
        },
    ]
}

fn load_err(proto: &ModelProto) -> Vec<String> {
    options()
        .into_iter()
        .map(
            |o| match Model::from_proto(proto, Path::new("bad.onnx"), o) {
                Ok(_) => panic!("a bad model loaded with {o:?}"),
                Err(e) => e.to_string(),
            },
        )
        .collect()
}

#[test]
fn a_dangling_graph_output_is_an_error_not_a_panic() {
    let mut proto = small_proto();
    let graph = proto.graph.as_mut().unwrap();
    let mut ghost = graph.output[0].clone();
    ghost.name = "ghost".into();
    graph.output.push(ghost);
    for e in load_err(&proto) {
        eprintln!("dangling output: {e}");
        assert!(e.contains("bad.onnx"), "{e}");
    }
    // The same with the declared output renamed so that nothing produces it.
    let mut proto = small_proto();
    proto.graph.as_mut().unwrap().output[0].name = "nobody".into();
    for e in load_err(&proto) {
        eprintln!("renamed output: {e}");
        assert!(e.contains("bad.onnx"), "{e}");
    }
}

#[test]
fn non_finite_weights_are_refused_at_load() {
    for bad in [f32::NAN, f32::INFINITY] {
        let mut proto = small_proto();
        let graph = proto.graph.as_mut().unwrap();
        let t = graph
            .initializer
            .iter_mut()
            .find(|t| {
                t.data_type == aagc_onnx::pb::tensor_proto::DataType::Float as i32
                    && (!t.raw_data.is_empty() || !t.float_data.is_empty())
            })
            .unwrap();
        if t.raw_data.is_empty() {
            t.float_data[0] = bad;
        } else {
            t.raw_data[..4].copy_from_slice(&bad.to_le_bytes());
        }
        for e in load_err(&proto) {
            eprintln!("{bad} weight: {e}");
            assert!(e.contains("non-finite weight"), "{e}");
        }
    }
}

#[test]
fn finite_weights_that_overflow_give_an_error_on_output() {
    let config = ModelConfig::preset("small").unwrap();
    // Huge but finite output weights: the output AAGC overflows to infinity.
    let params = Params::<f32>::init(&config, 4).unwrap().map(|v| v * 1e37);
    let meta = ModelMetadata::new(config.clone(), json!({}));
    let proto = aagc_onnx::export::export(&params, &meta).unwrap();
    let model = Model::from_proto(&proto, Path::new("huge.onnx"), LoadOptions::default()).unwrap();
    let per_frame = config.nodes * config.input_features;
    let e = model
        .run(&vec![0.5; 3 * per_frame])
        .unwrap_err()
        .to_string();
    eprintln!("overflowing weights, offline: {e}");
    assert!(e.contains("not finite") && e.contains("huge.onnx"), "{e}");
    let mut s = Session::new(&model, 0).unwrap();
    let e = s
        .push(
            &[Mat3::identity(); NUM_SENSORS],
            &[Vec3::new(1.0, 2.0, 3.0); NUM_SENSORS],
        )
        .unwrap_err()
        .to_string();
    eprintln!("overflowing weights, session: {e}");
    assert!(e.contains("not finite"), "{e}");
}

#[test]
fn sessions_refuse_absurd_lookaheads_and_accelerations() {
    let model =
        Model::from_proto(&small_proto(), Path::new("m.onnx"), LoadOptions::default()).unwrap();
    let e = Session::new(&model, u32::MAX as usize)
        .unwrap_err()
        .to_string();
    assert!(e.contains("MAX_LOOKAHEAD"), "{e}");
    assert!(Session::new(&model, aagc_runtime::session::MAX_LOOKAHEAD).is_ok());
    let mut s = Session::new(&model, 0).unwrap();
    let mut acc = [Vec3::zeros(); NUM_SENSORS];
    acc[2] = Vec3::new(0.0, 1e38, 0.0);
    let e = s
        .push(&[Mat3::identity(); NUM_SENSORS], &acc)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sensor 2") && e.contains("MAX_ACCELERATION"),
        "{e}"
    );
    // The refused frame was not consumed.
    assert_eq!(s.frames_pushed(), 0);
    acc[2] = Vec3::new(0.0, 9e3, 0.0);
    s.push(&[Mat3::identity(); NUM_SENSORS], &acc).unwrap();
}
