//! `aagc experiment`: trains every variant (AAGC-LSTM, the baselines, the ablations) at the same
//! budget on the same data with several seeds, evaluates each on held-out datasets and prints
//! the comparison in the shape of the paper's Tables 1 and 2.
//!
//! Every run is an ordinary `aagc train` run folder under `OUT/<variant>/seed<k>/`; a finished
//! run leaves `eval.json` there, so an interrupted experiment continues where it stopped
//! (finished runs are skipped, unfinished ones resume from their newest checkpoint). Cells of
//! the tables are mean ± std over seeds of the per-seed value, which is itself the mean over the
//! dataset's sequences of the per-sequence frame means (`aagc eval`). The tables go to stdout
//! and, with everything else, to `OUT/results.md` and `OUT/results.json`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use aagc_body::metrics::MeanStd;
use aagc_body::{Body, Skeleton};
use aagc_model::ModelConfig;
use aagc_model::config::AdjacencyInit;
use aagc_train::train::{Event, TrainOptions, train};
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::eval::{Predictor, SeqScores, Summary, evaluate, load_dataset, pm};

/// One trained variant of the comparison.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Variant {
    /// Folder name and `--variants` key.
    pub key: &'static str,
    /// Row label in the tables.
    pub label: &'static str,
    /// Network preset.
    pub preset: &'static str,
    /// Longitudinal loss weighting.
    pub llw: bool,
    /// Contralateral data augmentation.
    pub cda: bool,
    /// Which table: 1 (cells) or 2 (ablations); the full model is in both.
    pub tables: &'static [u8],
    /// The adjacency initialisation, when not the preset's.
    pub adjacency: Option<AdjacencyInit>,
}

/// The variants, in table order.
pub const VARIANTS: [Variant; 7] = [
    Variant {
        key: "aagc-lstm",
        label: "AAGC-LSTM (ours)",
        preset: "small",
        llw: true,
        cda: true,
        tables: &[1, 2],
        adjacency: None,
    },
    Variant {
        key: "flat-lstm",
        label: "flat BiLSTM (DIP-style)",
        preset: "flat-lstm",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "gcn-lstm",
        label: "GCN-LSTM (fixed Kipf A)",
        preset: "gcn-lstm",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "g-gru",
        label: "G-GRU-style",
        preset: "g-gru",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "no-llw",
        label: "AAGC-LSTM without LLW",
        preset: "small",
        llw: false,
        cda: true,
        tables: &[2],
        adjacency: None,
    },
    Variant {
        key: "no-cda",
        label: "AAGC-LSTM without CDA",
        preset: "small",
        llw: true,
        cda: false,
        tables: &[2],
        adjacency: None,
    },
    Variant {
        key: "aagc-kipf-init",
        label: "AAGC-LSTM, A initialised as Kipf Â (diagnostic)",
        preset: "small",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: Some(AdjacencyInit::Kipf),
    },
];

/// Arguments of `aagc experiment`.
#[derive(Args)]
pub struct ExperimentArgs {
    /// Training dataset folders (the same for every variant).
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Validation dataset folders (monitoring only: the final parameters are evaluated).
    #[arg(long, num_args = 1..)]
    val: Vec<PathBuf>,
    /// Held-out evaluation dataset folders; one column group per folder.
    #[arg(long, required = true, num_args = 1..)]
    test: Vec<PathBuf>,
    /// Experiment folder (run folders, results.md, results.json).
    #[arg(long, default_value = "runs/experiment")]
    out: PathBuf,
    /// Updates per run.
    #[arg(long, default_value_t = 1000)]
    steps: u64,
    /// Seeds (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    seeds: Vec<u64>,
    /// Variants to run (comma-separated keys; default all): aagc-lstm, flat-lstm, gcn-lstm,
    /// g-gru, no-llw, no-cda, aagc-kipf-init.
    #[arg(long, value_delimiter = ',')]
    variants: Vec<String>,
    /// Windows per batch.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Frames per window.
    #[arg(long, default_value_t = 128)]
    window: usize,
    /// Runs trained at the same time.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Worker threads per run.
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

/// What a finished run leaves in `eval.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct RunResult {
    variant: String,
    seed: u64,
    steps: u64,
    params: usize,
    trainable: usize,
    train_seconds: f64,
    /// Per test dataset: (folder, per-sequence scores as `aagc eval --json` writes them,
    /// the summary).
    datasets: Vec<DatasetResult>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct DatasetResult {
    data: String,
    sequences: usize,
    dip_err_deg: f64,
    ang_err_deg: f64,
    pos_err_cm: f64,
    jerk_err_km_s3: f64,
}

impl DatasetResult {
    fn of(data: &Path, scores: &[SeqScores]) -> Self {
        let s = Summary::of(scores);
        DatasetResult {
            data: data.display().to_string(),
            sequences: scores.len(),
            dip_err_deg: s.dip.mean,
            ang_err_deg: s.ang.mean,
            pos_err_cm: s.pos.mean,
            jerk_err_km_s3: s.jerk.mean,
        }
    }
}

fn selected(keys: &[String]) -> Result<Vec<Variant>> {
    if keys.is_empty() {
        return Ok(VARIANTS.to_vec());
    }
    keys.iter()
        .map(|k| {
            VARIANTS
                .iter()
                .find(|v| v.key == k)
                .cloned()
                .with_context(|| {
                    format!(
                        "--variants: unknown variant `{k}`; known: {}",
                        VARIANTS.map(|v| v.key).join(", ")
                    )
                })
        })
        .collect()
}

/// `aagc experiment`.
pub fn run_experiment(args: ExperimentArgs) -> Result<()> {
    let started = Instant::now();
    let variants = selected(&args.variants)?;
    if args.seeds.is_empty() {
        bail!("--seeds: give at least one seed");
    }
    let train_seqs = aagc_train::batch::load_sequences(&args.data)?;
    let val_seqs = aagc_train::batch::load_sequences(&args.val)?;
    let mut tests = Vec::new();
    for t in &args.test {
        tests.push((t.clone(), load_dataset(t)?));
    }
    let frames: usize = train_seqs.iter().map(|s| s.frames).sum();
    println!(
        "experiment in {}: {} variant(s) × {} seed(s), {} steps each (batch {} × {} frames), \
         training on {} sequences ({:.1} min), testing on {}",
        args.out.display(),
        variants.len(),
        args.seeds.len(),
        args.steps,
        args.batch,
        args.window,
        train_seqs.len(),
        frames as f64 / 3600.0,
        args.test
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let jobs: Vec<(Variant, u64)> = variants
        .iter()
        .flat_map(|v| args.seeds.iter().map(move |&s| (v.clone(), s)))
        .collect();
    let multi = MultiProgress::new();
    let overall = multi.add(ProgressBar::new(jobs.len() as u64));
    overall.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} runs")
            .expect("valid template"),
    );
    overall.set_prefix("experiment");
    let queue = Mutex::new(jobs.into_iter());
    let results: Mutex<Vec<RunResult>> = Mutex::new(Vec::new());
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let skeleton = Skeleton::smpl(Body::Neutral);
    std::thread::scope(|scope| {
        for _ in 0..args.jobs.max(1) {
            scope.spawn(|| {
                loop {
                    if failure.lock().expect("lock").is_some() {
                        return;
                    }
                    let Some((variant, seed)) = queue.lock().expect("lock").next() else {
                        return;
                    };
                    let bar = multi.insert_before(&overall, ProgressBar::new(args.steps));
                    bar.set_style(
                        ProgressStyle::with_template(
                            "{prefix:>18} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}",
                        )
                        .expect("valid template"),
                    );
                    bar.set_prefix(format!("{} s{seed}", variant.key));
                    let r = one_run(
                        &args,
                        &variant,
                        seed,
                        (&train_seqs, &val_seqs),
                        &tests,
                        &skeleton,
                        &bar,
                    );
                    bar.finish_and_clear();
                    match r {
                        Ok(r) => {
                            overall.inc(1);
                            multi.suspend(|| {
                                eprintln!(
                                    "{} seed {seed}: {:.0} s; {}",
                                    variant.key,
                                    r.train_seconds,
                                    r.datasets
                                        .iter()
                                        .map(|d| format!(
                                            "{}: Ang {:.2}° Pos {:.2} cm",
                                            short(&d.data),
                                            d.ang_err_deg,
                                            d.pos_err_cm
                                        ))
                                        .collect::<Vec<_>>()
                                        .join("; ")
                                )
                            });
                            results.lock().expect("lock").push(r);
                        }
                        Err(e) => {
                            *failure.lock().expect("lock") =
                                Some(e.context(format!("variant {} seed {seed}", variant.key)));
                        }
                    }
                }
            });
        }
    });
    overall.finish_and_clear();
    if let Some(e) = failure.into_inner().expect("lock") {
        return Err(e);
    }
    let results = results.into_inner().expect("lock");
    let md = tables(&args, &variants, &results);
    println!("{md}");
    let header = format!(
        "# `aagc experiment` results\n\nCommand: `aagc experiment {}`\n\nWall time {:.1} min.\n\n",
        std::env::args().skip(2).collect::<Vec<_>>().join(" "),
        started.elapsed().as_secs_f64() / 60.0
    );
    aagc_model::params::write_atomic(
        &args.out.join("results.md"),
        format!("{header}{md}").as_bytes(),
    )?;
    aagc_model::params::write_atomic(
        &args.out.join("results.json"),
        serde_json::to_string_pretty(&json!({ "runs": results }))?.as_bytes(),
    )?;
    println!(
        "wrote {} and {}",
        args.out.join("results.md").display(),
        args.out.join("results.json").display()
    );
    Ok(())
}

fn short(p: &str) -> String {
    Path::new(p)
        .file_name()
        .map_or_else(|| p.to_string(), |n| n.to_string_lossy().into_owned())
}

/// Trains (or resumes, or skips) one run and evaluates it.
fn one_run(
    args: &ExperimentArgs,
    variant: &Variant,
    seed: u64,
    data: (
        &[aagc_train::batch::Sequence],
        &[aagc_train::batch::Sequence],
    ),
    tests: &[(PathBuf, Vec<crate::eval::EvalSeq>)],
    skeleton: &Skeleton,
    bar: &ProgressBar,
) -> Result<RunResult> {
    let dir = args.out.join(variant.key).join(format!("seed{seed}"));
    let done = dir.join("eval.json");
    if let Ok(text) = std::fs::read_to_string(&done)
        && let Ok(r) = serde_json::from_str::<RunResult>(&text)
        && r.steps == args.steps
        && r.datasets.len() == tests.len()
    {
        return Ok(r);
    }
    let mut config = ModelConfig::preset(variant.preset)?;
    if let Some(a) = variant.adjacency {
        config.adjacency = a;
    }
    let options = TrainOptions {
        steps: args.steps,
        batch: args.batch,
        window: args.window,
        seed,
        threads: args.threads,
        val_every: (args.steps / 4).max(1),
        checkpoint_every: (args.steps / 4).max(1),
        log_every: 10,
        cda: variant.cda,
        llw: variant.llw,
        ..TrainOptions::default()
    };
    let resume =
        dir.join("checkpoints").is_dir() && aagc_train::checkpoint::load_latest(&dir).is_ok();
    let t0 = Instant::now();
    let mut on_event = |e: Event| {
        if let Event::Step { log, .. } = e {
            bar.set_position(log.step);
            bar.set_message(format!("loss {:.4}", log.loss));
        }
    };
    train(
        &dir,
        &config,
        &options,
        (&args.data, data.0),
        (&args.val, data.1),
        resume,
        &mut on_event,
    )
    .with_context(|| format!("training {}", dir.display()))?;
    let train_seconds = t0.elapsed().as_secs_f64();
    let predictor = Predictor::load(&dir)?;
    let mut datasets = Vec::new();
    for (path, seqs) in tests {
        let (scores, _) = evaluate(&predictor, seqs.clone(), None, args.threads, skeleton)?;
        datasets.push(DatasetResult::of(path, &scores));
    }
    let r = RunResult {
        variant: variant.key.to_string(),
        seed,
        steps: args.steps,
        params: config.param_count(),
        trainable: config.trainable_count(),
        train_seconds,
        datasets,
    };
    aagc_model::params::write_atomic(&done, serde_json::to_string_pretty(&r)?.as_bytes())?;
    Ok(r)
}

/// The Markdown tables: Table 1 (cells) and Table 2 (ablations), one column group per test
/// dataset.
fn tables(args: &ExperimentArgs, variants: &[Variant], results: &[RunResult]) -> String {
    let mut md = String::new();
    for (table, title) in [
        (
            1u8,
            "Table 1 shape: recurrent cells (same data, steps and seeds)",
        ),
        (2u8, "Table 2 shape: ablations of the standalone network"),
    ] {
        let rows: Vec<&Variant> = variants
            .iter()
            .filter(|v| v.tables.contains(&table))
            .collect();
        if rows.is_empty() {
            continue;
        }
        md.push_str(&format!("### {title}\n\n"));
        for test in &args.test {
            let data = test.display().to_string();
            md.push_str(&format!(
                "Test data `{data}`; mean ± std over seeds {:?}, {} steps each:\n\n",
                args.seeds, args.steps
            ));
            md.push_str(
                "| variant | trainable params | DIP Err (°) | Ang Err (°) | Pos Err (cm) | Jerk Err (km/s³) | train s/run |\n|---|---:|---:|---:|---:|---:|---:|\n",
            );
            for v in &rows {
                let runs: Vec<&RunResult> = results.iter().filter(|r| r.variant == v.key).collect();
                let col = |f: fn(&DatasetResult) -> f64| {
                    pm(MeanStd::of(runs.iter().filter_map(|r| {
                        r.datasets.iter().find(|d| d.data == data).map(f)
                    })))
                };
                let trainable = runs.first().map_or(0, |r| r.trainable);
                let secs = MeanStd::of(runs.iter().map(|r| r.train_seconds)).mean;
                md.push_str(&format!(
                    "| {} ({} seeds) | {} | {} | {} | {} | {} | {:.0} |\n",
                    v.label,
                    runs.len(),
                    aagc_model::config::group_thousands(trainable),
                    col(|d| d.dip_err_deg),
                    col(|d| d.ang_err_deg),
                    col(|d| d.pos_err_cm),
                    col(|d| d.jerk_err_km_s3),
                    secs
                ));
            }
            md.push('\n');
        }
    }
    md
}
