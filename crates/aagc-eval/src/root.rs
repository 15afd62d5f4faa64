//! How well a model with a root-motion head places the body in the world: per prepared
//! sequence, the root trajectory the runtime fuses (offline, or streamed with a lookahead)
//! against the sequence's own pelvis track ([`aagc_body::translation::translation_drift`]:
//! drift per metre walked, error at the end, mean error of the 10 s stretches — TransPose's
//! translation error over time), and the contact predictions against the labels.

use std::path::Path;

use aagc_body::Vec3;
use aagc_body::translation::{
    DriftMetrics, FusionOptions, feet_of, fuse_translation, translation_drift,
};
use aagc_data::pipeline::shard::Dataset;
use aagc_runtime::{Model, PoseFrame, Session, run_frames};
use aagc_train::root_fit::root_targets;
use serde::Serialize;

use crate::error::{EvalError, Result};
use crate::evaluate::source_label;
use crate::predict::sensor_frames;

/// One sequence's root figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RootScores {
    /// The sequence name.
    pub name: String,
    /// Its source collection ([`source_label`]).
    pub source: String,
    /// Drift of the fused trajectory.
    #[serde(serialize_with = "drift_json")]
    pub drift: DriftMetrics,
    /// Share of foot-frames whose contact is right at p = 0.5.
    pub contact_accuracy: f64,
}

fn drift_json<S: serde::Serializer>(
    d: &DriftMetrics,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    let finite = |v: f64| if v.is_finite() { Some(v) } else { None };
    serde_json::json!({
        "seconds": d.seconds,
        "path_m": d.path_m,
        "end_error_cm": d.end_error_cm,
        "cm_per_m": finite(d.cm_per_m),
        "mean_error_cm": finite(d.mean_error_cm),
        "error_after_10s_cm": finite(d.error_after_10s_cm),
    })
    .serialize(s)
}

/// The poses of `frames` offline ([`run_frames`]) or streamed with `lookahead` (a fresh
/// session, flushed at the end).
///
/// # Errors
/// A frame the runtime refuses.
pub fn poses(
    model: &Model,
    frames: &[aagc_runtime::SensorFrame],
    lookahead: Option<usize>,
) -> aagc_runtime::Result<Vec<PoseFrame>> {
    match lookahead {
        None => run_frames(model, frames, None),
        Some(l) => {
            let mut s = Session::new(model, l)?;
            let mut out = Vec::with_capacity(frames.len());
            for (o, a) in frames {
                out.extend(s.push(o, a)?);
            }
            out.extend(s.flush()?);
            Ok(out)
        }
    }
}

/// One sequence run through the model: its poses, its true pelvis track and contact labels.
struct Run {
    name: String,
    source: String,
    fps: f64,
    poses: Vec<PoseFrame>,
    truth: Vec<Vec3>,
    labels: Vec<f32>,
}

impl Run {
    fn contact_accuracy(&self) -> f64 {
        let mut right = 0usize;
        for (p, y) in self.poses.iter().zip(self.labels.chunks_exact(2)) {
            let c = p.root.map_or([0.0; 2], |r| r.contact);
            right += (0..2).filter(|&k| (c[k] > 0.5) == (y[k] > 0.5)).count();
        }
        right as f64 / (2 * self.poses.len()).max(1) as f64
    }

    fn scores(&self, estimate: &[Vec3]) -> Result<RootScores> {
        let drift = translation_drift(estimate, &self.truth, self.fps)
            .map_err(|e| EvalError::Options(e.to_string()).in_sequence(&self.name))?;
        Ok(RootScores {
            name: self.name.clone(),
            source: self.source.clone(),
            drift,
            contact_accuracy: self.contact_accuracy(),
        })
    }
}

/// Every sequence of `dir` through `model` (`threads` workers).
fn runs(model: &Model, dir: &Path, lookahead: Option<usize>, threads: usize) -> Result<Vec<Run>> {
    if model.root_head().is_none() {
        return Err(EvalError::Options(format!(
            "{}: the model has no root-motion head (give it one with `aagc fit-root`)",
            model.path().display()
        )));
    }
    let ds = Dataset::open(dir)?;
    let metas = ds.manifest().sequences.clone();
    let results = aagc_model::kernels::par_map(
        (0..metas.len()).collect(),
        threads.max(1),
        |_, i| -> Result<Run> {
            let meta = &metas[i];
            let data = ds
                .load(i)
                .map_err(|e| EvalError::from(e).in_sequence(&meta.name))?;
            let frames = sensor_frames(&data.imu_ori, &data.imu_acc);
            let poses = poses(model, &frames, lookahead)
                .map_err(|e| EvalError::from(e).in_sequence(&meta.name))?;
            let truth = data
                .pelvis
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0].into(), p[1].into(), p[2].into()))
                .collect();
            let (labels, _) = root_targets(&data, meta.body, meta.fps);
            Ok(Run {
                name: meta.name.clone(),
                source: source_label(&meta.source),
                fps: meta.fps,
                poses,
                truth,
                labels,
            })
        },
    );
    results.into_iter().collect()
}

/// Root figures of every sequence of the prepared dataset `dir` (`threads` workers): the
/// trajectory the runtime fuses with the model's own fusion options.
///
/// # Errors
/// A model without a root-motion head, a dataset that cannot be read, a frame the runtime
/// refuses (named with the sequence).
pub fn evaluate_root(
    model: &Model,
    dir: &Path,
    lookahead: Option<usize>,
    threads: usize,
) -> Result<Vec<RootScores>> {
    runs(model, dir, lookahead, threads)?
        .iter()
        .map(|r| {
            let estimate: Vec<Vec3> = r
                .poses
                .iter()
                .map(|p| p.root.map_or(Vec3::zeros(), |x| x.translation))
                .collect();
            r.scores(&estimate)
        })
        .collect()
}

/// The summary over the datasets `dirs` (offline) of the trajectories fused with each of
/// `candidates` instead of the model's own options: the network and head run once, the
/// fusion once per candidate. How `aagc fit-root` chooses the fusion on validation.
///
/// # Errors
/// Those of [`evaluate_root`], and candidates that are not blends.
pub fn fusion_grid(
    model: &Model,
    dirs: &[&Path],
    candidates: &[FusionOptions],
    threads: usize,
) -> Result<Vec<RootSummary>> {
    let mut all = Vec::new();
    for dir in dirs {
        all.extend(runs(model, dir, None, threads)?);
    }
    candidates
        .iter()
        .map(|opts| {
            let scores = all
                .iter()
                .map(|r| {
                    let contact: Vec<[f64; 2]> = r
                        .poses
                        .iter()
                        .map(|p| p.root.map_or([0.0; 2], |x| x.contact))
                        .collect();
                    let feet: Vec<[Vec3; 2]> =
                        r.poses.iter().map(|p| feet_of(&p.positions)).collect();
                    let velocity: Vec<Vec3> = r
                        .poses
                        .iter()
                        .map(|p| p.root.map_or(Vec3::zeros(), |x| x.velocity))
                        .collect();
                    let estimate =
                        fuse_translation(&contact, &feet, &velocity, r.fps, Vec3::zeros(), *opts)
                            .map_err(|e| EvalError::Options(e.to_string()).in_sequence(&r.name))?;
                    r.scores(&estimate)
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(RootSummary::of(&scores))
        })
        .collect()
}

/// Means over sequences of a group of [`RootScores`] (the NaN figures of short clips left
/// out of their means).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RootSummary {
    /// Sequences.
    pub sequences: usize,
    /// Seconds in all.
    pub seconds: f64,
    /// Metres of horizontal path in all.
    pub path_m: f64,
    /// Sum of end errors over sum of paths, cm per m (each clip's trajectory from its start).
    pub cm_per_m: f64,
    /// Mean end error, cm.
    pub end_error_cm: f64,
    /// Mean over the clips of 10 s or longer of their mean error after 10 s, cm (NaN: none).
    pub error_after_10s_cm: f64,
    /// Clips of 10 s or longer.
    pub long_clips: usize,
    /// Mean contact accuracy.
    pub contact_accuracy: f64,
}

impl RootSummary {
    /// The summary of `scores`.
    pub fn of(scores: &[RootScores]) -> RootSummary {
        let n = scores.len().max(1) as f64;
        let long: Vec<f64> = scores
            .iter()
            .map(|s| s.drift.error_after_10s_cm)
            .filter(|v| v.is_finite())
            .collect();
        let path: f64 = scores.iter().map(|s| s.drift.path_m).sum();
        let end: f64 = scores.iter().map(|s| s.drift.end_error_cm).sum();
        RootSummary {
            sequences: scores.len(),
            seconds: scores.iter().map(|s| s.drift.seconds).sum(),
            path_m: path,
            cm_per_m: if path > 0.0 { end / path } else { f64::NAN },
            end_error_cm: end / n,
            error_after_10s_cm: if long.is_empty() {
                f64::NAN
            } else {
                long.iter().sum::<f64>() / long.len() as f64
            },
            long_clips: long.len(),
            contact_accuracy: scores.iter().map(|s| s.contact_accuracy).sum::<f64>() / n,
        }
    }
}

/// The table of `rows` (label, summary): one line each.
pub fn root_table(rows: &[(String, RootSummary)]) -> String {
    let mut out = String::from(
        "| data | seqs | minutes | path m | drift cm/m | end err cm | err after 10 s cm (clips) | contact right |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (label, s) in rows {
        out.push_str(&format!(
            "| {label} | {} | {:.1} | {:.0} | {:.1} | {:.1} | {:.1} ({}) | {:.1}% |\n",
            s.sequences,
            s.seconds / 60.0,
            s.path_m,
            s.cm_per_m,
            s.end_error_cm,
            s.error_after_10s_cm,
            s.long_clips,
            100.0 * s.contact_accuracy
        ));
    }
    out
}
