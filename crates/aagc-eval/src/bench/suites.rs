//! The suites — streaming, offline (against onnxruntime), training, memory — and [`run`],
//! which measures them in that order and returns the table and the JSON.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Body, Mat3, Skeleton, Vec3};
use aagc_model::fast::FastOptions;
use aagc_model::kernels::Mixing;
use aagc_model::packed::Precision;
use aagc_model::reference::{Dropout, SeqShape};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization, Session};
use aagc_train::{fast_grad, grad};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use super::harness::{
    cpu_name, fma_peak_gflops, load_average, peak_mb, percentile, repeat_timed, reset_peak,
};
use super::ort::{Ort, OrtLevel, OrtRow, find_onnxruntime, ort_offline, python_candidates};
use super::table::{Row, format_table, ratio_x};
use super::torch::{Torch, find_torch, torch_candidates, torch_training};
use crate::error::{EvalError, Result};
use crate::predict::SensorFrame;

/// The frame period at 60 Hz, ms: the budget a streaming push has to fit.
pub const FRAME_BUDGET_MS: f64 = 1000.0 / 60.0;
/// Frames pushed into a new session before timing starts (more than any lookahead benched).
pub const STREAM_WARMUP_FRAMES: usize = 20;
/// Frames of the procedural clip the streaming rows cycle through (20 s at 60 Hz).
pub const STREAM_CLIP_FRAMES: usize = 1200;
/// Lookaheads of the streaming rows, frames.
pub const LOOKAHEADS: [usize; 2] = [0, 5];
/// Relative difference allowed between the reference's and the fast path's loss on the
/// reference batch, and between the two mixing kernels' losses (f32, different summation
/// order).
pub const LOSS_REL_TOL: f32 = 1e-4;
/// Largest absolute difference of the input gradient `∂L/∂x` between the reference and the
/// fast path on the reference batch, over the reference's largest absolute value (the
/// measure and bound of `aagc_train::fast_grad`'s tests).
pub const GRAD_REL_TOL: f64 = 1e-4;
/// Largest absolute difference between our offline output and onnxruntime's (or between our
/// two kernels') that the table reports as agreement (both f32, same graph; the export tests
/// hold them to 1e-5).
pub const OUTPUT_AGREE_TOL: f64 = 1e-4;

/// What a bench run measures.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BenchOptions {
    /// Shrink every measurement (a few frames and one run each; seconds in total): for tests,
    /// the figures are not meaningful.
    pub quick: bool,
    /// Worker threads of the second training row (`None`: the cores available).
    pub threads: Option<usize>,
    /// Bench these exported models (streaming and offline rows) instead of untrained `small`
    /// and `paper`. The training rows always use the presets.
    pub models: Vec<PathBuf>,
    /// Add the finer-grained rows (`cargo bench -p aagc-eval`): offline with the function
    /// kernel and onnxruntime without graph optimisation; training with the loop mixing kernel
    /// and the inference forward alone.
    pub detail: bool,
    /// The first word of the table's header (`aagc bench`; empty: `aagc bench`).
    pub title: String,
}

/// A bench run's results.
#[derive(Clone, Debug)]
pub struct BenchReport {
    /// The rows, in phase order.
    pub rows: Vec<Row>,
    /// The table: header (machine, threads, onnxruntime), column titles, one line per row.
    pub table: String,
    /// Every figure: machine, threads, onnxruntime, and per phase the records of its rows.
    pub json: Value,
}

/// One progress item of a bench run (a measured row, a lookup, a skipped row).
#[derive(Clone, Copy, Debug)]
pub struct BenchItem<'a> {
    /// Items started so far, this one included.
    pub done: usize,
    /// Items in the run.
    pub total: usize,
    /// Seconds since the run started.
    pub elapsed_s: f64,
    /// What is measured now.
    pub what: &'a str,
}

impl std::fmt::Display for BenchItem<'_> {
    /// `bench [ 3/17,    1.2 s] streaming small L=0`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "bench [{:>2}/{}, {:>6.1} s] {}",
            self.done, self.total, self.elapsed_s, self.what
        )
    }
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
    /// Sessions of the batched streaming row.
    batch_sessions: usize,
    /// Timed rounds (one frame into every session) of the batched row, at least.
    batch_min_rounds: usize,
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
                batch_sessions: 3,
                batch_min_rounds: 1,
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
                batch_sessions: 16,
                batch_min_rounds: 5,
            }
        }
    }
}

/// What a bench run collects: progress items, peak memory per row and phase, the table rows
/// and the JSON records per phase.
struct Recorder<'p> {
    done: usize,
    total: usize,
    start: Instant,
    progress: &'p mut dyn FnMut(&BenchItem),
    /// False once a VmHWM reset was refused.
    peak_reset: bool,
    /// Largest row peak per phase, in phase order.
    phase_peak: Vec<(&'static str, f64)>,
    rows: Vec<Row>,
    /// JSON records per phase, in phase order.
    json: Vec<(&'static str, Vec<Value>)>,
}

impl<'p> Recorder<'p> {
    fn new(total: usize, start: Instant, progress: &'p mut dyn FnMut(&BenchItem)) -> Self {
        Recorder {
            done: 0,
            total,
            start,
            progress,
            peak_reset: true,
            phase_peak: Vec::new(),
            rows: Vec::new(),
            json: Vec::new(),
        }
    }

    /// Reports the next item.
    fn item(&mut self, what: &str) {
        self.done += 1;
        (self.progress)(&BenchItem {
            done: self.done,
            total: self.total,
            elapsed_s: self.start.elapsed().as_secs_f64(),
            what,
        });
    }

    /// Starts a measured item: the progress item and a VmHWM reset.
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

/// One model to stream and run offline.
struct Bench {
    /// Shown in the table: the preset or the file name.
    label: String,
    /// Where it came from (JSON).
    source: String,
    /// What errors call it (the file, or `<memory: …>`).
    path: PathBuf,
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
        .map_err(|e| EvalError::from(e).in_bench(format!("exporting untrained `{preset}`")))?;
    let path = PathBuf::from(format!("<memory: untrained {preset}>"));
    let model = Model::from_proto(&proto, &path, LoadOptions::default())
        .map_err(|e| EvalError::from(e).in_bench(format!("loading untrained `{preset}`")))?;
    Ok(Bench {
        label: preset.to_string(),
        source: format!("untrained preset `{preset}` (seed 1), exported in memory"),
        bytes: aagc_onnx::export::encode(&proto),
        path,
        model,
    })
}

/// A model file given in [`BenchOptions::models`].
fn file_bench(path: &Path) -> Result<Bench> {
    let bytes = std::fs::read(path).map_err(|error| EvalError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let model = Model::from_bytes(&bytes, path, LoadOptions::default())
        .map_err(|e| EvalError::from(e).in_bench(format!("loading {}", path.display())))?;
    let label = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    Ok(Bench {
        label,
        source: path.display().to_string(),
        path: path.to_path_buf(),
        model,
        bytes,
    })
}

/// A procedural clip's virtual IMUs: at least `frames` frames (60 Hz).
pub(crate) fn sensor_stream(frames: usize) -> aagc_body::imu::Imu {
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
    threads: usize,
    stream: &[SensorFrame],
    sizes: &Sizes,
) -> Result<StreamRow> {
    let mut rows = stream_latencies(&[model], lookahead, threads, stream, sizes)?;
    Ok(rows.remove(0))
}

/// [`stream_latency`] of one fresh session per model, pushed in turn with the same frame
/// (so that the machine's drift hits every model alike): one row per model.
fn stream_latencies(
    models: &[&Model],
    lookahead: usize,
    threads: usize,
    stream: &[SensorFrame],
    sizes: &Sizes,
) -> Result<Vec<StreamRow>> {
    let mut sessions = Vec::with_capacity(models.len());
    for model in models {
        let mut session = Session::new(model, lookahead)?;
        session.set_threads(threads)?;
        let mut first = None;
        for f in &stream[..STREAM_WARMUP_FRAMES.min(stream.len())] {
            if let Some(pose) = session.push(&f.0, &f.1)? {
                first.get_or_insert(pose);
            }
        }
        check_first_pose(model, lookahead, stream, first.as_ref())?;
        sessions.push(session);
    }
    let mut t = STREAM_WARMUP_FRAMES;
    let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(sizes.stream_max_frames); models.len()];
    let start = Instant::now();
    while times[0].len() < sizes.stream_min_frames
        || (times[0].len() < sizes.stream_max_frames
            && start.elapsed().as_secs_f64() < sizes.stream_seconds * models.len() as f64)
    {
        let (o, a) = &stream[t % stream.len()];
        t += 1;
        for (session, times) in sessions.iter_mut().zip(&mut times) {
            let t0 = Instant::now();
            let pose = session.push(o, a)?;
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            if pose.is_none() {
                return Err(EvalError::Check(format!(
                    "session with lookahead {lookahead} emitted no pose after {} frames",
                    session.frames_pushed()
                )));
            }
        }
    }
    Ok(times
        .into_iter()
        .map(|mut times| {
            let mean_ms = times.iter().sum::<f64>() / times.len() as f64;
            times.sort_by(f64::total_cmp);
            StreamRow {
                frames: times.len(),
                mean_ms,
                p50_ms: percentile(&times, 0.5),
                p99_ms: percentile(&times, 0.99),
            }
        })
        .collect())
}

/// The network input `[T, N, 12]` of calibrated sensor frames, accelerations scaled by the
/// model's `acc_scale` (what a session computes per frame).
fn model_input(
    model: &Model,
    ori: &[[Mat3; NUM_SENSORS]],
    acc: &[[Vec3; NUM_SENSORS]],
) -> Vec<f32> {
    let meta = model.metadata();
    let mut x = aagc_body::normalize::network_input(&aagc_body::imu::Imu {
        fps: 60.0,
        ori: ori.to_vec(),
        acc: acc.to_vec(),
    });
    if meta.acc_scale != 1.0 {
        for node in x.chunks_exact_mut(meta.config.input_features) {
            node[9..]
                .iter_mut()
                .for_each(|a| *a *= meta.acc_scale as f32);
        }
    }
    x
}

/// Largest difference of a rotation-matrix entry between a session's first pose and the
/// offline run it must equal (both f32; the session tests hold L ≥ T − 1 to 1e-5).
pub const STREAM_AGREE_TOL: f64 = 1e-4;

/// Checks a streaming row's output before it is timed: a session's first pose (frame 0,
/// emitted when frame `L` arrives) comes from the window `[0, L]` with every carried state
/// still zero, so it equals frame 0 of the offline model (tract) run on frames `0..=L`.
fn check_first_pose(
    model: &Model,
    lookahead: usize,
    stream: &[SensorFrame],
    first: Option<&aagc_runtime::PoseFrame>,
) -> Result<()> {
    let Some(pose) = first else {
        return Err(EvalError::Check(format!(
            "session with lookahead {lookahead} emitted no pose in {STREAM_WARMUP_FRAMES} frames"
        )));
    };
    let window = &stream[..=lookahead];
    let (ori, acc): (Vec<_>, Vec<_>) = window.iter().copied().unzip();
    let out = model.run(&model_input(model, &ori, &acc))?;
    let nodes = aagc_body::normalize::output_frame_rotations(&out, true);
    let diff = nodes
        .iter()
        .zip(&pose.nodes)
        .flat_map(|(a, b)| (a - b).iter().map(|v| v.abs()).collect::<Vec<_>>())
        .fold(0.0, f64::max);
    if pose.frame == 0 && diff <= STREAM_AGREE_TOL {
        Ok(())
    } else {
        Err(EvalError::Check(format!(
            "session with lookahead {lookahead}: its first pose (frame {}) differs from the \
             offline run of frames 0..={lookahead} by {diff:.3e} (allowed \
             {STREAM_AGREE_TOL:.0e}); nothing was timed",
            pose.frame
        )))
    }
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

/// Phase 1: per-push latency of each model, each lookahead.
fn bench_streaming(
    rec: &mut Recorder,
    benches: &[Bench],
    stream: &[SensorFrame],
    sizes: &Sizes,
    two_threads: bool,
) -> Result<()> {
    for b in benches {
        // Each lookahead on 1 thread; the longest also on 2 when allowed (a session's large
        // products split over both cores, `Session::set_threads`).
        let mut runs: Vec<(usize, usize)> = LOOKAHEADS.iter().map(|&l| (l, 1)).collect();
        if two_threads {
            let longest = if b.model.metadata().config.bidirectional {
                LOOKAHEADS[LOOKAHEADS.len() - 1]
            } else {
                0
            };
            runs.push((longest, 2));
        }
        for (l, threads) in runs {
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
            rec.begin(&format!("streaming {} L={l}, {threads} thread(s)", b.label));
            let r = stream_latency(&b.model, l, threads, stream, sizes)
                .map_err(|e| e.in_bench(format!("streaming {} with lookahead {l}", b.label)))?;
            let peak = rec.end("streaming");
            let fps = 1e3 / r.mean_ms;
            let ratio = r.mean_ms / FRAME_BUDGET_MS;
            let mut row = Row::new(
                "streaming",
                &b.label,
                format!(
                    "L={l} ({} pushes, {threads} thread{})",
                    r.frames,
                    if threads == 1 { "" } else { "s" }
                ),
            )
            .with_rate(r.mean_ms, fps, peak);
            row.p50_ms = Some(r.p50_ms);
            row.p99_ms = Some(r.p99_ms);
            row.note = format!(
                "{} budget ({FRAME_BUDGET_MS:.1} ms at 60 Hz); p99 {}",
                ratio_x(ratio),
                ratio_x(r.p99_ms / FRAME_BUDGET_MS)
            );
            let record = json!({
                "model": b.label, "source": b.source, "lookahead": l, "frames": r.frames,
                "threads": threads, "mean_ms": r.mean_ms, "p50_ms": r.p50_ms, "p99_ms": r.p99_ms,
                "frames_per_s": fps, "budget_ms": FRAME_BUDGET_MS, "budget_ratio": ratio,
                "peak_mb": peak,
            });
            rec.push(row, record);
        }
        if b.model.metadata().config.bidirectional {
            bench_batched(rec, b, stream, sizes)?;
        } else {
            rec.item(&format!(
                "streaming {} batched: skipped (causal model)",
                b.label
            ));
        }
    }
    Ok(())
}

/// One frame into each of `sessions` sessions (session `k` reads `stream` `k · 7` frames
/// ahead, so their inputs differ), separately or as one batched push; the poses.
fn push_round(
    sessions: &mut [Session],
    batched: bool,
    stream: &[SensorFrame],
    t: usize,
) -> Result<Vec<Option<aagc_runtime::PoseFrame>>> {
    let frames: Vec<SensorFrame> = (0..sessions.len())
        .map(|k| stream[(t + 7 * k) % stream.len()])
        .collect();
    if batched {
        let mut refs: Vec<&mut Session> = sessions.iter_mut().collect();
        Ok(aagc_runtime::push_sessions(&mut refs, &frames)?)
    } else {
        sessions
            .iter_mut()
            .zip(&frames)
            .map(|(s, (o, a))| Ok(s.push(o, a)?))
            .collect()
    }
}

/// The batched streaming row: `sizes.batch_sessions` sessions at the longest lookahead, one
/// push each per round, timed as separate pushes and as one `push_sessions` call, rounds
/// alternating; every round's poses of the two sets are compared (bitwise) before its time
/// counts.
fn bench_batched(
    rec: &mut Recorder,
    b: &Bench,
    stream: &[SensorFrame],
    sizes: &Sizes,
) -> Result<()> {
    let l = LOOKAHEADS[LOOKAHEADS.len() - 1];
    let count = sizes.batch_sessions;
    rec.begin(&format!(
        "streaming {} L={l}: {count} sessions, separate and batched",
        b.label
    ));
    let fresh =
        || -> Result<Vec<Session>> { (0..count).map(|_| Ok(Session::new(&b.model, l)?)).collect() };
    let (mut separate, mut batched) = (fresh()?, fresh()?);
    let mut t = 0;
    let (mut sep_s, mut bat_s, mut rounds) = (0.0, 0.0, 0usize);
    let start = Instant::now();
    while t <= l
        || rounds < sizes.batch_min_rounds
        || start.elapsed().as_secs_f64() < sizes.stream_seconds
    {
        let t0 = Instant::now();
        let a = push_round(&mut separate, false, stream, t)?;
        let t1 = Instant::now();
        let z = push_round(&mut batched, true, stream, t)?;
        let t2 = Instant::now();
        if a != z {
            return Err(EvalError::Check(format!(
                "streaming {} L={l}: a batched push of {count} sessions gave other poses \
                 than separate pushes at frame {t}; nothing was timed",
                b.label
            )));
        }
        // Timed once every session emits.
        if t > l {
            sep_s += (t1 - t0).as_secs_f64();
            bat_s += (t2 - t1).as_secs_f64();
            rounds += 1;
        }
        t += 1;
    }
    let peak = rec.end("streaming");
    let pushes = (rounds * count) as f64;
    let (sep_fps, bat_fps) = (pushes / sep_s, pushes / bat_s);
    let ratio = bat_fps / sep_fps;
    let mean_ms = bat_s * 1e3 / rounds as f64;
    let row = Row::new(
        "streaming",
        &b.label,
        format!("L={l} {count} sessions batched ({rounds} rounds; ms a round)"),
    )
    .with_rate(mean_ms, bat_fps, peak);
    let mut row = row;
    row.note = format!(
        "{} separate pushes ({sep_fps:.0} frames/s); poses bitwise equal",
        ratio_x(ratio)
    );
    let record = json!({
        "model": b.label, "source": b.source, "lookahead": l, "batched": true, "sessions": count,
        "rounds": rounds, "batched_round_ms": mean_ms,
        "separate_round_ms": sep_s * 1e3 / rounds as f64,
        "batched_frames_per_s": bat_fps, "separate_frames_per_s": sep_fps,
        "batched_vs_separate": ratio, "peak_mb": peak,
    });
    rec.push(row, record);
    Ok(())
}

/// Phase 2: offline throughput of each model, ours and onnxruntime's, on the first
/// `sizes.offline_frames` frames of `imu`; with `detail`, also the function kernel and
/// onnxruntime without graph optimisation.
/// The offline phase's first row: one core's f32 multiply-add ceiling
/// ([`super::harness::fma_peak_gflops`]), which every 1-thread GFLOP/s of the phase is below.
fn fma_peak_row(rec: &mut Recorder, quick: bool) -> Result<()> {
    rec.begin("one core's f32 FMA peak (registers only)");
    let peak = fma_peak_gflops(quick)?;
    let mb = rec.end("offline");
    let mut row = Row::new(
        "offline",
        "-",
        format!(
            "f32 FMA peak, 1 core ({} chains, registers only)",
            aagc_model::packed::PEAK_CHAINS
        ),
    );
    row.peak_mb = Some(mb);
    row.note = match peak {
        Some(p) => format!(
            "{p:.1} GFLOP/s: the ceiling of every 1-thread GFLOP/s below (2 threads: twice it)"
        ),
        None => "not measured: this CPU has no AVX2 + FMA".to_string(),
    };
    let record = json!({"kind": "fma_peak", "threads": 1, "available": peak.is_some(),
                        "gflop_per_s": peak, "peak_mb": mb});
    rec.push(row, record);
    Ok(())
}

fn bench_offline(
    rec: &mut Recorder,
    benches: &[Bench],
    imu: &aagc_body::imu::Imu,
    ort: &std::result::Result<Ort, Vec<String>>,
    ort_note: &str,
    sizes: &Sizes,
    detail: bool,
    two_threads: bool,
) -> Result<Vec<OfflineRef>> {
    let frames = sizes.offline_frames;
    let budget = (sizes.offline_seconds, sizes.offline_max_runs);
    let mut refs = Vec::new();
    for b in benches {
        rec.begin(&format!(
            "offline {} ({frames} frames, ours{})",
            b.label,
            if ort.is_ok() { " and onnxruntime" } else { "" }
        ));
        let x = model_input(&b.model, &imu.ori[..frames], &imu.acc[..frames]);
        // Our output once, untimed (also the warm-up): onnxruntime compares with it before it
        // times anything, and a mismatch stops the bench.
        let ours = b
            .model
            .run(&x)
            .map_err(|e| EvalError::from(e).in_bench(format!("offline run of {}", b.label)))?;
        let ort_row = match ort {
            Err(_) => None,
            Ok(o) => Some((
                o,
                ort_checked(o, &b.bytes, &x, &ours, frames, budget, OrtLevel::All)
                    .map_err(|e| e.in_bench(format!("offline {}", b.label)))?,
            )),
        };
        let t = repeat_timed(false, sizes.offline_seconds, sizes.offline_max_runs, || {
            Ok(b.model.run(&x)?)
        })
        .map_err(|e| e.in_bench(format!("offline run of {}", b.label)))?;
        check_repeat(&t.first, &ours, &format!("offline {}", b.label))?;
        let peak = rec.end("offline");
        let mean_s = t.mean_s();
        let fps = frames as f64 / mean_s;
        let mut ort_fps = None;
        let (ort_json, ratio, note) = match ort_row {
            None => (Value::Null, None, ort_note.to_string()),
            Some((o, r)) => match r {
                Err(e) => (
                    json!({"version": o.version, "python": o.python.display().to_string(),
                           "error": e.to_string()}),
                    None,
                    format!("onnxruntime {} failed: {e}", o.version),
                ),
                Ok(r) => {
                    let ratio = fps / r.frames_per_s;
                    ort_fps = Some(r.frames_per_s);
                    let note = format!(
                        "{} onnxruntime {} ({:.1} frames/s, 1 thread, optimisation all); \
                         outputs agree (checked before timing), max |Δ| {:.1e}",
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
        )
        .with_rate(mean_s * 1e3, fps, peak);
        let gflops = flops_per_frame(&b.model.metadata().config) * fps / 1e9;
        row.note = format!("{gflops:.1} GFLOP/s; {note}");
        let record = json!({
            "model": b.label, "source": b.source, "frames": frames, "threads": 1,
            "kernel": "native", "runs": t.times.len(), "mean_ms": mean_s * 1e3,
            "frames_per_s": fps, "gflop_per_s": gflops, "peak_mb": peak, "onnxruntime": ort_json,
            "ratio_onnxruntime": ratio,
            "onnxruntime_note": if ort.is_err() { Value::from(ort_note) } else { Value::Null },
        });
        rec.push(row, record);
        if two_threads {
            offline_two_threads(rec, b, &x, (&ours, fps), sizes)?;
        }
        if detail {
            offline_detail(rec, b, &x, (&t.first, fps, ort_fps), ort, sizes)?;
        }
        refs.push(OfflineRef { out: ours, ort_fps });
    }
    Ok(refs)
}

/// A model's f32 offline figures, which its bf16 rows compare with.
struct OfflineRef {
    /// The f32 output on the offline clip.
    out: Vec<f32>,
    /// onnxruntime's frames/s on the same input, when it ran.
    ort_fps: Option<f64>,
}

/// Mean and max geodesic angle (degrees) between the projected node rotations of two
/// outputs of the same frames.
fn angle_diff_deg(a: &[f32], b: &[f32]) -> (f64, f64) {
    let (ra, rb) = (
        aagc_body::normalize::output_rotations(a, true),
        aagc_body::normalize::output_rotations(b, true),
    );
    let angles: Vec<f64> = ra
        .iter()
        .zip(&rb)
        .flat_map(|(fa, fb)| {
            fa.iter()
                .zip(fb)
                .map(|(x, y)| aagc_body::rotation::geodesic_angle(x, y).to_degrees())
        })
        .collect();
    let mean = angles.iter().sum::<f64>() / angles.len().max(1) as f64;
    (mean, angles.iter().copied().fold(0.0, f64::max))
}

/// Phase 3: each bidirectional model with its recurrent weights in bf16
/// (`LoadOptions::precision`): offline on 1 thread against f32 and onnxruntime, and streamed
/// at the longest lookahead on 1 and (when allowed) 2 threads. The bf16 output's difference
/// from f32 is measured before anything is timed and printed in degrees.
fn bench_bf16(
    rec: &mut Recorder,
    benches: &[Bench],
    refs: &[OfflineRef],
    (imu, stream): (&aagc_body::imu::Imu, &[SensorFrame]),
    sizes: &Sizes,
    two_threads: bool,
) -> Result<()> {
    let frames = sizes.offline_frames;
    let l = LOOKAHEADS[LOOKAHEADS.len() - 1];
    for (b, f32_ref) in benches.iter().zip(refs) {
        let thread_counts: &[usize] = if two_threads { &[1, 2] } else { &[1] };
        if !b.model.metadata().config.bidirectional {
            // One progress item per row it would have had.
            for _ in 0..=thread_counts.len() {
                rec.item(&format!("bf16 {}: skipped (causal model)", b.label));
            }
            continue;
        }
        rec.begin(&format!("offline {} bf16 ({frames} frames)", b.label));
        let options = LoadOptions {
            precision: Precision::Bf16,
            ..b.model.options()
        };
        let model = Model::from_bytes(&b.bytes, &b.path, options)
            .map_err(|e| EvalError::from(e).in_bench(format!("loading {} (bf16)", b.label)))?;
        let x = model_input(&model, &imu.ori[..frames], &imu.acc[..frames]);
        let first = model.run(&x).map_err(|e| {
            EvalError::from(e).in_bench(format!("offline run of {} (bf16)", b.label))
        })?;
        let max_abs = aagc_testkit::max_abs(&first, &f32_ref.out);
        let (mean_deg, max_deg) = angle_diff_deg(&first, &f32_ref.out);
        // f32 and bf16 in turn, each run timed on its own (the machine's drift hits both).
        let (mut full_s, mut half_s) = (Vec::new(), Vec::new());
        let t = repeat_timed(
            false,
            2.0 * sizes.offline_seconds,
            sizes.offline_max_runs,
            || {
                let t0 = Instant::now();
                let full = b.model.run(&x)?;
                full_s.push(t0.elapsed().as_secs_f64());
                let t1 = Instant::now();
                let half = model.run(&x)?;
                half_s.push(t1.elapsed().as_secs_f64());
                Ok((full, half))
            },
        )
        .map_err(|e| e.in_bench(format!("offline run of {} (bf16)", b.label)))?;
        check_repeat(
            &t.first.0,
            &f32_ref.out,
            &format!("offline {} f32", b.label),
        )?;
        check_repeat(&t.first.1, &first, &format!("offline {} bf16", b.label))?;
        let peak = rec.end("bf16");
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (full_mean, half_mean) = (mean(&full_s), mean(&half_s));
        let fps = frames as f64 / half_mean;
        let full_fps = frames as f64 / full_mean;
        let gflops = flops_per_frame(&model.metadata().config) * fps / 1e9;
        let vs_ort = f32_ref
            .ort_fps
            .map(|o| format!(", {} onnxruntime (f32)", ratio_x(fps / o)))
            .unwrap_or_default();
        let mut row = Row::new(
            "bf16",
            &b.label,
            format!("offline {frames} frames, 1 thread"),
        )
        .with_rate(half_mean * 1e3, fps, peak);
        // An untrained network's outputs are far from rotations, so projecting them magnifies
        // small differences; say so beside its degrees.
        let caveat = if b.source.starts_with("untrained") {
            " (untrained network; the shipped model on real clips: docs/benchmarks.md)"
        } else {
            ""
        };
        row.note = format!(
            "{gflops:.1} GFLOP/s; {} f32 (run in turn with it){vs_ort}; vs f32 (checked before timing): max |Δ| \
             {max_abs:.1e}, node rotations {mean_deg:.3}° mean, {max_deg:.3}° max{caveat}",
            ratio_x(fps / full_fps)
        );
        let record = json!({
            "kind": "offline", "model": b.label, "source": b.source, "frames": frames,
            "threads": 1, "runs": half_s.len(), "mean_ms": half_mean * 1e3,
            "frames_per_s": fps, "gflop_per_s": gflops, "peak_mb": peak,
            "ratio_f32": fps / full_fps, "f32_frames_per_s": full_fps,
            "ratio_onnxruntime": f32_ref.ort_fps.map(|o| fps / o),
            "max_abs_diff_f32": max_abs, "mean_deg_f32": mean_deg, "max_deg_f32": max_deg,
        });
        rec.push(row, record);
        for &threads in thread_counts {
            rec.begin(&format!(
                "streaming {} L={l} bf16, {threads} thread(s)",
                b.label
            ));
            let mut pair = stream_latencies(&[&model, &b.model], l, threads, stream, sizes)
                .map_err(|e| {
                    e.in_bench(format!("streaming {} bf16 with lookahead {l}", b.label))
                })?;
            let f32_row = pair.pop().expect("two rows");
            let r = pair.pop().expect("two rows");
            let peak = rec.end("bf16");
            let mut row = Row::new(
                "bf16",
                &b.label,
                format!(
                    "streaming L={l} ({} pushes, {threads} thread{})",
                    r.frames,
                    if threads == 1 { "" } else { "s" }
                ),
            )
            .with_rate(r.mean_ms, 1e3 / r.mean_ms, peak);
            row.p50_ms = Some(r.p50_ms);
            row.p99_ms = Some(r.p99_ms);
            let vs_f32 = format!(
                "{} f32 time ({:.3} ms, pushed in turn with it); ",
                ratio_x(r.mean_ms / f32_row.mean_ms),
                f32_row.mean_ms
            );
            row.note = format!(
                "{vs_f32}{} budget ({FRAME_BUDGET_MS:.1} ms at 60 Hz); p99 {}",
                ratio_x(r.mean_ms / FRAME_BUDGET_MS),
                ratio_x(r.p99_ms / FRAME_BUDGET_MS)
            );
            let record = json!({
                "ratio_f32_time": r.mean_ms / f32_row.mean_ms, "f32_mean_ms": f32_row.mean_ms,
                "kind": "streaming", "model": b.label, "source": b.source, "lookahead": l,
                "frames": r.frames, "threads": threads, "mean_ms": r.mean_ms,
                "p50_ms": r.p50_ms, "p99_ms": r.p99_ms, "frames_per_s": 1e3 / r.mean_ms,
                "peak_mb": peak,
            });
            rec.push(row, record);
        }
    }
    Ok(())
}

/// The offline row of one model on 2 threads: the two directions of each layer side by side
/// (`LoadOptions::parallel_directions`), its output checked bitwise against the 1-thread run
/// before timing. `one` is the 1-thread output and frames/s.
fn offline_two_threads(
    rec: &mut Recorder,
    b: &Bench,
    x: &[f32],
    (one_out, one_fps): (&[f32], f64),
    sizes: &Sizes,
) -> Result<()> {
    let frames = sizes.offline_frames;
    let config = &b.model.metadata().config;
    if !config.bidirectional {
        rec.item(&format!(
            "offline {}, 2 threads: skipped (causal model: one direction per layer)",
            b.label
        ));
        return Ok(());
    }
    rec.begin(&format!("offline {} ({frames} frames, 2 threads)", b.label));
    let options = LoadOptions {
        parallel_directions: true,
        ..b.model.options()
    };
    let model = Model::from_bytes(&b.bytes, &b.path, options)
        .map_err(|e| EvalError::from(e).in_bench(format!("loading {} (2 threads)", b.label)))?;
    let first = model.run(x).map_err(|e| {
        EvalError::from(e).in_bench(format!("offline run of {} (2 threads)", b.label))
    })?;
    check_repeat(
        &first,
        one_out,
        &format!("offline {} on 2 threads vs 1", b.label),
    )?;
    let t = repeat_timed(false, sizes.offline_seconds, sizes.offline_max_runs, || {
        Ok(model.run(x)?)
    })
    .map_err(|e| e.in_bench(format!("offline run of {} (2 threads)", b.label)))?;
    check_repeat(
        &t.first,
        one_out,
        &format!("offline {} on 2 threads", b.label),
    )?;
    drop(model);
    let peak = rec.end("offline");
    let mean_s = t.mean_s();
    let fps = frames as f64 / mean_s;
    let gflops = flops_per_frame(config) * fps / 1e9;
    let mut row = Row::new(
        "offline",
        &b.label,
        format!("{frames} frames, native kernel, 2 threads"),
    )
    .with_rate(mean_s * 1e3, fps, peak);
    row.note = format!(
        "{gflops:.1} GFLOP/s; {} 1 thread (directions side by side); bitwise equal to 1 thread \
         (checked before timing)",
        ratio_x(fps / one_fps)
    );
    let record = json!({
        "model": b.label, "source": b.source, "frames": frames, "threads": 2,
        "kernel": "native", "runs": t.times.len(), "mean_ms": mean_s * 1e3,
        "frames_per_s": fps, "gflop_per_s": gflops, "peak_mb": peak,
        "speedup_vs_1_thread": fps / one_fps, "bitwise_equal_1_thread": true,
    });
    rec.push(row, record);
    Ok(())
}

/// Floating-point operations of one frame offline (multiply and add counted apart), AAGC-LSTM
/// network: per cell direction the input and recurrent products (`2 · N · 2H · 4H`) and the
/// four gates' adjacency mixing (`2 · 4 · N² · H`), plus the input and output AAGCs; a
/// TransPose-style pipeline, the sum over its three networks.
pub fn flops_per_frame(c: &ModelConfig) -> f64 {
    if c.is_tp() {
        return c.stage_configs().iter().map(flops_per_frame).sum();
    }
    let (n, h) = (c.nodes as f64, c.hidden as f64);
    let (fi, fo) = (c.input_features as f64, c.output_features as f64);
    let directions = if c.bidirectional { 2.0 } else { 1.0 };
    let cell = 2.0 * n * (2.0 * h) * (4.0 * h) + 2.0 * 4.0 * n * n * h;
    let aagc = |a: f64, b: f64| 2.0 * n * a * b + 2.0 * n * n * b;
    c.layers as f64 * directions * cell + aagc(fi, h) + aagc(h, fo)
}

/// [`ort_offline`] with the output check's outcome apart: a mismatch with our output
/// ([`EvalError::Check`], found before anything is timed) is the outer error and stops the
/// bench; any other failure of onnxruntime is the inner one, which the table notes.
fn ort_checked(
    o: &Ort,
    bytes: &[u8],
    x: &[f32],
    ours: &[f32],
    frames: usize,
    budget: (f64, usize),
    level: OrtLevel,
) -> Result<Result<OrtRow>> {
    match ort_offline(o, bytes, x, ours, frames, budget, level, OUTPUT_AGREE_TOL) {
        Err(e @ EvalError::Check(_)) => Err(e),
        r => Ok(r),
    }
}

/// A timed run's output must equal the untimed first run bitwise (the kernels are
/// deterministic on one machine): else the timings are of a different computation.
fn check_repeat(timed: &[f32], first: &[f32], what: &str) -> Result<()> {
    let same = timed.len() == first.len()
        && timed
            .iter()
            .zip(first)
            .all(|(a, b)| a.to_bits() == b.to_bits());
    if same {
        Ok(())
    } else {
        Err(EvalError::Check(format!(
            "{what}: a timed run gave a different output than the untimed first run \
             (max |Δ| {:.3e})",
            aagc_testkit::max_abs(timed, first)
        )))
    }
}

/// The finer offline rows of one model: tract running the function bodies in its own ops,
/// and onnxruntime without graph optimisation. `native` is our output, native frames/s and
/// onnxruntime's frames/s (optimisation all) when it ran.
fn offline_detail(
    rec: &mut Recorder,
    b: &Bench,
    x: &[f32],
    (native_out, native_fps, ort_fps): (&[f32], f64, Option<f64>),
    ort: &std::result::Result<Ort, Vec<String>>,
    sizes: &Sizes,
) -> Result<()> {
    let frames = sizes.offline_frames;
    rec.begin(&format!(
        "offline {} ({frames} frames, function kernel)",
        b.label
    ));
    let function = LoadOptions {
        kernel: Kernel::Function,
        optimization: Optimization::Optimized,
        ..LoadOptions::default()
    };
    let model = Model::from_bytes(&b.bytes, &b.path, function).map_err(|e| {
        EvalError::from(e).in_bench(format!("loading {} (function kernel)", b.label))
    })?;
    let first = model.run(x).map_err(|e| {
        EvalError::from(e).in_bench(format!("offline run of {} (function kernel)", b.label))
    })?;
    let diff = aagc_testkit::max_abs(&first, native_out);
    if diff.is_nan() || diff > OUTPUT_AGREE_TOL {
        return Err(EvalError::Check(format!(
            "offline {}: the function kernel and the native kernel give different outputs on \
             the same input: max |Δ| {diff:.3e} > {OUTPUT_AGREE_TOL:.0e}; nothing was timed",
            b.label
        )));
    }
    let t = repeat_timed(false, sizes.offline_seconds, sizes.offline_max_runs, || {
        Ok(model.run(x)?)
    })
    .map_err(|e| e.in_bench(format!("offline run of {} (function kernel)", b.label)))?;
    check_repeat(
        &t.first,
        &first,
        &format!("offline {} (function kernel)", b.label),
    )?;
    drop(model);
    let peak = rec.end("offline");
    let mean_s = t.mean_s();
    let fps = frames as f64 / mean_s;
    let agree = "outputs agree (checked before timing)";
    let mut row = Row::new(
        "offline",
        &b.label,
        format!("{frames} frames, function kernel, 1 thread"),
    )
    .with_rate(mean_s * 1e3, fps, peak);
    let flops = flops_per_frame(&b.model.metadata().config);
    row.note = format!(
        "{:.1} GFLOP/s; {} native kernel{}; {agree} with native, max |Δ| {diff:.1e}",
        flops * fps / 1e9,
        ratio_x(fps / native_fps),
        ort_fps.map_or(String::new(), |o| format!(
            ", {} onnxruntime (all)",
            ratio_x(fps / o)
        ))
    );
    let record = json!({
        "model": b.label, "source": b.source, "frames": frames, "threads": 1,
        "kernel": "function", "runs": t.times.len(), "mean_ms": mean_s * 1e3,
        "frames_per_s": fps, "peak_mb": peak, "ratio_native": fps / native_fps,
        "max_abs_diff_native": diff,
    });
    rec.push(row, record);

    let Ok(o) = ort else {
        rec.item(&format!(
            "offline {}: onnxruntime, optimisation disabled: skipped (not found)",
            b.label
        ));
        return Ok(());
    };
    rec.item(&format!(
        "offline {} ({frames} frames, onnxruntime, optimisation disabled)",
        b.label
    ));
    let budget = (sizes.offline_seconds, sizes.offline_max_runs);
    let mut row = Row::new(
        "offline",
        &b.label,
        format!(
            "{frames} frames, onnxruntime {} optimisation disabled, 1 thread",
            o.version
        ),
    );
    let record = match ort_checked(
        o,
        &b.bytes,
        x,
        native_out,
        frames,
        budget,
        OrtLevel::Disabled,
    )
    .map_err(|e| {
        e.in_bench(format!(
            "offline {} (onnxruntime, optimisation disabled)",
            b.label
        ))
    })? {
        Err(e) => {
            row.note = format!("onnxruntime {} failed: {e}", o.version);
            json!({"model": b.label, "kernel": "onnxruntime", "optimisation": "disabled",
                   "error": e.to_string()})
        }
        Ok(r) => {
            row.mean_ms = Some(frames as f64 / r.frames_per_s * 1e3);
            row.frames_per_s = Some(r.frames_per_s);
            row.peak_mb = r.peak_mb;
            row.note = format!(
                "{:.1} GFLOP/s; {} native kernel{}; max |Δ| {:.1e} (checked before timing; \
                 its own process's peak)",
                flops * r.frames_per_s / 1e9,
                ratio_x(r.frames_per_s / native_fps),
                ort_fps.map_or(String::new(), |a| format!(
                    ", {} onnxruntime (all)",
                    ratio_x(r.frames_per_s / a)
                )),
                r.max_abs_diff
            );
            json!({"model": b.label, "source": b.source, "frames": frames, "threads": 1,
                   "kernel": "onnxruntime", "optimisation": "disabled", "version": o.version,
                   "runs": r.runs, "frames_per_s": r.frames_per_s,
                   "max_abs_diff": r.max_abs_diff, "peak_mb": r.peak_mb,
                   "ratio_native": r.frames_per_s / native_fps})
        }
    };
    rec.push(row, record);
    Ok(())
}

/// Phase 3: per preset, the plain reference on its reduced batch (checked against the fast
/// path on that batch), then the fast path on the full batch with each thread count; with
/// `detail`, after each fast row the loop mixing kernel and the inference forward alone.
fn bench_training(
    rec: &mut Recorder,
    train_threads: &[usize],
    sizes: &Sizes,
    detail: bool,
    torch: &std::result::Result<Torch, Vec<String>>,
) -> Result<()> {
    for &(preset, b, f, rb, rf) in &sizes.train {
        let r = batch(preset, rb, rf)?;
        rec.begin(&format!("training {preset}: reference {rb}×{rf}"));
        // Warmed up and timed once (a reference run of `paper` takes seconds).
        let rt = repeat_timed(true, 0.0, 1, || {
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
        let dx_rel = aagc_testkit::max_rel(&fast.x, &rt.first.x);
        if !(loss_rel <= LOSS_REL_TOL && dx_rel <= GRAD_REL_TOL) {
            return Err(EvalError::Check(format!(
                "training {preset}: the reference and the fast path disagree on the same batch: \
                 loss {ref_loss} vs {} (relative {loss_rel:.2e}, allowed {LOSS_REL_TOL:.0e}), \
                 ∂L/∂x relative {dx_rel:.2e} (allowed {GRAD_REL_TOL:.0e})",
                fast.loss
            )));
        }
        drop((fast, rt.first));
        // The fast path on the reference's own batch, warmed up, 1 thread: the like-for-like
        // ratio (the full batch below has other GEMM shapes).
        let same = repeat_timed(true, sizes.train_seconds, sizes.train_max_runs, || {
            Ok(
                fast_grad::loss_and_grad(&r.params, &r.x, &r.y, &r.shape, Some(&r.dropout), 1)?
                    .loss,
            )
        })?;
        drop(r);
        let ref_mean = rt.times[0];
        let ref_fps = (rb * rf) as f64 / ref_mean;
        let same_fps = (rb * rf) as f64 / same.mean_s();
        let mut row = Row::new(
            "training",
            preset,
            format!("{rb}×{rf} plain reference (f32), 1 thread"),
        )
        .with_rate(ref_mean * 1e3, ref_fps, ref_peak);
        row.note = format!(
            "fast path on this batch (both warm, 1 thread): {} faster ({same_fps:.1} frames/s); \
             loss rel. diff {loss_rel:.0e}, ∂L/∂x {dx_rel:.0e}",
            ratio_x(same_fps / ref_fps)
        );
        let record = json!({
            "model": preset, "kind": "reference", "batch": rb, "frames": rf, "threads": 1,
            "runs": 1, "mean_ms": ref_mean * 1e3, "frames_per_s": ref_fps,
            "fast_same_batch_frames_per_s": same_fps, "fast_same_batch_x": same_fps / ref_fps,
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
            let plural = if threads == 1 { "" } else { "s" };
            let mut row = Row::new(
                "training",
                preset,
                format!("{b}×{f} fast, {threads} thread{plural}"),
            )
            .with_rate(mean * 1e3, fps, peak);
            row.note = format!("{} 1 thread", ratio_x(speedup));
            let record = json!({
                "model": preset, "kind": "fast", "batch": b, "frames": f, "threads": threads,
                "runs": t.times.len(), "mean_ms": mean * 1e3, "frames_per_s": fps,
                "speedup_vs_1_thread": speedup, "peak_mb": peak,
            });
            rec.push(row, record);
            if detail {
                training_detail(rec, preset, &s, threads, (t.first, fps), sizes)?;
            }
        }
        training_vs_torch(rec, preset, &s, (b, f), sizes, torch)?;
    }
    Ok(())
}

/// Largest relative difference (per tensor, of its largest value) of PyTorch's f32 loss and
/// gradients from ours on the same batch: both are f32 sums in different orders over
/// recurrences of up to 128 steps.
pub const TORCH_AGREE_TOL: f64 = 1e-3;

/// The PyTorch row of a preset: one training step without dropout on batch `s`, ours and
/// PyTorch's (`tools/torch_reference.py`), both 1 thread and warm, checked against each other
/// first.
fn training_vs_torch(
    rec: &mut Recorder,
    preset: &str,
    s: &Batch,
    (b, f): (usize, usize),
    sizes: &Sizes,
    torch: &std::result::Result<Torch, Vec<String>>,
) -> Result<()> {
    rec.begin(&format!(
        "training {preset}: {b}×{f} ours and PyTorch, 1 thread, no dropout"
    ));
    let setting = format!("{b}×{f} fast vs PyTorch, 1 thread, no dropout");
    let Ok(t) = torch else {
        let mut row = Row::new("training", preset, setting);
        row.note = "skipped: PyTorch not found (header)".into();
        let record = json!({"model": preset, "kind": "pytorch", "batch": b, "frames": f,
                            "skipped": "PyTorch not found"});
        rec.push(row, record);
        return Ok(());
    };
    let n = s.params.dims()?.nodes;
    let (fin, fout) = (s.x.len() / (b * f * n), s.y.len() / (b * f * n));
    let ours = fast_grad::loss_and_grad(&s.params, &s.x, &s.y, &s.shape, None, 1)?;
    let theirs = torch_training(
        t,
        &s.params,
        (&s.x, [b, f, n, fin]),
        (&s.y, [b, f, n, fout]),
        &ours,
        (sizes.train_seconds, sizes.train_max_runs),
        TORCH_AGREE_TOL,
        1,
    )?;
    drop(ours);
    let mine = repeat_timed(true, sizes.train_seconds, sizes.train_max_runs, || {
        Ok(fast_grad::loss_and_grad(&s.params, &s.x, &s.y, &s.shape, None, 1)?.loss)
    })?;
    let peak = rec.end("training");
    let fps = (b * f) as f64 / mine.mean_s();
    let torch_fps = (b * f) as f64 / theirs.mean_s;
    let mut row = Row::new("training", preset, setting).with_rate(mine.mean_s() * 1e3, fps, peak);
    row.note = format!(
        "{} PyTorch {} ({torch_fps:.1} frames/s, {} thread); loss and gradients agree (max \
         rel. {:.0e} at {}, checked before timing)",
        ratio_x(fps / torch_fps),
        t.version,
        theirs.threads,
        theirs.worst_rel,
        theirs.worst
    );
    let record = json!({
        "model": preset, "kind": "pytorch", "batch": b, "frames": f, "threads": 1,
        "runs": mine.times.len(), "mean_ms": mine.mean_s() * 1e3, "frames_per_s": fps,
        "torch_version": t.version, "torch_threads": theirs.threads,
        "torch_runs": theirs.runs, "torch_mean_ms": theirs.mean_s * 1e3,
        "torch_frames_per_s": torch_fps, "x_torch": fps / torch_fps,
        "worst_rel_diff": theirs.worst_rel, "worst_tensor": theirs.worst,
        "torch_peak_mb": theirs.peak_mb, "peak_mb": peak,
    });
    rec.push(row, record);
    Ok(())
}

/// The finer training rows of one preset and thread count: the fast path with the loop
/// mixing kernel (checked against the GEMM kernel's loss), and the inference forward alone
/// (`aagc_model::fast::forward`). `gemm` is the GEMM row's loss and frames/s.
fn training_detail(
    rec: &mut Recorder,
    preset: &str,
    s: &Batch,
    threads: usize,
    (gemm_loss, gemm_fps): (f32, f64),
    sizes: &Sizes,
) -> Result<()> {
    let (b, f) = (s.shape.batch, s.shape.frames);
    let plural = if threads == 1 { "" } else { "s" };
    rec.begin(&format!(
        "training {preset}: fast {b}×{f}, loop mixing, {threads} thread(s)"
    ));
    let options = FastOptions {
        threads,
        mixing: Mixing::Loop,
    };
    let t = repeat_timed(true, sizes.train_seconds, sizes.train_max_runs, || {
        Ok(fast_grad::loss_and_grad_with(
            &s.params,
            &s.x,
            &s.y,
            &s.shape,
            Some(&s.dropout),
            options,
        )?
        .loss)
    })?;
    let peak = rec.end("training");
    let rel = ((t.first - gemm_loss) / gemm_loss).abs();
    if rel.is_nan() || rel > LOSS_REL_TOL {
        return Err(EvalError::Check(format!(
            "training {preset}: the loop and GEMM mixing kernels disagree on the same batch: \
             loss {} vs {gemm_loss} (relative {rel:.2e}, allowed {LOSS_REL_TOL:.0e})",
            t.first
        )));
    }
    let fps = (b * f) as f64 / t.mean_s();
    let mut row = Row::new(
        "training",
        preset,
        format!("{b}×{f} fast, loop mixing, {threads} thread{plural}"),
    )
    .with_rate(t.mean_s() * 1e3, fps, peak);
    row.note = format!(
        "{} GEMM mixing; loss rel. diff {rel:.0e}",
        ratio_x(fps / gemm_fps)
    );
    let record = json!({
        "model": preset, "kind": "fast-loop", "batch": b, "frames": f, "threads": threads,
        "runs": t.times.len(), "mean_ms": t.mean_s() * 1e3, "frames_per_s": fps,
        "x_gemm": fps / gemm_fps, "loss_rel_diff_gemm": rel,
        "peak_mb": peak,
    });
    rec.push(row, record);

    rec.begin(&format!(
        "training {preset}: forward only {b}×{f}, {threads} thread(s)"
    ));
    let t = repeat_timed(true, sizes.train_seconds, sizes.train_max_runs, || {
        Ok(aagc_model::fast::forward(&s.params, &s.x, &s.shape, None, threads)?.len())
    })?;
    let peak = rec.end("training");
    let fps = (b * f) as f64 / t.mean_s();
    let mut row = Row::new(
        "training",
        preset,
        format!("{b}×{f} forward only (inference), {threads} thread{plural}"),
    )
    .with_rate(t.mean_s() * 1e3, fps, peak);
    row.note = format!("{} forward + backward (GEMM)", ratio_x(fps / gemm_fps));
    let record = json!({
        "model": preset, "kind": "forward", "batch": b, "frames": f, "threads": threads,
        "runs": t.times.len(), "mean_ms": t.mean_s() * 1e3, "frames_per_s": fps,
        "x_forward_backward": fps / gemm_fps, "peak_mb": peak,
    });
    rec.push(row, record);
    Ok(())
}

/// Measures the suites — streaming, offline, training, memory — as `options` say, reporting
/// each item to `progress` as it starts; returns the rows, the table and the JSON.
///
/// The models are untrained `small` and `paper` (seed 1; timing does not depend on the
/// values), exported in memory and loaded with [`Model::from_proto`], or
/// [`BenchOptions::models`]. Streaming and offline run on the calling thread; the training
/// rows run on 1 thread and on [`BenchOptions::threads`].
pub fn run(options: &BenchOptions, progress: &mut dyn FnMut(&BenchItem)) -> Result<BenchReport> {
    let started = Instant::now();
    let sizes = Sizes::new(options.quick);
    let detail = options.detail;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = options.threads.unwrap_or(cores).max(1);
    let train_threads: Vec<usize> = if threads == 1 {
        vec![1]
    } else {
        vec![1, threads]
    };
    let sources: Vec<std::result::Result<&str, &PathBuf>> = if options.models.is_empty() {
        ["small", "paper"].into_iter().map(Ok).collect()
    } else {
        options.models.iter().map(Err).collect()
    };
    // onnxruntime, PyTorch, the FMA peak; per model (load, streaming rows, offline), per
    // preset (reference, threads); with detail, per model two more offline items and per
    // training row two more.
    // Offline (the directions of each layer side by side) and the longest lookahead's
    // streaming also on 2 threads when 2 are allowed.
    let offline_two = threads >= 2;
    let mut total = 3
        + sources.len() * (3 + LOOKAHEADS.len() + 2 * usize::from(offline_two))
        + sources.len() * (2 + usize::from(offline_two))
        + sizes.train.len() * (2 + train_threads.len());
    if detail {
        total += sources.len() * 2 + sizes.train.len() * train_threads.len() * 2;
    }
    let mut rec = Recorder::new(total, started, progress);

    rec.item("looking for onnxruntime");
    let ort = find_onnxruntime(&python_candidates());
    rec.item("looking for PyTorch");
    let torch = find_torch(&torch_candidates());
    let torch_note = match &torch {
        Ok(t) => format!("PyTorch {} ({})", t.version, t.python.display()),
        Err(searched) => format!("PyTorch: not installed (searched {})", searched.join("; ")),
    };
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

    bench_streaming(&mut rec, &benches, &stream, &sizes, offline_two)?;
    fma_peak_row(&mut rec, options.quick)?;
    let refs = bench_offline(
        &mut rec,
        &benches,
        &imu,
        &ort,
        &ort_note,
        &sizes,
        detail,
        offline_two,
    )?;
    bench_bf16(
        &mut rec,
        &benches,
        &refs,
        (&imu, &stream),
        &sizes,
        offline_two,
    )?;
    drop(benches);
    bench_training(&mut rec, &train_threads, &sizes, detail, &torch)?;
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
    let title = if options.title.is_empty() {
        "aagc bench"
    } else {
        options.title.as_str()
    };
    let header = format!(
        "{title} {}{} ({build}), {wall:.0} s: {cores} core(s){}{}; streaming and offline \
         1{} thread(s), training {threads_list} thread(s); {ort_note}; {torch_note}; peak MB = \
         {}",
        env!("CARGO_PKG_VERSION"),
        if options.quick { " --quick" } else { "" },
        cpu_name().map(|c| format!(" ({c})")).unwrap_or_default(),
        load_average()
            .map(|l| format!(", load average {l:.2}"))
            .unwrap_or_default(),
        if offline_two { " and 2" } else { "" },
        if rec.peak_reset {
            "VmHWM of this process, reset per row"
        } else {
            "VmHWM peak since start (reset refused)"
        }
    );
    let table = format_table(&header, &rec.rows);
    let json = json!({
        "version": env!("CARGO_PKG_VERSION"),
        "build": if cfg!(debug_assertions) { "debug" } else { "release" },
        "quick": options.quick,
        "wall_seconds": wall,
        "machine": {"cores": cores, "cpu": cpu_name(), "load_average": load_average()},
        "threads": {"streaming": if offline_two { vec![1, 2] } else { vec![1] },
                    "offline": if offline_two { vec![1, 2] } else { vec![1] },
                    "training": train_threads},
        "peak_reset": rec.peak_reset,
        "onnxruntime": match &ort {
            Ok(o) => json!({"found": true, "version": o.version,
                            "python": o.python.display().to_string()}),
            Err(searched) => json!({"found": false, "searched": searched, "note": ort_note}),
        },
        "pytorch": match &torch {
            Ok(t) => json!({"found": true, "version": t.version,
                            "python": t.python.display().to_string()}),
            Err(searched) => json!({"found": false, "searched": searched, "note": torch_note}),
        },
        "streaming": rec.records("streaming"),
        "offline": rec.records("offline"),
        "bf16": rec.records("bf16"),
        "training": rec.records("training"),
        "memory": rec.records("memory"),
    });
    Ok(BenchReport {
        rows: rec.rows,
        table,
        json,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One frame of the paper network is ≈ 254 MFLOP (issue 17); the TransPose-style
    /// pipeline three of them, less stage 1's narrower output and plus the wider inputs.
    #[test]
    fn flops_of_a_pipeline_are_its_three_networks() {
        let paper = flops_per_frame(&ModelConfig::preset("paper").unwrap());
        assert!((paper / 1e6 - 254.0).abs() < 2.0, "{paper}");
        let tp = flops_per_frame(&ModelConfig::preset("paper-tp").unwrap());
        assert!((tp / paper - 3.0).abs() < 0.01, "{tp} vs {paper}");
    }

    /// The quick sizes keep every row to a few frames and one run, and the full sizes run the
    /// reference on a smaller batch than the fast path.
    #[test]
    fn sizes() {
        let (q, f) = (Sizes::new(true), Sizes::new(false));
        assert_eq!((q.offline_max_runs, q.train_max_runs), (1, 1));
        assert!(q.stream_min_frames <= q.stream_max_frames);
        assert!(f.stream_min_frames <= f.stream_max_frames);
        for (_, b, fr, rb, rf) in f.train.iter().chain(&q.train) {
            assert!(rb * rf <= b * fr);
        }
        assert!(STREAM_WARMUP_FRAMES > *LOOKAHEADS.iter().max().unwrap());
    }

    #[test]
    fn progress_items() {
        let item = BenchItem {
            done: 3,
            total: 17,
            elapsed_s: 1.25,
            what: "streaming small L=0",
        };
        assert_eq!(
            item.to_string(),
            "bench [ 3/17,    1.2 s] streaming small L=0"
        );
    }

    /// A recorder keeps the rows in order, the records per phase and the largest peak per
    /// phase, and reports every item.
    #[test]
    fn recorder_collects_rows_and_phases() {
        let mut seen = Vec::new();
        let progress: &mut dyn FnMut(&BenchItem) =
            &mut |i| seen.push((i.done, i.total, i.what.to_string()));
        let mut rec = Recorder::new(3, Instant::now(), progress);
        for (phase, model) in [("streaming", "a"), ("offline", "a"), ("streaming", "b")] {
            rec.begin(&format!("{phase} {model}"));
            let mb = rec.end(phase);
            let mut row = Row::new(phase, model, "s".into());
            row.peak_mb = Some(mb);
            rec.push(row, json!({"model": model}));
        }
        rec.memory_rows();
        let phases: Vec<&str> = rec.rows.iter().map(|r| r.phase).collect();
        assert_eq!(
            phases,
            ["streaming", "offline", "streaming", "memory", "memory"]
        );
        assert_eq!(
            rec.records("streaming"),
            json!([{"model": "a"}, {"model": "b"}])
        );
        assert_eq!(rec.records("training"), json!([]));
        assert_eq!(rec.rows[3].setting, "streaming phase");
        drop(rec);
        assert_eq!(seen.len(), 3);
        assert_eq!(seen[2], (3, 3, "streaming b".to_string()));
    }
}
