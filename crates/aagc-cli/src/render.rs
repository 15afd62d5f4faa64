//! `aagc render`: one sequence as an animated GIF and a PNG contact sheet — ground truth beside
//! the prediction of an exported model, or the prediction alone for a recording without
//! ground truth.
//!
//! Decisions:
//! - **Input.** `--data` is a prepared dataset (`manifest.json`; `--sequence` picks one, and may
//!   be left out when there is only one) or a recording folder (`ori.npy` + `acc.npy`,
//!   [`aagc_data::recording`]). A dataset sequence whose target is all zeros (no ground truth)
//!   is drawn like a recording.
//! - **Prediction** as `aagc eval` makes it ([`crate::eval::Predictor`]): offline on `X` then
//!   SO(3) projection, or a streaming session with `--lookahead L` over the sensor frames.
//! - **Positions** of truth and prediction by [`aagc_viz::positions_from_nodes`] (the metrics'
//!   FK: root fixed at the origin, non-node joints identity local rotation) on the skeleton of
//!   the sequence's body (`manifest.json`; SMPL neutral for a recording); per-frame Ang Err
//!   and Pos Err by `aagc_body::metrics::paper_errors` on the same skeleton.
//! - **Frames.** The whole sequence is predicted (the backward directions need it); the
//!   pictures show its first `--frames × --stride` frames (the GIF gets every `--stride`-th,
//!   at most `--frames`; the sheet `--sheet-frames` evenly spaced over the same span, and the
//!   error strip covers it). The printed means are over the whole sequence.

use crate::eval::Predictor;
use crate::onnx_cmds::{rotations, sensor_frames};
use aagc_body::{Body, Skeleton};
use aagc_data::recording;
use aagc_data::shard::Dataset;
use aagc_viz::{Clip, RenderOptions};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `aagc render`.
#[derive(Args)]
pub struct RenderArgs {
    /// The model: an `aagc export` ONNX file, or a training run folder / `.safetensors` file
    /// (baselines; offline only).
    #[arg(long)]
    model: PathBuf,
    /// A prepared dataset folder (`aagc prepare` output) or a recording folder with `ori.npy`
    /// [T, 6, 3, 3] and `acc.npy` [T, 6, 3] (no ground truth: the prediction is drawn alone).
    #[arg(long)]
    data: PathBuf,
    /// The sequence of a dataset (may be left out when the dataset holds one).
    #[arg(long)]
    sequence: Option<String>,
    /// The GIF to write.
    #[arg(long)]
    out: PathBuf,
    /// The PNG contact sheet to write (default: OUT with the extension .png).
    #[arg(long)]
    sheet: Option<PathBuf>,
    /// Most frames of the GIF.
    #[arg(long, default_value_t = 300)]
    frames: usize,
    /// Source frames per GIF frame (2: a 60 Hz sequence plays at 30 frames/s, in real time;
    /// 1 plays at most 50 frames/s, the GIF's limit, slower than real time).
    #[arg(long, default_value_t = 2)]
    stride: usize,
    /// Stream through a session with this lookahead (frames) instead of running offline.
    #[arg(long)]
    lookahead: Option<usize>,
    /// Side of one panel, pixels.
    #[arg(long, default_value_t = 240)]
    panel: u32,
    /// Frames on the contact sheet.
    #[arg(long = "sheet-frames", default_value_t = 6)]
    sheet_frames: usize,
}

/// What is rendered: name, network input, sensor frames, ground truth, body, fps.
struct Source {
    name: String,
    x: Vec<f32>,
    sensors: Vec<crate::onnx_cmds::SensorFrame>,
    truth: Option<Vec<f32>>,
    body: Body,
    fps: f64,
}

fn load_source(data: &Path, sequence: Option<&str>) -> Result<Source> {
    if recording::is_recording_dir(data) && !data.join("manifest.json").exists() {
        if let Some(s) = sequence {
            bail!(
                "{} is a recording folder (ori.npy + acc.npy): it has no sequences, drop --sequence {s}",
                data.display()
            );
        }
        let rec = recording::read_dir(data)?;
        let sensors = rec
            .imu
            .ori
            .iter()
            .copied()
            .zip(rec.imu.acc.iter().copied())
            .collect();
        let name = data.file_name().map_or_else(
            || data.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        return Ok(Source {
            name,
            x: rec.x,
            sensors,
            truth: None,
            body: Body::Neutral,
            fps: rec.fps,
        });
    }
    if !data.join("manifest.json").is_file() {
        bail!(
            "{}: neither a prepared dataset (manifest.json) nor a recording folder (ori.npy + acc.npy)",
            data.display()
        );
    }
    let ds = Dataset::open(data)?;
    let names: Vec<&str> = ds
        .manifest()
        .sequences
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    let index = match sequence {
        Some(s) => ds.find(s).with_context(|| {
            format!(
                "{}: no sequence `{s}`; available: {}",
                data.display(),
                names.join(", ")
            )
        })?,
        None if names.len() == 1 => 0,
        None => bail!(
            "{} holds {} sequences: pick one with --sequence NAME (available: {})",
            data.display(),
            names.len(),
            names.join(", ")
        ),
    };
    let meta = &ds.manifest().sequences[index];
    let d = ds.load(index)?;
    let truth = d.y.iter().any(|&v| v != 0.0).then_some(d.y);
    Ok(Source {
        name: meta.name.clone(),
        sensors: sensor_frames(&d.imu_ori, &d.imu_acc),
        x: d.x,
        truth,
        body: meta.body,
        fps: meta.fps,
    })
}

/// `aagc render`.
pub fn run_render(args: RenderArgs) -> Result<()> {
    let started = Instant::now();
    let src = load_source(&args.data, args.sequence.as_deref())?;
    let predictor = Predictor::load(&args.model)?;
    let n = src.x.len() / 180;
    let pred = predictor
        .predict(&src.x, &src.sensors, args.lookahead)
        .with_context(|| format!("sequence {}", src.name))?;
    let mode = match args.lookahead {
        Some(l) => format!("streamed L={l}"),
        None => "offline".into(),
    };
    let skeleton = Skeleton::smpl(src.body);
    let pred_nodes = rotations(&pred);
    let shown = n.min(args.frames.max(1).saturating_mul(args.stride.max(1)));
    let model_name = args.model.file_name().map_or_else(
        || args.model.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    );
    let truth_nodes = src.truth.as_deref().map(rotations);
    let title = format!("{} · {model_name} · {mode}", src.name);
    let clip = Clip::from_nodes(
        title,
        src.fps,
        truth_nodes.as_deref(),
        &pred_nodes,
        &skeleton,
    )?;
    match (&clip.frame_errors_deg, &clip.frame_errors_cm) {
        (Some(a), Some(p)) => println!(
            "{} ({n} frames, {mode}): Ang Err {:.2}°, Pos Err {:.2} cm",
            src.name,
            a.iter().sum::<f64>() / a.len() as f64,
            p.iter().sum::<f64>() / p.len() as f64
        ),
        _ => println!(
            "{} ({n} frames, {mode}): no ground truth, drawing the prediction alone",
            src.name
        ),
    }
    let clip = clip.truncated(shown);
    let opts = RenderOptions {
        panel_px: args.panel,
        max_frames: args.frames,
        stride: args.stride,
        ..RenderOptions::default()
    };
    let sheet_path = args
        .sheet
        .clone()
        .unwrap_or_else(|| args.out.with_extension("png"));
    write_pictures(&args.out, &sheet_path, &clip, &opts, args.sheet_frames)?;
    println!(
        "render finished in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Writes the GIF `out` and the contact sheet `sheet` of `clip` (creating their folder) and
/// prints what was written where.
pub(crate) fn write_pictures(
    out: &Path,
    sheet: &Path,
    clip: &Clip,
    opts: &RenderOptions,
    sheet_frames: usize,
) -> Result<()> {
    for dir in [out, sheet]
        .iter()
        .filter_map(|p| p.parent())
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let t0 = Instant::now();
    let gif = aagc_viz::write_gif(out, clip, opts)?;
    println!(
        "wrote {} ({} frames of source frames {}..={} every {}, {}×{} px, {:.1} KB, plays {:.2} s; {:.1} s)",
        gif.path.display(),
        gif.frames,
        gif.source_range.0,
        gif.source_range.1,
        opts.stride,
        gif.width,
        gif.height,
        gif.bytes as f64 / 1e3,
        gif.duration_s,
        t0.elapsed().as_secs_f64()
    );
    let sheet = aagc_viz::write_contact_sheet(sheet, clip, opts, sheet_frames)?;
    println!(
        "wrote {} ({} frames {:?}, grid {}×{}, {}×{} px, {:.1} KB)",
        sheet.path.display(),
        sheet.frames.len(),
        sheet.frames,
        sheet.grid.0,
        sheet.grid.1,
        sheet.width,
        sheet.height,
        sheet.bytes as f64 / 1e3
    );
    Ok(())
}
