//! `aagc bench`: the library's performance figures, all measured in this run, as one table
//! (the suites and the harness are [`aagc_eval::bench`]; `cargo bench -p aagc-eval` runs the
//! same with finer-grained rows). This module parses the arguments, prints the progress lines
//! on stderr and the table on stdout, and writes the optional JSON.

use std::path::{Path, PathBuf};

use aagc_eval::bench::soak::{SoakOptions, soak};
use aagc_eval::bench::{BenchOptions, run};
use aagc_runtime::{LoadOptions, Model};
use anyhow::Result;
use clap::Args;

use crate::cli::write_json;

/// Arguments of `aagc bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Shrink every measurement (a few frames and one run each; seconds in total): for tests,
    /// the figures are not meaningful.
    #[arg(long)]
    quick: bool,
    /// Also write every figure as JSON to FILE (nothing else is written); `-` prints it to
    /// stdout instead of the table.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Worker threads of the second training row (default: every core).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    threads: Option<u64>,
    /// Bench this exported model (streaming and offline rows) instead of untrained `small`
    /// and `paper`; repeatable. The training rows always use the presets.
    #[arg(long = "model", value_name = "M.onnx")]
    models: Vec<PathBuf>,
    /// Instead of the table: stream sessions for MINUTES with resets and calibrations, and
    /// report the resident set, push latency and a bitwise repeat check per interval (the
    /// model: the first --model, else the shipped models/aagc-medium.onnx).
    #[arg(long, value_name = "MINUTES")]
    soak: Option<f64>,
    /// Sessions streamed side by side in --soak.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..=1024))]
    sessions: u64,
    /// Seconds between two report lines of --soak.
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    interval: f64,
}

/// `aagc bench --soak`.
fn run_soak(args: &BenchArgs, minutes: f64) -> Result<()> {
    if !(args.interval.is_finite() && args.interval > 0.0) {
        anyhow::bail!(
            "--interval must be a positive number of seconds, got {}",
            args.interval
        );
    }
    let (model, name) = match args.models.first() {
        Some(p) => (
            Model::load(p, LoadOptions::default())?,
            p.display().to_string(),
        ),
        None => (
            Model::from_bytes(
                crate::demo::SHIPPED_MODEL,
                Path::new("models/aagc-medium.onnx"),
                LoadOptions::default(),
            )?,
            "models/aagc-medium.onnx (built in)".to_string(),
        ),
    };
    let options = SoakOptions {
        minutes,
        model: args.models.first().cloned(),
        sessions: args.sessions as usize,
        interval_s: args.interval,
        ..SoakOptions::default()
    };
    eprintln!(
        "soak: {} session(s) of {name}, lookahead {}, a {}-frame clip per round, {minutes} min",
        options.sessions, options.lookahead, options.clip_frames
    );
    let report = soak(&options, &model, &name, &mut |s| println!("{s}"))?;
    let (first, last) = report.rss_first_last_mb;
    println!(
        "soak: {} rounds, {} not bitwise identical to their reference; RSS {first:.1} MB at the \
         first report, {last:.1} MB at the last",
        report.rounds, report.mismatched_rounds
    );
    if let Some(path) = &args.json {
        write_json(path, &report.json, "soak")?;
    }
    if report.mismatched_rounds > 0 {
        anyhow::bail!(
            "{} round(s) differed from their reference: a reset did not restore the session",
            report.mismatched_rounds
        );
    }
    Ok(())
}

/// `aagc bench`.
pub fn run_bench(args: BenchArgs) -> Result<()> {
    if let Some(minutes) = args.soak {
        return run_soak(&args, minutes);
    }
    let options = BenchOptions {
        quick: args.quick,
        threads: args.threads.map(|t| t as usize),
        models: args.models,
        detail: false,
        title: "aagc bench".to_string(),
    };
    let report = run(&options, &mut |item| eprintln!("{item}"))?;
    let to_stdout = args.json.as_deref() == Some(Path::new("-"));
    if !to_stdout {
        print!("{}", report.table);
    }
    if let Some(path) = &args.json {
        write_json(path, &report.json, "bench")?;
    }
    Ok(())
}
