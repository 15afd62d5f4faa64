//! `aagc export` and `aagc infer`: the ONNX file and inference through the runtime
//! (predictions by [`aagc_eval::Predictor`], offline or streamed).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_body::graph::NUM_NODES;
use aagc_body::metrics::{MeanStd, paper_errors};
use aagc_body::normalize::output_rotations;
use aagc_body::{Body, Skeleton};
use aagc_data::formats::recording;
use aagc_data::formats::stream_file::StreamFile;
use aagc_data::pipeline::shard::Dataset;
use aagc_eval::Predictor;
use aagc_eval::evaluate::{EvalSeq, load_source};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use ndarray::{Array4, ArrayD, IxDyn};
use ndarray_npy::{NpzReader, NpzWriter};
use serde_json::{Value, json};

use crate::cli::streaming_mode;

/// Arguments of `aagc export`.
#[derive(Args)]
pub struct ExportArgs {
    /// The trained network: a training run folder (`config.json` + `model.safetensors`, as
    /// `aagc train --out` writes), or a parameter file `*.safetensors` with its `config.json`
    /// beside it.
    #[arg(
        long = "model",
        value_name = "RUN",
        required_unless_present = "preset",
        conflicts_with = "preset"
    )]
    run: Option<PathBuf>,
    /// Export an untrained network of this preset (paper, medium, small, causal, …) instead of
    /// a run: for benchmarks and for testing an integration before a model is trained.
    #[arg(long)]
    preset: Option<String>,
    /// Seed of the untrained parameters (with --preset).
    #[arg(long, default_value_t = 1, requires = "preset")]
    seed: u64,
    /// The ONNX file to write.
    #[arg(short, long)]
    out: PathBuf,
    /// A JSON object stored in the model's training summary (`aagc.training`) under `card`:
    /// what a model card says (data and licences, commands, training time, test table).
    #[arg(long, value_name = "FILE.json")]
    card: Option<PathBuf>,
    /// Attach a root-motion head saved by `aagc fit-root --save-head` (its fit, fusion
    /// thresholds included, goes into the training summary under `root`), so the exported
    /// model gives the root's translation as `aagc fit-root` wrote it.
    #[arg(long, value_name = "HEAD.safetensors")]
    root: Option<PathBuf>,
    /// Write the recurrent layers inlined (standard ONNX ops only, no `ai.aagc` function):
    /// for `onnx.version_converter`, converters and runtimes without model-local functions.
    /// onnxruntime gives the same outputs; libaagc's runtime loads only the regular file.
    #[arg(long)]
    inline: bool,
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
    /// A prepared dataset folder (`manifest.json`, every sequence is run), a recording folder
    /// (`ori.npy` + `acc.npy`, as `aagc check-recording` and `aagc render` take it) or an
    /// `.npz` with `imu [T, 15, 12]` (the network input, float32 or float64).
    #[arg(long)]
    input: PathBuf,
    /// Only this sequence of a dataset.
    #[arg(long)]
    sequence: Option<String>,
    /// The `.npz` to write: per sequence `[T, 15, 3, 3]` float32 node rotations relative to the
    /// pelvis sensor, projected to SO(3); key `pose` for an npz input or a recording, the
    /// sequence name (with `/` as `__`) for a dataset. Without it, only the table is printed.
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Also write the sequence's sensor frames (and its ground truth, for a prepared sequence
    /// that has one) as a stream file, the format the examples and bindings read
    /// (`bindings/README.md`): one sequence only (`--sequence` for a dataset of several).
    #[arg(long, value_name = "FILE")]
    stream_file: Option<PathBuf>,
    /// Implementation of the recurrent layers.
    #[arg(long, value_enum, default_value = "native")]
    kernel: KernelArg,
    /// Stream each sequence frame by frame through a session with this lookahead (frames)
    /// instead of running it offline; needs sensor data (a dataset or a recording folder).
    #[arg(long)]
    lookahead: Option<usize>,
}

/// The last validation line of `metrics.jsonl` and the run's options, as the training summary.
/// Minutes of training data per licence (the manifests' `licence` per sequence; procedural
/// motion as `procedural`, other sequences without a licence as `unknown`), per dataset folder.
fn data_licences(datasets: &[Value]) -> Value {
    let mut out = Vec::new();
    for d in datasets {
        let Some(dir) = d.as_str() else { continue };
        let Ok(ds) = aagc_data::pipeline::shard::Dataset::open(Path::new(dir)) else {
            out.push(json!({"dataset": dir, "error": "manifest not readable at export time"}));
            continue;
        };
        let mut minutes = serde_json::Map::new();
        for m in &ds.manifest().sequences {
            let key = m.licence.clone().unwrap_or_else(|| {
                if m.format == "procedural" {
                    "procedural".into()
                } else {
                    "unknown".into()
                }
            });
            let e = minutes.entry(key).or_insert(json!(0.0));
            *e = json!(e.as_f64().unwrap_or(0.0) + m.seconds / 60.0);
        }
        out.push(json!({"dataset": dir, "sequences": ds.len(), "minutes_by_licence": minutes}));
    }
    Value::Array(out)
}

fn training_summary(run: &Path) -> Value {
    // `RUN/best` (the best validation of a run) is summarised by its run, plus its validation.
    let selected = std::fs::read_to_string(run.join("val.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok());
    let (run, best) = match (&selected, run.parent()) {
        (Some(v), Some(parent)) if parent.join("metrics.jsonl").exists() => (parent, Some(v)),
        _ => (run, None),
    };
    let mut summary = json!({ "run": run.display().to_string() });
    if let Some(v) = best {
        summary["selected_on_validation"] = v.clone();
    }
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
            if let Some(data) = v["data"].as_array() {
                summary["training_data"] = data_licences(data);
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
            if !run.exists() {
                anyhow::bail!(
                    "{}: not found (give a run folder of `aagc train` or its model.safetensors)",
                    run.display()
                );
            }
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
        (None, None) => bail!("give --model RUN (a run folder) or --preset"),
    };
    let mut training = training;
    if let Some(card) = &args.card {
        let text = std::fs::read_to_string(card)
            .with_context(|| format!("reading --card {}", card.display()))?;
        let v: Value = serde_json::from_str(&text)
            .with_context(|| format!("--card {}: not JSON", card.display()))?;
        if !v.is_object() {
            bail!("--card {}: must hold a JSON object", card.display());
        }
        training["card"] = v;
    }
    let head = match &args.root {
        Some(path) => {
            let bytes = std::fs::read(path)
                .with_context(|| format!("reading --root {}", path.display()))?;
            let (head, info) = aagc_model::root::RootHead::from_safetensors(&bytes, path)?;
            training["root"] = info;
            Some(head)
        }
        None => None,
    };
    let meta = ModelMetadata::new(config.clone(), training);
    let model =
        aagc_onnx::export::export_with_root(&params, head.as_ref(), &meta).with_context(|| {
            match &args.root {
                Some(p) => format!("attaching --root {}", p.display()),
                None => "exporting".to_string(),
            }
        })?;
    let model = if args.inline {
        aagc_onnx::inline::inline_functions(&model)?
    } else {
        model
    };
    aagc_onnx::export::write(&args.out, &model)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {} ({}{}{}, H = {}, {} parameters, {:.1} MB)",
        args.out.display(),
        config.name,
        if args.inline { ", inlined" } else { "" },
        if head.is_some() {
            ", with a root-motion head"
        } else {
            ""
        },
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
        ..LoadOptions::default()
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

/// `aagc infer`.
pub fn run_infer(args: InferArgs) -> Result<()> {
    let (input, out) = (&args.input, args.out.as_ref());
    let predictor = Predictor::Onnx(Box::new(Model::load(&args.model, load_opts(args.kernel))?));
    let meta = predictor.config();
    println!(
        "model {} ({}, H = {}, {})",
        args.model.display(),
        meta.name,
        meta.hidden,
        if meta.bidirectional {
            "bidirectional"
        } else {
            "causal"
        }
    );
    let mut seqs: Vec<Seq> = Vec::new();
    if recording::is_recording_dir(input) && !input.join("manifest.json").exists() {
        // The loader `aagc render` uses (it refuses --sequence on a recording).
        let source = load_source(input, args.sequence.as_deref())?;
        seqs.push(Seq {
            key: "pose".into(),
            seq: source.seq,
        });
    } else if input.is_dir() {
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
            seqs.push(Seq {
                key: name.replace('/', "__"),
                seq: EvalSeq::from_data(&name, d),
            });
        }
    } else {
        if args.sequence.is_some() {
            bail!("--sequence applies to a dataset folder, not to an npz");
        }
        if args.lookahead.is_some() || args.stream_file.is_some() {
            bail!(
                "--lookahead and --stream-file need sensor data: give a prepared dataset or a \
                 recording folder, not an npz of network inputs"
            );
        }
        let x = read_npz_input(input)?;
        seqs.push(Seq {
            key: "pose".into(),
            seq: EvalSeq {
                name: input.display().to_string(),
                x,
                truth: None,
                sensors: Vec::new(),
                pelvis: None,
            },
        });
    }
    if let Some(path) = &args.stream_file {
        write_stream_file(path, &seqs)?;
    }
    let mode = match args.lookahead {
        Some(l) => streaming_mode(l),
        None => "offline".to_string(),
    };
    println!("{mode}");
    let skeleton = Skeleton::smpl(Body::Neutral);
    let mut npz = Vec::new();
    let root_model = match &predictor {
        aagc_eval::Predictor::Onnx(m) if m.root_head().is_some() => Some(m.as_ref()),
        _ => None,
    };
    let mut with_root = 0usize;
    let (mut ang, mut pos) = (Vec::new(), Vec::new());
    println!(
        "{:<40} {:>7} {:>9} {:>9} {:>9}",
        "sequence", "frames", "frames/s", "Ang Err°", "Pos Err cm"
    );
    for Seq {
        key,
        seq:
            EvalSeq {
                name,
                x,
                truth,
                sensors,
                ..
            },
    } in seqs
    {
        let t0 = Instant::now();
        let pose = predictor
            .predict(&x, &sensors, args.lookahead)
            .with_context(|| format!("sequence {name}"))?;
        let fps = (x.len() / 180) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let frames = pose.len() / (NUM_NODES * 9);
        let errs = truth.map(|y| {
            let (p, t) = (output_rotations(&pose, false), output_rotations(&y, false));
            let m = paper_errors(&p, &t, &skeleton, 60.0).means();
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
        if let Some(model) = root_model.filter(|_| !sensors.is_empty()) {
            let poses = aagc_eval::root::poses(model, &sensors, args.lookahead)
                .with_context(|| format!("sequence {name}"))?;
            let (mut t, mut c) = (Vec::new(), Vec::new());
            for p in &poses {
                let r = p.root.expect("a model with a root-motion head");
                t.extend(r.translation.iter().map(|&v| v as f32));
                c.extend(r.contact.map(|v| v as f32));
            }
            npz.push((
                format!("{key}.translation"),
                ArrayD::from_shape_vec(IxDyn(&[poses.len(), 3]), t)?,
            ));
            npz.push((
                format!("{key}.contact"),
                ArrayD::from_shape_vec(IxDyn(&[poses.len(), 2]), c)?,
            ));
            with_root += 1;
        }
        npz.push((
            key,
            Array4::from_shape_vec((frames, NUM_NODES, 3, 3), pose)?.into_dyn(),
        ));
    }
    if !ang.is_empty() {
        let (a, p) = (MeanStd::of(ang), MeanStd::of(pos));
        println!(
            "mean over sequences: Ang Err {:.2} ± {:.2}°, Pos Err {:.2} ± {:.2} cm",
            a.mean, a.std, p.mean, p.std
        );
    }
    if let Some(out) = out {
        write_npz(out, &npz)?;
        println!(
            "wrote {} ({} sequences{})",
            out.display(),
            npz.len() - 2 * with_root,
            if with_root > 0 {
                format!(
                    "; with `<key>.translation [T, 3]` (the root's position, world, m) and \
                     `<key>.contact [T, 2]` for {with_root}"
                )
            } else {
                String::new()
            }
        );
    }
    Ok(())
}

/// One sequence to infer, with its key in the output npz (sensor frames are empty for an npz
/// of network inputs).
struct Seq {
    key: String,
    seq: EvalSeq,
}

/// `aagc infer --stream-file`: the one sequence's frames (and truth) as a stream file.
fn write_stream_file(path: &Path, seqs: &[Seq]) -> Result<()> {
    let [Seq { seq, .. }] = seqs else {
        bail!(
            "--stream-file writes one sequence, the input holds {}: choose one with --sequence",
            seqs.len()
        );
    };
    let imu = aagc_body::imu::Imu {
        fps: 60.0,
        ori: seq.sensors.iter().map(|f| f.0).collect(),
        acc: seq.sensors.iter().map(|f| f.1).collect(),
    };
    let file = StreamFile::from_imu(&imu, seq.truth.as_deref())
        .map_err(|e| anyhow::anyhow!("sequence {}: {e}", seq.name))?;
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    file.write(path)?;
    println!(
        "wrote {} ({} frames of {}, {})",
        path.display(),
        file.frames(),
        seq.name,
        if file.truth.is_some() {
            "with ground truth"
        } else {
            "no ground truth"
        }
    );
    Ok(())
}
/// Writes the arrays into `path` atomically (temporary file in the same folder, then rename).
fn write_npz(path: &Path, arrays: &[(String, ArrayD<f32>)]) -> Result<()> {
    let result = (|| -> Result<()> {
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
        for (k, a) in arrays {
            w.add_array(k.as_str(), a)?;
        }
        aagc_body::atomic::write_atomic(path, &w.finish()?.into_inner())?;
        Ok(())
    })();
    result.with_context(|| format!("writing {}", path.display()))
}
