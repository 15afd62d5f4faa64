//! `aagc eval`: the paper's Table 1 columns on prepared datasets, and the TransPose/PIP form
//! beside them. Parses the arguments, runs [`aagc_eval::evaluate`] per dataset, prints the
//! tables ([`aagc_eval::score::format_tables`]) or one JSON object.

use std::path::{Path, PathBuf};

use aagc_body::{Body, Skeleton};
use aagc_data::perturb::SensorNoise;
use aagc_eval::evaluate::{evaluate, load_dataset, perturb_all, source_label};
use aagc_eval::{Predictor, Summary};
use aagc_model::packed::Precision;
use aagc_runtime::LoadOptions;
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;

use crate::cli::{streaming_mode, threads_or_all, write_json};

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
    /// Also write every figure (per dataset and per sequence) as one JSON object to FILE; `-`
    /// prints it to stdout instead of the tables.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also print one row per sequence.
    #[arg(long)]
    pub per_sequence: bool,
    /// Worker threads (sequences are evaluated in parallel; default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Evaluate on sensor data with real-sensor errors (`aagc_data::perturb`, the same model as
    /// `aagc train --perturb`): the default standard deviations times SCALE, one fixed draw per
    /// sequence (seed `--perturb-seed` + sequence index). 0: clean.
    #[arg(long, value_name = "SCALE", default_value_t = 0.0)]
    pub perturb: f64,
    /// Seed of the first sequence's sensor errors (with `--perturb`).
    #[arg(long, default_value_t = 1000)]
    pub perturb_seed: u64,
    /// One table row per source collection of each dataset (`CMU ASF/AMC`, `CMU DAZ BVH`,
    /// `AIST++`, `Bandai-Namco`, `older clips`, …: from the manifest's source paths, see
    /// `aagc_eval::evaluate::source_label`) instead of one per dataset folder.
    #[arg(long)]
    pub by_source: bool,
    /// How an exported model's recurrent weights are stored while it runs: `f32` (as trained)
    /// or `bf16` (half the bytes, f32 arithmetic; faster where the weights do not fit the
    /// cache, with a small error: compare the two tables). `.onnx` models only.
    #[arg(long, default_value = "f32", value_parser = crate::cli::parse_precision)]
    pub precision: Precision,
}

/// `aagc eval`.
pub fn run_eval(args: EvalArgs) -> Result<()> {
    let predictor = Predictor::load_with(
        &args.model,
        LoadOptions {
            precision: args.precision,
            ..aagc_eval::predict::runtime_options()
        },
    )?;
    let config = predictor.config().clone();
    let mode = match args.lookahead {
        Some(l) => streaming_mode(l),
        None => "offline (whole sequences)".to_string(),
    };
    let mode = match args.precision {
        Precision::F32 => mode,
        p => format!("{mode}; {} weights", p.name()),
    };
    if !(args.perturb.is_finite() && args.perturb >= 0.0) {
        bail!("--perturb must be a number ≥ 0, got {}", args.perturb);
    }
    let noise = (args.perturb > 0.0).then(|| SensorNoise::default().scaled(args.perturb));
    let mode = match &noise {
        Some(_) => format!(
            "{mode}; sensor errors ×{} (seed {})",
            args.perturb, args.perturb_seed
        ),
        None => mode,
    };
    let skeleton = Skeleton::smpl(Body::Neutral);
    let threads = threads_or_all(args.threads);
    let json_to_stdout = args.json.as_deref() == Some(Path::new("-"));
    let mut rows = Vec::new();
    let mut json_sets = Vec::new();
    let root_model = match &predictor {
        aagc_eval::Predictor::Onnx(m) if m.root_head().is_some() => Some(m),
        _ => None,
    };
    let mut root_rows = Vec::new();
    let mut root_json = Vec::new();
    for dir in args.data.iter().filter(|_| root_model.is_some()) {
        let model = root_model.expect("filtered");
        let scores = aagc_eval::root::evaluate_root(model, dir, args.lookahead, threads)
            .with_context(|| format!("root translation on {}", dir.display()))?;
        let label = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let mut groups: Vec<(String, Vec<aagc_eval::root::RootScores>)> =
            vec![(label.clone(), scores.clone())];
        if args.by_source {
            for s in &scores {
                let g = format!("{label}: {}", s.source);
                match groups.iter_mut().skip(1).find(|(k, _)| *k == g) {
                    Some((_, v)) => v.push(s.clone()),
                    None => groups.push((g, vec![s.clone()])),
                }
            }
        }
        for (g, sc) in groups {
            let summary = aagc_eval::root::RootSummary::of(&sc);
            root_json.push(json!({"data": g, "summary": summary, "sequences": sc}));
            root_rows.push((g, summary));
        }
    }
    for dir in &args.data {
        let mut seqs = load_dataset(dir)?;
        if let Some(noise) = &noise {
            seqs = perturb_all(seqs, noise, args.perturb_seed);
        }
        let (scores, no_truth) = evaluate(&predictor, seqs, args.lookahead, threads, &skeleton)
            .with_context(|| format!("dataset {}", dir.display()))?;
        if !no_truth.is_empty() && !json_to_stdout {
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
        if args.by_source {
            let ds = aagc_data::pipeline::shard::Dataset::open(dir)?;
            let src: std::collections::HashMap<&str, String> = ds
                .manifest()
                .sequences
                .iter()
                .map(|m| (m.name.as_str(), source_label(&m.source)))
                .collect();
            let mut groups: Vec<(String, Vec<_>)> = Vec::new();
            for s in &scores {
                let g = src
                    .get(s.name.as_str())
                    .cloned()
                    .unwrap_or_else(|| "other".into());
                match groups.iter_mut().find(|(k, _)| *k == g) {
                    Some((_, v)) => v.push(s.clone()),
                    None => groups.push((g, vec![s.clone()])),
                }
            }
            for (g, sc) in &groups {
                json_sets.push(json!({
                    "data": dir.display().to_string(),
                    "source": g,
                    "sequences": sc.iter().map(|s| s.to_json()).collect::<Vec<_>>(),
                    "summary": Summary::of(sc).to_json(),
                }));
            }
            rows.extend(
                groups
                    .into_iter()
                    .map(|(g, sc)| (format!("{label}: {g}"), sc)),
            );
            continue;
        }
        json_sets.push(json!({
            "data": dir.display().to_string(),
            "sequences": scores.iter().map(|s| s.to_json()).collect::<Vec<_>>(),
            "unscored": no_truth,
            "summary": Summary::of(&scores).to_json(),
        }));
        rows.push((label, scores));
    }
    let out = json!({
        "model": args.model.display().to_string(),
        "config": config.name,
        "cell": config.cell.to_string(),
        "mode": mode,
        "lookahead": args.lookahead,
        "perturb": args.perturb,
        "perturb_seed": args.perturb_seed,
        "datasets": json_sets,
        "root": root_json,
    });
    if json_to_stdout {
        write_json(Path::new("-"), &out, "eval")?;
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
    print!("{}", aagc_eval::score::format_tables(&rows));
    if !root_rows.is_empty() {
        println!(
            "\nroot translation (the model's root-motion head fused with the planted foot, \
             against each sequence's pelvis track; both start at the origin):"
        );
        print!("{}", aagc_eval::root::root_table(&root_rows));
    }
    if let Some(path) = &args.json {
        write_json(path, &out, "eval")?;
    }
    Ok(())
}
