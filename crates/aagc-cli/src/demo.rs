//! `aagc demo`: the README's main command. The shipped model (`models/aagc-medium.onnx`, built
//! into the binary) runs through a streaming session on built-in procedural test motion and,
//! when `../shared/data` is found, on the real clips the model never saw in training; it prints
//! the metrics table and writes `demo.gif` (ground truth beside the streamed prediction) and a
//! PNG contact sheet into the output folder. With a root-motion head (the shipped model has
//! one) it also prints how far each real clip's fused root drifts from the true one, and the
//! pictures show both skeletons walking through the world.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_body::Skeleton;
use aagc_body::normalize::output_rotations;
use aagc_eval::evaluate::{evaluate, prepare_files, procedural_sequences};
use aagc_eval::{EvalSeq, Predictor, SeqScores};
use anyhow::{Context, Result};
use clap::Args;

use aagc_viz::{Clip, RenderOptions};

/// The shipped default model (see models/README.md).
pub const SHIPPED_MODEL: &[u8] = include_bytes!("../../../models/aagc-medium.onnx");

/// Real clips of `../shared/data` from the **test** part of the committed split
/// (`crates/aagc-data/splits/real-v1.json`: subjects, dancers and actors no part of the shipped
/// model's training or model choice saw; paths relative to the data folder), one per convention:
/// the 3dsMax-friendly BVH, ASF/AMC, DAZ BVH, the CC rig, AIST++, Bandai-Namco. models/README.md
/// reports the whole test part.
pub const HELD_OUT_CLIPS: [&str; 6] = [
    "mocap/cmu/131_03.bvh",
    "mocap/cmu/asf_amc/11_01.amc",
    "corpus/cmu/przestr_daz/data/08/08_02.bvh.gz",
    "corpus/cmu/dragonforged_ccrig/All_BVH/subjects/006/006_07.bvh.gz",
    "corpus/aistpp/motions/gPO_sFM_cAll_d12_mPO0_ch15.pkl",
    "corpus/bandai_namco_nc/dataset/Bandai-Namco-Research-Motiondataset-1/data/dataset-1_walk_normal_001.bvh.gz",
];

/// Seed of the procedural test motion: the shipped model was trained on seed 1 and validated
/// on seed 2.
pub const TEST_SEED: u64 = 1000;

/// Arguments of `aagc demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Another model (an `aagc export` file) instead of the shipped one.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Folder for demo.gif and demo.png.
    #[arg(short, long, default_value = ".")]
    out: PathBuf,
    /// Lookahead of the streaming session, frames (5 = 83 ms latency).
    #[arg(long, default_value_t = 5)]
    lookahead: usize,
    /// Seconds of procedural test motion.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// The shared data folder with real clips (default: `../shared/data` from the working
    /// folder, else beside the source checkout); `none` to skip real clips.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Frames of the GIF (at most).
    #[arg(long, default_value_t = 300)]
    gif_frames: usize,
    /// Worker threads (default: every core).
    #[arg(long)]
    threads: Option<usize>,
}

/// Finds the shared data folder: `--data`, `../shared/data`, or the one beside this source tree.
fn find_data(arg: Option<&Path>) -> Option<PathBuf> {
    match arg {
        Some(p) if p.as_os_str() == "none" => None,
        Some(p) => Some(p.to_path_buf()),
        None => [
            PathBuf::from("../shared/data"),
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")),
        ]
        .into_iter()
        .find(|p| p.join("mocap").is_dir()),
    }
}

/// Prepares the held-out real clips of `data` in memory; missing files are reported.
fn real_test(data: &Path) -> Result<Vec<EvalSeq>> {
    let paths: Vec<PathBuf> = HELD_OUT_CLIPS.iter().map(|c| data.join(c)).collect();
    for p in &paths {
        if !p.exists() {
            eprintln!("demo: {} not found; left out", p.display());
        }
    }
    let present: Vec<PathBuf> = paths.into_iter().filter(|p| p.exists()).collect();
    prepare_files(&present).context("demo")
}

/// `aagc demo`.
pub fn run_demo(args: DemoArgs) -> Result<()> {
    let threads = crate::cli::threads_or_all(args.threads);
    let started = Instant::now();
    let (predictor, model_name) = match &args.model {
        Some(p) => (Predictor::load(p)?, p.display().to_string()),
        None => (
            Predictor::from_onnx_bytes(SHIPPED_MODEL, Path::new("models/aagc-medium.onnx"))?,
            "the shipped model models/aagc-medium.onnx (built in)".to_string(),
        ),
    };
    let config = predictor.config();
    println!(
        "aagc demo: {model_name}: `{}`, H = {}, {} parameters",
        config.name,
        config.hidden,
        aagc_model::config::group_thousands(config.param_count())
    );
    let skeleton = Skeleton::smpl(aagc_body::Body::Neutral);
    let mut sets: Vec<(String, Vec<EvalSeq>)> = vec![(
        format!("procedural (seed {TEST_SEED})"),
        procedural_sequences(TEST_SEED, args.seconds)?,
    )];
    match find_data(args.data.as_deref()) {
        Some(d) => {
            let real = real_test(&d)?;
            if !real.is_empty() {
                println!(
                    "real clips from {} (held out from training): {}",
                    d.display(),
                    real.iter()
                        .map(|s| s.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
                sets.push(("real, held out".to_string(), real));
            }
        }
        None => println!(
            "no ../shared/data here: procedural test motion only (see README for the real clips)"
        ),
    }
    let l = args.lookahead;
    println!(
        "streaming frame by frame, lookahead {l} frames ({:.0} ms latency), and offline:",
        l as f64 / 0.06
    );
    let mut rows: Vec<(String, Vec<SeqScores>)> = Vec::new();
    let mut gif_source: Option<(EvalSeq, Vec<f32>)> = None;
    let root_model = match &predictor {
        Predictor::Onnx(m) if m.root_head().is_some() => Some(m.as_ref()),
        _ => None,
    };
    let mut root_rows: Vec<(String, aagc_body::translation::DriftMetrics)> = Vec::new();
    for (label, seqs) in sets {
        let frames: usize = seqs.iter().map(EvalSeq::frames).sum();
        // The GIF shows the first sequence of the last set (a real clip when there are any).
        let first = seqs.first().cloned();
        if let Some(model) = root_model.filter(|_| label.starts_with("real")) {
            let drifts = aagc_model::kernels::par_map(seqs.clone(), threads, |_, s| {
                aagc_eval::root::poses(model, &s.sensors, Some(l))
                    .map_err(anyhow::Error::from)
                    .and_then(|p| crate::cli::world_tracks(&s, &p, &skeleton, 60.0))
                    .map(|w| (s.name.clone(), w.drift))
            });
            for d in drifts {
                if let (name, Some(d)) = d? {
                    root_rows.push((name, d));
                }
            }
        }
        let (offline, _) = evaluate(&predictor, seqs.clone(), None, threads, &skeleton)?;
        let t0 = Instant::now();
        let (streamed, _) = evaluate(&predictor, seqs, Some(l), threads, &skeleton)?;
        let secs = t0.elapsed().as_secs_f64();
        eprintln!(
            "  {label}: {frames} frames streamed in {secs:.2} s ({:.0} frames/s over {} thread(s))",
            frames as f64 / secs.max(1e-9),
            threads
        );
        rows.push((format!("{label}, streamed L={l}"), streamed));
        rows.push((format!("{label}, offline"), offline));
        if let Some(s) = first.filter(|s| s.truth.is_some()) {
            let pred = predictor
                .predict(&s.x, &s.sensors, Some(l))
                .with_context(|| format!("sequence {}", s.name))?;
            gif_source = Some((s, pred));
        }
    }
    println!();
    print!("{}", aagc_eval::score::format_tables(&rows));
    println!();
    if !root_rows.is_empty() {
        println!(
            "root translation, streamed L={l} (the root-motion head fused with the planted foot, \
             against the clip's own pelvis track; both from the origin):"
        );
        println!(
            "{:<44} {:>7} {:>8} {:>12} {:>11}",
            "clip", "seconds", "path m", "drift cm/m", "end err cm"
        );
        for (name, d) in &root_rows {
            println!(
                "{name:<44} {:>7.1} {:>8.2} {:>12.1} {:>11.1}",
                d.seconds, d.path_m, d.cm_per_m, d.end_error_cm
            );
        }
        println!();
    }
    if let Some((seq, pred)) = gif_source {
        let world = match root_model {
            Some(model) => {
                let poses = aagc_eval::root::poses(model, &seq.sensors, Some(l))
                    .with_context(|| format!("sequence {}", seq.name))?;
                Some(crate::cli::world_tracks(&seq, &poses, &skeleton, 60.0)?)
            }
            None => None,
        };
        write_pictures(
            &args.out,
            &seq,
            l,
            &pred,
            world.as_ref(),
            args.gif_frames,
            &skeleton,
        )?;
    }
    println!("demo finished in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

/// Writes `demo.gif` and `demo.png` (ground truth beside the streamed prediction of `seq`)
/// into `out`; with `world`, both skeletons are drawn in the world where their roots are.
fn write_pictures(
    out: &Path,
    seq: &EvalSeq,
    lookahead: usize,
    pred: &[f32],
    world: Option<&crate::cli::WorldTracks>,
    max_frames: usize,
    skeleton: &Skeleton,
) -> Result<()> {
    let truth = seq.truth.as_deref().map(|t| output_rotations(t, false));
    let mut clip = Clip::from_nodes(
        format!(
            "{} · shipped model · streamed, lookahead {lookahead}",
            seq.name
        ),
        60.0,
        truth.as_deref(),
        &output_rotations(pred, false),
        skeleton,
    )?;
    if let Some(w) = world {
        for t in &mut clip.tracks {
            match (t.label.as_str(), &w.truth) {
                ("prediction", _) => t.frames = w.pred.clone(),
                ("ground truth", Some(truth)) => t.frames = truth.clone(),
                _ => {}
            }
        }
        clip.validate()?;
    }
    let out = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let opts = RenderOptions {
        max_frames,
        ..RenderOptions::default()
    };
    let clip = clip.truncated(max_frames * opts.stride);
    crate::cli::write_pictures(
        &out.join("demo.gif"),
        &out.join("demo.png"),
        &clip,
        &opts,
        6,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_data::datasets::splits::real_split;
    use aagc_data::pipeline::sequence::Split;

    /// The demo's real clips are test-part files of the committed split (no training or model
    /// choice saw their subjects), one per convention.
    #[test]
    fn demo_clips_are_in_the_test_part() {
        let split = real_split();
        let mut groups = std::collections::HashSet::new();
        for c in HELD_OUT_CLIPS {
            let g = split
                .group_of(Path::new("/d/shared/data").join(c).as_path())
                .unwrap_or_else(|| panic!("{c} is in no group of the split"));
            assert_eq!(g.part, Split::Test, "{c}: group {} is {}", g.id, g.part);
            groups.insert(g.id.as_str());
        }
        assert_eq!(groups.len(), HELD_OUT_CLIPS.len(), "one clip per group");
    }
}
