//! Helpers the subcommand modules share: progress bars, the streaming-mode phrase and the
//! picture writer that prints what it wrote. Subcommand modules use this module and the
//! libraries, never each other.

use std::path::Path;
use std::time::Instant;

use aagc_viz::{Clip, RenderOptions};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;

/// A progress bar of `len` items with the prefix `what`.
pub fn progress(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{elapsed_precise}] {bar:30} {pos}/{len} {wide_msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// `streaming, lookahead 5 frames (83 ms)`.
pub fn streaming_mode(lookahead: usize) -> String {
    format!(
        "streaming, lookahead {lookahead} frames ({:.0} ms)",
        lookahead as f64 / 0.06
    )
}

/// Writes the GIF `out` and the contact sheet `sheet` of `clip` (creating their folder) and
/// prints what was written where.
pub fn write_pictures(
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

/// `--threads`: the value given, else every core this process may use (one default for every
/// command; results do not depend on it).
pub fn threads_or_all(threads: Option<usize>) -> usize {
    threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// `--json FILE`: `-` prints `value` to stdout (the command then prints nothing else there);
/// any other path is written atomically and named on stderr. Returns whether it went to
/// stdout.
pub fn write_json(target: &Path, value: &Value, command: &str) -> Result<bool> {
    let text = serde_json::to_string_pretty(value)?;
    if target.as_os_str() == "-" {
        println!("{text}");
        return Ok(true);
    }
    if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    aagc_body::atomic::write_atomic(target, text.as_bytes())
        .with_context(|| format!("writing {}", target.display()))?;
    eprintln!("{command}: wrote {}", target.display());
    Ok(false)
}

/// Ground truth and prediction of `seq` in the world, each where its root is, for a model with
/// a root-motion head: the prediction from `poses` (world positions plus the fused
/// translation), the truth (when `seq` has it) from its pelvis-relative nodes turned by the
/// pelvis sensor's rotation (virtual IMUs: the pelvis bone's) at its pelvis track, both from
/// the origin; with the drift of the prediction's root against the truth's. Positions by the
/// metrics' FK on `skeleton`, as the in-place pictures draw them.
pub struct WorldTracks {
    /// `[T]` true joint positions in the world, when the sequence has ground truth.
    pub truth: Option<Vec<aagc_viz::Joints>>,
    /// `[T]` predicted joint positions in the world.
    pub pred: Vec<aagc_viz::Joints>,
    /// The predicted root's drift against the true one, with ground truth.
    pub drift: Option<aagc_body::translation::DriftMetrics>,
}

/// [`WorldTracks`] of `seq` from its `poses` (one per frame, from a model with a head).
pub fn world_tracks(
    seq: &aagc_eval::EvalSeq,
    poses: &[aagc_runtime::PoseFrame],
    skeleton: &aagc_body::Skeleton,
    fps: f64,
) -> Result<WorldTracks> {
    use aagc_body::Vec3;
    let shift = |p: &[Vec3], offset: Vec3| -> aagc_viz::Joints {
        std::array::from_fn(|j| {
            let q = p[j] + offset;
            [q.x, q.y, q.z]
        })
    };
    let estimate: Vec<Vec3> = poses
        .iter()
        .map(|p| p.root.map_or(Vec3::zeros(), |r| r.translation))
        .collect();
    let pred = poses
        .iter()
        .zip(&estimate)
        .map(|(p, t)| shift(&p.positions, *t))
        .collect();
    let (truth, drift) = match (&seq.truth, &seq.pelvis) {
        (Some(t), Some(pelvis)) => {
            let nodes = aagc_body::normalize::output_rotations(t, false);
            let local = aagc_viz::positions_from_nodes(&nodes, skeleton);
            let start = pelvis.first().copied().unwrap_or_default();
            let world = local
                .iter()
                .zip(&seq.sensors)
                .zip(pelvis)
                .map(|((joints, (ori, _)), p)| {
                    let r = ori[aagc_body::sensors::PELVIS_SENSOR];
                    let turned: Vec<Vec3> = joints.iter().map(|q| r * Vec3::from(*q)).collect();
                    shift(&turned, p - start)
                })
                .collect();
            let d = aagc_body::translation::translation_drift(&estimate, pelvis, fps)?;
            (Some(world), Some(d))
        }
        _ => (None, None),
    };
    Ok(WorldTracks { truth, pred, drift })
}

/// `--precision`: a weight precision by name (`f32`, `bf16`).
pub fn parse_precision(name: &str) -> std::result::Result<aagc_model::packed::Precision, String> {
    aagc_model::packed::Precision::parse(name).map_err(|e| e.to_string())
}
