//! End-to-end test of `aagc fit-root` and what a model with a root-motion head adds to
//! `aagc model`, `aagc eval` and `aagc render`: a prepared procedural dataset and an untrained
//! exported model (plumbing, not accuracy: the shipped model's figures are in models/README.md).

mod common;
use common::{aagc, fails, ok, s};

#[test]
fn fit_root_then_model_eval_and_render_show_the_root() {
    let tmp = tempfile::tempdir().unwrap();
    let (data, model) = (tmp.path().join("prep"), tmp.path().join("small.onnx"));
    ok(&aagc(&["prepare", "--out", s(&data)]));
    ok(&aagc(&["export", "--preset", "small", "-o", s(&model)]));
    let (root, head) = (
        tmp.path().join("root.onnx"),
        tmp.path().join("head.safetensors"),
    );
    let out = ok(&aagc(&[
        "fit-root",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--val",
        s(&data),
        "--steps",
        "40",
        "--val-every",
        "20",
        "--hidden",
        "8",
        "-o",
        s(&root),
        "--save-head",
        s(&head),
    ]));
    println!("{out}");
    for needle in [
        "training features:",
        "step     20:",
        "kept the head of step",
        "fusion on validation",
        "0.40 – 0.80, floor",
        "chose lower",
        &format!("wrote {}", root.display()),
    ] {
        assert!(out.contains(needle), "missing `{needle}`:\n{out}");
    }
    assert!(head.is_file());
    let info = ok(&aagc(&["model", s(&root)]));
    assert!(info.contains("root-motion head: 8 hidden units"), "{info}");
    let plain = ok(&aagc(&["model", s(&model)]));
    assert!(plain.contains("no root-motion head"), "{plain}");
    let eval = ok(&aagc(&["eval", "--model", s(&root), "--data", s(&data)]));
    assert!(
        eval.contains("root translation") && eval.contains("drift cm/m"),
        "{eval}"
    );
    let eval_plain = ok(&aagc(&["eval", "--model", s(&model), "--data", s(&data)]));
    assert!(!eval_plain.contains("root translation"), "{eval_plain}");
    let gif = tmp.path().join("walk.gif");
    let render = ok(&aagc(&[
        "render",
        "--model",
        s(&root),
        "--data",
        s(&data),
        "--sequence",
        "proc-s1-0001",
        "--out",
        s(&gif),
        "--frames",
        "10",
    ]));
    assert!(
        render.contains("root: ") && render.contains("cm per m walked"),
        "{render}"
    );
    assert!(gif.is_file());
    // The saved head attaches to a re-export of the same network (untrained `small`, seed 1),
    // and refuses one of another size, naming the flag and the sizes.
    let again = tmp.path().join("again.onnx");
    let out = ok(&aagc(&[
        "export",
        "--preset",
        "small",
        "--root",
        s(&head),
        "-o",
        s(&again),
    ]));
    assert!(out.contains("with a root-motion head"), "{out}");
    assert_eq!(
        std::fs::read(&again).unwrap().len(),
        std::fs::read(&root).unwrap().len()
    );
    let info = ok(&aagc(&["model", s(&again)]));
    assert!(info.contains("root-motion head: 8 hidden units") && info.contains("\"floor\""));
    let e = fails(&aagc(&[
        "export",
        "--preset",
        "medium",
        "--root",
        s(&head),
        "-o",
        s(&again),
    ]));
    assert!(
        e.contains("--root") && e.contains("960") && e.contains("1920"),
        "{e}"
    );
    // `aagc infer` writes the translation and contacts beside the rotations.
    let npz = tmp.path().join("out.npz");
    let out = ok(&aagc(&[
        "infer",
        "--model",
        s(&root),
        "--input",
        s(&data),
        "--out",
        s(&npz),
    ]));
    assert!(out.contains(".translation [T, 3]"), "{out}");
    let mut r = ndarray_npy::NpzReader::new(std::fs::File::open(&npz).unwrap()).unwrap();
    let names = r.names().unwrap();
    let t: ndarray::Array2<f32> = r.by_name("proc-s1-0001.translation.npy").unwrap();
    assert_eq!(t.ncols(), 3, "{names:?}");
    assert!(t.iter().all(|v| v.is_finite()));
    // A missing model is named once; no output is written.
    let missing = tmp.path().join("nope.onnx");
    let e = fails(&aagc(&[
        "fit-root",
        "--model",
        s(&missing),
        "--data",
        s(&data),
        "--val",
        s(&data),
        "-o",
        s(&tmp.path().join("x.onnx")),
    ]));
    assert_eq!(e.matches(s(&missing)).count(), 1, "{e}");
    assert!(!tmp.path().join("x.onnx").exists());
}
