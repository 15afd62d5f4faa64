//! One grammar across commands (`--model`, `-o`/`--out`, `--json FILE`, `--threads` with one
//! default, workflow order), `aagc model FILE`, shell completions, and `aagc infer` on a
//! recording folder with `--stream-file`.

mod common;
use common::{aagc, fails, ok, s};

use aagc_data::formats::stream_file::StreamFile;

/// The help text of `aagc SUB`.
fn help(sub: &str) -> String {
    ok(&aagc(&[sub, "--help"]))
}

#[test]
fn every_command_speaks_the_same_options() {
    for sub in [
        "prepare",
        "synth",
        "train",
        "export",
        "infer",
        "render",
        "demo",
        "experiment",
    ] {
        assert!(help(sub).contains("-o, --out"), "{sub}: no -o, --out");
    }
    for sub in ["export", "infer", "eval", "render", "demo", "bench"] {
        assert!(help(sub).contains("--model"), "{sub}: no --model");
    }
    for sub in ["eval", "bench"] {
        assert!(
            help(sub).contains("--json <FILE>"),
            "{sub}: --json takes no FILE"
        );
    }
    for sub in ["train", "eval", "experiment", "demo", "bench"] {
        let h = help(sub);
        let line = h
            .split("--threads")
            .nth(1)
            .unwrap_or_else(|| panic!("{sub}: no --threads"));
        // The option's line and its description (the next lines up to the next option).
        let doc: String = line
            .lines()
            .take_while(|l| !l.trim_start().starts_with('-') || l.contains("<THREADS>"))
            .collect::<Vec<_>>()
            .join(" ");
        assert!(
            doc.contains("every core") && !doc.contains("[default:"),
            "{sub}: --threads {doc}"
        );
    }
    // `export` takes its run with --model, no positional argument.
    let e = fails(&aagc(&["export", "runs/x", "-o", "x.onnx"]));
    assert!(e.contains("unexpected argument 'runs/x'"), "{e}");
}

#[test]
fn commands_are_listed_in_workflow_order() {
    let h = ok(&aagc(&["--help"]));
    let listed: Vec<&str> = h
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(
        listed,
        [
            "prepare",
            "synth",
            "stats",
            "check-recording",
            "info",
            "train",
            "export",
            "fit-root",
            "model",
            "infer",
            "eval",
            "experiment",
            "render",
            "demo",
            "bench",
            "completions",
            "help"
        ]
    );
}

#[test]
fn model_prints_what_a_file_holds_and_names_a_bad_one_once() {
    let file = aagc_testkit::workspace_root().join("models/aagc-medium.onnx");
    let out = ok(&aagc(&["model", s(&file)]));
    for needle in [
        "configuration `small-h128`",
        "533,211 parameters",
        "input:  imu [T, 15, 12]",
        "left_forearm (SMPL joint 18)",
        "\"card\"",
        "root-motion head: 64 hidden units, 123,269 parameters",
        "output: contact [T, 2]",
        "\"floor\": true",
    ] {
        assert!(out.contains(needle), "missing `{needle}`:\n{out}");
    }
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.onnx");
    std::fs::write(&bad, b"not a model").unwrap();
    let e = fails(&aagc(&["model", s(&bad)]));
    assert_eq!(e.matches(s(&bad)).count(), 1, "{e}");
}

#[test]
fn completions_cover_every_command() {
    for shell in ["bash", "zsh", "fish"] {
        let script = ok(&aagc(&["completions", shell]));
        for sub in ["check-recording", "stream-file", "completions"] {
            assert!(script.contains(sub), "{shell}: no `{sub}`");
        }
    }
    let e = fails(&aagc(&["completions", "nushell"]));
    assert!(e.contains("possible values"), "{e}");
}

#[test]
fn infer_runs_a_recording_folder_and_writes_its_stream_file() {
    let Some(rec) = aagc_testkit::shared_path("imu/transpose_example") else {
        return;
    };
    let model = aagc_testkit::workspace_root().join("models/aagc-medium.onnx");
    let tmp = tempfile::tempdir().unwrap();
    let clip = tmp.path().join("rec.bin");
    let pred = tmp.path().join("pred.npz");
    let out = ok(&aagc(&[
        "infer",
        "--model",
        s(&model),
        "--input",
        s(&rec),
        "--lookahead",
        "5",
        "--stream-file",
        s(&clip),
        "-o",
        s(&pred),
    ]));
    assert!(out.contains("1760 frames"), "{out}");
    assert!(pred.is_file());
    let bytes = std::fs::read(&clip).unwrap();
    let file = StreamFile::parse(&bytes, &clip).unwrap();
    assert_eq!((file.frames(), file.truth.is_none()), (1760, true));
    // The file's first frame is the recording's (f32 as stored, orientations projected).
    let ori: ndarray::Array4<f32> = ndarray_npy::read_npy(rec.join("ori.npy")).unwrap();
    let first: Vec<f32> = ori.iter().take(54).copied().collect();
    let diff = first
        .iter()
        .zip(&file.ori)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(diff < 1e-5, "first frame differs by {diff}");
    // Without -o only the table; --stream-file of a dataset of several sequences asks for one.
    let table = ok(&aagc(&["infer", "--model", s(&model), "--input", s(&rec)]));
    assert!(!table.contains("wrote"), "{table}");
}

#[test]
fn a_stream_file_of_several_sequences_asks_for_one() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("synth");
    ok(&aagc(&["synth", "--minutes", "1.2", "-o", s(&data)]));
    let model = tmp.path().join("m.onnx");
    ok(&aagc(&["export", "--preset", "small", "-o", s(&model)]));
    let clip = tmp.path().join("c.bin");
    let e = fails(&aagc(&[
        "infer",
        "--model",
        s(&model),
        "--input",
        s(&data),
        "--stream-file",
        s(&clip),
    ]));
    assert!(e.contains("choose one with --sequence"), "{e}");
    assert!(!clip.exists());
}

#[test]
fn check_recording_reads_a_csv_with_declared_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("log.csv");
    let names = aagc_body::sensors::SENSOR_NAMES;
    let mut header = vec!["time".to_string()];
    for n in names {
        header.extend(["qw", "qx", "qy", "qz", "ax", "ay", "az"].map(|c| format!("{n}_{c}")));
    }
    let mut text = header.join(",") + "\n";
    for t in 0..120 {
        let a = (t as f64 * 0.1).sin();
        let mut row = vec![format!("{}", t as f64 / 60.0)];
        for _ in names {
            let (c, s) = ((0.5 * a).cos(), (0.5 * a).sin());
            row.extend([c, 0.0, s, 0.0, 3.0 * a, 1.0, -2.0 * a].map(|v| format!("{v}")));
        }
        text += &(row.join(",") + "\n");
    }
    std::fs::write(&path, text).unwrap();
    let o = aagc(&["check-recording", s(&path)]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("120 frames at 60.0 Hz"), "{out}");
    assert!(out.contains("timestamps increasing"), "{out}");
    let missing = tmp.path().join("bad.csv");
    std::fs::write(&missing, "time,head_qw\n0,1\n").unwrap();
    let e = fails(&aagc(&["check-recording", s(&missing)]));
    assert!(
        e.contains("no column `left_forearm_qw`")
            || e.contains("no orientation columns for left_forearm"),
        "{e}"
    );
}

/// A reader that stops early (`aagc info --config paper | head -1`) ends the command quietly:
/// no panic report on stderr, and the status of a process killed by SIGPIPE (141), or 0 if the
/// whole output fitted into the pipe before it closed.
#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    use std::process::{Command, Stdio};
    for args in [
        &["info", "--config", "paper"][..],
        &["completions", "bash"][..],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_aagc"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader is gone before the command writes
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.is_empty(), "{args:?}: stderr {err}");
        assert!(
            matches!(out.status.code(), Some(141 | 0)),
            "{args:?}: {:?}",
            out.status
        );
    }
}
