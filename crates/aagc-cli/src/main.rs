//! `aagc`: the command-line front end of libaagc — full-body pose from six IMUs with the
//! AAGC-LSTM network, from data to deployment.
//!
//! Data: `aagc prepare` turns motion capture and IMU datasets into training shards, `aagc synth`
//! writes procedural motion in the same format, `aagc stats` compares per-joint angle ranges.
//! Network: `aagc info` (layer table), `aagc train`, `aagc export` (ONNX), `aagc infer`.
//! Evaluation: `aagc eval`, `aagc experiment` (every variant, several seeds), `aagc render`
//! (GIF and PNG), `aagc demo` (the shipped model), `aagc bench`. Run `aagc --help` for the
//! options.
//!
//! Each subcommand module parses its arguments, calls the library crates (evaluation,
//! experiments and benchmarks live in `aagc-eval`) and prints; the modules share only
//! [`cli`], never each other.

mod bench;
mod cli;
mod demo;
mod eval;
mod experiment;
mod fit_root;
mod onnx_cmds;
mod render;

use aagc_body::Body;
use aagc_body::sensors::SENSOR_LABELS;
use aagc_data::UpAxis;
use aagc_data::pipeline::gate::{GateOptions, GateReport};
use aagc_data::pipeline::jointmap;
use aagc_data::pipeline::sequence::Prepared;
use aagc_data::pipeline::shard::{Dataset, DatasetWriter, Manifest};
use aagc_data::prepare::{self, PrepareOptions};
use aagc_data::procedural::{self, ProceduralOptions};
use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use cli::progress;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "aagc",
    version,
    about = "Full-body pose from six IMUs (AAGC-LSTM): prepare data, check a recording, train, \
             export to ONNX, infer, evaluate, compare variants, render, benchmark",
    after_help = "Commands are listed in workflow order. Your own sensors: docs/hardware.md; the \
                  C, C++, Python and C# library: bindings/README.md."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time streaming, offline inference (against onnxruntime when found) and training
    /// steps, and print one table of the figures with peak memory (nothing is written but an
    /// optional --json FILE). About a minute in a release build.
    #[command(display_order = 14)]
    Bench(bench::BenchArgs),
    /// Write a trained network (a run folder of `aagc train`) as one ONNX file that
    /// onnxruntime and libaagc's runtime both load.
    #[command(display_order = 6)]
    Export(onnx_cmds::ExportArgs),
    /// Give an exported model a root-motion head (foot contacts and root velocity, fused into
    /// the root's translation so the avatar walks), fitted on prepared real motion with the
    /// network frozen (its poses do not change); writes a new ONNX file.
    #[command(name = "fit-root", display_order = 7)]
    FitRoot(fit_root::FitRootArgs),
    /// The paper's Table 1 columns (DIP, Ang, Pos, Jerk Err; mean ± std over sequences) per
    /// prepared dataset, and the TransPose/PIP form beside them, for an ONNX model or a run.
    #[command(display_order = 10)]
    Eval(eval::EvalArgs),
    /// Run the shipped model through a streaming session on built-in procedural test motion
    /// (and the held-out real clips of ../shared/data when present); print the metrics and
    /// write demo.gif and demo.png.
    #[command(display_order = 13)]
    Demo(demo::DemoArgs),
    /// Train every variant (AAGC-LSTM, flat BiLSTM, GCN-LSTM, G-GRU, graph GRU, without LLW,
    /// without CDA, the TransPose-style pipeline) at the same budget with several seeds, evaluate on held-out data and print
    /// the comparison in the shape of the paper's Tables 1 and 2 (resumable).
    #[command(display_order = 11)]
    Experiment(experiment::ExperimentArgs),
    /// Run an exported model on prepared sequences, a recording folder (ori.npy + acc.npy) or
    /// an npz of network inputs, offline or streamed; print the errors where the truth is known,
    /// write the predicted node rotations (projected to SO(3)) as npz (with a root-motion head
    /// also each sequence's translation and contacts) and the sensor frames as
    /// a stream file for the examples and bindings.
    #[command(display_order = 9)]
    Infer(onnx_cmds::InferArgs),
    /// Draw one sequence as an animated GIF and a PNG contact sheet: ground truth beside the
    /// prediction of an exported model (front and side views, per-frame Ang/Pos Err), or the
    /// prediction alone for a recording folder (ori.npy + acc.npy).
    #[command(display_order = 12)]
    Render(render::RenderArgs),
    /// Turn motion files (BVH, CMU ASF/AMC, AMASS/AIST++ npz) into training shards with virtual
    /// IMUs, and real IMU datasets (DIP-IMU, TotalCapture as DIP distributes it, DIP's network
    /// and synthetic files) into shards with their measured sensor data.
    ///
    /// INPUT may be files or folders (searched recursively). Without INPUT, one minute of
    /// built-in procedural motion (seed 1) is prepared. Pickles are read by a safe reader that
    /// never executes them. Exit status: 0 when every file was prepared, 2 when some failed
    /// (the others are written), 1 when nothing could be written.
    #[command(display_order = 0)]
    Prepare {
        /// Motion files or folders.
        inputs: Vec<PathBuf>,
        /// Output folder for `manifest.json` and the shards.
        #[arg(short, long, default_value = "prepared")]
        out: PathBuf,
        /// A JSON joint map for BVH namings that are not built in (tried before the built-in ones).
        #[arg(long = "joint-map", value_name = "FILE")]
        joint_maps: Vec<PathBuf>,
        /// SMPL mean shape the motion is put on.
        #[arg(long, default_value = "neutral")]
        body: BodyArg,
        /// Length unit of BVH/ASF files: m, cm, mm, inch, cmu, or metres per unit as a number.
        /// Default: the joint map's unit, else detected from the skeleton's height.
        #[arg(long, value_parser = parse_unit)]
        unit: Option<f64>,
        /// Up axis of BVH files (default: the joint map's, else detected).
        #[arg(long)]
        up: Option<UpArg>,
        /// Acceleration smoothing n of the virtual IMUs (frames).
        #[arg(long, default_value_t = aagc_body::imu::DEFAULT_SMOOTHING)]
        smoothing: usize,
        /// Reader for .npz / .pkl files: amass, dip-nn, dip-imu, dip-synthetic, totalcapture
        /// (default: told from the file's keys).
        #[arg(long, value_parser = parse_format)]
        format: Option<prepare::Format>,
        /// SMPL model file (.npz, or the original .pkl read safely): AMASS/AIST++ motions get
        /// the file's betas and sensors on mesh vertices (TransPose's vertex ids).
        #[arg(long = "smpl-model", value_name = "FILE")]
        smpl_model: Option<PathBuf>,
        /// Keep only this built-in split: train, validation or test. The motion capture of
        /// ../shared/data is split by subject in crates/aagc-data/splits/real-v1.json; DIP-IMU
        /// s_09, s_10 and TotalCapture subjects 4, 5 are test, their other sequences 70/30
        /// train/validation (docs/datasets.md); any other motion file is train.
        #[arg(long, value_parser = parse_split)]
        split: Option<aagc_data::pipeline::sequence::Split>,
        /// Leave out data whose licence forbids commercial use (the Bandai-Namco set, CC BY-NC):
        /// for models that may be used commercially.
        #[arg(long)]
        commercial_only: bool,
        /// Cut-off of the quality gate's zero-phase low-pass of the source motion, Hz (0 = off;
        /// applied when below the source's Nyquist frequency). Real IMU datasets are never
        /// filtered.
        #[arg(long, value_name = "HZ", default_value_t = aagc_data::pipeline::gate::DEFAULT_LOWPASS_HZ)]
        lowpass: f64,
        /// Switch the data quality gate off: no trimming, repair, splitting, low-pass or
        /// acceleration check (the motion as read).
        #[arg(long = "no-gate")]
        no_gate: bool,
        /// Replace an existing dataset in OUT.
        #[arg(long)]
        overwrite: bool,
    },
    /// Write procedural whole-body motion (walking, running, turning, gestures, squats, jumps,
    /// random motion) with virtual IMUs as training shards.
    #[command(display_order = 1)]
    Synth {
        /// Total minutes of motion.
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Random seed; the same seed gives the same motion.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder.
        #[arg(short, long)]
        out: PathBuf,
        /// SMPL mean shape.
        #[arg(long, default_value = "neutral")]
        body: BodyArg,
        /// Replace an existing dataset in OUT.
        #[arg(long)]
        overwrite: bool,
    },
    /// Train an AAGC-LSTM on prepared datasets (resumable; metrics in RUN/metrics.jsonl).
    #[command(display_order = 5)]
    Train {
        /// Network configuration: paper (H = 512), medium (H = 128, Kipf init: the shipped
        /// model's), small (H = 64), causal (H = 64, forward only),
        /// or a baseline: gcn-lstm, flat-lstm, g-gru, gru. Default: small, or the configuration of
        /// --init.
        #[arg(long)]
        config: Option<String>,
        /// Override the hidden size per node.
        #[arg(long)]
        hidden: Option<usize>,
        /// Initial adjacency of the learnable A: distance (paper Eq. 2, the presets' default),
        /// hop (Eq. 2 on bone hops) or kipf (the Kipf-normalised skeleton adjacency; see
        /// docs/results.md for why).
        #[arg(long, value_parser = parse_adjacency)]
        adjacency: Option<aagc_model::config::AdjacencyInit>,
        /// Training dataset folders (from `aagc prepare` / `aagc synth`).
        #[arg(long, required = true, num_args = 1..)]
        data: Vec<PathBuf>,
        /// Validation dataset folder(s).
        #[arg(long, num_args = 1..)]
        val: Vec<PathBuf>,
        /// Run folder: checkpoints, metrics.jsonl, model.safetensors.
        #[arg(short, long)]
        out: PathBuf,
        /// Total updates.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Windows per batch.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        /// Frames per window (random crops; shorter sequences are padded and masked).
        #[arg(long, default_value_t = 128)]
        window: usize,
        /// Seed of initialisation, batches and dropout.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Worker threads (default: every core; the result does not depend on it).
        #[arg(long)]
        threads: Option<usize>,
        /// Validate every N updates.
        #[arg(long, default_value_t = 100)]
        val_every: u64,
        /// Checkpoint every N updates.
        #[arg(long, default_value_t = 100)]
        checkpoint_every: u64,
        /// Switch off contralateral augmentation (mirroring).
        #[arg(long)]
        no_cda: bool,
        /// Ablation: train on the loss with weight 1.0 on every node instead of LLW (validation
        /// still reports the LLW loss).
        #[arg(long)]
        no_llw: bool,
        /// Continue the run in OUT from its newest checkpoint.
        #[arg(long)]
        resume: bool,
        /// Fine-tune: start a new run from the parameters of RUN (its newest checkpoint, else its
        /// model.safetensors; or a .safetensors file), with a fresh Adam from step 0. The
        /// network configuration is RUN's; the init model is validated once before the first
        /// update (step 0 in metrics.jsonl).
        #[arg(long, value_name = "RUN", conflicts_with = "resume")]
        init: Option<PathBuf>,
        /// Learning rate of Adam before decay.
        #[arg(long, default_value_t = aagc_train::optim::AdamConfig::default().lr)]
        lr: f64,
        /// Sensor-error augmentation: every training window's sensor data gets the errors of a
        /// real, calibrated IMU (`aagc_data::perturb`: mount and heading errors, drift, noise,
        /// bias, sensor offsets) with the default standard deviations times a factor drawn in
        /// [0, 1.5 × SCALE]. 0 switches it off.
        #[arg(long, value_name = "SCALE", default_value_t = 0.0)]
        perturb: f64,
        /// Also validate on sensor data with the default errors times SCALE (one fixed draw per
        /// sequence); the best model (RUN/best) is then chosen on that Ang Err. 0: clean only.
        #[arg(long, value_name = "SCALE", default_value_t = 0.0)]
        val_perturb: f64,
    },
    /// The layer table and parameter count of a network configuration.
    #[command(display_order = 4)]
    Info {
        /// paper, medium, small, causal, gcn-lstm, flat-lstm, g-gru, paper-g-gru, gru,
        /// small-tp or paper-tp (the TransPose-style pipeline of three networks).
        #[arg(long, default_value = "paper")]
        config: String,
        /// Override the hidden size per node.
        #[arg(long)]
        hidden: Option<usize>,
    },
    /// Per-joint local rotation ranges of prepared datasets, side by side.
    #[command(display_order = 2)]
    Stats {
        /// Dataset folders (each holds a manifest.json).
        datasets: Vec<PathBuf>,
    },
    /// Check a recording of your own sensors before streaming it: a folder with ori.npy
    /// [T, 6, 3, 3] and acc.npy [T, 6, 3], or a CSV file whose header declares its columns:
    /// `time` (seconds, optional) and per sensor (left_forearm, right_forearm, left_shank,
    /// right_shank, head, pelvis) `<name>_qw,_qx,_qy,_qz` (or `<name>_r00 … _r22`) and
    /// `<name>_ax,_ay,_az`. Reports values a session refuses (NaN, matrices that are not
    /// rotations), gravity left in, g instead of m/s², a rate other than 60 Hz (measured from
    /// the time column), gaps and disorder in the times, repeated readings, sensors that never
    /// move and orientation jumps.
    ///
    /// Exit status: 0 when nothing looks wrong, 2 with warnings only, 1 with a problem (or an
    /// unreadable folder).
    #[command(display_order = 3)]
    CheckRecording {
        /// The recording folder, or a `.csv` file.
        dir: PathBuf,
        /// The rate the recording was captured at, Hz (the files do not store one).
        #[arg(long, default_value_t = 60.0)]
        fps: f64,
    },
    /// What a model file holds: its configuration and layer table, input and output layout,
    /// sensors, and its training summary (data, licences, validation figures, model card).
    #[command(display_order = 8)]
    Model {
        /// An `aagc export` file.
        file: PathBuf,
    },
    /// Print a shell completion script: `aagc completions bash > ~/.local/share/bash-completion/completions/aagc`
    /// (zsh: into a folder of `$fpath` as `_aagc`; fish: `~/.config/fish/completions/aagc.fish`).
    #[command(display_order = 15)]
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum BodyArg {
    Neutral,
    Male,
    Female,
}

impl From<BodyArg> for Body {
    fn from(b: BodyArg) -> Self {
        match b {
            BodyArg::Neutral => Body::Neutral,
            BodyArg::Male => Body::Male,
            BodyArg::Female => Body::Female,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum UpArg {
    Y,
    Z,
}

fn parse_unit(s: &str) -> Result<f64, String> {
    let named = match s.to_ascii_lowercase().as_str() {
        "m" | "metre" | "meter" => Some(1.0),
        "cm" => Some(0.01),
        "mm" => Some(0.001),
        "inch" | "in" => Some(0.0254),
        "cmu" => Some(0.0254 / 0.45),
        _ => None,
    };
    match named {
        Some(u) => Ok(u),
        None => match s.parse::<f64>() {
            Ok(u) if u.is_finite() && u > 0.0 => Ok(u),
            _ => Err(format!(
                "`{s}` is not a unit: use m, cm, mm, inch, cmu or a positive number of metres per unit"
            )),
        },
    }
}

fn parse_format(s: &str) -> Result<prepare::Format, String> {
    s.parse()
}

fn parse_adjacency(s: &str) -> Result<aagc_model::config::AdjacencyInit, String> {
    serde_json::from_value(serde_json::Value::String(s.to_string()))
        .map_err(|_| format!("`{s}` is not an adjacency init: use distance, hop or kipf"))
}

fn parse_split(s: &str) -> Result<aagc_data::pipeline::sequence::Split, String> {
    s.parse()
}

/// One row of the closing table of `aagc prepare` and `aagc synth`.
struct Row {
    name: String,
    frames: usize,
    seconds: f64,
    rms: [f64; 6],
    gate: Option<GateReport>,
}

/// The closing table: one row per sequence with per-sensor acceleration RMS and what the
/// quality gate did (source frames trimmed at start + end, joint-frames repaired, the low-pass
/// cut-off, the piece of a split file; `-` where the gate did not run); then the gate's totals
/// and every refusal with its reason (`refused`: the error messages).
fn print_table(rows: &[Row], refused: &[String]) {
    let w = rows
        .iter()
        .map(|r| r.name.len())
        .max()
        .unwrap_or(8)
        .clamp(8, 48);
    let gate_cols = rows.iter().any(|r| r.gate.is_some());
    print!("{:<w$} {:>7} {:>7}", "sequence", "frames", "seconds");
    for l in SENSOR_LABELS {
        print!(" {l:>7}");
    }
    if gate_cols {
        print!(
            " {:>7} {:>6} {:>7} {:>5}",
            "trim", "fixed", "lowpass", "part"
        );
    }
    print!("   (acceleration RMS per sensor, m/s²");
    if gate_cols {
        print!(
            "; quality gate: source frames trimmed start+end, joint-frames repaired, low-pass Hz, piece of a split file"
        );
    }
    println!(")");
    for r in rows {
        let shown = if r.name.len() > w {
            format!("…{}", &r.name[r.name.len() - (w - 1)..])
        } else {
            r.name.clone()
        };
        print!("{shown:<w$} {:>7} {:>7.2}", r.frames, r.seconds);
        for v in r.rms {
            print!(" {v:>7.2}");
        }
        if gate_cols {
            let (trim, fixed, lowpass, part) = match &r.gate {
                None => ("-".into(), "-".into(), "-".into(), String::new()),
                Some(g) => (
                    format!("{}+{}", g.trimmed_start, g.trimmed_end),
                    g.repaired.to_string(),
                    g.lowpass_hz.map_or("-".into(), |hz| format!("{hz}")),
                    g.part.map_or(String::new(), |[k, n]| format!("{k}/{n}")),
                ),
            };
            print!(" {trim:>7} {fixed:>6} {lowpass:>7} {part:>5}");
        }
        println!();
    }
    let gated: Vec<&GateReport> = rows.iter().filter_map(|r| r.gate.as_ref()).collect();
    if !gated.is_empty() || !refused.is_empty() {
        let trimmed = gated
            .iter()
            .filter(|g| g.trimmed_start + g.trimmed_end > 0)
            .count();
        let repaired = gated.iter().filter(|g| g.repaired > 0).count();
        let split = gated.iter().filter(|g| !g.splits.is_empty()).count();
        let filtered = gated.iter().filter(|g| g.lowpass_hz.is_some()).count();
        println!(
            "quality gate: of {} gated sequence(s) {trimmed} trimmed, {repaired} repaired, {split} from a split or cut file, {filtered} low-passed; {} refused",
            gated.len(),
            refused.len()
        );
        for r in refused {
            println!("  refused: {r}");
        }
    }
}

fn row(p: &Prepared) -> Row {
    Row {
        name: p.meta.name.clone(),
        frames: p.meta.frames,
        seconds: p.meta.seconds,
        rms: p.meta.acc_rms,
        gate: p.meta.gate.clone(),
    }
}

fn summary(m: &Manifest, out: &Path, started: Instant) {
    let frames: usize = m.sequences.iter().map(|s| s.frames).sum();
    println!(
        "wrote {} sequences, {} frames ({:.1} min at 60 Hz) in {} shard(s) to {} ({:.1} s)",
        m.sequences.len(),
        frames,
        frames as f64 / 3600.0,
        m.shards.len(),
        out.join("manifest.json").display(),
        started.elapsed().as_secs_f64()
    );
}

fn run_prepare(
    inputs: Vec<PathBuf>,
    out: PathBuf,
    joint_maps: Vec<PathBuf>,
    body: Body,
    unit: Option<f64>,
    up: Option<UpAxis>,
    smoothing: usize,
    format: Option<prepare::Format>,
    smpl_model: Option<PathBuf>,
    split: Option<aagc_data::pipeline::sequence::Split>,
    commercial_only: bool,
    gate: GateOptions,
    overwrite: bool,
) -> Result<ExitCode> {
    let started = Instant::now();
    if !(gate.lowpass_hz.is_finite() && gate.lowpass_hz >= 0.0) {
        bail!(
            "--lowpass must be 0 (off) or a positive cut-off in Hz, got {}",
            gate.lowpass_hz
        );
    }
    let mut maps = Vec::new();
    for f in &joint_maps {
        maps.extend(jointmap::from_json_file(f)?);
    }
    maps.extend(jointmap::builtin());
    let smpl_model = match smpl_model {
        Some(p) => {
            let m = aagc_data::formats::smpl_model::SmplModel::load(&p)?;
            println!(
                "SMPL model {}: {} vertices, {} shape components; sensors on vertices {:?}",
                p.display(),
                m.vertices(),
                m.num_betas,
                m.sensor_vertices
            );
            Some(std::sync::Arc::new(m))
        }
        None => None,
    };
    let opts = PrepareOptions {
        body,
        joint_maps: maps,
        unit_m: unit,
        up,
        smoothing,
        format,
        smpl_model,
        split,
        commercial_only,
        gate,
    };
    let mut writer = DatasetWriter::create_with(&out, overwrite)?;
    let mut rows = Vec::new();
    let mut refused = Vec::new();
    let mut failed = 0usize;

    if inputs.is_empty() {
        println!(
            "no INPUT given: preparing one minute of built-in procedural motion (seed 1); see `aagc prepare --help`"
        );
        let popts = ProceduralOptions {
            seed: 1,
            seconds: 60.0,
            body,
            ..ProceduralOptions::default()
        };
        for (name, motion) in procedural::generate(&popts) {
            let p = prepare::prepare_motion(
                &name,
                Path::new("builtin:procedural"),
                "procedural",
                motion.fps,
                body,
                motion,
                smoothing,
                vec![],
            )?;
            writer.add(p.meta.clone(), &p.data)?;
            rows.push(row(&p));
        }
    } else {
        let found = prepare::discover(&inputs);
        for (path, why) in &found.skipped {
            eprintln!("skipped {}: {why}", path.display());
        }
        for e in &found.errors {
            eprintln!("error: {e}");
        }
        failed += found.errors.len();
        let pb = progress(found.files.len() as u64, "prepare");
        let mut other_split = 0usize;
        for file in &found.files {
            pb.set_message(file.name.clone());
            for outcome in prepare::prepare_input(file, &opts) {
                match outcome {
                    prepare::Outcome::Prepared(p) => {
                        writer.add(p.meta.clone(), &p.data)?;
                        rows.push(row(&p));
                    }
                    prepare::Outcome::Skipped { .. } => other_split += 1,
                    prepare::Outcome::Failed(e) => {
                        pb.suspend(|| eprintln!("error: {e}"));
                        if matches!(e, aagc_data::DataError::Refused { .. }) {
                            refused.push(e.to_string());
                        }
                        failed += 1;
                    }
                }
            }
            pb.inc(1);
        }
        pb.finish_and_clear();
        if let Some(s) = split {
            println!("kept split `{s}`: {other_split} sequence(s) of other splits left out");
        }
    }
    if rows.is_empty() {
        bail!(
            "no sequence could be prepared ({failed} error(s) above); nothing written to {}",
            out.display()
        );
    }
    let manifest = writer.finish()?;
    print_table(&rows, &refused);
    summary(&manifest, &out, started);
    if failed > 0 {
        eprintln!("{failed} input(s) failed; the others were written");
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

fn run_synth(
    minutes: f64,
    seed: u64,
    out: PathBuf,
    body: Body,
    overwrite: bool,
) -> Result<ExitCode> {
    if !(minutes.is_finite() && minutes > 0.0) {
        bail!("--minutes must be a positive number, got {minutes}");
    }
    let started = Instant::now();
    let mut writer = DatasetWriter::create_with(&out, overwrite)?;
    let opts = ProceduralOptions {
        seed,
        seconds: minutes * 60.0,
        body,
        ..ProceduralOptions::default()
    };
    let clips = procedural::generate(&opts);
    let pb = progress(clips.len() as u64, "synth");
    let mut rows = Vec::new();
    for (name, motion) in clips {
        pb.set_message(name.clone());
        let source = format!("builtin:procedural?seed={seed}");
        let p = prepare::prepare_motion(
            &name,
            Path::new(&source),
            "procedural",
            motion.fps,
            body,
            motion,
            aagc_body::imu::DEFAULT_SMOOTHING,
            vec![],
        )?;
        writer.add(p.meta.clone(), &p.data)?;
        rows.push(row(&p));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let manifest = writer.finish()?;
    print_table(&rows, &[]);
    summary(&manifest, &out, started);
    Ok(ExitCode::SUCCESS)
}

fn run_check_recording(dir: &Path, fps: f64) -> Result<ExitCode> {
    use aagc_data::check::{Level, check_dir};
    if !(fps.is_finite() && fps > 0.0) {
        bail!("--fps {fps}: give the capture rate in Hz (a positive number)");
    }
    let csv = dir
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let report = if csv {
        aagc_data::check::check_csv(dir, fps)?
    } else {
        check_dir(dir, fps)?
    };
    println!(
        "{}: {} frames at {:.1} Hz",
        dir.display(),
        report.frames,
        report.fps
    );
    for f in &report.findings {
        println!("{:8} {:10} {}", f.level.word(), f.check, f.msg);
    }
    let count = |l: Level| report.findings.iter().filter(|f| f.level == l).count();
    let (problems, warnings) = (count(Level::Problem), count(Level::Warning));
    println!(
        "{problems} problem(s), {warnings} warning(s){}",
        if problems + warnings > 0 {
            " (frames and units a session expects: aagc_runtime::session, \
             bindings/README.md)"
        } else {
            ""
        }
    );
    Ok(match report.worst() {
        Level::Ok => ExitCode::SUCCESS,
        Level::Warning => ExitCode::from(2),
        Level::Problem => ExitCode::FAILURE,
    })
}

fn run_stats(datasets: Vec<PathBuf>) -> Result<ExitCode> {
    if datasets.is_empty() {
        bail!("give at least one dataset folder (written by `aagc prepare` or `aagc synth`)");
    }
    let mut groups = Vec::new();
    for dir in &datasets {
        let ds = Dataset::open(dir)?;
        let mut motions = Vec::new();
        for (i, meta) in ds.manifest().sequences.iter().enumerate() {
            let data = ds
                .load(i)
                .with_context(|| format!("loading sequence {}", meta.name))?;
            motions.push(data.to_motion(aagc_body::Skeleton::smpl(meta.body)));
        }
        let refs: Vec<&aagc_body::Motion> = motions.iter().collect();
        let label = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string());
        groups.push((label, aagc_data::stats::joint_angle_ranges(&refs)));
    }
    let rows: Vec<(&str, _)> = groups.iter().map(|(l, r)| (l.as_str(), *r)).collect();
    print!("{}", aagc_data::stats::format_table(&rows));
    Ok(ExitCode::SUCCESS)
}

fn model_config(name: &str, hidden: Option<usize>) -> Result<aagc_model::ModelConfig> {
    let mut c = aagc_model::ModelConfig::preset(name)?;
    if let Some(h) = hidden {
        c.hidden = h;
        c.name = format!("{name}-h{h}");
    }
    c.validate()?;
    Ok(c)
}

/// `aagc model FILE`.
fn run_model(file: &Path) -> Result<ExitCode> {
    let model = aagc_runtime::Model::load(file, aagc_runtime::LoadOptions::default())?;
    let m = model.metadata();
    let c = &m.config;
    let bytes = std::fs::metadata(file).map(|f| f.len()).unwrap_or(0);
    println!(
        "{}: {:.2} MB, written by `aagc export`",
        file.display(),
        bytes as f64 / 1e6
    );
    print!(
        "{}",
        aagc_model::config::format_layer_table(&c.layer_table())
    );
    println!(
        "configuration `{}`: cell {}, hidden {} per node, {} layers, {}, {} parameters",
        c.name,
        c.cell,
        c.hidden,
        c.layers,
        if c.bidirectional {
            "bidirectional (streams with a lookahead)"
        } else {
            "causal (forward only; streams with lookahead 0)"
        },
        aagc_model::config::group_thousands(c.param_count())
    );
    println!(
        "{} Hz, acceleration scale {}\ninput:  {}\noutput: {}",
        m.fps,
        m.acc_scale,
        aagc_onnx::metadata::INPUT_LAYOUT,
        aagc_onnx::metadata::OUTPUT_LAYOUT
    );
    match model.root_head() {
        Some(head) => {
            for (name, t) in head.tensors() {
                println!(
                    "root head         {name:<7} {:<17} {:>9}",
                    format!("{:?}", t.shape),
                    aagc_model::config::group_thousands(t.len())
                );
            }
            println!(
                "root-motion head: {} hidden units, {} parameters (aagc fit-root)\noutput: {}\noutput: {}",
                head.hidden(),
                aagc_model::config::group_thousands(head.param_count()),
                aagc_onnx::export::CONTACT_LAYOUT,
                aagc_onnx::export::ROOT_VELOCITY_LAYOUT
            );
        }
        None => println!(
            "no root-motion head: the root does not move (give it one with `aagc fit-root`)"
        ),
    }
    let sensors: Vec<String> = m
        .sensor_names
        .iter()
        .zip(&m.sensor_joints)
        .map(|(n, j)| format!("{n} (SMPL joint {j})"))
        .collect();
    println!("sensors, in input order: {}", sensors.join(", "));
    println!(
        "training summary (aagc.training):\n{}",
        serde_json::to_string_pretty(&m.training)?
    );
    Ok(ExitCode::SUCCESS)
}

fn run_info(name: &str, hidden: Option<usize>) -> Result<ExitCode> {
    let c = model_config(name, hidden)?;
    print!(
        "{}",
        aagc_model::config::format_layer_table(&c.layer_table())
    );
    println!(
        "configuration `{}`: cell {}, hidden {} per node, {}, {} parameters ({} trainable)",
        c.name,
        c.cell,
        c.hidden,
        if c.bidirectional {
            "bidirectional"
        } else {
            "causal (forward only)"
        },
        aagc_model::config::group_thousands(c.param_count()),
        aagc_model::config::group_thousands(c.trainable_count())
    );
    if c.is_tp() {
        let stages: Vec<String> = c
            .stage_configs()
            .iter()
            .map(|s| {
                format!(
                    "{} → {} ({})",
                    s.input_features,
                    s.output_features,
                    aagc_model::config::group_thousands(s.param_count())
                )
            })
            .collect();
        println!(
            "transpose pipeline, three networks of this size: {} per node; stage 1 predicts the \
             leaf-joint positions, stage 2 all 15 positions, stage 3 the rotations; \
             accelerations × 1/30",
            stages.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The default sensor errors times `scale` (`None` for 0), checked.
fn noise_arg(scale: f64, flag: &str) -> Result<Option<aagc_data::perturb::SensorNoise>> {
    if !(scale.is_finite() && scale >= 0.0) {
        bail!("{flag} must be a number ≥ 0, got {scale}");
    }
    Ok((scale > 0.0).then(|| aagc_data::perturb::SensorNoise::default().scaled(scale)))
}

fn run_train(
    config: Option<String>,
    hidden: Option<usize>,
    adjacency: Option<aagc_model::config::AdjacencyInit>,
    data: Vec<PathBuf>,
    val: Vec<PathBuf>,
    out: PathBuf,
    mut options: aagc_train::options::TrainOptions,
    (perturb, val_perturb): (f64, f64),
    resume: bool,
) -> Result<ExitCode> {
    use aagc_train::train::{Event, train};
    options.perturb = noise_arg(perturb, "--perturb")?;
    options.val_perturb = noise_arg(val_perturb, "--val-perturb")?;
    if !(options.adam.lr.is_finite() && options.adam.lr > 0.0) {
        bail!("--lr must be a positive number, got {}", options.adam.lr);
    }
    // A resumed run continues with its checkpoint's network and a fine-tune with its init's;
    // --config/--hidden may only repeat what they hold.
    let stored = |flag: &str, path: &Path, c: aagc_model::config::ModelConfig| {
        let asked = match &config {
            Some(n) => Some(model_config(n, hidden)?),
            None => None,
        };
        if asked.is_some_and(|a| a.name != c.name) || hidden.is_some_and(|h| h != c.hidden) {
            bail!(
                "{flag} {} holds configuration `{}` (hidden {}); drop --config/--hidden or make them match",
                path.display(),
                c.name,
                c.hidden
            );
        }
        Ok(c)
    };
    let cfg = match &options.init {
        _ if resume => stored(
            "--resume:",
            &out,
            aagc_train::checkpoint::latest_config(&out)?,
        )?,
        Some(init) => {
            let c = stored("--init", init, aagc_train::checkpoint::load_init(init)?.0)?;
            println!(
                "fine-tuning from {} (configuration `{}`), fresh Adam, lr {:.1e}",
                init.display(),
                c.name,
                options.adam.lr
            );
            c
        }
        None => {
            let mut c = model_config(config.as_deref().unwrap_or("small"), hidden)?;
            if let Some(a) = adjacency {
                c.adjacency = a;
            }
            c
        }
    };
    if (resume || options.init.is_some()) && adjacency.is_some() {
        bail!(
            "--adjacency sets the initial A of a new network; it does not apply with --init or --resume"
        );
    }
    let train_seqs = aagc_train::batch::load_sequences(&data)?;
    let val_seqs = aagc_train::batch::load_sequences(&val)?;
    let frames: usize = train_seqs.iter().map(|s| s.frames).sum();
    println!(
        "training `{}` ({} parameters) on {} sequences ({:.1} min), validating on {} sequences; run folder {}",
        cfg.name,
        aagc_model::config::group_thousands(cfg.param_count()),
        train_seqs.len(),
        frames as f64 / 3600.0,
        val_seqs.len(),
        out.display()
    );
    let pb = progress(options.steps, "train");
    let steps = options.steps;
    let mut on_event = |e: Event| {
        match e {
        Event::Step { log, .. } => {
            pb.set_position(log.step);
            pb.set_message(format!(
                "loss {:.4}  lr {:.2e}  {:.0} frames/s",
                log.loss, log.lr, log.frames_per_s
            ));
        }
        Event::Val(v) => pb.println(format!(
            "step {:>6}/{steps}  val loss {:.4}  Ang Err {:.2}°  Pos Err {:.2} cm  DIP Err {:.2}°{}",
            v.step,
            v.loss,
            v.ang_err_deg,
            v.pos_err_cm,
            v.dip_err_deg,
            v.perturbed.map_or(String::new(), |p| format!(
                "  perturbed: Ang Err {:.2}°  Pos Err {:.2} cm",
                p.ang_err_deg, p.pos_err_cm
            ))
        )),
        Event::Best(v) => pb.println(format!(
            "step {:>6}/{steps}  best so far (validation Ang Err {:.2}°): {}",
            v.step,
            v.selection_ang_err(),
            out.join(aagc_train::train::BEST_DIR).display()
        )),
        Event::Checkpoint(_) => {}
    }
    };
    let (_, last) = train(
        &out,
        &cfg,
        &options,
        (&data, &train_seqs),
        (&val, &val_seqs),
        resume,
        &mut on_event,
    )?;
    pb.finish_and_clear();
    if let Some(v) = last {
        println!(
            "final validation: loss {:.4}, Ang Err {:.2}°, Pos Err {:.2} cm",
            v.loss, v.ang_err_deg, v.pos_err_cm
        );
    }
    println!(
        "wrote {} (metrics: {})",
        out.join("model.safetensors").display(),
        out.join("metrics.jsonl").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Output piped into a reader that stops early (`aagc info | head -3`) is not an error: the
/// process ends quietly with the status of one killed by SIGPIPE (141, as `yes | head` gives),
/// where `println!` would panic with a backtrace. Rust ignores SIGPIPE, so a closed pipe shows
/// up as that panic; every other panic keeps the default report.
fn quiet_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(141);
        }
        default(info);
    }));
}

fn main() -> ExitCode {
    quiet_broken_pipe();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(args) => bench::run_bench(args).map(|()| ExitCode::SUCCESS),
        Command::Export(args) => onnx_cmds::run_export(args).map(|()| ExitCode::SUCCESS),
        Command::FitRoot(args) => fit_root::run_fit_root(args).map(|()| ExitCode::SUCCESS),
        Command::Eval(args) => eval::run_eval(args).map(|()| ExitCode::SUCCESS),
        Command::Demo(args) => demo::run_demo(args).map(|()| ExitCode::SUCCESS),
        Command::Experiment(args) => experiment::run_experiment(args).map(|()| ExitCode::SUCCESS),
        Command::Infer(args) => onnx_cmds::run_infer(args).map(|()| ExitCode::SUCCESS),
        Command::Render(args) => render::run_render(args).map(|()| ExitCode::SUCCESS),
        Command::Prepare {
            inputs,
            out,
            joint_maps,
            body,
            unit,
            up,
            smoothing,
            format,
            smpl_model,
            split,
            commercial_only,
            lowpass,
            no_gate,
            overwrite,
        } => run_prepare(
            inputs,
            out,
            joint_maps,
            body.into(),
            unit,
            up.map(|u| match u {
                UpArg::Y => UpAxis::Y,
                UpArg::Z => UpAxis::Z,
            }),
            smoothing,
            format,
            smpl_model,
            split,
            commercial_only,
            GateOptions {
                enabled: !no_gate,
                lowpass_hz: lowpass,
            },
            overwrite,
        ),
        Command::Synth {
            minutes,
            seed,
            out,
            body,
            overwrite,
        } => run_synth(minutes, seed, out, body.into(), overwrite),
        Command::Stats { datasets } => run_stats(datasets),
        Command::CheckRecording { dir, fps } => run_check_recording(&dir, fps),
        Command::Model { file } => run_model(&file),
        Command::Completions { shell } => {
            let mut cmd = <Cli as clap::CommandFactory>::command();
            // Into a buffer, then printed: a closed pipe then ends quietly (quiet_broken_pipe)
            // instead of panicking inside clap_complete.
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut cmd, "aagc", &mut script);
            print!("{}", String::from_utf8_lossy(&script));
            Ok(ExitCode::SUCCESS)
        }
        Command::Info { config, hidden } => run_info(&config, hidden),
        Command::Train {
            config,
            hidden,
            adjacency,
            data,
            val,
            out,
            steps,
            batch,
            window,
            seed,
            threads,
            val_every,
            checkpoint_every,
            no_cda,
            no_llw,
            resume,
            init,
            lr,
            perturb,
            val_perturb,
        } => run_train(
            config,
            hidden,
            adjacency,
            data,
            val,
            out,
            aagc_train::options::TrainOptions {
                steps,
                batch,
                window,
                seed,
                threads: cli::threads_or_all(threads),
                val_every,
                checkpoint_every,
                cda: !no_cda,
                llw: !no_llw,
                init,
                adam: aagc_train::optim::AdamConfig {
                    lr,
                    ..Default::default()
                },
                ..Default::default()
            },
            (perturb, val_perturb),
            resume,
        ),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, each cause once: a cause whose text the message holds
/// already (the crates' errors print their source inline) is not appended again.
fn report(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}
