//! `aagc export` and `aagc infer`: the ONNX file and inference through the runtime.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_body::graph::NUM_NODES;
use aagc_body::metrics::{MeanStd, paper_errors};
use aagc_body::normalize::mat_from_row_major;
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Body, Mat3, Skeleton, Vec3};
use aagc_data::shard::Dataset;
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization, Session};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use ndarray::{Array4, ArrayD, IxDyn};
use ndarray_npy::{NpzReader, NpzWriter};
use serde_json::{Value, json};

/// Arguments of `aagc export`.
#[derive(Args)]
pub struct ExportArgs {
    /// A training run folder (`config.json` + `model.safetensors`, as `aagc train --out`
    /// writes), or a parameter file `*.safetensors` with its `config.json` beside it.
    #[arg(required_unless_present = "preset", conflicts_with = "preset")]
    run: Option<PathBuf>,
    /// Export an untrained network of this preset (paper, small, causal) instead of a run: for
    /// benchmarks and for testing an integration before a model is trained.
    #[arg(long)]
    preset: Option<String>,
    /// Seed of the untrained parameters (with --preset).
    #[arg(long, default_value_t = 1, requires = "preset")]
    seed: u64,
    /// The ONNX file to write.
    #[arg(short, long)]
    out: PathBuf,
}

/// Which implementation runs the recurrent layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum KernelArg {
    /// The native ai.aagc::AagcLstm kernel.
    Native,
    /// The function bodies, inlined, in tract's own ops.
    Function,
}

/// Arguments of `aagc infer`.
#[derive(Args)]
pub struct InferArgs {
    /// The model (`aagc export` output).
    #[arg(long)]
    model: PathBuf,
    /// A prepared dataset folder (`manifest.json`, every sequence is run) or an `.npz` with
    /// `imu [T, 15, 12]` (the network input, float32 or float64).
    #[arg(long, required_unless_present = "bench")]
    input: Option<PathBuf>,
    /// Only this sequence of a dataset.
    #[arg(long)]
    sequence: Option<String>,
    /// The `.npz` to write: per sequence `[T, 15, 3, 3]` float32 node rotations relative to the
    /// pelvis sensor, projected to SO(3); key `pose` for an npz input, the sequence name (with
    /// `/` as `__`) for a dataset.
    #[arg(long, required_unless_present = "bench")]
    out: Option<PathBuf>,
    /// Implementation of the recurrent layers.
    #[arg(long, value_enum, default_value = "native")]
    kernel: KernelArg,
    /// Stream each sequence frame by frame through a session with this lookahead (frames)
    /// instead of running it offline; needs a dataset folder (its sensor data).
    #[arg(long)]
    lookahead: Option<usize>,
    /// Instead of inferring, time offline inference of both kernels and print frames/s
    /// (one thread, random input).
    #[arg(long)]
    bench: bool,
    /// Frames of the benchmark sequence.
    #[arg(long, default_value_t = 600, requires = "bench")]
    frames: usize,
    /// Seconds each benchmark runs at least.
    #[arg(long, default_value_t = 2.0, requires = "bench")]
    seconds: f64,
    /// Print the benchmark as one JSON object.
    #[arg(long, requires = "bench")]
    json: bool,
}

/// The last validation line of `metrics.jsonl` and the run's options, as the training summary.
fn training_summary(run: &Path) -> Value {
    let mut summary = json!({ "run": run.display().to_string() });
    if let Ok(text) = std::fs::read_to_string(run.join("metrics.jsonl")) {
        let lines: Vec<Value> = text
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        let last = |kind: &str| lines.iter().rev().find(|v| v["kind"] == kind).cloned();
        if let Some(v) = last("val") {
            summary["last_validation"] = v;
        }
        if let Some(v) = last("train") {
            summary["steps"] = v["step"].clone();
        }
    }
    let latest = run.join("checkpoints").join("latest");
    if let Ok(name) = std::fs::read_to_string(&latest) {
        let state = run.join("checkpoints").join(name.trim()).join("state.json");
        if let Ok(text) = std::fs::read_to_string(state)
            && let Ok(v) = serde_json::from_str::<Value>(&text)
        {
            for key in ["options", "data", "val", "created_by"] {
                summary[key] = v[key].clone();
            }
        }
    }
    summary
}

/// `aagc export`.
pub fn run_export(args: ExportArgs) -> Result<()> {
    let (config, params, training) = match (&args.run, &args.preset) {
        (_, Some(preset)) => {
            let config = ModelConfig::preset(preset)?;
            let params = Params::<f32>::init(&config, args.seed)?;
            let summary = json!({"untrained": true, "preset": preset, "seed": args.seed});
            (config, params, summary)
        }
        (Some(run), None) => {
            let file = if run.is_dir() {
                run.join("model.safetensors")
            } else {
                run.clone()
            };
            let (config, params) = Params::<f32>::load(&file)
                .with_context(|| format!("reading the model of {}", run.display()))?;
            let dir = if run.is_dir() {
                run.clone()
            } else {
                run.parent().unwrap_or(Path::new(".")).to_path_buf()
            };
            (config, params, training_summary(&dir))
        }
        (None, None) => bail!("give a RUN folder or --preset"),
    };
    let meta = ModelMetadata::new(config.clone(), training);
    let model = aagc_onnx::export::export(&params, &meta)?;
    aagc_onnx::export::write(&args.out, &model)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {} ({}, H = {}, {} parameters, {:.1} MB)",
        args.out.display(),
        config.name,
        config.hidden,
        aagc_model::config::group_thousands(params.param_count()),
        size as f64 / 1e6
    );
    Ok(())
}

fn load_opts(kernel: KernelArg) -> LoadOptions {
    LoadOptions {
        kernel: match kernel {
            KernelArg::Native => Kernel::Native,
            KernelArg::Function => Kernel::Function,
        },
        optimization: Optimization::Optimized,
    }
}

/// The `imu` array of an npz as float32 `[T, 15, 12]`.
fn read_npz_input(path: &Path) -> Result<Vec<f32>> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut npz =
        NpzReader::new(file).with_context(|| format!("{}: not an npz", path.display()))?;
    let names = npz.names().unwrap_or_default();
    if !names.iter().any(|n| n == "imu" || n == "imu.npy") {
        bail!(
            "{}: no array `imu` (found: {}); expected imu [T, 15, 12]",
            path.display(),
            names.join(", ")
        );
    }
    let a: ArrayD<f32> = match npz.by_name::<ndarray::OwnedRepr<f32>, IxDyn>("imu") {
        Ok(a) => a,
        Err(_) => npz
            .by_name::<ndarray::OwnedRepr<f64>, IxDyn>("imu")
            .with_context(|| format!("{}: `imu` is not float32 or float64", path.display()))?
            .mapv(|v| v as f32),
    };
    if a.ndim() != 3 || a.shape()[1] != 15 || a.shape()[2] != 12 {
        bail!(
            "{}: `imu` has shape {:?}, expected [T, 15, 12]",
            path.display(),
            a.shape()
        );
    }
    Ok(a.as_standard_layout().iter().copied().collect())
}

pub(crate) fn rotations(v: &[f32]) -> Vec<[Mat3; NUM_NODES]> {
    v.chunks_exact(NUM_NODES * 9)
        .map(|f| std::array::from_fn(|n| mat_from_row_major(&f[n * 9..n * 9 + 9])))
        .collect()
}

/// `aagc infer`.
pub fn run_infer(args: InferArgs) -> Result<()> {
    if args.bench {
        return run_bench(&args);
    }
    let (Some(input), Some(out)) = (&args.input, &args.out) else {
        bail!("--input and --out are required (or --bench)");
    };
    let model = Model::load(&args.model, load_opts(args.kernel))?;
    let meta = model.metadata();
    println!(
        "model {} ({}, H = {}, {})",
        args.model.display(),
        meta.config.name,
        meta.config.hidden,
        if meta.config.bidirectional {
            "bidirectional"
        } else {
            "causal"
        }
    );
    // (key, name, input, ground truth, sensors)
    let mut seqs: Vec<Seq> = Vec::new();
    if input.is_dir() {
        let ds = Dataset::open(input)?;
        let indices: Vec<usize> = match &args.sequence {
            Some(name) => vec![
                ds.find(name)
                    .with_context(|| format!("{}: no sequence `{name}`", input.display()))?,
            ],
            None => (0..ds.len()).collect(),
        };
        for i in indices {
            let name = ds.manifest().sequences[i].name.clone();
            let d = ds.load(i)?;
            let truth = d.y.iter().any(|&v| v != 0.0).then_some(d.y.clone());
            let sensors = Some(sensor_frames(&d.imu_ori, &d.imu_acc));
            seqs.push((name.replace('/', "__"), name, d.x, truth, sensors));
        }
    } else {
        if args.sequence.is_some() {
            bail!("--sequence applies to a dataset folder, not to an npz");
        }
        if args.lookahead.is_some() {
            bail!(
                "--lookahead streams sensor data: give a prepared dataset folder, not an npz of \
                 network inputs"
            );
        }
        let x = read_npz_input(input)?;
        seqs.push(("pose".into(), input.display().to_string(), x, None, None));
    }
    let mode = match args.lookahead {
        Some(l) => format!(
            "streaming, lookahead {l} frames ({:.0} ms)",
            l as f64 / 0.06
        ),
        None => "offline".to_string(),
    };
    println!("{mode}");
    let skeleton = Skeleton::smpl(Body::Neutral);
    let mut npz = Vec::new();
    let (mut ang, mut pos) = (Vec::new(), Vec::new());
    println!(
        "{:<40} {:>7} {:>9} {:>9} {:>9}",
        "sequence", "frames", "frames/s", "Ang Err°", "Pos Err cm"
    );
    for (key, name, x, truth, sensors) in seqs {
        let t0 = Instant::now();
        let pose = match (args.lookahead, sensors) {
            (Some(l), Some(frames)) => {
                stream(&model, l, &frames).with_context(|| format!("sequence {name}"))?
            }
            _ => {
                let mut p = model.run(&x).with_context(|| format!("sequence {name}"))?;
                aagc_runtime::project_so3(&mut p);
                p
            }
        };
        let fps = (x.len() / 180) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let frames = pose.len() / (NUM_NODES * 9);
        let errs = truth.map(|y| {
            let m = paper_errors(&rotations(&pose), &rotations(&y), &skeleton, 60.0).means();
            ang.push(m.ang_err_deg);
            pos.push(m.pos_err_cm);
            (m.ang_err_deg, m.pos_err_cm)
        });
        let cell = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
        println!(
            "{:<40} {frames:>7} {fps:>9.0} {:>9} {:>9}",
            name,
            cell(errs.map(|e| e.0)),
            cell(errs.map(|e| e.1))
        );
        npz.push((
            key,
            Array4::from_shape_vec((frames, NUM_NODES, 3, 3), pose)?,
        ));
    }
    if !ang.is_empty() {
        let (a, p) = (MeanStd::of(ang), MeanStd::of(pos));
        println!(
            "mean over sequences: Ang Err {:.2} ± {:.2}°, Pos Err {:.2} ± {:.2} cm",
            a.mean, a.std, p.mean, p.std
        );
    }
    write_npz(out, &npz)?;
    println!("wrote {} ({} sequences)", out.display(), npz.len());
    Ok(())
}

/// One sequence to infer: (npz key, name, network input, ground truth, sensor frames).
type Seq = (
    String,
    String,
    Vec<f32>,
    Option<Vec<f32>>,
    Option<Vec<SensorFrame>>,
);
/// One frame of the six sensors: bone rotations and free accelerations, world frame.
pub(crate) type SensorFrame = ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]);

/// The sensor frames of a prepared sequence (`imu_ori [T, 6, 3, 3]`, `imu_acc [T, 6, 3]`).
pub(crate) fn sensor_frames(ori: &[f32], acc: &[f32]) -> Vec<SensorFrame> {
    ori.chunks_exact(NUM_SENSORS * 9)
        .zip(acc.chunks_exact(NUM_SENSORS * 3))
        .map(|(o, a)| {
            (
                std::array::from_fn(|k| mat_from_row_major(&o[9 * k..9 * k + 9])),
                std::array::from_fn(|k| {
                    Vec3::new(a[3 * k].into(), a[3 * k + 1].into(), a[3 * k + 2].into())
                }),
            )
        })
        .collect()
}

/// Streams `frames` through a session with lookahead `l`: `[T, 15, 9]` projected node rotations.
pub(crate) fn stream(model: &Model, l: usize, frames: &[SensorFrame]) -> Result<Vec<f32>> {
    let mut session = Session::new(model, l)?;
    let mut poses = Vec::with_capacity(frames.len());
    for (t, (o, a)) in frames.iter().enumerate() {
        poses.extend(session.push(o, a).with_context(|| format!("frame {t}"))?);
    }
    poses.extend(session.flush()?);
    let mut out = Vec::with_capacity(poses.len() * NUM_NODES * 9);
    for p in poses {
        for r in p.nodes {
            for i in 0..3 {
                for j in 0..3 {
                    out.push(r[(i, j)] as f32);
                }
            }
        }
    }
    Ok(out)
}

/// Writes the arrays into `path` atomically (temporary file in the same folder, then rename).
fn write_npz(path: &Path, arrays: &[(String, Array4<f32>)]) -> Result<()> {
    let result = (|| -> Result<()> {
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        for (k, a) in arrays {
            w.add_array(k.as_str(), a)?;
        }
        aagc_model::params::write_atomic(path, &w.finish()?.into_inner())?;
        Ok(())
    })();
    result.with_context(|| format!("writing {}", path.display()))
}

/// Frames per second of `model.run` on `x`, repeated for at least `seconds`.
/// (One untimed warm-up run first; the timing loop is `aagc bench`'s.)
fn time_runs(model: &Model, x: &[f32], seconds: f64) -> Result<(f64, usize)> {
    let frames = x.len() / 180;
    let t = crate::bench::repeat_timed(true, seconds, usize::MAX, || Ok(model.run(x)?))?;
    Ok((frames as f64 / t.mean_s(), t.times.len()))
}

fn run_bench(args: &InferArgs) -> Result<()> {
    let x: Vec<f32> = {
        let mut s = 0x2545F4914F6CDD1D_u64;
        (0..args.frames * 180)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
            })
            .collect()
    };
    let mut rows = Vec::new();
    for kernel in [KernelArg::Native, KernelArg::Function] {
        let model = Model::load(&args.model, load_opts(kernel))?;
        let (fps, runs) = time_runs(&model, &x, args.seconds)?;
        rows.push((kernel, fps, runs, model.metadata().config.name.clone()));
    }
    if args.json {
        let v: Vec<Value> = rows
            .iter()
            .map(|(k, fps, runs, _)| json!({"kernel": format!("{k:?}").to_lowercase(), "frames_per_s": fps, "runs": runs}))
            .collect();
        println!(
            "{}",
            json!({"model": args.model.display().to_string(), "frames": args.frames, "threads": 1, "results": v})
        );
    } else {
        println!(
            "offline inference, {} frames, 1 thread, {}",
            args.frames,
            args.model.display()
        );
        let native = rows[0].1;
        for (k, fps, runs, name) in &rows {
            println!(
                "  {name:<8} {:<9} {fps:>9.1} frames/s  ({runs} runs)  {:.2}× native",
                format!("{k:?}").to_lowercase(),
                fps / native
            );
        }
    }
    Ok(())
}
