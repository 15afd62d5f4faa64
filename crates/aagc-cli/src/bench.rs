//! `aagc bench`: the library's performance figures, all measured in this run, as one table.
//!
//! Rows, in order (every figure is timed now; nothing is read from a file or hard-coded):
//! 1. **streaming**: wall time of one [`Session::push`] for lookahead L = 0 and L = 5 (mean,
//!    median, 99th percentile, ms), the frames per second one core sustains (`1000 / mean`) and
//!    the mean as a fraction of the 60 Hz frame budget ([`FRAME_BUDGET_MS`]);
//! 2. **offline**: frames per second of [`Model::run`] (tract, native kernel) on one
//!    600-frame sequence, beside onnxruntime on the same ONNX bytes and the same input (child
//!    Python process, [`ORT_SCRIPT`]) with the ratio ours / onnxruntime and the largest
//!    absolute difference of the two outputs;
//! 3. **training**: frames per second of [`fast_grad::loss_and_grad`] (forward + backward, all
//!    gradients) on a random batch, 1 thread and `--threads`, the speed-up over 1 thread, and
//!    the plain reference ([`grad::loss_and_grad`]) on a reduced batch for a "× reference"
//!    ratio (its row says which batch);
//! 4. **memory**: the peak resident set (VmHWM) per phase.
//!
//! The models are `small` and `paper` with untrained parameters (seed 1; timing does not depend
//! on the values), exported in memory ([`aagc_onnx::export::export`]) and loaded with
//! [`Model::from_proto`], or the files given with `--model`. The sensor stream and the
//! offline input are one procedural motion clip (seed 1) with its virtual IMUs
//! ([`aagc_data::procedural::generate_clip`], [`aagc_body::imu::synthesize`],
//! [`aagc_body::normalize::network_input`]), so the network sees realistic values.
//!
//! # Decisions
//! - **Throughput is a mean rate**: frames × timed runs / their total wall time, after one
//!   untimed warm-up run ([`repeat_timed`]; the reference has no warm-up, it is too slow to run
//!   twice). Not best-of: the figure should be what a user gets on a shared machine.
//! - **Percentiles are nearest-rank** ([`percentile`]) over the timed pushes; a session is
//!   first fed [`STREAM_WARMUP_FRAMES`] frames so that every timed push emits a pose.
//! - **The reference is the f32 instantiation** of the generic plain implementation
//!   (`aagc_model::reference` + `aagc_train::grad`), as in `cargo bench --bench train_step`:
//!   the ratio compares algorithms, not float widths. Its loss on the reduced batch is checked
//!   against the fast path's on the same batch, and so is the input gradient `∂L/∂x`
//!   ([`LOSS_REL_TOL`], [`GRAD_REL_TOL`]), before any ratio is shown.
//! - **Peak memory**: `/proc/self/clear_refs` ← `5` resets VmHWM to the current resident set
//!   before every row; a row's peak is VmHWM after it, a phase's peak the largest of its rows
//!   (model export and loading is its own phase, `load`). Where the reset is refused the figures
//!   are the process-wide peak since start and the table says so. onnxruntime runs in a child
//!   process: its own VmHWM is in the JSON (`onnxruntime.peak_mb`), not in our column.
//! - **onnxruntime** is looked up as `$AAGC_PYTHON`, then `./.venv/bin/python` (relative to
//!   the working directory), then `python3`; the first that imports numpy and onnxruntime is
//!   used. It gets the model bytes, the input and our output on stdin (nothing is written to
//!   disk) and runs with 1 intra-op and 1 inter-op thread, sequential execution, graph
//!   optimisation level "all", CPU provider.
//! - Streaming and offline run on the calling thread (1 thread); `--threads` (default: the
//!   cores available) applies to the training rows only.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use aagc_body::{Body, Mat3, Skeleton, Vec3};
use aagc_model::reference::{Dropout, SeqShape};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{LoadOptions, Model, Session};
use aagc_train::{fast_grad, grad};
use anyhow::{Context, Result, bail};
use clap::Args;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

/// The frame period at 60 Hz, ms: the budget a streaming push has to fit.
pub const FRAME_BUDGET_MS: f64 = 1000.0 / 60.0;
/// Frames pushed into a new session before timing starts (more than any lookahead benched).
pub const STREAM_WARMUP_FRAMES: usize = 20;
/// Frames of the procedural clip the streaming rows cycle through (20 s at 60 Hz).
pub const STREAM_CLIP_FRAMES: usize = 1200;
/// Lookaheads of the streaming rows, frames.
pub const LOOKAHEADS: [usize; 2] = [0, 5];
/// Relative difference allowed between the reference's and the fast path's loss on the
/// reference batch (f32, different summation order; the value `cargo bench` uses).
pub const LOSS_REL_TOL: f32 = 1e-4;
/// Largest absolute difference of the input gradient `∂L/∂x` between the reference and the
/// fast path on the reference batch, over the reference's largest absolute value (the
/// measure and bound of `aagc_train::fast_grad`'s tests).
pub const GRAD_REL_TOL: f64 = 1e-4;
/// Largest absolute difference between our offline output and onnxruntime's that the table
/// reports as agreement (both f32, same graph; the export tests hold them to 1e-5).
pub const OUTPUT_AGREE_TOL: f64 = 1e-4;

/// Arguments of `aagc bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Shrink every measurement (a few frames and one run each; seconds in total): for tests,
    /// the figures are not meaningful.
    #[arg(long)]
    quick: bool,
    /// Also write every figure as JSON to FILE (nothing else is written).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Worker threads of the second training row (default: the cores available).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    threads: Option<u64>,
    /// Bench this exported model (streaming and offline rows) instead of untrained `small`
    /// and `paper`; repeatable. The training rows always use the presets.
    #[arg(long = "model", value_name = "M.onnx")]
    models: Vec<PathBuf>,
}

/// Sizes and time budgets of one bench run.
#[derive(Clone, Debug)]
struct Sizes {
    /// Timed pushes per streaming row, at most.
    stream_max_frames: usize,
    /// Timed pushes per streaming row, at least.
    stream_min_frames: usize,
    /// Seconds a streaming row runs once it has its minimum.
    stream_seconds: f64,
    /// Frames of the offline sequence.
    offline_frames: usize,
    /// Seconds of timed offline runs (at least one run).
    offline_seconds: f64,
    /// Timed offline runs, at most.
    offline_max_runs: usize,
    /// Training rows: (preset, batch, frames, reference batch, reference frames).
    train: Vec<(&'static str, usize, usize, usize, usize)>,
    /// Seconds of timed training steps (at least one).
    train_seconds: f64,
    /// Timed training steps, at most.
    train_max_runs: usize,
}

impl Sizes {
    fn new(quick: bool) -> Self {
        if quick {
            Sizes {
                stream_max_frames: 8,
                stream_min_frames: 4,
                stream_seconds: 0.0,
                offline_frames: 30,
                offline_seconds: 0.0,
                offline_max_runs: 1,
                train: vec![("small", 2, 8, 1, 2), ("paper", 1, 2, 1, 1)],
                train_seconds: 0.0,
                train_max_runs: 1,
            }
        } else {
            Sizes {
                stream_max_frames: 3000,
                stream_min_frames: 200,
                stream_seconds: 3.0,
                offline_frames: 600,
                offline_seconds: 2.0,
                offline_max_runs: usize::MAX,
                // The reference runs ~1 frame/s at paper size: 4 frames keep it to seconds.
                train: vec![("small", 8, 128, 2, 32), ("paper", 2, 64, 1, 4)],
                train_seconds: 2.0,
                train_max_runs: 20,
            }
        }
    }
}

/// Per-run wall times of [`repeat_timed`] and the first run's result.
pub(crate) struct Timed<T> {
    /// Seconds of each timed run.
    pub times: Vec<f64>,
    /// What the first call returned (the warm-up run's, if there was one).
    pub first: T,
}

impl<T> Timed<T> {
    /// Mean seconds per timed run.
    pub fn mean_s(&self) -> f64 {
        self.times.iter().sum::<f64>() / self.times.len() as f64
    }
}

/// Calls `step` once untimed if `warmup`, then times it repeatedly: at least once, until
/// `seconds` of wall time have passed or `max_runs` runs are done (`max_runs ≥ 1`).
pub(crate) fn repeat_timed<T>(
    warmup: bool,
    seconds: f64,
    max_runs: usize,
    mut step: impl FnMut() -> Result<T>,
) -> Result<Timed<T>> {
    let mut first = if warmup { Some(step()?) } else { None };
    let mut times = Vec::new();
    let start = Instant::now();
    while times.is_empty() || (times.len() < max_runs && start.elapsed().as_secs_f64() < seconds) {
        let t = Instant::now();
        let out = step()?;
        times.push(t.elapsed().as_secs_f64());
        if first.is_none() {
            first = Some(out);
        }
    }
    let first = first.expect("at least one run");
    Ok(Timed { times, first })
}

/// Nearest-rank percentile `q ∈ [0, 1]` of ascending `sorted` (the smallest value with at least
/// `q · n` values ≤ it); NaN when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// A memory field (`VmHWM`, `VmRSS`, …) of a `/proc/<pid>/status` text, MB (2^20 bytes).
pub fn status_field_mb(status: &str, field: &str) -> Option<f64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map(|kb| kb / 1024.0)
}

/// This process's peak resident set (VmHWM), MB; NaN where `/proc` is not available.
fn peak_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| status_field_mb(&s, "VmHWM"))
        .unwrap_or(f64::NAN)
}

/// Resets VmHWM to the current resident set; true if the kernel accepted it.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// One model to stream and run offline.
struct Bench {
    /// Shown in the table: the preset or the file name.
    label: String,
    /// Where it came from (JSON).
    source: String,
    model: Model,
    /// The ONNX bytes (what onnxruntime loads).
    bytes: Vec<u8>,
}

/// The untrained preset exported in memory and loaded from the proto.
fn preset_bench(preset: &str) -> Result<Bench> {
    let config = ModelConfig::preset(preset)?;
    let params = Params::<f32>::init(&config, 1)?;
    let meta = ModelMetadata::new(
        config,
        json!({"untrained": true, "preset": preset, "seed": 1, "bench": true}),
    );
    let proto = aagc_onnx::export::export(&params, &meta)
        .with_context(|| format!("exporting untrained `{preset}`"))?;
    let path = PathBuf::from(format!("<memory: untrained {preset}>"));
    let model = Model::from_proto(&proto, &path, LoadOptions::default())
        .with_context(|| format!("loading untrained `{preset}`"))?;
    Ok(Bench {
        label: preset.to_string(),
        source: format!("untrained preset `{preset}` (seed 1), exported in memory"),
        bytes: aagc_onnx::export::encode(&proto),
        model,
    })
}

/// A model file given with `--model`.
fn file_bench(path: &Path) -> Result<Bench> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let model = Model::from_bytes(&bytes, path, LoadOptions::default())
        .with_context(|| format!("loading {}", path.display()))?;
    let label = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    Ok(Bench {
        label,
        source: path.display().to_string(),
        model,
        bytes,
    })
}

/// One frame of the six sensors (world frame: bone rotations, free accelerations in m/s²).
type SensorFrame = ([Mat3; 6], [Vec3; 6]);

/// A procedural clip's virtual IMUs: at least `frames` frames (60 Hz).
fn sensor_stream(frames: usize) -> aagc_body::imu::Imu {
    let skeleton = Skeleton::smpl(Body::Neutral);
    let motion = aagc_data::procedural::generate_clip(1, 0, frames.max(1) as f64 / 60.0, &skeleton);
    aagc_body::imu::synthesize(&motion, aagc_body::imu::DEFAULT_SMOOTHING)
}

/// Figures of one streaming row.
struct StreamRow {
    frames: usize,
    mean_ms: f64,
    p50_ms: f64,
    p99_ms: f64,
}

/// Times single pushes into a fresh session with `lookahead` (frames cycle through `stream`).
fn stream_latency(
    model: &Model,
    lookahead: usize,
    stream: &[SensorFrame],
    sizes: &Sizes,
) -> Result<StreamRow> {
    let mut session = Session::new(model, lookahead)?;
    let mut t = 0usize;
    let mut next = || {
        let f = &stream[t % stream.len()];
        t += 1;
        f
    };
    for _ in 0..STREAM_WARMUP_FRAMES {
        let (o, a) = next();
        session.push(o, a)?;
    }
    let mut times = Vec::with_capacity(sizes.stream_max_frames);
    let start = Instant::now();
    while times.len() < sizes.stream_min_frames
        || (times.len() < sizes.stream_max_frames
            && start.elapsed().as_secs_f64() < sizes.stream_seconds)
    {
        let (o, a) = next();
        let t0 = Instant::now();
        let pose = session.push(o, a)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if pose.is_none() {
            bail!(
                "session with lookahead {lookahead} emitted no pose after {} frames",
                session.frames_pushed()
            );
        }
    }
    let mean_ms = times.iter().sum::<f64>() / times.len() as f64;
    times.sort_by(f64::total_cmp);
    Ok(StreamRow {
        frames: times.len(),
        mean_ms,
        p50_ms: percentile(&times, 0.5),
        p99_ms: percentile(&times, 0.99),
    })
}

/// The Python used for onnxruntime.
#[derive(Clone, Debug)]
struct Ort {
    python: PathBuf,
    version: String,
}

/// The embedded onnxruntime timing script. Without arguments it prints
/// `{"version": …}` (the probe); with `FRAMES SECONDS MAX_RUNS` it reads from stdin the input
/// `imu [FRAMES, 15, 12]` (f32 little-endian), our output `pose [FRAMES, 15, 9]`, then the ONNX
/// bytes, runs the model once (warm-up), times `InferenceSession.run` for at least SECONDS
/// (at least once, at most MAX_RUNS), and prints one JSON object. Exit status 3 (and
/// `{"error": …}`) when numpy or onnxruntime cannot be imported.
pub const ORT_SCRIPT: &str = r#"
import json, sys, time
try:
    import numpy as np
    import onnxruntime as ort
except Exception as e:
    print(json.dumps({"error": "%s: %s" % (type(e).__name__, e)}))
    sys.exit(3)
if len(sys.argv) < 4:
    print(json.dumps({"version": ort.__version__}))
    sys.exit(0)
frames, seconds, max_runs = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
data = sys.stdin.buffer.read()
nx, ny = frames * 15 * 12, frames * 15 * 9
x = np.frombuffer(data, dtype="<f4", count=nx).reshape(frames, 15, 12)
ours = np.frombuffer(data, dtype="<f4", count=ny, offset=4 * nx).reshape(frames, 15, 9)
opts = ort.SessionOptions()
opts.intra_op_num_threads = 1
opts.inter_op_num_threads = 1
opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
session = ort.InferenceSession(data[4 * (nx + ny):], opts, providers=["CPUExecutionProvider"])
pose = session.run(["pose"], {"imu": x})[0]
times, start = [], time.perf_counter()
while not times or (len(times) < max_runs and time.perf_counter() - start < seconds):
    t = time.perf_counter()
    session.run(["pose"], {"imu": x})
    times.append(time.perf_counter() - t)
peak = None
try:
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            peak = float(line.split()[1]) / 1024.0
except OSError:
    pass
print(json.dumps({"version": ort.__version__, "runs": len(times), "seconds": sum(times),
                  "max_abs_diff": float(np.max(np.abs(pose - ours))), "peak_mb": peak}))
"#;

/// Where onnxruntime is looked for, in order: `(what the table calls it, program)`; `None` as
/// program when the candidate is not set.
fn python_candidates() -> Vec<(String, Option<PathBuf>)> {
    let env = std::env::var_os("AAGC_PYTHON").filter(|v| !v.is_empty());
    vec![
        (
            match &env {
                Some(v) => format!("$AAGC_PYTHON={}", v.to_string_lossy()),
                None => "$AAGC_PYTHON".to_string(),
            },
            env.map(PathBuf::from),
        ),
        (
            "./.venv/bin/python".to_string(),
            Some(PathBuf::from("./.venv/bin/python")),
        ),
        ("python3".to_string(), Some(PathBuf::from("python3"))),
    ]
}

/// The last non-empty line of a text, for error notes.
fn last_line(s: &str) -> &str {
    s.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
}

/// The first candidate that imports numpy and onnxruntime, or what each one said.
fn find_onnxruntime(candidates: &[(String, Option<PathBuf>)]) -> Result<Ort, Vec<String>> {
    let mut searched = Vec::new();
    for (name, program) in candidates {
        let Some(program) = program else {
            searched.push(format!("{name} unset"));
            continue;
        };
        if program.components().count() > 1 && !program.exists() {
            searched.push(format!("{name}: missing"));
            continue;
        }
        match Command::new(program)
            .args(["-c", ORT_SCRIPT])
            .stdin(Stdio::null())
            .output()
        {
            Err(e) => searched.push(format!("{name}: {e}")),
            Ok(out) => {
                let stdout = String::from_utf8_lossy(&out.stdout);
                let v: Option<Value> = serde_json::from_str(last_line(&stdout)).ok();
                match v.as_ref().and_then(|v| v["version"].as_str()) {
                    Some(version) if out.status.success() => {
                        return Ok(Ort {
                            python: program.clone(),
                            version: version.to_string(),
                        });
                    }
                    _ => {
                        let why = v
                            .as_ref()
                            .and_then(|v| v["error"].as_str())
                            .map(str::to_string)
                            .unwrap_or_else(|| {
                                let err = String::from_utf8_lossy(&out.stderr);
                                format!("{} ({})", last_line(&err), out.status)
                            });
                        searched.push(format!("{name}: {why}"));
                    }
                }
            }
        }
    }
    Err(searched)
}

/// Figures of onnxruntime on one model.
struct OrtRow {
    frames_per_s: f64,
    runs: u64,
    max_abs_diff: f64,
    peak_mb: Option<f64>,
}

/// Runs [`ORT_SCRIPT`] on `bytes` with input `x` and our output `ours`.
fn ort_offline(
    ort: &Ort,
    bytes: &[u8],
    x: &[f32],
    ours: &[f32],
    frames: usize,
    sizes: &Sizes,
) -> Result<OrtRow> {
    let max_runs = sizes.offline_max_runs.min(1 << 30).to_string();
    let mut child = Command::new(&ort.python)
        .args(["-c", ORT_SCRIPT])
        .args([
            frames.to_string(),
            sizes.offline_seconds.to_string(),
            max_runs,
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {}", ort.python.display()))?;
    let mut payload = Vec::with_capacity(4 * (x.len() + ours.len()) + bytes.len());
    for v in x.iter().chain(ours) {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    payload.extend_from_slice(bytes);
    let mut stdin = child.stdin.take().expect("piped stdin");
    // Written from a thread: the child may fail and write to stderr before reading it all.
    let writer = std::thread::spawn(move || stdin.write_all(&payload));
    let out = child.wait_with_output()?;
    let written = writer.join().expect("stdin writer");
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        bail!(
            "onnxruntime ({}) failed, {}: {}",
            ort.python.display(),
            out.status,
            last_line(&String::from_utf8_lossy(&out.stderr))
        );
    }
    written.context("writing the model to onnxruntime's stdin")?;
    let v: Value = serde_json::from_str(last_line(&stdout))
        .with_context(|| format!("onnxruntime printed no JSON: {stdout}"))?;
    let (Some(runs), Some(seconds), Some(diff)) = (
        v["runs"].as_u64(),
        v["seconds"].as_f64(),
        v["max_abs_diff"].as_f64(),
    ) else {
        bail!("onnxruntime's JSON lacks runs, seconds or max_abs_diff: {v}");
    };
    Ok(OrtRow {
        frames_per_s: (runs as f64 * frames as f64) / seconds,
        runs,
        max_abs_diff: diff,
        peak_mb: v["peak_mb"].as_f64(),
    })
}

/// A random training batch of a preset (parameters at the preset's init, x and y uniform in
/// ±1, dropout masks at the configuration's rates, shared over time as in training).
struct Batch {
    params: Params<f32>,
    x: Vec<f32>,
    y: Vec<f32>,
    shape: SeqShape,
    dropout: Dropout<f32>,
}

fn batch(preset: &str, batch: usize, frames: usize) -> Result<Batch> {
    let config = ModelConfig::preset(preset)?;
    let params = Params::<f32>::init(&config, 1)?;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let shape = SeqShape::full(batch, frames);
    let mut uniform =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let x = uniform(batch * frames * config.nodes * config.input_features);
    let y = uniform(batch * frames * config.nodes * config.output_features);
    let dims = params.dims()?;
    let dropout = Dropout::sample(
        &mut rng,
        &dims,
        &shape,
        config.dropout_input,
        config.dropout_hidden,
        false,
    );
    Ok(Batch {
        params,
        x,
        y,
        shape,
        dropout,
    })
}

/// One row of the table.
struct Row {
    phase: &'static str,
    model: String,
    setting: String,
    mean_ms: Option<f64>,
    p50_ms: Option<f64>,
    p99_ms: Option<f64>,
    frames_per_s: Option<f64>,
    peak_mb: Option<f64>,
    note: String,
}

impl Row {
    /// A row with the given phase, model and setting and no figures yet.
    fn new(phase: &'static str, model: &str, setting: String) -> Row {
        Row {
            phase,
            model: model.to_string(),
            setting,
            mean_ms: None,
            p50_ms: None,
            p99_ms: None,
            frames_per_s: None,
            peak_mb: None,
            note: String::new(),
        }
    }
}

/// What a bench run collects: progress lines on stderr, peak memory per row and phase, the
/// table rows and the JSON records per phase.
struct Recorder {
    done: usize,
    total: usize,
    start: Instant,
    /// False once a VmHWM reset was refused.
    peak_reset: bool,
    /// Largest row peak per phase, in phase order.
    phase_peak: Vec<(&'static str, f64)>,
    rows: Vec<Row>,
    /// JSON records per phase, in phase order.
    json: Vec<(&'static str, Vec<Value>)>,
}

impl Recorder {
    fn new(total: usize, start: Instant) -> Self {
        Recorder {
            done: 0,
            total,
            start,
            peak_reset: true,
            phase_peak: Vec::new(),
            rows: Vec::new(),
            json: Vec::new(),
        }
    }

    /// Prints "bench [i/n, t s] what" on stderr.
    fn item(&mut self, what: &str) {
        self.done += 1;
        eprintln!(
            "bench [{:>2}/{}, {:>6.1} s] {what}",
            self.done,
            self.total,
            self.start.elapsed().as_secs_f64()
        );
    }

    /// Starts a measured item: the progress line and a VmHWM reset.
    fn begin(&mut self, what: &str) {
        self.item(what);
        self.peak_reset &= reset_peak();
    }

    /// Ends a measured item of `phase`: its peak resident set, MB (also kept for the phase).
    fn end(&mut self, phase: &'static str) -> f64 {
        let mb = peak_mb();
        match self.phase_peak.iter_mut().find(|(p, _)| *p == phase) {
            Some((_, m)) => *m = m.max(mb),
            None => self.phase_peak.push((phase, mb)),
        }
        mb
    }

    /// Adds a table row and its JSON record under `phase`.
    fn push(&mut self, row: Row, record: Value) {
        let phase = row.phase;
        self.rows.push(row);
        match self.json.iter_mut().find(|(p, _)| *p == phase) {
            Some((_, v)) => v.push(record),
            None => self.json.push((phase, vec![record])),
        }
    }

    /// Appends the memory rows (one per phase seen so far).
    fn memory_rows(&mut self) {
        let what = if self.peak_reset {
            "largest row peak (VmHWM reset per row)"
        } else {
            "peak since start (VmHWM reset refused)"
        };
        for (phase, mb) in self.phase_peak.clone() {
            let mut row = Row::new("memory", "-", format!("{phase} phase"));
            row.peak_mb = Some(mb);
            row.note = what.to_string();
            let record = json!({"phase": phase, "peak_mb": mb, "peak_reset": self.peak_reset});
            self.push(row, record);
        }
    }

    /// The JSON records of `phase` (empty when it has none).
    fn records(&self, phase: &str) -> Value {
        self.json
            .iter()
            .find(|(p, _)| *p == phase)
            .map_or(json!([]), |(_, v)| Value::from(v.clone()))
    }
}

fn fmt_opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.decimals$}"),
        _ => "-".to_string(),
    }
}

/// The table: a header line, the column titles and one line per row.
fn format_table(header: &str, rows: &[Row]) -> String {
    let mw = rows.iter().map(|r| r.model.len()).max().unwrap_or(5).max(5);
    let sw = rows
        .iter()
        .map(|r| r.setting.len())
        .max()
        .unwrap_or(7)
        .max(7);
    let mut s = format!("{header}\n");
    s += &format!(
        "{:<9} {:<mw$} {:<sw$} {:>9} {:>9} {:>9} {:>10} {:>8}  {}\n",
        "phase", "model", "setting", "mean ms", "p50 ms", "p99 ms", "frames/s", "peak MB", "ratio"
    );
    for r in rows {
        s += &format!(
            "{:<9} {:<mw$} {:<sw$} {:>9} {:>9} {:>9} {:>10} {:>8}  {}\n",
            r.phase,
            r.model,
            r.setting,
            fmt_opt(r.mean_ms, 3),
            fmt_opt(r.p50_ms, 3),
            fmt_opt(r.p99_ms, 3),
            fmt_opt(
                r.frames_per_s,
                if r.frames_per_s < Some(10.0) { 2 } else { 1 }
            ),
            fmt_opt(r.peak_mb, 0),
            r.note
        );
    }
    s
}

/// The CPU model name from `/proc/cpuinfo`, if any.
fn cpu_name() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    info.lines()
        .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

/// The 1-minute load average, if any.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Phase 1: per-push latency of each model, each lookahead.
fn bench_streaming(
    rec: &mut Recorder,
    benches: &[Bench],
    stream: &[SensorFrame],
    sizes: &Sizes,
) -> Result<()> {
    for b in benches {
        for &l in &LOOKAHEADS {
            if l > 0 && !b.model.metadata().config.bidirectional {
                rec.item(&format!(
                    "streaming {} L={l}: skipped (causal model)",
                    b.label
                ));
                let mut row = Row::new("streaming", &b.label, format!("L={l}"));
                row.note = "skipped: a causal model has no lookahead".into();
                let record = json!({"model": b.label, "source": b.source, "lookahead": l,
                                    "skipped": "causal model"});
                rec.push(row, record);
                continue;
            }
            rec.begin(&format!("streaming {} L={l}", b.label));
            let r = stream_latency(&b.model, l, stream, sizes)
                .with_context(|| format!("streaming {} with lookahead {l}", b.label))?;
            let peak = rec.end("streaming");
            let fps = 1e3 / r.mean_ms;
            let ratio = r.mean_ms / FRAME_BUDGET_MS;
            let mut row = Row::new(
                "streaming",
                &b.label,
                format!("L={l} ({} pushes, 1 thread)", r.frames),
            );
            row.mean_ms = Some(r.mean_ms);
            row.p50_ms = Some(r.p50_ms);
            row.p99_ms = Some(r.p99_ms);
            row.frames_per_s = Some(fps);
            row.peak_mb = Some(peak);
            row.note = format!(
                "{} budget ({FRAME_BUDGET_MS:.1} ms at 60 Hz); p99 {}",
                ratio_x(ratio),
                ratio_x(r.p99_ms / FRAME_BUDGET_MS)
            );
            let record = json!({
                "model": b.label, "source": b.source, "lookahead": l, "frames": r.frames,
                "threads": 1, "mean_ms": r.mean_ms, "p50_ms": r.p50_ms, "p99_ms": r.p99_ms,
                "frames_per_s": fps, "budget_ms": FRAME_BUDGET_MS, "budget_ratio": ratio,
                "peak_mb": peak,
            });
            rec.push(row, record);
        }
    }
    Ok(())
}

/// Phase 2: offline throughput of each model, ours and onnxruntime's, on the first
/// `sizes.offline_frames` frames of `imu`.
fn bench_offline(
    rec: &mut Recorder,
    benches: &[Bench],
    imu: &aagc_body::imu::Imu,
    ort: &Result<Ort, Vec<String>>,
    ort_note: &str,
    sizes: &Sizes,
) -> Result<()> {
    let frames = sizes.offline_frames;
    for b in benches {
        rec.begin(&format!(
            "offline {} ({frames} frames, ours{})",
            b.label,
            if ort.is_ok() { " and onnxruntime" } else { "" }
        ));
        let meta = b.model.metadata();
        let mut x = aagc_body::normalize::network_input(&aagc_body::imu::Imu {
            fps: imu.fps,
            ori: imu.ori[..frames].to_vec(),
            acc: imu.acc[..frames].to_vec(),
        });
        if meta.acc_scale != 1.0 {
            for node in x.chunks_exact_mut(meta.config.input_features) {
                node[9..]
                    .iter_mut()
                    .for_each(|a| *a *= meta.acc_scale as f32);
            }
        }
        let t = repeat_timed(true, sizes.offline_seconds, sizes.offline_max_runs, || {
            Ok(b.model.run(&x)?)
        })
        .with_context(|| format!("offline run of {}", b.label))?;
        let peak = rec.end("offline");
        let mean_s = t.mean_s();
        let fps = frames as f64 / mean_s;
        let (ort_json, ratio, note) = match ort {
            Err(_) => (Value::Null, None, ort_note.to_string()),
            Ok(o) => match ort_offline(o, &b.bytes, &x, &t.first, frames, sizes) {
                Err(e) => (
                    json!({"version": o.version, "python": o.python.display().to_string(),
                           "error": format!("{e:#}")}),
                    None,
                    format!("onnxruntime {} failed: {e:#}", o.version),
                ),
                Ok(r) => {
                    let ratio = fps / r.frames_per_s;
                    let agree = if r.max_abs_diff <= OUTPUT_AGREE_TOL {
                        "outputs agree"
                    } else {
                        "OUTPUTS DIFFER"
                    };
                    let note = format!(
                        "{} onnxruntime {} ({:.1} frames/s, 1 thread, optimisation all); \
                         {agree}, max |Δ| {:.1e}",
                        ratio_x(ratio),
                        o.version,
                        r.frames_per_s,
                        r.max_abs_diff
                    );
                    let v = json!({"version": o.version, "python": o.python.display().to_string(),
                                   "frames_per_s": r.frames_per_s, "runs": r.runs,
                                   "max_abs_diff": r.max_abs_diff, "peak_mb": r.peak_mb});
                    (v, Some(ratio), note)
                }
            },
        };
        let mut row = Row::new(
            "offline",
            &b.label,
            format!("{frames} frames, native kernel, 1 thread"),
        );
        row.mean_ms = Some(mean_s * 1e3);
        row.frames_per_s = Some(fps);
        row.peak_mb = Some(peak);
        row.note = note;
        let record = json!({
            "model": b.label, "source": b.source, "frames": frames, "threads": 1,
            "kernel": "native", "runs": t.times.len(), "mean_ms": mean_s * 1e3,
            "frames_per_s": fps, "peak_mb": peak, "onnxruntime": ort_json,
            "ratio_onnxruntime": ratio,
            "onnxruntime_note": if ort.is_err() { Value::from(ort_note) } else { Value::Null },
        });
        rec.push(row, record);
    }
    Ok(())
}

/// Phase 3: per preset, the plain reference on its reduced batch (checked against the fast
/// path on that batch), then the fast path on the full batch with each thread count.
fn bench_training(rec: &mut Recorder, train_threads: &[usize], sizes: &Sizes) -> Result<()> {
    for &(preset, b, f, rb, rf) in &sizes.train {
        let r = batch(preset, rb, rf)?;
        rec.begin(&format!("training {preset}: reference {rb}×{rf}"));
        let rt = repeat_timed(false, 0.0, 1, || {
            Ok(grad::loss_and_grad(
                &r.params,
                &r.x,
                &r.y,
                &r.shape,
                Some(&r.dropout),
            )?)
        })?;
        let ref_peak = rec.end("training");
        let fast = fast_grad::loss_and_grad(&r.params, &r.x, &r.y, &r.shape, Some(&r.dropout), 1)?;
        let ref_loss = rt.first.loss;
        let loss_rel = ((fast.loss - ref_loss) / ref_loss).abs();
        let dx_rel = max_rel_diff(&fast.x, &rt.first.x);
        if !(loss_rel <= LOSS_REL_TOL && dx_rel <= GRAD_REL_TOL) {
            bail!(
                "training {preset}: the reference and the fast path disagree on the same batch: \
                 loss {ref_loss} vs {} (relative {loss_rel:.2e}, allowed {LOSS_REL_TOL:.0e}), \
                 ∂L/∂x relative {dx_rel:.2e} (allowed {GRAD_REL_TOL:.0e})",
                fast.loss
            );
        }
        drop((fast, rt.first, r));
        let ref_mean = rt.times[0];
        let ref_fps = (rb * rf) as f64 / ref_mean;
        let mut row = Row::new(
            "training",
            preset,
            format!("{rb}×{rf} plain reference (f32), 1 thread"),
        );
        row.mean_ms = Some(ref_mean * 1e3);
        row.frames_per_s = Some(ref_fps);
        row.peak_mb = Some(ref_peak);
        row.note =
            format!("fast path on this batch: loss rel. diff {loss_rel:.0e}, ∂L/∂x {dx_rel:.0e}");
        let record = json!({
            "model": preset, "kind": "reference", "batch": rb, "frames": rf, "threads": 1,
            "runs": 1, "mean_ms": ref_mean * 1e3, "frames_per_s": ref_fps,
            "loss": ref_loss, "fast_loss_rel_diff": loss_rel, "fast_dx_rel_diff": dx_rel,
            "peak_mb": ref_peak,
        });
        rec.push(row, record);

        let s = batch(preset, b, f)?;
        let mut one_thread_fps = None;
        for &threads in train_threads {
            rec.begin(&format!(
                "training {preset}: fast {b}×{f}, {threads} thread(s)"
            ));
            let t = repeat_timed(true, sizes.train_seconds, sizes.train_max_runs, || {
                Ok(fast_grad::loss_and_grad(
                    &s.params,
                    &s.x,
                    &s.y,
                    &s.shape,
                    Some(&s.dropout),
                    threads,
                )?
                .loss)
            })?;
            let peak = rec.end("training");
            let mean = t.mean_s();
            let fps = (b * f) as f64 / mean;
            let speedup = fps / *one_thread_fps.get_or_insert(fps);
            let x_ref = fps / ref_fps;
            let plural = if threads == 1 { "" } else { "s" };
            let mut row = Row::new(
                "training",
                preset,
                format!("{b}×{f} fast, {threads} thread{plural}"),
            );
            row.mean_ms = Some(mean * 1e3);
            row.frames_per_s = Some(fps);
            row.peak_mb = Some(peak);
            row.note = format!(
                "{} 1 thread, {} reference ({rb}×{rf})",
                ratio_x(speedup),
                ratio_x(x_ref)
            );
            let record = json!({
                "model": preset, "kind": "fast", "batch": b, "frames": f, "threads": threads,
                "runs": t.times.len(), "mean_ms": mean * 1e3, "frames_per_s": fps,
                "speedup_vs_1_thread": speedup, "x_reference": x_ref,
                "reference_batch": rb, "reference_frames": rf, "peak_mb": peak,
            });
            rec.push(row, record);
        }
    }
    Ok(())
}

/// `aagc bench`.
pub fn run_bench(args: BenchArgs) -> Result<()> {
    let started = Instant::now();
    let sizes = Sizes::new(args.quick);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = args.threads.map_or(cores, |t| t as usize);
    let train_threads: Vec<usize> = if threads == 1 {
        vec![1]
    } else {
        vec![1, threads]
    };
    let sources: Vec<Result<&str, &PathBuf>> = if args.models.is_empty() {
        ["small", "paper"].into_iter().map(Ok).collect()
    } else {
        args.models.iter().map(Err).collect()
    };
    // onnxruntime, per model (load, streaming rows, offline), per preset (reference, threads).
    let total =
        1 + sources.len() * (2 + LOOKAHEADS.len()) + sizes.train.len() * (1 + train_threads.len());
    let mut rec = Recorder::new(total, started);

    rec.item("looking for onnxruntime");
    let ort = find_onnxruntime(&python_candidates());
    let ort_note = match &ort {
        Ok(o) => format!("onnxruntime {} ({})", o.version, o.python.display()),
        Err(searched) => format!(
            "onnxruntime: not installed (searched {})",
            searched.join("; ")
        ),
    };

    // Export and tract plans.
    let mut benches = Vec::new();
    for src in sources {
        let b = match src {
            Ok(p) => {
                rec.begin(&format!(
                    "load: export untrained `{p}` and build its tract plan"
                ));
                preset_bench(p)?
            }
            Err(path) => {
                rec.begin(&format!("load: {}", path.display()));
                file_bench(path)?
            }
        };
        rec.end("load");
        benches.push(b);
    }
    let stream_frames = sizes.stream_max_frames + STREAM_WARMUP_FRAMES;
    let imu = sensor_stream(
        sizes
            .offline_frames
            .max(stream_frames.min(STREAM_CLIP_FRAMES)),
    );
    let stream: Vec<SensorFrame> = imu
        .ori
        .iter()
        .copied()
        .zip(imu.acc.iter().copied())
        .collect();

    bench_streaming(&mut rec, &benches, &stream, &sizes)?;
    bench_offline(&mut rec, &benches, &imu, &ort, &ort_note, &sizes)?;
    drop(benches);
    bench_training(&mut rec, &train_threads, &sizes)?;
    rec.memory_rows();

    let wall = started.elapsed().as_secs_f64();
    let build = if cfg!(debug_assertions) {
        "debug build: figures not representative"
    } else {
        "release build"
    };
    let threads_list = train_threads
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(" and ");
    let header = format!(
        "aagc bench {}{} ({build}), {wall:.0} s: {cores} core(s){}{}; streaming and offline \
         1 thread, training {threads_list} thread(s); {ort_note}; peak MB = {}",
        env!("CARGO_PKG_VERSION"),
        if args.quick { " --quick" } else { "" },
        cpu_name().map(|c| format!(" ({c})")).unwrap_or_default(),
        load_average()
            .map(|l| format!(", load average {l:.2}"))
            .unwrap_or_default(),
        if rec.peak_reset {
            "VmHWM of this process, reset per row"
        } else {
            "VmHWM peak since start (reset refused)"
        }
    );
    print!("{}", format_table(&header, &rec.rows));

    if let Some(path) = &args.json {
        let v = json!({
            "version": env!("CARGO_PKG_VERSION"),
            "build": if cfg!(debug_assertions) { "debug" } else { "release" },
            "quick": args.quick,
            "wall_seconds": wall,
            "machine": {"cores": cores, "cpu": cpu_name(), "load_average": load_average()},
            "threads": {"streaming": 1, "offline": 1, "training": train_threads},
            "peak_reset": rec.peak_reset,
            "onnxruntime": match &ort {
                Ok(o) => json!({"found": true, "version": o.version,
                                "python": o.python.display().to_string()}),
                Err(searched) => json!({"found": false, "searched": searched, "note": ort_note}),
            },
            "streaming": rec.records("streaming"),
            "offline": rec.records("offline"),
            "training": rec.records("training"),
            "memory": rec.records("memory"),
        });
        let text = serde_json::to_string_pretty(&v)?;
        aagc_model::params::write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("bench: wrote {}", path.display());
    }
    Ok(())
}

/// `max |a − b| / max |b|` (0 when both are all zero; infinite on a length mismatch or NaN).
pub fn max_rel_diff(a: &[f32], b: &[f32]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    let (mut diff, mut scale) = (0f64, 0f64);
    for (x, y) in a.iter().zip(b) {
        let d = (*x as f64 - *y as f64).abs();
        if d.is_nan() {
            return f64::INFINITY;
        }
        diff = diff.max(d);
        scale = scale.max((*y as f64).abs());
    }
    if diff == 0.0 { 0.0 } else { diff / scale }
}

/// A ratio as `0.94×`: two significant digits below 1 (`0.048×`, `0.0079×`), two decimals
/// up to 10, one above.
fn ratio_x(r: f64) -> String {
    if !r.is_finite() || r < 0.0 {
        "-".to_string()
    } else if r >= 10.0 {
        format!("{r:.1}×")
    } else if r >= 1.0 || r == 0.0 {
        format!("{r:.2}×")
    } else {
        let decimals = (1 - r.log10().floor() as i32).clamp(2, 8) as usize;
        format!("{r:.decimals$}×")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        // (values, q, expected): nearest rank = value at index ceil(q n) − 1.
        let cases: [(&[f64], f64, f64); 7] = [
            (&v, 0.5, 50.0),
            (&v, 0.99, 99.0),
            (&v, 1.0, 100.0),
            (&v, 0.0, 1.0),
            (&[7.0], 0.99, 7.0),
            (&[1.0, 2.0, 3.0], 0.5, 2.0),
            (&[1.0, 2.0], 0.5, 1.0),
        ];
        for (values, q, want) in cases {
            assert_eq!(percentile(values, q), want, "q = {q} of {values:?}");
        }
        assert!(percentile(&[], 0.5).is_nan());
    }

    #[test]
    fn status_fields() {
        let status = "Name:\taagc\nVmHWM:\t  204800 kB\nVmRSS:\t   1024 kB\n";
        let cases = [
            ("VmHWM", Some(200.0)),
            ("VmRSS", Some(1.0)),
            ("VmSwap", None),
        ];
        for (field, want) in cases {
            assert_eq!(status_field_mb(status, field), want, "{field}");
        }
    }

    #[test]
    fn relative_differences() {
        let cases: [(&[f32], &[f32], f64); 5] = [
            (&[1.0, 2.0], &[1.0, 2.0], 0.0),
            (&[0.0, 0.0], &[0.0, 0.0], 0.0),
            (&[1.5, -4.0], &[1.0, -4.0], 0.5 / 4.0),
            (&[1.0], &[1.0, 2.0], f64::INFINITY),
            (&[f32::NAN], &[1.0], f64::INFINITY),
        ];
        for (a, b, want) in cases {
            assert_eq!(max_rel_diff(a, b), want, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn ratios() {
        let cases = [
            (0.0123, "0.012×"),
            (0.048, "0.048×"),
            (0.00794, "0.0079×"),
            (0.1, "0.10×"),
            (0.94, "0.94×"),
            (1.0, "1.00×"),
            (24.94, "24.9×"),
            (f64::NAN, "-"),
        ];
        for (r, want) in cases {
            assert_eq!(ratio_x(r), want, "{r}");
        }
    }

    #[test]
    fn repeat_timed_counts_runs() {
        // (warm-up, seconds, max runs) → calls, timed runs: at least one, at most max_runs.
        let cases = [
            (true, 0.0, 1, 2, 1),
            (false, 0.0, 1, 1, 1),
            (false, 0.0, 5, 1, 1),
            (true, 10.0, 3, 4, 3),
        ];
        for (warm, secs, max, calls, runs) in cases {
            let mut n = 0;
            let t = repeat_timed(warm, secs, max, || {
                n += 1;
                Ok(n)
            })
            .unwrap();
            assert_eq!((n, t.times.len(), t.first), (calls, runs, 1));
            assert!(t.mean_s() >= 0.0);
        }
    }

    #[test]
    fn missing_pythons_are_listed() {
        let candidates = vec![
            ("$AAGC_PYTHON".to_string(), None),
            (
                "./no-such-dir/bin/python".to_string(),
                Some(PathBuf::from("./no-such-dir/bin/python")),
            ),
            (
                "no-such-python-aagc".to_string(),
                Some(PathBuf::from("no-such-python-aagc")),
            ),
        ];
        let searched = find_onnxruntime(&candidates).unwrap_err();
        assert_eq!(searched.len(), 3, "{searched:?}");
        assert_eq!(searched[0], "$AAGC_PYTHON unset");
        assert_eq!(searched[1], "./no-such-dir/bin/python: missing");
        assert!(
            searched[2].starts_with("no-such-python-aagc: "),
            "{searched:?}"
        );
    }

    #[test]
    fn table_has_one_line_per_row() {
        let row = |phase, note: &str| Row {
            phase,
            model: "small".into(),
            setting: "L=0".into(),
            mean_ms: Some(0.1),
            p50_ms: None,
            p99_ms: Some(f64::NAN),
            frames_per_s: Some(10000.0),
            peak_mb: Some(100.0),
            note: note.into(),
        };
        let t = format_table("header", &[row("streaming", "a"), row("offline", "b")]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4, "{t}");
        assert!(
            lines[2].starts_with("streaming") && lines[2].ends_with("  a"),
            "{t}"
        );
        assert!(
            lines[3].contains("10000.0") && lines[3].contains(" - "),
            "{t}"
        );
    }
}
