//! `aagc render`: one sequence as an animated GIF and a PNG contact sheet — ground truth beside
//! the prediction of an exported model, or the prediction alone for a recording without
//! ground truth.
//!
//! Decisions:
//! - **Input.** `--data` is a prepared dataset (`manifest.json`; `--sequence` picks one, and may
//!   be left out when there is only one) or a recording folder (`ori.npy` + `acc.npy`,
//!   [`aagc_data::formats::recording`]). A dataset sequence whose target is all zeros (no
//!   ground truth) is drawn like a recording.
//! - **Prediction** as `aagc eval` makes it ([`aagc_eval::Predictor`]): offline on `X` then
//!   SO(3) projection, or a streaming session with `--lookahead L` over the sensor frames.
//! - **Positions** of truth and prediction by [`aagc_viz::positions_from_nodes`] (the metrics'
//!   FK: root fixed at the origin, non-node joints identity local rotation) on the skeleton of
//!   the sequence's body (`manifest.json`; SMPL neutral for a recording); per-frame Ang Err
//!   and Pos Err by `aagc_body::metrics::paper_errors` on the same skeleton.
//! - **Where the body is.** With a model that has a root-motion head (`aagc fit-root`) both
//!   skeletons are drawn in the world (world axes, not the pelvis frame), each where its root
//!   is: the prediction at the runtime's fused translation, the truth at its pelvis track, both
//!   starting at the origin, under one fixed camera for the whole clip, so a walk crosses the
//!   picture. The drift of the shown clip is printed. `--in-place` draws the pelvis-frame
//!   skeletons at the origin instead, as for a model without a head.
//! - **Frames.** The whole sequence is predicted (the backward directions need it); the
//!   pictures show its first `--frames × --stride` frames (the GIF gets every `--stride`-th,
//!   at most `--frames`; the sheet `--sheet-frames` evenly spaced over the same span, and the
//!   error strip covers it). The printed means are over the whole sequence.

use crate::cli::write_pictures;
use aagc_body::Skeleton;
use aagc_body::normalize::output_rotations;
use aagc_eval::Predictor;
use aagc_eval::evaluate::load_source;
use aagc_viz::{Clip, RenderOptions};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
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
    #[arg(short, long)]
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
    /// With a model that has a root-motion head: draw the skeletons at the origin in the pelvis
    /// frame instead of walking through the world.
    #[arg(long)]
    in_place: bool,
}

/// `aagc render`.
pub fn run_render(args: RenderArgs) -> Result<()> {
    let started = Instant::now();
    let src = load_source(&args.data, args.sequence.as_deref())?;
    let seq = &src.seq;
    let predictor = Predictor::load(&args.model)?;
    let n = seq.frames();
    let pred = predictor
        .predict(&seq.x, &seq.sensors, args.lookahead)
        .with_context(|| format!("sequence {}", seq.name))?;
    let mode = match args.lookahead {
        Some(l) => format!("streamed L={l}"),
        None => "offline".into(),
    };
    let skeleton = Skeleton::smpl(src.body);
    let pred_nodes = output_rotations(&pred, false);
    let shown = n.min(args.frames.max(1).saturating_mul(args.stride.max(1)));
    let model_name = args.model.file_name().map_or_else(
        || args.model.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    );
    let truth_nodes = seq.truth.as_deref().map(|t| output_rotations(t, false));
    let title = format!("{} · {model_name} · {mode}", seq.name);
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
            seq.name,
            a.iter().sum::<f64>() / a.len() as f64,
            p.iter().sum::<f64>() / p.len() as f64
        ),
        _ => println!(
            "{} ({n} frames, {mode}): no ground truth, drawing the prediction alone",
            seq.name
        ),
    }
    let mut clip = clip;
    let root_model = match &predictor {
        Predictor::Onnx(m) if m.root_head().is_some() && !args.in_place => Some(m),
        _ => None,
    };
    if let Some(model) = root_model {
        let poses = aagc_eval::root::poses(model, &seq.sensors, args.lookahead)
            .with_context(|| format!("sequence {}", seq.name))?;
        let world = crate::cli::world_tracks(seq, &poses, &skeleton, src.fps)?;
        for t in &mut clip.tracks {
            match t.label.as_str() {
                "prediction" => t.frames = world.pred.clone(),
                "ground truth" => {
                    if let Some(w) = &world.truth {
                        t.frames = w.clone();
                    }
                }
                _ => {}
            }
        }
        if let Some(d) = world.drift {
            println!(
                "root: {:.2} m of path in {:.1} s; the fused translation ends {:.1} cm from the truth ({:.1} cm per m walked), mean error {:.1} cm",
                d.path_m, d.seconds, d.end_error_cm, d.cm_per_m, d.mean_error_cm
            );
        }
        clip.validate()?;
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
