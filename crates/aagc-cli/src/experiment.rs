//! `aagc experiment`: trains every variant (AAGC-LSTM, the baselines, the ablations) at the same
//! budget on the same data with several seeds, evaluates each on held-out datasets and prints
//! the comparison in the shape of the paper's Tables 1 and 2 ([`aagc_eval::experiment`]; an
//! interrupted experiment resumes). This module parses the arguments, draws one progress bar
//! per running run under an overall bar, and prints the tables.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_eval::experiment::{
    Experiment, ExperimentOptions, Progress, RunProgress, RunResult, Variant,
};
use anyhow::Result;
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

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
    #[arg(short, long, default_value = "runs/experiment")]
    out: PathBuf,
    /// Updates per run.
    #[arg(long, default_value_t = 1000)]
    steps: u64,
    /// Seeds (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    seeds: Vec<u64>,
    /// Variants to run (comma-separated keys; default all): aagc-lstm, flat-lstm, gcn-lstm,
    /// g-gru, gru, no-llw, no-cda, aagc-kipf-init, tp, tp-kipf-init (tp: the TransPose-style
    /// pipeline, three networks).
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
    /// Worker threads per run (default: every core, shared by the --jobs runs).
    #[arg(long)]
    threads: Option<usize>,
}

impl From<ExperimentArgs> for ExperimentOptions {
    fn from(a: ExperimentArgs) -> Self {
        ExperimentOptions {
            data: a.data,
            val: a.val,
            test: a.test,
            out: a.out,
            steps: a.steps,
            seeds: a.seeds,
            variants: a.variants,
            batch: a.batch,
            window: a.window,
            jobs: a.jobs,
            threads: a
                .threads
                .unwrap_or_else(|| (crate::cli::threads_or_all(None) / a.jobs.max(1)).max(1)),
        }
    }
}

/// The bars: one per running run, inserted above the overall bar.
struct Bars {
    multi: MultiProgress,
    overall: ProgressBar,
}

/// One run's bar.
struct RunBar(ProgressBar);

impl RunProgress for RunBar {
    fn step(&mut self, step: u64, loss: f64) {
        self.0.set_position(step);
        self.0.set_message(format!("loss {loss:.4}"));
    }
}

impl Progress for Bars {
    type Run = RunBar;

    fn run_started(&self, variant: &Variant, seed: u64, steps: u64) -> RunBar {
        let bar = self
            .multi
            .insert_before(&self.overall, ProgressBar::new(steps));
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix:>18} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}",
            )
            .expect("valid template"),
        );
        bar.set_prefix(format!("{} s{seed}", variant.key));
        RunBar(bar)
    }

    fn run_finished(&self, run: RunBar, variant: &Variant, seed: u64, r: Option<&RunResult>) {
        run.0.finish_and_clear();
        let Some(r) = r else { return };
        self.overall.inc(1);
        self.multi.suspend(|| {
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
    }
}

fn short(p: &str) -> String {
    Path::new(p)
        .file_name()
        .map_or_else(|| p.to_string(), |n| n.to_string_lossy().into_owned())
}

/// `aagc experiment`.
pub fn run_experiment(args: ExperimentArgs) -> Result<()> {
    let started = Instant::now();
    let exp = Experiment::load(args.into())?;
    println!("{}", exp.summary());
    let multi = MultiProgress::new();
    let overall = multi.add(ProgressBar::new(exp.jobs().len() as u64));
    overall.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} runs")
            .expect("valid template"),
    );
    overall.set_prefix("experiment");
    let bars = Bars { multi, overall };
    let results = exp.run(&bars);
    bars.overall.finish_and_clear();
    let results = results?;
    println!("{}", exp.tables(&results));
    let command = std::env::args().skip(2).collect::<Vec<_>>().join(" ");
    let (md, json) = exp.write_results(&results, &command, started.elapsed().as_secs_f64())?;
    println!("wrote {} and {}", md.display(), json.display());
    Ok(())
}
