//! `aagc fit-root`: a root-motion head (contacts and root velocity, so the avatar walks)
//! fitted to an exported model with the network frozen, written as a new ONNX file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_data::pipeline::shard::Dataset;
use aagc_train::root_fit::{self, FitOptions, RootData};
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;

use crate::cli::progress;
use aagc_body::translation::FusionOptions;

/// The fusion thresholds `(lower, upper)` tried on validation.
const FUSION_GRID: [(f64, f64); 7] = [
    (0.2, 0.5),
    (0.3, 0.7),
    (0.4, 0.8),
    (0.5, 0.9),
    (0.6, 0.9),
    (0.7, 0.95),
    (0.8, 0.99),
];

/// Arguments of `aagc fit-root`.
#[derive(Args)]
pub struct FitRootArgs {
    /// The exported model (`aagc export` output) whose network the head reads; it is not
    /// changed (its poses stay the same).
    #[arg(long)]
    model: PathBuf,
    /// Prepared training datasets (`aagc prepare` folders with real motion: the root's track
    /// is the target).
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Prepared validation datasets (other people): the head with the lowest validation loss
    /// is kept.
    #[arg(long, required = true, num_args = 1..)]
    val: Vec<PathBuf>,
    /// The ONNX file to write: the model with the head (outputs `contact`, `root_velocity`).
    #[arg(short, long)]
    out: PathBuf,
    /// Also write the head alone (safetensors), e.g. to attach it again later.
    #[arg(long, value_name = "FILE")]
    save_head: Option<PathBuf>,
    /// Hidden units of the head.
    #[arg(long, default_value_t = 64)]
    hidden: usize,
    /// Updates.
    #[arg(long, default_value_t = 4000)]
    steps: usize,
    /// Frames per minibatch.
    #[arg(long, default_value_t = 512)]
    batch: usize,
    /// Use every n-th training frame (memory: 4 · 15 · H bytes per frame kept).
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Validation every this many updates.
    #[arg(long, default_value_t = 250)]
    val_every: usize,
    /// Learning rate (Adam).
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Weight of the velocity error (m²/s²) beside the contacts' cross-entropy.
    #[arg(long, default_value_t = 1.0)]
    velocity_weight: f64,
    /// Seed of the initialisation and the minibatches.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Threads of the network's forward pass.
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

/// Minutes of motion per licence in the datasets `dirs` (the manifest's `licence`, or
/// "unrecorded").
fn minutes_by_licence(dirs: &[PathBuf]) -> Result<BTreeMap<String, f64>> {
    let mut out = BTreeMap::new();
    for d in dirs {
        let ds = Dataset::open(d).with_context(|| format!("reading {}", d.display()))?;
        for s in &ds.manifest().sequences {
            let key = s.licence.clone().unwrap_or_else(|| "unrecorded".into());
            *out.entry(key).or_insert(0.0) += s.seconds / 60.0;
        }
    }
    Ok(out)
}

fn collect(
    params: &aagc_model::Params<f32>,
    dirs: &[PathBuf],
    stride: usize,
    threads: usize,
    what: &str,
) -> Result<RootData> {
    let paths: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
    let pb = progress(0, what);
    let data = root_fit::collect(params, &paths, stride, threads, |done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
    println!(
        "{what}: {} sequences, {:.1} min, {} frames of {} features ({:.0} MB)",
        data.sequences,
        data.seconds / 60.0,
        data.frames(),
        data.dim,
        data.features.len() as f64 * 4.0 / 1e6
    );
    Ok(data)
}

/// `aagc fit-root`.
pub fn run_fit_root(args: FitRootArgs) -> Result<()> {
    let t0 = Instant::now();
    // The read error names the file itself.
    let proto = aagc_onnx::export::read(&args.model).context("reading --model")?;
    let mut meta = aagc_onnx::export::metadata(&proto)
        .with_context(|| format!("--model {}", args.model.display()))?;
    let params = aagc_onnx::export::params(&proto)
        .with_context(|| format!("--model {}", args.model.display()))?;
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if meta.config.is_tp() {
        bail!(
            "--model {}: `{}` is a TransPose-style pipeline (three networks), which takes no \
             root-motion head; fit one on a standalone network",
            args.model.display(),
            meta.config.name
        );
    }
    let train = collect(
        &params,
        &args.data,
        args.stride,
        args.threads,
        "training features",
    )?;
    let val = collect(&params, &args.val, 1, args.threads, "validation features")?;
    let opts = FitOptions {
        hidden: args.hidden,
        steps: args.steps,
        batch: args.batch,
        velocity_weight: args.velocity_weight,
        val_every: args.val_every,
        seed: args.seed,
        adam: aagc_train::optim::AdamConfig {
            lr: args.lr,
            ..FitOptions::default().adam
        },
    };
    let pb = progress(args.steps as u64, "fitting");
    let fit_start = Instant::now();
    let (head, report) = root_fit::fit(&train, &val, &opts, |step, loss, s| {
        pb.set_position(step as u64);
        pb.set_message(format!(
            "train loss {loss:.3}, val: contact {:.1}% right, velocity RMSE {:.3} m/s",
            100.0 * s.contact_accuracy,
            s.velocity_rmse
        ));
        // `suspend`, not `println`: a hidden bar (output not a terminal) prints nothing.
        pb.suspend(|| {
            println!(
                "step {step:>6}: train loss {loss:.4} | val loss {:.4}, contact {:.1}% right, velocity RMSE {:.3} m/s (speed RMS {:.3})",
                s.loss.loss,
                100.0 * s.contact_accuracy,
                s.velocity_rmse,
                s.speed_rms
            )
        });
    })?;
    pb.finish_and_clear();
    let fit_seconds = fit_start.elapsed().as_secs_f64();
    println!(
        "kept the head of step {} (lowest validation loss {:.4}): contact {:.1}% right, velocity RMSE {:.3} m/s against a speed RMS of {:.3} m/s; {} parameters, fitted in {:.0} s",
        report.best_step,
        report.val.loss.loss,
        100.0 * report.val.contact_accuracy,
        report.val.velocity_rmse,
        report.val.speed_rms,
        aagc_model::config::group_thousands(head.param_count()),
        fit_seconds
    );
    // The fusion thresholds, chosen on validation: the network and head run once, each
    // candidate fuses the same outputs; the lowest drift per metre walked wins.
    let candidates: Vec<FusionOptions> = [false, true]
        .into_iter()
        .flat_map(|floor| {
            FUSION_GRID
                .iter()
                .map(move |&(lower, upper)| FusionOptions {
                    lower,
                    upper,
                    floor,
                })
        })
        .collect();
    let probe_meta = aagc_onnx::ModelMetadata {
        training: json!({}),
        ..meta.clone()
    };
    let probe = aagc_onnx::export::export_with_root(&params, Some(&head), &probe_meta)?;
    let probe =
        aagc_runtime::Model::from_proto(&probe, &args.out, aagc_eval::predict::runtime_options())?;
    let val_dirs: Vec<&Path> = args.val.iter().map(PathBuf::as_path).collect();
    let grid = aagc_eval::root::fusion_grid(&probe, &val_dirs, &candidates, args.threads)?;
    println!(
        "fusion on validation (the planted foot trusted from `lower`, fully from `upper`; \
         `floor`: held on a flat floor):"
    );
    let rows: Vec<(String, aagc_eval::root::RootSummary)> = candidates
        .iter()
        .zip(&grid)
        .map(|(c, g)| {
            let floor = if c.floor { ", floor" } else { "" };
            (format!("{:.2} – {:.2}{floor}", c.lower, c.upper), g.clone())
        })
        .collect();
    print!("{}", aagc_eval::root::root_table(&rows));
    let (fusion, chosen) = candidates
        .iter()
        .zip(&grid)
        .min_by(|a, b| a.1.cm_per_m.total_cmp(&b.1.cm_per_m))
        .expect("a non-empty grid");
    println!(
        "chose lower {:.2}, upper {:.2}, floor {}: {:.1} cm per m walked on validation",
        fusion.lower, fusion.upper, fusion.floor, chosen.cm_per_m
    );
    let info = json!({
        "fit": report,
        "data": args.data.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "val": args.val.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "training_minutes_by_licence": minutes_by_licence(&args.data)?,
        "frames": {"train": train.frames(), "val": val.frames(), "stride": args.stride},
        "fit_seconds": fit_seconds,
        "fusion": {
            "lower": fusion.lower,
            "upper": fusion.upper,
            "floor": fusion.floor,
            "chosen_on": "validation: lowest drift per metre walked (sum of end errors over sum of paths)",
            "validation_cm_per_m": chosen.cm_per_m,
            "validation_error_after_10s_cm": if chosen.error_after_10s_cm.is_finite() { Some(chosen.error_after_10s_cm) } else { None },
            "grid": FUSION_GRID,
            "contact_speed_m_s": aagc_body::translation::CONTACT_SPEED,
        },
    });
    if let Some(path) = &args.save_head {
        let bytes = head.to_safetensors(&info)?;
        aagc_body::atomic::write_atomic(path, &bytes)
            .with_context(|| format!("writing --save-head {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    meta.training["root"] = info;
    let out = aagc_onnx::export::export_with_root(&params, Some(&head), &meta)?;
    aagc_onnx::export::write(&args.out, &out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {} ({} with a root-motion head, {:.1} MB) in {:.0} s",
        args.out.display(),
        meta.config.name,
        size as f64 / 1e6,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
