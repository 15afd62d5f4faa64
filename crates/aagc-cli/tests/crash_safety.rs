//! `kill -9` at random moments of `aagc export`, `aagc prepare` and `aagc train`: each leaves
//! either the complete previous result or a complete new one, never a half-written file that a
//! later run accepts, and a rerun into the same place recovers (and clears what the killed run
//! left behind).
//!
//! The kill points are spread over the measured length of one whole run with a fixed seed, so
//! the test is repeatable; each test prints how many kill points it tried and how many of them
//! landed while the command was still running.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::ok;

fn aagc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aagc"))
}

/// Kill points per command.
const KILLS: usize = 20;

/// A small fixed-seed generator of kill delays (xorshift64*), uniform in `[0, 1)`.
struct Delays(u64);

impl Delays {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Runs `cmd` to the end; returns how long it took.
fn timed(mut cmd: Command) -> Duration {
    let t = Instant::now();
    ok(&cmd.output().unwrap());
    t.elapsed()
}

/// How long a warm run of `make()` takes (the shorter of two: the first one pays for cold
/// caches), so that kill points spread over the real run.
fn warm(make: impl Fn() -> Command) -> Duration {
    let first = timed(make());
    first.min(timed(make()))
}

/// Starts `cmd`, kills it (SIGKILL) after `delay`; true if it was still running then.
fn kill_after(mut cmd: Command, delay: Duration) -> bool {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while t.elapsed() < delay {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let running = child.try_wait().unwrap().is_none();
    child.kill().ok();
    child.wait().unwrap();
    running
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn killed_exports_leave_the_old_file_or_the_new_one() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("m.onnx");
    let export = || {
        let mut c = aagc();
        c.args(["export", "--preset", "small", "-o"]).arg(&out);
        c
    };
    let whole = warm(export);
    let good = std::fs::read(&out).unwrap();
    let mut delays = Delays(0x5eed_0001);
    let mut landed = 0;
    for _ in 0..KILLS {
        let d = whole.mul_f64(delays.next());
        landed += usize::from(kill_after(export(), d));
        // The same preset and seed give the same bytes: anything else is a torn file.
        assert!(
            std::fs::read(&out).unwrap() == good,
            "after a kill at {d:?}, {} is not the complete file",
            out.display()
        );
        aagc_runtime::Model::load(&out, Default::default()).unwrap();
    }
    // A whole rerun clears the temporary files the killed runs left.
    timed(export());
    assert_eq!(names(tmp.path()), ["m.onnx"]);
    eprintln!("export: {KILLS} kill points, {landed} while running (run {whole:?})");
    assert!(
        landed >= KILLS / 4,
        "only {landed} kills landed while export ran"
    );
}

/// The committed dataset fixtures (AMASS, DIP-IMU, TotalCapture, DIP network files).
fn fixtures() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/datasets"
    ))
}

#[test]
fn killed_prepares_leave_the_old_dataset_or_the_new_one() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("prepared");
    let prepare = |overwrite: bool| {
        let mut c = aagc();
        c.arg("prepare").arg(fixtures()).arg("--out").arg(&out);
        if overwrite {
            c.arg("--overwrite");
        }
        c
    };
    let whole = timed(prepare(false)).min(timed(prepare(true)));
    let reference = aagc_data::pipeline::shard::Dataset::open(&out).unwrap();
    let want: Vec<String> = reference
        .manifest()
        .sequences
        .iter()
        .map(|s| s.name.clone())
        .collect();
    let loads = |dir: &Path| -> Option<Vec<String>> {
        let ds = aagc_data::pipeline::shard::Dataset::open(dir).ok()?;
        for i in 0..ds.len() {
            ds.load(i)
                .unwrap_or_else(|e| panic!("a listed sequence does not load: {e}"));
        }
        Some(
            ds.manifest()
                .sequences
                .iter()
                .map(|s| s.name.clone())
                .collect(),
        )
    };
    let mut delays = Delays(0x5eed_0002);
    let mut landed = 0;
    for _ in 0..KILLS {
        let d = whole.mul_f64(delays.next());
        landed += usize::from(kill_after(prepare(true), d));
        // The dataset is always there and complete: the old one until the new one lands.
        let got = loads(&out).expect("after a kill the folder holds no complete dataset");
        assert_eq!(got, want);
    }
    timed(prepare(true));
    assert_eq!(loads(&out).unwrap(), want);
    let left: Vec<String> = names(&out)
        .into_iter()
        .filter(|n| n.ends_with(".tmp") || !reference_files(&out).contains(n))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    eprintln!("prepare: {KILLS} kill points, {landed} while running (run {whole:?})");
    assert!(
        landed >= KILLS / 4,
        "only {landed} kills landed while prepare ran"
    );
}

/// The manifest and the shards it lists.
fn reference_files(dir: &Path) -> Vec<String> {
    let ds = aagc_data::pipeline::shard::Dataset::open(dir).unwrap();
    let mut v = ds.manifest().shards.clone();
    v.push("manifest.json".into());
    v
}

#[test]
fn killed_training_resumes_to_the_same_model() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    ok(&aagc()
        .args(["synth", "--minutes", "0.3", "--seed", "5", "--out"])
        .arg(&data)
        .output()
        .unwrap());
    let train = |run: &Path, resume: bool| {
        let mut c = aagc();
        c.args([
            "train",
            "--config",
            "small",
            "--hidden",
            "4",
            "--batch",
            "2",
            "--window",
            "16",
            "--steps",
            "40",
            "--checkpoint-every",
            "2",
            "--val-every",
            "1000",
            "--threads",
            "1",
        ])
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(run);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let whole_dir = tmp.path().join("whole");
    let whole = timed(train(&whole_dir, false));
    let killed = tmp.path().join("killed");
    let mut delays = Delays(0x5eed_0003);
    let mut landed = 0;
    // What a user reruns: the same command, with --resume once a checkpoint exists.
    let has_checkpoint = |run: &Path| run.join("checkpoints").join("latest").exists();
    for _ in 0..KILLS {
        let d = whole.mul_f64(0.6 * delays.next());
        landed += usize::from(kill_after(train(&killed, has_checkpoint(&killed)), d));
    }
    ok(&train(&killed, has_checkpoint(&killed)).output().unwrap());
    let stale: Vec<String> = names(&killed.join("checkpoints"))
        .into_iter()
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(stale.is_empty(), "killed runs' temporaries left: {stale:?}");
    let model = |r: &Path| std::fs::read(r.join("model.safetensors")).unwrap();
    assert!(
        model(&whole_dir) == model(&killed),
        "the resumed run's final parameters differ from the whole run's"
    );
    eprintln!("train: {KILLS} kill points, {landed} while running (run {whole:?})");
    assert!(
        landed >= KILLS / 4,
        "only {landed} kills landed while training ran"
    );
}
