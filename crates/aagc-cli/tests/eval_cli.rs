//! End-to-end tests of `aagc eval` and `aagc demo`.

mod common;
use common::{aagc, fails, ok, s};

use serde_json::Value;

/// The same parameters run by the trainer's fast forward (run folder) and by the tract runtime
/// (its ONNX export) give the same per-sequence metrics up to float rounding, degrees / cm.
const RUNTIME_METRIC_TOL: f64 = 1e-3;
/// A session whose lookahead covers the whole sequence equals the offline network.
const STREAM_METRIC_TOL: f64 = 1e-3;
/// bf16 weights against f32, per-sequence metrics (degrees / cm / km/s³): the shipped model's
/// nodes move by ~0.01° on real clips (`aagc-eval/tests/precision.rs`).
const BF16_METRIC_TOL: f64 = 0.05;

/// The per-sequence rows of the first dataset of an `aagc eval --json` output.
fn sequences(json: &str) -> Vec<Value> {
    let v: Value = serde_json::from_str(json).unwrap();
    v["datasets"][0]["sequences"].as_array().unwrap().clone()
}

const METRICS: [&str; 9] = [
    "dip_err_deg",
    "ang_err_deg",
    "pos_err_cm",
    "jerk_err_km_s3",
    "sip_err_deg",
    "ang_err_24_deg",
    "pos_err_24_cm",
    "jitter_100m_s3",
    "jitter_km_s3",
];

fn assert_close(a: &[Value], b: &[Value], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: sequence count");
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x["name"], y["name"]);
        for m in METRICS {
            let (p, q) = (x[m].as_f64().unwrap(), y[m].as_f64().unwrap());
            assert!(
                (p - q).abs() <= tol,
                "{what}: {} {m}: {p} vs {q}",
                x["name"]
            );
        }
    }
}

/// A 3-second procedural dataset in `dir`.
fn synth(dir: &std::path::Path, seed: &str) {
    ok(&aagc(&[
        "synth",
        "--minutes",
        "0.05",
        "--seed",
        seed,
        "--out",
        s(dir),
    ]));
}

/// Three updates of `aagc train` (with `extra` arguments) on `data` into `run`, exported to
/// `onnx`; returns what train printed.
fn train_and_export(
    data: &std::path::Path,
    run: &std::path::Path,
    onnx: &std::path::Path,
    extra: &[&str],
) -> String {
    let mut args = vec![
        "train",
        "--data",
        s(data),
        "--out",
        s(run),
        "--steps",
        "3",
        "--batch",
        "2",
        "--window",
        "32",
    ];
    args.extend_from_slice(extra);
    let out = ok(&aagc(&args));
    ok(&aagc(&["export", "--model", s(run), "-o", s(onnx)]));
    out
}

/// A temporary folder with a procedural dataset (seed `seed`), a run trained on it for three
/// updates and its export: `(folder, data, run, onnx)`.
fn trained(
    seed: &str,
) -> (
    tempfile::TempDir,
    std::path::PathBuf,
    std::path::PathBuf,
    std::path::PathBuf,
) {
    let tmp = tempfile::tempdir().unwrap();
    let (data, run, onnx) = (
        tmp.path().join("data"),
        tmp.path().join("run"),
        tmp.path().join("m.onnx"),
    );
    synth(&data, seed);
    train_and_export(&data, &run, &onnx, &[]);
    (tmp, data, run, onnx)
}

#[test]
fn eval_agrees_across_runtimes_and_streaming() {
    let (tmp, data, run, onnx) = trained("5");

    let from_run = ok(&aagc(&[
        "eval",
        "--model",
        s(&run),
        "--data",
        s(&data),
        "--json",
        "-",
    ]));
    let from_onnx = ok(&aagc(&[
        "eval",
        "--model",
        s(&onnx),
        "--data",
        s(&data),
        "--json",
        "-",
    ]));
    let (a, b) = (sequences(&from_run), sequences(&from_onnx));
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(a.len(), manifest["sequences"].as_array().unwrap().len());
    for seq in &a {
        for m in METRICS {
            let v = seq[m].as_f64().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{m} = {v}");
        }
        // DIP Err and SIP Err cover the same four joints (hips, shoulders).
        assert!(
            (seq["dip_err_deg"].as_f64().unwrap() - seq["sip_err_deg"].as_f64().unwrap()).abs()
                < 1e-9
        );
    }
    assert_close(&a, &b, RUNTIME_METRIC_TOL, "run folder vs ONNX");

    let streamed = ok(&aagc(&[
        "eval",
        "--model",
        s(&onnx),
        "--data",
        s(&data),
        "--json",
        "-",
        // The largest lookahead a session takes (MAX_LOOKAHEAD), more than the 180 frames of
        // the 3-second sequences: every window reaches the end, so streaming equals offline.
        "--lookahead",
        "600",
    ]));
    assert_close(
        &b,
        &sequences(&streamed),
        STREAM_METRIC_TOL,
        "offline vs L = ∞",
    );
    // A short lookahead is a different computation: the comparison above can fail.
    let short = sequences(&ok(&aagc(&[
        "eval",
        "--model",
        s(&onnx),
        "--data",
        s(&data),
        "--json",
        "-",
        "--lookahead",
        "0",
    ])));
    let differs = b.iter().zip(&short).any(|(x, y)| {
        (x["ang_err_deg"].as_f64().unwrap() - y["ang_err_deg"].as_f64().unwrap()).abs()
            > STREAM_METRIC_TOL
    });
    assert!(
        differs,
        "L = 0 should differ from the bidirectional offline network"
    );

    // `--json FILE`: the tables on stdout and the same figures as `--json -` in FILE.
    let json_file = tmp.path().join("eval.json");
    let table = ok(&aagc(&[
        "eval",
        "--model",
        s(&onnx),
        "--data",
        s(&data),
        "--json",
        s(&json_file),
    ]));
    let from_file = std::fs::read_to_string(&json_file).unwrap();
    assert_close(&b, &sequences(&from_file), 0.0, "--json FILE vs --json -");
    for col in [
        "DIP Err (°)",
        "Ang Err (°)",
        "Pos Err (cm)",
        "Jerk Err (km/s³)",
        "SIP Err (°)",
        "Jitter (100m/s³)",
    ] {
        assert!(table.contains(col), "missing column {col}:\n{table}");
    }
}

#[test]
fn eval_errors_name_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nothing-here");
    let err = fails(&aagc(&[
        "eval",
        "--model",
        s(&missing),
        "--data",
        s(tmp.path()),
    ]));
    assert!(
        err.contains("nothing-here") && err.contains("no such model"),
        "{err}"
    );

    let onnx = tmp.path().join("m.onnx");
    ok(&aagc(&["export", "--preset", "small", "-o", s(&onnx)]));
    let err = fails(&aagc(&["eval", "--model", s(&onnx), "--data", s(&missing)]));
    assert!(err.contains("nothing-here"), "{err}");

    // A baseline has no ONNX form: offline works, streaming is refused with the reason.
    let (data, run) = (tmp.path().join("data"), tmp.path().join("g-gru"));
    synth(&data, "6");
    ok(&aagc(&[
        "train",
        "--config",
        "g-gru",
        "--data",
        s(&data),
        "--out",
        s(&run),
        "--steps",
        "2",
        "--batch",
        "2",
        "--window",
        "16",
    ]));
    ok(&aagc(&["eval", "--model", s(&run), "--data", s(&data)]));
    let eval_fails = |model: &std::path::Path, extra: &[&str]| {
        let base = ["eval", "--model", s(model), "--data", s(&data)];
        fails(&aagc(&[&base[..], extra].concat()))
    };
    let err = eval_fails(&run, &["--lookahead", "5"]);
    assert!(
        err.contains("g-gru") && err.contains("offline") && err.contains("ONNX form"),
        "{err}"
    );
    // bf16 weights are for exported models; an unknown precision is refused by name.
    let err = eval_fails(&run, &["--precision", "bf16"]);
    assert!(
        err.contains("bf16 weights apply to exported models") && err.contains("aagc export"),
        "{err}"
    );
    let err = eval_fails(&onnx, &["--precision", "f16"]);
    assert!(err.contains("`f16` is not a weight precision"), "{err}");
}

/// `--precision bf16` evaluates an exported model with bf16 weights: the mode line says so,
/// and every per-sequence metric is close to the f32 run's but not all equal.
#[test]
fn eval_with_bf16_weights_is_close_to_f32() {
    let (_tmp, data, _, onnx) = trained("7");
    let eval = |precision: &str| {
        ok(&aagc(&[
            "eval",
            "--model",
            s(&onnx),
            "--data",
            s(&data),
            "--precision",
            precision,
            "--json",
            "-",
        ]))
    };
    let (full, half) = (eval("f32"), eval("bf16"));
    let v: Value = serde_json::from_str(&half).unwrap();
    assert!(v["mode"].as_str().unwrap().contains("bf16 weights"), "{v}");
    let (a, b) = (sequences(&full), sequences(&half));
    assert_close(&a, &b, BF16_METRIC_TOL, "bf16 vs f32");
    assert!(
        a.iter()
            .zip(&b)
            .any(|(x, y)| METRICS.iter().any(|m| x[m] != y[m])),
        "bf16 gave exactly the f32 metrics"
    );
}

#[test]
fn demo_runs_without_shared_data() {
    let tmp = tempfile::tempdir().unwrap();
    let out = ok(&aagc(&[
        "demo",
        "--data",
        "none",
        "--seconds",
        "12",
        "--gif-frames",
        "12",
        "--out",
        s(tmp.path()),
    ]));
    assert!(
        out.contains("procedural (seed 1000), streamed L=5"),
        "{out}"
    );
    assert!(out.contains("Ang Err (°)"), "{out}");
    assert!(out.contains("demo.gif"), "{out}");
    assert!(tmp.path().join("demo.gif").is_file());
    assert!(tmp.path().join("demo.png").is_file());
}

/// The TransPose-style pipeline end to end: `aagc info`, training a tiny `small-tp`, its export
/// (one file, twelve AagcLstm nodes), `aagc model`, and `aagc eval` from the run folder (native
/// chain), from the file (tract) and streamed with a window to the end (sessions), agreeing.
#[test]
fn a_transpose_pipeline_trains_exports_evaluates_and_streams() {
    let info = ok(&aagc(&["info", "--config", "paper-tp"]));
    assert!(
        info.contains("25,233,285") && info.contains("s3.out.b") && info.contains("stage 1"),
        "{info}"
    );
    let tmp = tempfile::tempdir().unwrap();
    let (data, run, onnx) = (
        tmp.path().join("data"),
        tmp.path().join("run"),
        tmp.path().join("tp.onnx"),
    );
    synth(&data, "6");
    let trained = train_and_export(
        &data,
        &run,
        &onnx,
        &["--config", "small-tp", "--hidden", "8"],
    );
    assert!(trained.contains("small-tp"), "{trained}");
    let model = ok(&aagc(&["model", s(&onnx)]));
    assert!(
        model.contains("s1.l1f.W") && model.contains("s3.out.b"),
        "{model}"
    );
    let eval = |args: &[&str]| {
        let mut a = vec!["eval", "--data", s(&data), "--json", "-"];
        a.extend_from_slice(args);
        sequences(&ok(&aagc(&a)))
    };
    let native = eval(&["--model", s(&run)]);
    let file = eval(&["--model", s(&onnx)]);
    assert_close(
        &native,
        &file,
        RUNTIME_METRIC_TOL,
        "pipeline: run folder vs ONNX",
    );
    let streamed = eval(&["--model", s(&onnx), "--lookahead", "600"]);
    assert_close(
        &file,
        &streamed,
        STREAM_METRIC_TOL,
        "pipeline: offline vs L = ∞",
    );
    // A pipeline takes no root-motion head: said once, naming the model.
    let e = fails(&aagc(&[
        "fit-root",
        "--model",
        s(&onnx),
        "--data",
        s(&data),
        "--val",
        s(&data),
        "-o",
        s(&tmp.path().join("root.onnx")),
    ]));
    assert!(
        e.contains("TransPose-style") && e.matches("tp.onnx").count() == 1,
        "{e}"
    );
}
