//! Sequences to evaluate and their evaluation: loading prepared datasets, recordings and
//! in-memory test motion, then predicting and scoring every sequence with ground truth, in
//! parallel over `threads` workers.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aagc_body::graph::NUM_NODES;
use aagc_body::imu::Imu;
use aagc_body::normalize::{INPUT_FEATURES, network_input};
use aagc_body::{Body, Skeleton};
use aagc_data::formats::recording;
use aagc_data::perturb::{SensorNoise, perturb};
use aagc_data::pipeline::shard::{Dataset, SequenceData};
use aagc_data::prepare::{self, Outcome, PrepareOptions};
use aagc_data::procedural::{self, ProceduralOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{EvalError, Result};
use crate::predict::{Predictor, SensorFrame, sensor_frames};
use crate::score::{SeqScores, score};

/// One sequence to evaluate.
#[derive(Clone)]
pub struct EvalSeq {
    /// Its name.
    pub name: String,
    /// Network input `[T, 15, 12]` (pelvis-sensor frame, m/s²).
    pub x: Vec<f32>,
    /// Ground-truth node rotations `[T, 15, 9]` (pelvis frame), when the sequence has them.
    pub truth: Option<Vec<f32>>,
    /// The six sensors per frame, `[T]` (for streaming).
    pub sensors: Vec<SensorFrame>,
    /// The true root (pelvis) track, world, metres, `[T]`, with the ground truth (`None`
    /// without): what a root-motion head's trajectory is measured against.
    pub pelvis: Option<Vec<aagc_body::Vec3>>,
}

impl EvalSeq {
    /// From a prepared sequence; all-zero targets (a recording without ground truth) give
    /// `truth = None`.
    pub fn from_data(name: &str, d: SequenceData) -> EvalSeq {
        let truth = d.y.iter().any(|&v| v != 0.0).then_some(d.y);
        let pelvis = truth.as_ref().map(|_| {
            d.pelvis
                .chunks_exact(3)
                .map(|p| aagc_body::Vec3::new(p[0].into(), p[1].into(), p[2].into()))
                .collect()
        });
        EvalSeq {
            name: name.to_string(),
            sensors: sensor_frames(&d.imu_ori, &d.imu_acc),
            x: d.x,
            truth,
            pelvis,
        }
    }

    /// Frames `T`.
    pub fn frames(&self) -> usize {
        self.x.len() / (NUM_NODES * INPUT_FEATURES)
    }

    /// The same sequence as a real sensor set with the errors of `noise` would report it
    /// ([`aagc_data::perturb`]): its sensor data perturbed (one draw from `seed`) and the
    /// network input made from it again. The ground truth is unchanged.
    pub fn perturbed(&self, noise: &SensorNoise, seed: u64) -> EvalSeq {
        let imu = Imu {
            fps: aagc_data::TARGET_FPS,
            ori: self.sensors.iter().map(|f| f.0).collect(),
            acc: self.sensors.iter().map(|f| f.1).collect(),
        };
        let noisy = perturb(&imu, noise, &mut ChaCha8Rng::seed_from_u64(seed));
        EvalSeq {
            name: self.name.clone(),
            x: network_input(&noisy),
            truth: self.truth.clone(),
            sensors: noisy.ori.into_iter().zip(noisy.acc).collect(),
            pelvis: self.pelvis.clone(),
        }
    }
}

/// The source a prepared sequence of `../shared/data` came from, for per-source tables, from its
/// manifest `source` path: below a `corpus` folder the collection (`CMU ASF/AMC`, `CMU DAZ BVH`,
/// `CMU DAZ martial arts`, `CMU CC rig`, `AIST++`, `Bandai-Namco`; another folder by its
/// name), below `mocap` or `smpl_motion` `older clips`, anything else `other`.
pub fn source_label(source: &str) -> String {
    let comps: Vec<&str> = source
        .split(['/', '\\'])
        .filter(|c| !c.is_empty())
        .collect();
    if let Some(i) = comps.iter().rposition(|c| *c == "corpus") {
        let (a, b) = (comps.get(i + 1).copied(), comps.get(i + 2).copied());
        return match (a, b) {
            (Some("cmu"), Some("cyun9601_asfamc")) => "CMU ASF/AMC".into(),
            (Some("cmu"), Some("przestr_daz")) => "CMU DAZ BVH".into(),
            (Some("cmu"), Some("papagina_daz")) => "CMU DAZ martial arts".into(),
            (Some("cmu"), Some("dragonforged_ccrig")) => "CMU CC rig".into(),
            (Some("aistpp"), _) => "AIST++".into(),
            (Some("bandai_namco_nc"), _) => "Bandai-Namco".into(),
            (Some(a), Some(b)) => format!("corpus/{a}/{b}"),
            (Some(a), None) => format!("corpus/{a}"),
            _ => "other".into(),
        };
    }
    if comps.iter().any(|c| *c == "mocap" || *c == "smpl_motion") {
        return "older clips".into();
    }
    "other".into()
}

/// Every sequence [`EvalSeq::perturbed`], sequence `i` with seed `seed + i` (so a table is
/// reproducible and every model sees the same errors).
pub fn perturb_all(seqs: Vec<EvalSeq>, noise: &SensorNoise, seed: u64) -> Vec<EvalSeq> {
    seqs.iter()
        .enumerate()
        .map(|(i, s)| s.perturbed(noise, seed.wrapping_add(i as u64)))
        .collect()
}

/// Loads every sequence of a prepared dataset folder (`manifest.json` + shards).
pub fn load_dataset(dir: &Path) -> Result<Vec<EvalSeq>> {
    let ds = Dataset::open(dir)?;
    let mut seqs = Vec::with_capacity(ds.len());
    for i in 0..ds.len() {
        let name = ds.manifest().sequences[i].name.clone();
        let d = ds.load(i).map_err(|source| EvalError::LoadSequence {
            dataset: dir.to_path_buf(),
            name: name.clone(),
            source,
        })?;
        seqs.push(EvalSeq::from_data(&name, d));
    }
    Ok(seqs)
}

/// One sequence with what drawing or scoring it on the right skeleton needs.
pub struct Source {
    /// The sequence (`truth = None` for a recording, or a dataset sequence without targets).
    pub seq: EvalSeq,
    /// The body it was prepared on (SMPL neutral for a recording).
    pub body: Body,
    /// Frame rate, Hz.
    pub fps: f64,
}

/// One sequence of `data`: a prepared dataset (`manifest.json`; `sequence` picks one and may
/// be `None` when it holds one) or a recording folder (`ori.npy` + `acc.npy`,
/// [`aagc_data::formats::recording`]; no sequences, no ground truth).
pub fn load_source(data: &Path, sequence: Option<&str>) -> Result<Source> {
    if recording::is_recording_dir(data) && !data.join("manifest.json").exists() {
        if let Some(s) = sequence {
            return Err(EvalError::RecordingHasNoSequences {
                path: data.to_path_buf(),
                sequence: s.to_string(),
            });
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
            seq: EvalSeq {
                name,
                x: rec.x,
                truth: None,
                sensors,
                pelvis: None,
            },
            body: Body::Neutral,
            fps: rec.fps,
        });
    }
    if !data.join("manifest.json").is_file() {
        return Err(EvalError::input(
            data,
            "neither a prepared dataset (manifest.json) nor a recording folder (ori.npy + acc.npy)",
        ));
    }
    let ds = Dataset::open(data)?;
    let names: Vec<&str> = ds
        .manifest()
        .sequences
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    let index = match sequence {
        Some(s) => ds.find(s).ok_or_else(|| {
            EvalError::input(
                data,
                format!("no sequence `{s}`; available: {}", names.join(", ")),
            )
        })?,
        None if names.len() == 1 => 0,
        None => {
            return Err(EvalError::Ambiguous {
                path: data.to_path_buf(),
                count: names.len(),
                available: names.join(", "),
            });
        }
    };
    let meta = &ds.manifest().sequences[index];
    let d = ds.load(index).map_err(|source| EvalError::LoadSequence {
        dataset: data.to_path_buf(),
        name: meta.name.clone(),
        source,
    })?;
    Ok(Source {
        seq: EvalSeq::from_data(&meta.name, d),
        body: meta.body,
        fps: meta.fps,
    })
}

/// Built-in procedural test motion (SMPL neutral, `seconds` in total, seed `seed`) prepared in
/// memory, one sequence per clip.
pub fn procedural_sequences(seed: u64, seconds: f64) -> Result<Vec<EvalSeq>> {
    let opts = ProceduralOptions {
        seed,
        seconds,
        ..ProceduralOptions::default()
    };
    let mut seqs = Vec::new();
    for (name, motion) in procedural::generate(&opts) {
        let p = prepare::prepare_motion(
            &name,
            Path::new("builtin:procedural"),
            "procedural",
            motion.fps,
            opts.body,
            motion,
            aagc_body::imu::DEFAULT_SMOOTHING,
            vec![],
        )?;
        seqs.push(EvalSeq::from_data(&name, p.data));
    }
    Ok(seqs)
}

/// Motion files prepared in memory with the default options (files found under `paths` as
/// `aagc prepare` finds them; inputs that cannot be found are passed over, a file that
/// cannot be prepared is an error naming it).
pub fn prepare_files(paths: &[PathBuf]) -> Result<Vec<EvalSeq>> {
    let found = prepare::discover(paths);
    let opts = PrepareOptions::default();
    let mut seqs = Vec::new();
    for file in &found.files {
        for outcome in prepare::prepare_input(file, &opts) {
            match outcome {
                Outcome::Prepared(p) => seqs.push(EvalSeq::from_data(&p.meta.name, p.data)),
                Outcome::Skipped { .. } => {}
                Outcome::Failed(source) => {
                    return Err(EvalError::Prepare {
                        path: file.path.clone(),
                        source,
                    });
                }
            }
        }
    }
    Ok(seqs)
}

/// Predicts (offline, or streamed with `lookahead`) and scores every sequence with ground
/// truth on `skeleton`, `threads` sequences at a time; returns the scores (in input order,
/// with the prediction's frames per second) and the names of the sequences without ground
/// truth.
pub fn evaluate(
    predictor: &Predictor,
    seqs: Vec<EvalSeq>,
    lookahead: Option<usize>,
    threads: usize,
    skeleton: &Skeleton,
) -> Result<(Vec<SeqScores>, Vec<String>)> {
    let (with, without): (Vec<EvalSeq>, Vec<EvalSeq>) =
        seqs.into_iter().partition(|s| s.truth.is_some());
    let results = aagc_model::kernels::par_map(with, threads.max(1), |_, s| -> Result<SeqScores> {
        let t0 = Instant::now();
        let pred = predictor
            .predict(&s.x, &s.sensors, lookahead)
            .map_err(|e| e.in_sequence(&s.name))?;
        let secs = t0.elapsed().as_secs_f64().max(1e-9);
        let truth = s.truth.as_deref().expect("partitioned on truth");
        let mut sc = score(&s.name, &pred, truth, skeleton);
        sc.frames_per_s = s.frames() as f64 / secs;
        Ok(sc)
    });
    let scores = results.into_iter().collect::<Result<Vec<_>>>()?;
    Ok((scores, without.into_iter().map(|s| s.name).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Evaluation keeps the input order whatever the thread count, scores only the sequences
    /// with ground truth, and gives the same numbers on 1 and 2 threads.
    /// No errors leave a sequence as it is (to f32 rounding of the recomputed input); errors
    /// change the input, not the truth, and the same seed gives the same draw.
    #[test]
    fn source_labels() {
        let cases = [
            (
                "/d/shared/data/corpus/cmu/przestr_daz/data/08/08_02.bvh.gz",
                "CMU DAZ BVH",
            ),
            (
                "../shared/data/corpus/cmu/cyun9601_asfamc/data/x/02_01.amc.gz",
                "CMU ASF/AMC",
            ),
            (
                "corpus/cmu/dragonforged_ccrig/All_BVH/subjects/006/006_07.bvh.gz",
                "CMU CC rig",
            ),
            (
                "corpus/aistpp/motions/gPO_sFM_cAll_d12_mPO0_ch15.pkl",
                "AIST++",
            ),
            (
                "corpus/bandai_namco_nc/dataset/x/data/y.bvh.gz",
                "Bandai-Namco",
            ),
            ("corpus/newset/sub/a.bvh", "corpus/newset/sub"),
            ("../shared/data/mocap/cmu/131_03.bvh", "older clips"),
            ("../shared/data/smpl_motion/a.npz", "older clips"),
            ("/home/me/walk.bvh", "other"),
        ];
        for (src, want) in cases {
            assert_eq!(source_label(src), want, "{src}");
        }
    }

    #[test]
    fn perturbed_sequences() {
        let clip = procedural_sequences(3, 1.0).unwrap().remove(0);
        let same = clip.perturbed(&SensorNoise::none(), 1);
        let d = clip
            .x
            .iter()
            .zip(&same.x)
            .fold(0.0_f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(d < 1e-5, "{d}");
        let a = clip.perturbed(&SensorNoise::default(), 9);
        let b = clip.perturbed(&SensorNoise::default(), 9);
        assert_eq!(a.x, b.x);
        assert_eq!(a.truth, clip.truth);
        let d = clip
            .x
            .iter()
            .zip(&a.x)
            .fold(0.0_f32, |m, (p, q)| m.max((p - q).abs()));
        assert!(d > 1e-3, "the default errors change the input ({d})");
        let all = perturb_all(vec![clip.clone(), clip.clone()], &SensorNoise::default(), 9);
        assert_eq!(all[0].x, a.x);
        assert_ne!(all[1].x, a.x, "sequence 1 gets seed 10");
    }

    #[test]
    fn evaluate_over_threads() {
        let clip = procedural_sequences(7, 2.0).unwrap().remove(0);
        assert!(clip.frames() >= 90, "{} frames", clip.frames());
        // Three pieces of the clip: frames 0..40, 40..90 without ground truth, 50..90.
        let piece = |name: &str, t0: usize, t1: usize, truth: bool| EvalSeq {
            name: name.to_string(),
            x: clip.x[t0 * 180..t1 * 180].to_vec(),
            truth: truth.then(|| clip.truth.as_ref().unwrap()[t0 * 135..t1 * 135].to_vec()),
            sensors: clip.sensors[t0..t1].to_vec(),
            pelvis: None,
        };
        let seqs = vec![
            piece("a", 0, 40, true),
            piece("recording", 40, 90, false),
            piece("c", 50, 90, true),
        ];
        let config = aagc_model::ModelConfig::preset("small").unwrap();
        let params = aagc_model::Params::<f32>::init(&config, 1).unwrap();
        let p = Predictor::Network {
            config,
            params: Box::new(params),
            streaming: std::sync::OnceLock::new(),
        };
        let skeleton = Skeleton::smpl(Body::Neutral);
        let names = |s: &[SeqScores]| s.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
        let (one, unscored) = evaluate(&p, seqs.clone(), None, 1, &skeleton).unwrap();
        let (two, _) = evaluate(&p, seqs.clone(), None, 2, &skeleton).unwrap();
        assert_eq!(unscored, ["recording"]);
        assert_eq!(names(&one), ["a", "c"]);
        assert_eq!((one[0].frames, one[1].frames), (40, 40));
        assert_eq!(names(&one), names(&two));
        for (a, b) in one.iter().zip(&two) {
            assert_eq!(a.paper, b.paper, "{}", a.name);
            assert!(a.frames_per_s > 0.0);
        }
    }

    #[test]
    fn bad_sources_are_named() {
        let tmp = tempfile::tempdir().unwrap();
        let e = load_source(tmp.path(), None)
            .err()
            .expect("an empty folder");
        assert!(e.to_string().contains("neither a prepared dataset"), "{e}");
        let e = load_dataset(&tmp.path().join("missing"))
            .err()
            .expect("missing");
        assert!(e.to_string().contains("missing"), "{e}");
    }
}
