//! `aagc eval`: the paper's Table 1 columns on prepared datasets, and the TransPose/PIP form
//! beside them.
//!
//! A model is an exported ONNX file (run by the tract runtime) or a training run folder / a
//! `.safetensors` file (run by the trainer's fast forward: this is how the baselines, which have
//! no ONNX form, are evaluated). Every sequence with ground truth is predicted as a whole
//! (offline) or streamed frame by frame through a session (`--lookahead L`); predictions are
//! projected to SO(3) before any metric. Per DESIGN.md "Metrics": each metric is averaged over
//! a sequence's frames, then mean ± (population) std over the dataset's sequences.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use aagc_body::graph::NUM_NODES;
use aagc_body::metrics::{
    MeanStd, PaperMetrics, TransPoseMetrics, paper_errors, pose_from_nodes, transpose_metrics,
};
use aagc_body::{Body, Mat3, Skeleton};
use aagc_data::shard::{Dataset, SequenceData};
use aagc_model::reference::SeqShape;
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization};
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::{Value, json};

use crate::onnx_cmds::{SensorFrame, rotations, sensor_frames, stream};

/// Arguments of `aagc eval`.
#[derive(Args)]
pub struct EvalArgs {
    /// The model: an `aagc export` ONNX file, a training run folder, or a `.safetensors` file
    /// with its `config.json` beside it (baselines are evaluated this way).
    #[arg(long)]
    pub model: PathBuf,
    /// Prepared dataset folders (`aagc prepare`); one table row per folder.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Stream every sequence frame by frame with this lookahead (frames) instead of running it
    /// offline.
    #[arg(long)]
    pub lookahead: Option<usize>,
    /// Print one JSON object (per dataset and per sequence) instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Also print one row per sequence.
    #[arg(long)]
    pub per_sequence: bool,
    /// Worker threads (sequences are evaluated in parallel).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// A network to evaluate.
pub enum Predictor {
    /// An exported model in the tract runtime.
    Onnx(Box<Model>),
    /// Trainer parameters (a run folder or safetensors), run by `aagc_model::fast`.
    Network {
        /// The configuration.
        config: ModelConfig,
        /// The parameters.
        params: Box<Params<f32>>,
        /// The same network in the runtime, built on the first streamed sequence (AAGC-LSTM
        /// cells only; the error says why not).
        streaming: OnceLock<std::result::Result<Box<Model>, String>>,
    },
}

impl Predictor {
    /// Loads an `.onnx` file, a run folder or a `.safetensors` file.
    pub fn load(path: &Path) -> Result<Predictor> {
        if path.extension().is_some_and(|e| e == "onnx") {
            let model = Model::load(path, runtime_options())?;
            return Ok(Predictor::Onnx(Box::new(model)));
        }
        if !path.exists() {
            bail!(
                "{}: no such model (give an .onnx file, a run folder or a .safetensors file)",
                path.display()
            );
        }
        let (config, params) = aagc_train::checkpoint::load_init(path)
            .with_context(|| format!("loading the model {}", path.display()))?;
        Ok(Predictor::Network {
            config,
            params: Box::new(params),
            streaming: OnceLock::new(),
        })
    }

    /// The embedded or given ONNX bytes as a predictor.
    pub fn from_onnx_bytes(bytes: &[u8], name: &Path) -> Result<Predictor> {
        Ok(Predictor::Onnx(Box::new(Model::from_bytes(
            bytes,
            name,
            runtime_options(),
        )?)))
    }

    /// The network configuration.
    pub fn config(&self) -> &ModelConfig {
        match self {
            Predictor::Onnx(m) => &m.metadata().config,
            Predictor::Network { config, .. } => config,
        }
    }

    /// The runtime model that streams this network: the ONNX model itself, or a run's
    /// parameters exported in memory once (only AAGC-LSTM networks have an ONNX form).
    fn runtime(&self) -> Result<&Model> {
        match self {
            Predictor::Onnx(m) => Ok(m),
            Predictor::Network {
                config,
                params,
                streaming,
            } => streaming
                .get_or_init(|| {
                    let meta = ModelMetadata::new(config.clone(), json!({ "run": "in memory" }));
                    aagc_onnx::export::export(params, &meta)
                        .map_err(|e| e.to_string())
                        .and_then(|proto| {
                            Model::from_proto(&proto, Path::new("<in memory>"), runtime_options())
                                .map_err(|e| e.to_string())
                        })
                        .map(Box::new)
                })
                .as_deref()
                .map_err(|e| {
                    anyhow::anyhow!(
                        "--lookahead streams through the runtime, which `{}` (cell {}) cannot \
                         enter: {e}; evaluate it offline (leave out --lookahead)",
                        config.name,
                        config.cell
                    )
                }),
        }
    }

    /// Projected node rotations `[T, 15, 9]` of one sequence: offline from `x [T, 15, 12]`,
    /// or streamed from the sensor frames with lookahead `l`.
    pub fn predict(
        &self,
        x: &[f32],
        sensors: &[SensorFrame],
        lookahead: Option<usize>,
    ) -> Result<Vec<f32>> {
        if let Some(l) = lookahead {
            return stream(self.runtime()?, l, sensors);
        }
        let mut pose = match self {
            Predictor::Onnx(m) => m.run(x)?,
            Predictor::Network { params, .. } => {
                let frames = x.len() / (NUM_NODES * 12);
                aagc_model::fast::forward(params, x, &SeqShape::full(1, frames), None, 1)?
            }
        };
        aagc_runtime::project_so3(&mut pose);
        Ok(pose)
    }
}

fn runtime_options() -> LoadOptions {
    LoadOptions {
        kernel: Kernel::Native,
        optimization: Optimization::Optimized,
    }
}

/// One sequence to evaluate.
#[derive(Clone)]
pub struct EvalSeq {
    /// Its name.
    pub name: String,
    /// Network input `[T, 15, 12]`.
    pub x: Vec<f32>,
    /// Ground-truth node rotations `[T, 15, 9]`, when the sequence has them.
    pub truth: Option<Vec<f32>>,
    /// The six sensors per frame (for streaming).
    pub sensors: Vec<SensorFrame>,
}

impl EvalSeq {
    /// From a prepared sequence; all-zero targets (a recording without ground truth) give
    /// `truth = None`.
    pub fn from_data(name: &str, d: SequenceData) -> EvalSeq {
        let truth = d.y.iter().any(|&v| v != 0.0).then_some(d.y);
        EvalSeq {
            name: name.to_string(),
            sensors: sensor_frames(&d.imu_ori, &d.imu_acc),
            x: d.x,
            truth,
        }
    }

    /// Frames.
    pub fn frames(&self) -> usize {
        self.x.len() / (NUM_NODES * 12)
    }
}

/// The scores of one sequence.
#[derive(Clone, Debug)]
pub struct SeqScores {
    /// Sequence name.
    pub name: String,
    /// Frames.
    pub frames: usize,
    /// The paper's metrics (frame means).
    pub paper: PaperMetrics,
    /// The TransPose/PIP form.
    pub transpose: TransPoseMetrics,
    /// Frames per second of the prediction (wall clock).
    pub frames_per_s: f64,
}

/// Scores projected predictions `[T, 15, 9]` against the truth.
pub fn score(name: &str, pred: &[f32], truth: &[f32], skeleton: &Skeleton) -> SeqScores {
    let (p, t) = (rotations(pred), rotations(truth));
    let paper = paper_errors(&p, &t, skeleton, 60.0).means();
    let poses = |r: &[[Mat3; NUM_NODES]]| r.iter().map(pose_from_nodes).collect::<Vec<_>>();
    let transpose = transpose_metrics(&poses(&p), &poses(&t), skeleton, 60.0);
    SeqScores {
        name: name.to_string(),
        frames: p.len(),
        paper,
        transpose,
        frames_per_s: 0.0,
    }
}

/// Predicts and scores every sequence with ground truth; returns the scores and the names of
/// the sequences without ground truth.
pub fn evaluate(
    predictor: &Predictor,
    seqs: Vec<EvalSeq>,
    lookahead: Option<usize>,
    threads: usize,
    skeleton: &Skeleton,
) -> Result<(Vec<SeqScores>, Vec<String>)> {
    let (with, without): (Vec<EvalSeq>, Vec<EvalSeq>) =
        seqs.into_iter().partition(|s| s.truth.is_some());
    let results = aagc_model::fast::par_map(with, threads.max(1), |_, s| -> Result<SeqScores> {
        let t0 = Instant::now();
        let pred = predictor
            .predict(&s.x, &s.sensors, lookahead)
            .with_context(|| format!("sequence {}", s.name))?;
        let secs = t0.elapsed().as_secs_f64().max(1e-9);
        let truth = s.truth.as_deref().expect("partitioned on truth");
        let mut sc = score(&s.name, &pred, truth, skeleton);
        sc.frames_per_s = s.frames() as f64 / secs;
        Ok(sc)
    });
    let scores = results.into_iter().collect::<Result<Vec<_>>>()?;
    Ok((scores, without.into_iter().map(|s| s.name).collect()))
}

/// Mean ± std over sequences of every column.
#[derive(Clone, Copy, Debug)]
pub struct Summary {
    /// DIP Err, degrees.
    pub dip: MeanStd,
    /// Ang Err (15 nodes), degrees.
    pub ang: MeanStd,
    /// Pos Err (15 joints), cm.
    pub pos: MeanStd,
    /// Jerk Err, km/s³.
    pub jerk: MeanStd,
    /// SIP Err, degrees.
    pub sip: MeanStd,
    /// Angle over 24 joints, degrees.
    pub ang24: MeanStd,
    /// Position over 24 joints, cm.
    pub pos24: MeanStd,
    /// Jitter of the prediction, 100 m/s³ (TransPose's unit).
    pub jitter_100: MeanStd,
    /// Jitter of the prediction, km/s³ (PIP's unit).
    pub jitter_km: MeanStd,
}

impl Summary {
    /// Of a dataset's sequence scores.
    pub fn of(scores: &[SeqScores]) -> Summary {
        let m = |f: fn(&SeqScores) -> f64| MeanStd::of(scores.iter().map(f));
        Summary {
            dip: m(|s| s.paper.dip_err_deg),
            ang: m(|s| s.paper.ang_err_deg),
            pos: m(|s| s.paper.pos_err_cm),
            jerk: m(|s| s.paper.jerk_err_km_s3),
            sip: m(|s| s.transpose.sip_err_deg),
            ang24: m(|s| s.transpose.ang_err_deg),
            pos24: m(|s| s.transpose.pos_err_cm),
            jitter_100: m(|s| s.transpose.jitter_100m_s3),
            jitter_km: m(|s| s.transpose.jitter_km_s3),
        }
    }

    /// As JSON: `{column: {mean, std}}` with the units in the keys.
    pub fn to_json(self) -> Value {
        let ms = |v: MeanStd| json!({ "mean": v.mean, "std": v.std });
        json!({
            "dip_err_deg": ms(self.dip),
            "ang_err_deg": ms(self.ang),
            "pos_err_cm": ms(self.pos),
            "jerk_err_km_s3": ms(self.jerk),
            "transpose": {
                "sip_err_deg": ms(self.sip),
                "ang_err_24_deg": ms(self.ang24),
                "pos_err_24_cm": ms(self.pos24),
                "jitter_100m_s3": ms(self.jitter_100),
                "jitter_km_s3": ms(self.jitter_km),
            }
        })
    }
}

/// `12.34 ± 1.23`.
pub fn pm(v: MeanStd) -> String {
    if v.mean.is_nan() {
        "-".to_string()
    } else {
        format!("{:.2} ± {:.2}", v.mean, v.std)
    }
}

/// Prints the two tables (paper form, TransPose/PIP form), one row per `(label, scores)`.
pub fn print_tables(rows: &[(String, Vec<SeqScores>)]) {
    let w = rows
        .iter()
        .map(|r| r.0.chars().count())
        .max()
        .unwrap_or(8)
        .max(8);
    println!(
        "{:<w$} {:>4} {:>15} {:>15} {:>15} {:>15}",
        "", "seqs", "DIP Err (°)", "Ang Err (°)", "Pos Err (cm)", "Jerk Err (km/s³)"
    );
    for (label, scores) in rows {
        let s = Summary::of(scores);
        println!(
            "{label:<w$} {:>4} {:>15} {:>15} {:>15} {:>15}",
            scores.len(),
            pm(s.dip),
            pm(s.ang),
            pm(s.pos),
            pm(s.jerk)
        );
    }
    println!();
    println!(
        "TransPose/PIP form (24 joints, non-node joints identity local in both; jitter of the \
         prediction, TransPose reports 100 m/s³, PIP km/s³):"
    );
    println!(
        "{:<w$} {:>4} {:>15} {:>15} {:>15} {:>17} {:>15}",
        "",
        "seqs",
        "SIP Err (°)",
        "Ang Err (°)",
        "Pos Err (cm)",
        "Jitter (100m/s³)",
        "Jitter (km/s³)"
    );
    for (label, scores) in rows {
        let s = Summary::of(scores);
        println!(
            "{label:<w$} {:>4} {:>15} {:>15} {:>15} {:>17} {:>15}",
            scores.len(),
            pm(s.sip),
            pm(s.ang24),
            pm(s.pos24),
            pm(s.jitter_100),
            pm(s.jitter_km)
        );
    }
}

fn seq_json(s: &SeqScores) -> Value {
    json!({
        "name": s.name,
        "frames": s.frames,
        "dip_err_deg": s.paper.dip_err_deg,
        "ang_err_deg": s.paper.ang_err_deg,
        "pos_err_cm": s.paper.pos_err_cm,
        "jerk_err_km_s3": s.paper.jerk_err_km_s3,
        "sip_err_deg": s.transpose.sip_err_deg,
        "ang_err_24_deg": s.transpose.ang_err_deg,
        "pos_err_24_cm": s.transpose.pos_err_cm,
        "jitter_100m_s3": s.transpose.jitter_100m_s3,
        "jitter_km_s3": s.transpose.jitter_km_s3,
    })
}

/// Loads every sequence of a prepared dataset.
pub fn load_dataset(dir: &Path) -> Result<Vec<EvalSeq>> {
    let ds = Dataset::open(dir)?;
    let mut seqs = Vec::with_capacity(ds.len());
    for i in 0..ds.len() {
        let name = ds.manifest().sequences[i].name.clone();
        let d = ds
            .load(i)
            .with_context(|| format!("{}: sequence {name}", dir.display()))?;
        seqs.push(EvalSeq::from_data(&name, d));
    }
    Ok(seqs)
}

/// `aagc eval`.
pub fn run_eval(args: EvalArgs) -> Result<()> {
    let predictor = Predictor::load(&args.model)?;
    let config = predictor.config().clone();
    let mode = match args.lookahead {
        Some(l) => format!(
            "streaming, lookahead {l} frames ({:.0} ms)",
            l as f64 / 0.06
        ),
        None => "offline (whole sequences)".to_string(),
    };
    let skeleton = Skeleton::smpl(Body::Neutral);
    let mut rows = Vec::new();
    let mut json_sets = Vec::new();
    for dir in &args.data {
        let seqs = load_dataset(dir)?;
        let (scores, no_truth) =
            evaluate(&predictor, seqs, args.lookahead, args.threads, &skeleton)
                .with_context(|| format!("dataset {}", dir.display()))?;
        if !no_truth.is_empty() && !args.json {
            eprintln!(
                "{}: {} sequence(s) without ground truth not scored: {}",
                dir.display(),
                no_truth.len(),
                no_truth.join(", ")
            );
        }
        if scores.is_empty() {
            bail!(
                "{}: no sequence with ground truth to evaluate",
                dir.display()
            );
        }
        let label = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        json_sets.push(json!({
            "data": dir.display().to_string(),
            "sequences": scores.iter().map(seq_json).collect::<Vec<_>>(),
            "unscored": no_truth,
            "summary": Summary::of(&scores).to_json(),
        }));
        rows.push((label, scores));
    }
    if args.json {
        let out = json!({
            "model": args.model.display().to_string(),
            "config": config.name,
            "cell": config.cell.to_string(),
            "mode": mode,
            "lookahead": args.lookahead,
            "datasets": json_sets,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "model {} ({}, cell {}, H = {}); {mode}; mean ± std over sequences of per-sequence means, 60 Hz",
        args.model.display(),
        config.name,
        config.cell,
        config.hidden
    );
    if args.per_sequence {
        for (label, scores) in &rows {
            println!("{label}:");
            for s in scores {
                println!(
                    "  {:<40} {:>6} frames  DIP {:>6.2}°  Ang {:>6.2}°  Pos {:>6.2} cm  Jerk {:>6.3} km/s³",
                    s.name,
                    s.frames,
                    s.paper.dip_err_deg,
                    s.paper.ang_err_deg,
                    s.paper.pos_err_cm,
                    s.paper.jerk_err_km_s3
                );
            }
        }
        println!();
    }
    print_tables(&rows);
    Ok(())
}
