//! End-to-end tests of `aagc export` and `aagc infer`.

mod common;
use common::{aagc, fails, ok, s};

use std::fs::File;

use aagc_body::normalize::mat_from_row_major;
use aagc_body::rotation::project_so3;
use aagc_data::pipeline::shard::Dataset;
use aagc_model::{Params, SeqShape};
use ndarray::{Array3, Array4};
use ndarray_npy::{NpzReader, NpzWriter};

/// `aagc infer` (tract, native kernel, then SO(3) projection) vs the library's fast forward
/// plus projection of the same parameters, max abs difference per rotation entry.
const INFER_ABS_TOL: f32 = 1e-5;
/// Orthonormality of the written rotations.
const ORTHO_TOL: f32 = 1e-5;

#[test]
fn export_a_run_and_infer_on_its_data() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run) = (tmp.path().join("data"), tmp.path().join("run"));
    ok(&aagc(&[
        "synth",
        "--minutes",
        "0.2",
        "--seed",
        "4",
        "--out",
        s(&data),
    ]));
    ok(&aagc(&[
        "train",
        "--config",
        "small",
        "--hidden",
        "6",
        "--steps",
        "2",
        "--batch",
        "2",
        "--window",
        "16",
        "--threads",
        "1",
        "--data",
        s(&data),
        "--val",
        s(&data),
        "--val-every",
        "1",
        "--out",
        s(&run),
    ]));
    let model = tmp.path().join("m.onnx");
    let out = ok(&aagc(&["export", "--model", s(&run), "-o", s(&model)]));
    assert!(out.contains("H = 6"), "{out}");
    let pred = tmp.path().join("pred.npz");
    let out = ok(&aagc(&[
        "infer",
        "--model",
        s(&model),
        "--input",
        s(&data),
        "--out",
        s(&pred),
    ]));
    assert!(out.contains("mean over sequences: Ang Err"), "{out}");

    let (_, params) = Params::<f32>::load(&run.join("model.safetensors")).unwrap();
    let ds = Dataset::open(&data).unwrap();
    let mut npz = NpzReader::new(File::open(&pred).unwrap()).unwrap();
    assert_eq!(npz.names().unwrap().len(), ds.len());
    for i in 0..ds.len() {
        let name = ds.manifest().sequences[i].name.replace('/', "__");
        let got: Array4<f32> = npz.by_name(&name).unwrap();
        let d = ds.load(i).unwrap();
        assert_eq!(got.shape(), &[d.frames, 15, 3, 3]);
        let shape = SeqShape::full(1, d.frames);
        let want = aagc_model::fast::forward(&params, &d.x, &shape, None, 1).unwrap();
        let got: Vec<f32> = got.iter().copied().collect();
        for (g, w) in got.chunks_exact(9).zip(want.chunks_exact(9)) {
            let p = project_so3(&mat_from_row_major(w));
            let r = mat_from_row_major(g);
            let e = (r - p).abs().max() as f32;
            assert!(e < INFER_ABS_TOL, "{name}: {e}");
            let ortho = (r * r.transpose() - aagc_body::Mat3::identity())
                .abs()
                .max() as f32;
            assert!(ortho < ORTHO_TOL, "{name}: {ortho}");
        }
    }
    // The run's summary is in the model's metadata.
    let bytes = std::fs::read(&model).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    assert!(
        text.contains("aagc.training") && text.contains("created_by"),
        "no summary"
    );
    assert!(
        text.contains("minutes_by_licence") && text.contains("procedural"),
        "no training data by licence"
    );

    // The best-on-validation model with a model card: the summary is the run's, plus the
    // validation it was selected on and the card.
    let card = tmp.path().join("card.json");
    std::fs::write(&card, r#"{"licence": "test-licence-xyz"}"#).unwrap();
    let best = tmp.path().join("best.onnx");
    ok(&aagc(&[
        "export",
        "--model",
        s(&run.join("best")),
        "--card",
        s(&card),
        "-o",
        s(&best),
    ]));
    let text = String::from_utf8_lossy(&std::fs::read(&best).unwrap()).into_owned();
    for key in ["selected_on_validation", "test-licence-xyz", "created_by"] {
        assert!(text.contains(key), "no `{key}` in the metadata of RUN/best");
    }
    std::fs::write(&card, "[1, 2]").unwrap();
    let e = fails(&aagc(&[
        "export",
        "--model",
        s(&run),
        "--card",
        s(&card),
        "-o",
        s(&best),
    ]));
    assert!(e.contains("card.json") && e.contains("JSON object"), "{e}");
}

#[test]
fn infer_an_npz_with_an_untrained_preset() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("causal.onnx");
    ok(&aagc(&["export", "--preset", "causal", "-o", s(&model)]));
    let input = tmp.path().join("in.npz");
    let mut w = NpzWriter::new(File::create(&input).unwrap());
    let x = Array3::<f64>::from_shape_fn((9, 15, 12), |(t, n, f)| {
        ((t * 31 + n * 7 + f) as f64 * 0.37).sin()
    });
    w.add_array("imu", &x).unwrap();
    w.finish().unwrap();
    let pred = tmp.path().join("out").join("pred.npz");
    ok(&aagc(&[
        "infer",
        "--model",
        s(&model),
        "--input",
        s(&input),
        "--out",
        s(&pred),
        "--kernel",
        "function",
    ]));
    let mut npz = NpzReader::new(File::open(&pred).unwrap()).unwrap();
    let got: Array4<f32> = npz.by_name("pose").unwrap();
    assert_eq!(got.shape(), &[9, 15, 3, 3]);
}

#[test]
fn bad_models_and_inputs_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("small.onnx");
    ok(&aagc(&["export", "--preset", "small", "-o", s(&model)]));
    let bytes = std::fs::read(&model).unwrap();
    let cut = tmp.path().join("cut.onnx");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let out = tmp.path().join("o.npz");

    let good_input = tmp.path().join("good.npz");
    let mut w = NpzWriter::new(File::create(&good_input).unwrap());
    w.add_array("imu", &Array3::<f32>::zeros((4, 15, 12)))
        .unwrap();
    w.finish().unwrap();
    let e = fails(&aagc(&[
        "infer",
        "--model",
        s(&cut),
        "--input",
        s(&good_input),
        "--out",
        s(&out),
    ]));
    assert!(e.contains("cut.onnx") && e.contains("truncated"), "{e}");

    let cases: [(&str, Array3<f32>, &str); 2] = [
        ("other", Array3::zeros((4, 15, 12)), "no array `imu`"),
        ("imu", Array3::zeros((4, 15, 11)), "expected [T, 15, 12]"),
    ];
    for (key, a, needle) in cases {
        let input = tmp.path().join(format!("{key}.npz"));
        let mut w = NpzWriter::new(File::create(&input).unwrap());
        w.add_array(key, &a).unwrap();
        w.finish().unwrap();
        let e = fails(&aagc(&[
            "infer",
            "--model",
            s(&model),
            "--input",
            s(&input),
            "--out",
            s(&out),
        ]));
        assert!(
            e.contains(needle) && e.contains(&format!("{key}.npz")),
            "{e}"
        );
    }
    let e = fails(&aagc(&[
        "export",
        "--model",
        "/nonexistent/run",
        "-o",
        s(&out),
    ]));
    assert!(e.contains("/nonexistent/run"), "{e}");
    assert!(!out.exists(), "nothing written on failure");
}
