//! End-to-end tests of the `aagc` binary.

use std::path::Path;
use std::process::Command;

mod common;
use common::small_bvh;

fn aagc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aagc"))
}

fn manifest_names(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest written");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap().to_string())
        .collect()
}

/// Acceptance: a file that cannot be read gets an error naming the file and the reason, and the
/// other files still complete (exit status 2 = partial).
#[test]
fn corrupt_file_is_named_and_the_others_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    std::fs::create_dir(&input).unwrap();
    let good = small_bvh();
    std::fs::write(input.join("good.bvh"), &good).unwrap();
    // Truncated in the middle of the motion section.
    std::fs::write(input.join("broken.bvh"), &good[..good.len() * 2 / 3]).unwrap();
    std::fs::write(input.join("notes.txt"), "not motion").unwrap();
    let out = tmp.path().join("out");
    let o = aagc()
        .arg("prepare")
        .arg(&input)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout:\n{stdout}\nstderr:\n{stderr}"
    );
    assert!(
        stderr.contains("broken.bvh"),
        "the error names the file:\n{stderr}"
    );
    assert!(
        stderr.contains("notes.txt") && stderr.contains("unsupported extension"),
        "{stderr}"
    );
    assert_eq!(manifest_names(&out), vec!["good".to_string()]);
    assert!(
        stdout.contains("good") && stdout.contains("m/s²"),
        "closing table:\n{stdout}"
    );
}

#[test]
fn existing_dataset_is_not_overwritten_without_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("a.bvh");
    std::fs::write(&f, small_bvh()).unwrap();
    let out = tmp.path().join("out");
    let ok = aagc()
        .arg("prepare")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let again = aagc()
        .arg("prepare")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("manifest.json"));
    let forced = aagc()
        .arg("prepare")
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .arg("--overwrite")
        .output()
        .unwrap();
    assert!(forced.status.success());
}

#[test]
fn bad_arguments_are_named() {
    let o = aagc()
        .args(["prepare", "x.bvh", "--unit", "furlong"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("furlong"));
    let tmp = tempfile::tempdir().unwrap();
    let o = aagc()
        .arg("prepare")
        .arg(tmp.path().join("missing.bvh"))
        .arg("--out")
        .arg(tmp.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.bvh"));
}

#[test]
fn synth_is_seeded() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |dir: &str| {
        let out = tmp.path().join(dir);
        let o = aagc()
            .args(["synth", "--minutes", "0.5", "--seed", "7", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    };
    let (a, b) = (run("a"), run("b"));
    assert_eq!(manifest_names(&a), manifest_names(&b));
    let shard = |d: &Path| std::fs::read(d.join("shard-00000.safetensors")).unwrap();
    // (Not assert_eq: a failure would print megabytes.)
    assert!(shard(&a) == shard(&b), "same seed, same bytes");
}

fn train_curve(run: &Path) -> Vec<(u64, String, String)> {
    // (step, loss, grad_norm) as printed: compared as text, i.e. bit for bit.
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).ok()?;
            (v["kind"] == "train").then(|| {
                (
                    v["step"].as_u64().unwrap(),
                    v["loss"].to_string(),
                    v["grad_norm"].to_string(),
                )
            })
        })
        .collect()
}

/// Acceptance: a run killed with SIGKILL resumes from its last checkpoint and its loss curve
/// continues exactly as an uninterrupted run with the same seed and one thread.
#[test]
fn killed_training_resumes_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let o = aagc()
        .args(["synth", "--minutes", "0.3", "--seed", "3", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let train = |run: &Path, extra: &[&str]| {
        let mut c = aagc();
        c.args([
            "train", "--config", "small", "--hidden", "4", "--batch", "2", "--window", "16",
            "--steps", "60",
        ])
        .args([
            "--checkpoint-every",
            "5",
            "--val-every",
            "1000",
            "--threads",
            "1",
            "--data",
        ])
        .arg(&data)
        .arg("--out")
        .arg(run)
        .args(extra);
        c
    };
    let whole = tmp.path().join("whole");
    let o = train(&whole, &[]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let killed = tmp.path().join("killed");
    let mut child = train(&killed, &[])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let latest = killed.join("checkpoints").join("latest");
    let started = std::time::Instant::now();
    loop {
        let step = std::fs::read_to_string(&latest)
            .ok()
            .and_then(|s| s.trim().trim_start_matches("step-").parse::<u64>().ok());
        if step.is_some_and(|s| s >= 15) {
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("training ended ({status}) before it could be killed");
        }
        assert!(
            started.elapsed().as_secs() < 120,
            "no checkpoint after 120 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let o = train(&killed, &["--resume"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (train_curve(&whole), train_curve(&killed));
    assert_eq!(a.len(), 6, "log every 10 steps");
    assert_eq!(a, b);
    let model = |r: &Path| std::fs::read(r.join("model.safetensors")).unwrap();
    assert!(
        model(&whole) == model(&killed),
        "final parameters are the same"
    );
    // A resumed run keeps its network: a different --hidden is refused, naming the stored one.
    let o = aagc()
        .args([
            "train", "--resume", "--hidden", "8", "--steps", "61", "--data",
        ])
        .arg(&data)
        .arg("--out")
        .arg(&killed)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("(hidden 4)"), "{err}");
}

fn fixtures() -> std::path::PathBuf {
    std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures"))
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

/// Acceptance: `aagc prepare` on the fixtures folder reads every dataset format (AMASS npz,
/// DIP-IMU and TotalCapture pickles, DIP network npz, DIP synthetic protocol-0 pickle), with the
/// built-in splits; `--split test` keeps the test subjects; `--smpl-model` applies the betas and
/// mesh sensors to AMASS.
#[test]
fn prepare_reads_the_real_dataset_fixtures() {
    let tmp = tempfile::tempdir().unwrap();
    let all = tmp.path().join("all");
    let o = aagc()
        .arg("prepare")
        .arg(fixtures().join("datasets"))
        .arg("--out")
        .arg(&all)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m = manifest(&all);
    let seqs = m["sequences"].as_array().unwrap();
    let formats: std::collections::BTreeSet<&str> =
        seqs.iter().map(|s| s["format"].as_str().unwrap()).collect();
    assert_eq!(
        formats.into_iter().collect::<Vec<_>>(),
        vec![
            "dip-imu-pkl",
            "dip-nn-npz",
            "dip-synthetic-pkl",
            "smpl-npz",
            "totalcapture-pkl"
        ]
    );
    assert_eq!(seqs.len(), 8);
    let notes = |name: &str| -> String {
        seqs.iter()
            .find(|s| s["name"] == name)
            .unwrap_or_else(|| panic!("{name}"))["notes"]
            .to_string()
    };
    assert!(notes("dip_imu/s_09/05").contains("split: test"));
    assert!(notes("dip_imu/s_09/05").contains("measured IMU data"));
    assert!(notes("dip_nn/imu_own_validation/001").contains("split: validation"));

    let test = tmp.path().join("test");
    let o = aagc()
        .arg("prepare")
        .arg(fixtures().join("datasets"))
        .args(["--split", "test", "--out"])
        .arg(&test)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        manifest_names(&test),
        vec![
            "dip_imu/s_09/05".to_string(),
            "totalcapture/s4_acting1".to_string()
        ]
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("left out"));

    let shaped = tmp.path().join("shaped");
    let o = aagc()
        .arg("prepare")
        .arg(fixtures().join("datasets/amass"))
        .arg("--smpl-model")
        .arg(fixtures().join("smpl/fake_smpl.npz"))
        .arg("--out")
        .arg(&shaped)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = manifest(&shaped)["sequences"][0]["notes"].to_string();
    assert!(
        s.contains("from SMPL model") && s.contains("10 of the file's 16 betas"),
        "{s}"
    );
}

/// Acceptance: truncated, wrong keys, wrong shape, too many NaN and an `os.system` pickle are
/// each named with the reason; nothing is executed (the payload would create a file).
#[test]
fn prepare_rejects_bad_fixtures_and_runs_no_pickle() {
    const CANARY: &str = "/tmp/aagc_fixture_canary_must_not_exist";
    let _ = std::fs::remove_file(CANARY);
    let tmp = tempfile::tempdir().unwrap();
    let o = aagc()
        .arg("prepare")
        .arg(fixtures().join("bad"))
        .arg("--out")
        .arg(tmp.path().join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(1),
        "nothing could be prepared:\n{stderr}"
    );
    for (file, why) in [
        ("evil_os_system.pkl", "refused global `os.system`"),
        ("truncated.pkl", "truncated"),
        ("wrong_keys.pkl", "`imu_ori`: missing"),
        ("wrong_shape.pkl", "`imu_ori`: shape"),
        ("long_gap.pkl", "too many missing values"),
        ("wrong_shape.npz", "`orientation`"),
    ] {
        assert!(
            stderr.lines().any(|l| l.contains(file) && l.contains(why)),
            "{file}: `{why}` not in\n{stderr}"
        );
    }
    assert!(!Path::new(CANARY).exists(), "a pickle was executed");
}

/// Acceptance: `aagc train --init RUN` starts from RUN's parameters: its first logged loss is
/// the loss of RUN's model on the first batch (recomputed here with the reference f64
/// implementation from the seed's batch and dropout stream), not that of a fresh
/// initialisation; Adam starts fresh (learning rate of step 0, steps counted from 1); the init
/// model is validated at step 0.
#[test]
fn train_init_fine_tunes_from_a_run() {
    use aagc_model::reference::forward;
    use aagc_train::loss::llw_loss;
    let tmp = tempfile::tempdir().unwrap();
    let synth = tmp.path().join("synth");
    let o = aagc()
        .args(["synth", "--minutes", "0.2", "--seed", "4", "--out"])
        .arg(&synth)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let real = tmp.path().join("real");
    let val = tmp.path().join("real-val");
    for (split, dir) in [("train", &real), ("test", &val)] {
        let o = aagc()
            .arg("prepare")
            .arg(fixtures().join("datasets"))
            .args(["--split", split, "--out"])
            .arg(dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let common = [
        "--batch",
        "2",
        "--window",
        "16",
        "--threads",
        "1",
        "--val-every",
        "1000",
    ];
    let base = tmp.path().join("base");
    let o = aagc()
        .args(["train", "--hidden", "4", "--steps", "3", "--seed", "2"])
        .args(common)
        .arg("--data")
        .arg(&synth)
        .arg("--out")
        .arg(&base)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fine = tmp.path().join("fine");
    let o = aagc()
        // One update: the log (every 10 updates and at the end) then holds update 1.
        .args(["train", "--steps", "1", "--seed", "9"])
        .args(common)
        .arg("--init")
        .arg(&base)
        .arg("--data")
        .arg(&real)
        .arg("--val")
        .arg(&val)
        .arg("--out")
        .arg(&fine)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("fine-tuning from"), "{stdout}");
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(fine.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(
        (lines[0]["kind"].as_str(), lines[0]["step"].as_u64()),
        (Some("val"), Some(0))
    );
    let first = lines.iter().find(|l| l["kind"] == "train").unwrap();
    assert_eq!(first["step"].as_u64(), Some(1));
    assert_eq!(
        first["lr"].as_f64(),
        Some(1e-3),
        "fresh Adam: the schedule starts at step 0"
    );
    let logged = first["loss"].as_f64().unwrap();

    // Recompute the loss of update 1 with the reference implementation.
    let seqs = aagc_train::batch::load_sequences(&[&real]).unwrap();
    let (cfg, init) = aagc_model::Params::<f32>::load(&base.join("model.safetensors")).unwrap();
    let loss_of = |params: &aagc_model::Params<f32>| -> f64 {
        let opts = aagc_train::options::TrainOptions {
            seed: 9,
            batch: 2,
            window: 16,
            cda: true,
            ..Default::default()
        };
        let (batch, d) =
            aagc_train::train::step_inputs(&seqs, &opts, &cfg, &params.dims().unwrap(), 0);
        let p64 = params.cast::<f64>();
        let x: Vec<f64> = batch.x.iter().map(|&v| f64::from(v)).collect();
        let y: Vec<f64> = batch.y.iter().map(|&v| f64::from(v)).collect();
        let pred = forward(&p64, &x, &batch.shape, Some(&d.cast::<f64>())).unwrap();
        llw_loss(&pred, &y, &batch.shape).unwrap()
    };
    let from_init = loss_of(&init);
    let fresh = loss_of(&aagc_model::Params::<f32>::init(&cfg, 9).unwrap());
    // f32 fast training path vs f64 reference on the same parameters and masks.
    const LOSS_REL_TOL: f64 = 1e-4;
    eprintln!("first logged loss {logged}, init model {from_init}, fresh init {fresh}");
    assert!(
        (logged - from_init).abs() <= LOSS_REL_TOL * from_init.abs(),
        "{logged} vs {from_init}"
    );
    assert!(
        (logged - fresh).abs() > 100.0 * LOSS_REL_TOL * fresh.abs(),
        "indistinguishable from a fresh init"
    );

    // A mismatching --hidden is refused.
    let o = aagc()
        .args(["train", "--hidden", "8", "--steps", "1"])
        .arg("--init")
        .arg(&base)
        .arg("--data")
        .arg(&real)
        .arg("--out")
        .arg(tmp.path().join("x"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("hidden 4"));
}

/// A missing model file or run folder is named once, with the reason once.
#[test]
fn a_missing_model_is_named_once() {
    let Some(data) = aagc_testkit::shared_path("imu/transpose_example") else {
        return;
    };
    let rec = data.to_str().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nonexistent.onnx");
    let m = missing.to_str().unwrap();
    let cases: [Vec<&str>; 3] = [
        vec!["eval", "--model", m, "--data", rec],
        vec!["render", "--model", m, "--data", rec, "--out", "r"],
        vec!["export", "--out", "x.onnx", "--model", m],
    ];
    for args in cases {
        let o = aagc().args(&args).current_dir(tmp.path()).output().unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        let line = err.lines().find(|l| l.starts_with("error:")).unwrap_or("");
        assert_eq!(line.matches(m).count(), 1, "{args:?}: {err}");
        assert!(
            line.contains("No such file") || line.contains("not found"),
            "{args:?}: {err}"
        );
        assert!(line.matches("No such file").count() <= 1, "{args:?}: {err}");
    }
}

/// `aagc check-recording`: one line per check, the exit status by the worst finding.
#[test]
fn check_recording_reports_each_check_and_exits_by_the_worst() {
    let Some(data) = aagc_testkit::shared_path("imu/transpose_example") else {
        return;
    };
    let o = aagc()
        .args(["check-recording", data.to_str().unwrap()])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let checks: Vec<&str> = out
        .lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().nth(1))
        .take(8)
        .collect();
    assert_eq!(
        checks,
        [
            "values",
            "rotations",
            "gravity",
            "units",
            "rate",
            "repeats",
            "still",
            "jumps"
        ],
        "{out}"
    );
    // The example repeats about a fifth of its readings: a warning, exit status 2.
    assert!(out.contains("warning  repeats"), "{out}");
    assert_eq!(o.status.code(), Some(2), "{out}");
    let o = aagc()
        .args(["check-recording", data.to_str().unwrap(), "--fps", "100"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("PROBLEM  rate"));
    let tmp = tempfile::tempdir().unwrap();
    let o = aagc()
        .args(["check-recording", tmp.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("ori.npy"));
}
