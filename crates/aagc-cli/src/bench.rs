//! `aagc bench`: the library's performance figures, all measured in this run, as one table
//! (the suites and the harness are [`aagc_eval::bench`]; `cargo bench -p aagc-eval` runs the
//! same with finer-grained rows). This module parses the arguments, prints the progress lines
//! on stderr and the table on stdout, and writes the optional JSON.

use std::path::PathBuf;

use aagc_eval::bench::{BenchOptions, run};
use anyhow::{Context, Result};
use clap::Args;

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

/// `aagc bench`.
pub fn run_bench(args: BenchArgs) -> Result<()> {
    let options = BenchOptions {
        quick: args.quick,
        threads: args.threads.map(|t| t as usize),
        models: args.models,
        detail: false,
        title: "aagc bench".to_string(),
    };
    let report = run(&options, &mut |item| eprintln!("{item}"))?;
    print!("{}", report.table);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.json)?;
        aagc_body::atomic::write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("bench: wrote {}", path.display());
    }
    Ok(())
}
