//! The training loop: seeded batches and dropout, LLW loss, Adam with decay and clipping,
//! validation, JSONL metrics and resumable checkpoints.
//!
//! Reproducibility: the parameters are initialised from `seed`; the batch and the dropout masks
//! of update `k` come from a ChaCha8 stream `(seed, k)`, so they depend on nothing but the seed
//! and the step. With one thread the computation is deterministic, so a run resumed from a
//! checkpoint continues exactly as the uninterrupted run would.
//!
//! Gradients come from the fast implementation (`fast_grad`, tested against the reference
//! backward), validation from `aagc_model::fast::forward`; both give bitwise-identical results
//! for any thread count.
//!
//! Loss: LLW-weighted (paper Eq. 5) unless [`TrainOptions::llw`] is false (the no-LLW
//! ablation, `aagc train --no-llw`): then the training loss weights every node 1.0. Validation
//! always reports the LLW loss and the metrics, so runs with and without LLW compare directly.
//!
//! Every cell kind of `aagc_model::config::CellKind` trains through the same loop: the gradient
//! comes from [`crate::fast_grad::loss_and_grad_weighted`], which dispatches on the kind; a
//! TransPose-style pipeline's from [`crate::tp::loss_and_grad_chain`] (each stage on the same
//! fast kernels, its own dropout masks, drawn after stage 3's from the step's stream).
//!
//! Dropout masks are shared over the frames of a window (the Keras LSTM `dropout` /
//! `recurrent_dropout` form, which the paper's TensorFlow code used).
//!
//! Model selection: every validation that improves on the best so far (on
//! [`ValLog::selection_ang_err`]: the perturbed validation Ang Err when
//! [`TrainOptions::val_perturb`] is set, else the clean one) writes its parameters to
//! `RUN/best/` ([`BEST_DIR`]), so the stopping point is chosen on validation data only; the
//! last parameters stay in `RUN/model.safetensors` and the checkpoints.

use crate::batch::{Batch, BatchSpec, Sequence, sample_batch};
use crate::checkpoint::{self, TrainState};
use crate::error::{Result, TrainError};
use crate::loss::{UNIFORM_WEIGHTS, llw_loss};
use crate::optim::Adam;
use crate::options::TrainOptions;
use aagc_body::Skeleton;
use aagc_body::graph::LLW_WEIGHTS;
use aagc_body::metrics::{MeanStd, paper_errors};
use aagc_body::normalize::{network_input, output_rotations};
use aagc_data::perturb::{SensorNoise, perturb};
use aagc_model::params::Dims;
use aagc_model::reference::{Dropout, SeqShape};
use aagc_model::{ModelConfig, Params};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The folder of a run that holds the parameters of the best validation so far
/// (`model.safetensors`, `config.json`, `val.json`): a run folder of its own for `aagc eval`,
/// `aagc export` and `aagc train --init`. Chosen on [`ValLog::selection_ang_err`].
pub const BEST_DIR: &str = "best";

/// Seed of the fixed sensor-error draw of validation sequence `i`: `VAL_PERTURB_SEED + i`.
pub const VAL_PERTURB_SEED: u64 = 0x5e_11_50_12;

/// One logged training update.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepLog {
    /// Updates made (1-based: the update just done).
    pub step: u64,
    /// Training loss of the batch: LLW-weighted, or uniform when [`TrainOptions::llw`] is false.
    pub loss: f64,
    /// Learning rate used.
    pub lr: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Training frames per second over the last logged interval.
    pub frames_per_s: f64,
}

/// One validation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValLog {
    /// Updates made.
    pub step: u64,
    /// LLW loss over the validation sequences (mean over frames).
    pub loss: f64,
    /// Ang Err, degrees (mean over sequences of the per-sequence frame means).
    pub ang_err_deg: f64,
    /// Pos Err, centimetres.
    pub pos_err_cm: f64,
    /// DIP Err, degrees.
    pub dip_err_deg: f64,
    /// The same metrics on the validation sequences with sensor errors
    /// ([`TrainOptions::val_perturb`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perturbed: Option<ValErrors>,
}

/// Validation errors on perturbed sensor data.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValErrors {
    /// Ang Err, degrees.
    pub ang_err_deg: f64,
    /// Pos Err, centimetres.
    pub pos_err_cm: f64,
    /// DIP Err, degrees.
    pub dip_err_deg: f64,
}

impl ValLog {
    /// What the best model is chosen on: the perturbed Ang Err when there is one, else the clean
    /// Ang Err.
    pub fn selection_ang_err(&self) -> f64 {
        self.perturbed.map_or(self.ang_err_deg, |p| p.ang_err_deg)
    }
}

/// What the loop reports as it goes.
#[derive(Clone, Debug)]
pub enum Event {
    /// A training update (every update; `logged` when it went to the log).
    Step {
        /// The update.
        log: StepLog,
        /// Whether it was written to `metrics.jsonl`.
        logged: bool,
    },
    /// A validation.
    Val(ValLog),
    /// A checkpoint was written.
    Checkpoint(PathBuf),
    /// A validation improved on the best so far; its parameters are in [`BEST_DIR`].
    Best(ValLog),
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Line {
    Train(StepLog),
    Val(ValLog),
}

/// What update `step` (0-based) of a run with `opts` trains on: the batch of windows, then the
/// dropout masks, both drawn from the step's own random stream (see the module doc). The
/// training loop and every test that recomputes an update use this one function.
pub fn step_inputs(
    seqs: &[Sequence],
    opts: &TrainOptions,
    config: &ModelConfig,
    dims: &Dims,
    step: u64,
) -> (Batch, Dropout<f32>) {
    let mut rng = rng_for(opts.seed, step);
    let spec = BatchSpec {
        batch: opts.batch,
        window: opts.window,
        cda: opts.cda,
        perturb: opts.perturb,
    };
    let batch = sample_batch(seqs, spec, &mut rng);
    let sample = |rng: &mut ChaCha8Rng| {
        Dropout::<f32>::sample(
            rng,
            dims,
            &batch.shape,
            config.dropout_input,
            config.dropout_hidden,
            false,
        )
    };
    let mut dropout = sample(&mut rng);
    if config.is_tp() {
        // Every stage has the same cells (one size), each its own masks.
        dropout.stages = (1..aagc_model::config::TP_STAGES)
            .map(|_| sample(&mut rng))
            .collect();
    }
    (batch, dropout)
}

fn rng_for(seed: u64, step: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step);
    rng
}

/// Validation metrics of `params` on whole sequences (no dropout); with `noise`, also on the
/// sequences' sensor data with those errors (draw `VAL_PERTURB_SEED + i` for sequence `i`;
/// sequences without sensor data count clean).
pub fn validate(
    params: &Params<f32>,
    seqs: &[Sequence],
    skeleton: &Skeleton,
    threads: usize,
    noise: Option<&SensorNoise>,
) -> Result<ValLog> {
    let (mut loss_sum, mut frames) = (0.0, 0usize);
    let (mut ang, mut pos, mut dip) = (vec![], vec![], vec![]);
    let (mut p_ang, mut p_pos, mut p_dip) = (vec![], vec![], vec![]);
    let rots = |v: &[f32]| output_rotations(v, true);
    for (i, s) in seqs.iter().enumerate() {
        let shape = SeqShape::full(1, s.frames);
        let pred = aagc_model::fast::forward(params, &s.x, &shape, None, threads.max(1))?;
        loss_sum += f64::from(llw_loss(&pred, &s.y, &shape)?) * s.frames as f64;
        frames += s.frames;
        let truth = rots(&s.y);
        let m = paper_errors(&rots(&pred), &truth, skeleton, 60.0).means();
        ang.push(m.ang_err_deg);
        pos.push(m.pos_err_cm);
        dip.push(m.dip_err_deg);
        if let Some(noise) = noise {
            let m = match &s.imu {
                Some(imu) => {
                    let mut rng = ChaCha8Rng::seed_from_u64(VAL_PERTURB_SEED + i as u64);
                    let x = network_input(&perturb(imu, noise, &mut rng));
                    let pred = aagc_model::fast::forward(params, &x, &shape, None, threads.max(1))?;
                    paper_errors(&rots(&pred), &truth, skeleton, 60.0).means()
                }
                None => m,
            };
            p_ang.push(m.ang_err_deg);
            p_pos.push(m.pos_err_cm);
            p_dip.push(m.dip_err_deg);
        }
    }
    Ok(ValLog {
        step: 0,
        loss: loss_sum / frames.max(1) as f64,
        ang_err_deg: MeanStd::of(ang).mean,
        pos_err_cm: MeanStd::of(pos).mean,
        dip_err_deg: MeanStd::of(dip).mean,
        perturbed: noise.map(|_| ValErrors {
            ang_err_deg: MeanStd::of(p_ang).mean,
            pos_err_cm: MeanStd::of(p_pos).mean,
            dip_err_deg: MeanStd::of(p_dip).mean,
        }),
    })
}

/// The best validation recorded in `run`'s [`BEST_DIR`], if any (restoring a best folder whose
/// replacement was interrupted).
pub fn best_so_far(run: &Path) -> Result<Option<ValLog>> {
    let best = run.join(BEST_DIR);
    let old = run.join(format!(".{BEST_DIR}.old"));
    if !best.exists() && old.exists() {
        std::fs::rename(&old, &best).map_err(|e| TrainError::io(&best, e))?;
    }
    let path = best.join("val.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(
            serde_json::from_str(&text).map_err(|e| TrainError::run(&path, e.to_string()))?,
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(TrainError::io(&path, e)),
    }
}

/// Writes `params` as the run's best ([`BEST_DIR`]): a complete folder made beside it, then
/// swapped in (the previous best stays until the new one is complete).
fn save_best(run: &Path, config: &ModelConfig, params: &Params<f32>, v: &ValLog) -> Result<()> {
    checkpoint::remove_stale_dirs(run);
    let tmp = run.join(format!(".{BEST_DIR}.{}.tmp", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    params.save(&tmp.join("model.safetensors"), config)?;
    let json = serde_json::to_vec_pretty(v).expect("validation serialises");
    aagc_body::atomic::write_atomic(&tmp.join("val.json"), &json)?;
    let best = run.join(BEST_DIR);
    let old = run.join(format!(".{BEST_DIR}.old"));
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| TrainError::io(&old, e))?;
    }
    if best.exists() {
        std::fs::rename(&best, &old).map_err(|e| TrainError::io(&best, e))?;
    }
    std::fs::rename(&tmp, &best).map_err(|e| TrainError::io(&best, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| TrainError::io(&old, e))?;
    }
    Ok(())
}

/// Keeps the lines of `metrics.jsonl` up to `step` (used on resume), atomically.
fn truncate_log(path: &Path, step: u64) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let mut kept = String::new();
    for line in text.lines() {
        let keep = match serde_json::from_str::<Line>(line) {
            Ok(Line::Train(l)) => l.step <= step,
            Ok(Line::Val(l)) => l.step <= step,
            Err(_) => false, // a line cut by a crash
        };
        if keep {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    Ok(aagc_body::atomic::write_atomic(path, kept.as_bytes())?)
}

/// Trains in `run` (created if needed). With `resume`, continues from the newest checkpoint of
/// `run` (its options win, except `steps` and `threads` from `options`); without, `run` must not
/// hold a checkpoint yet.
///
/// With [`TrainOptions::init`] (fine-tuning) a new run starts from those parameters, whose
/// configuration must equal `config`, with a fresh Adam state (zero moments, step 0, the
/// learning-rate schedule from its start) and the batches and dropout of a new run with `seed`;
/// the init parameters are validated once before the first update (a `val` line with step 0).
pub fn train(
    run: &Path,
    config: &ModelConfig,
    options: &TrainOptions,
    data: (&[PathBuf], &[Sequence]),
    val: (&[PathBuf], &[Sequence]),
    resume: bool,
    on_event: &mut dyn FnMut(Event),
) -> Result<(Params<f32>, Option<ValLog>)> {
    if options.batch == 0 || options.window < 4 || options.steps == 0 {
        return Err(TrainError::Options(format!(
            "need --steps ≥ 1, --batch ≥ 1 and --window ≥ 4 (got {}, {}, {})",
            options.steps, options.batch, options.window
        )));
    }
    if data.1.is_empty() {
        return Err(TrainError::Options("no training sequences".into()));
    }
    std::fs::create_dir_all(run).map_err(|e| TrainError::io(run, e))?;
    let log_path = run.join("metrics.jsonl");
    let (config, mut params, mut adam, mut opts, start) = if resume {
        let ck = checkpoint::load_latest(run)?;
        let mut opts = ck.state.options.clone();
        opts.steps = options.steps;
        opts.threads = options.threads;
        truncate_log(&log_path, ck.state.step)?;
        (ck.config, ck.params, ck.adam, opts, ck.state.step)
    } else {
        if run.join("checkpoints").join("latest").exists() {
            return Err(TrainError::run(
                run,
                "holds a training run already: pass --resume to continue it, or choose another --out",
            ));
        }
        config.validate()?;
        let params = match &options.init {
            Some(path) => {
                let (init_config, params) = checkpoint::load_init(path)?;
                if init_config != *config {
                    return Err(TrainError::run(
                        path,
                        format!(
                            "its network configuration (`{}`, hidden {}) differs from the one asked for (`{}`, hidden {})",
                            init_config.name, init_config.hidden, config.name, config.hidden
                        ),
                    ));
                }
                params
            }
            None => Params::<f32>::init(config, options.seed)?,
        };
        let adam = Adam::new(options.adam.clone(), &params);
        let _ = std::fs::remove_file(&log_path);
        (config.clone(), params, adam, options.clone(), 0)
    };
    opts.adam = adam.config.clone();
    let dims = params.dims()?;
    let skeleton = Skeleton::default();
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| TrainError::io(&log_path, e))?;
    let mut write_line = |line: &Line| -> Result<()> {
        let mut s = serde_json::to_string(line).expect("log line serialises");
        s.push('\n');
        log.write_all(s.as_bytes())
            .and_then(|_| log.flush())
            .map_err(|e| TrainError::io(&log_path, e))
    };
    let state = |step: u64| TrainState {
        step,
        options: opts.clone(),
        data: data.0.to_vec(),
        val: val.0.to_vec(),
        created_by: format!("aagc-train {}", env!("CARGO_PKG_VERSION")),
    };
    let mut last_val = None;
    let mut best = if start == 0 {
        let _ = std::fs::remove_dir_all(run.join(BEST_DIR));
        None
    } else {
        best_so_far(run)?.map(|v| v.selection_ang_err())
    };
    let mut record =
        |v: &ValLog, params: &Params<f32>, on_event: &mut dyn FnMut(Event)| -> Result<()> {
            let sel = v.selection_ang_err();
            if best.is_none_or(|b| sel < b) {
                save_best(run, &config, params, v)?;
                best = Some(sel);
                on_event(Event::Best(v.clone()));
            }
            Ok(())
        };
    if start == 0 && opts.init.is_some() && !val.1.is_empty() {
        let v = validate(
            &params,
            val.1,
            &skeleton,
            opts.threads,
            opts.val_perturb.as_ref(),
        )?;
        write_line(&Line::Val(v.clone()))?;
        on_event(Event::Val(v.clone()));
        record(&v, &params, on_event)?;
        last_val = Some(v);
    }
    let mut interval = (Instant::now(), 0usize);
    for step in start..opts.steps {
        let (batch, dropout) = step_inputs(data.1, &opts, &config, &dims, step);
        let weights = if opts.llw {
            &LLW_WEIGHTS
        } else {
            &UNIFORM_WEIGHTS
        };
        let (x, y, shape) = (&batch.x, &batch.y, &batch.shape);
        let threads = opts.threads.max(1);
        let g = if params.is_tp() {
            let stage = crate::tp::FastStage { threads };
            crate::tp::loss_and_grad_chain(&stage, &params, x, y, shape, Some(&dropout), weights)
        } else {
            crate::fast_grad::loss_and_grad_weighted(
                &params,
                x,
                y,
                shape,
                Some(&dropout),
                threads,
                weights,
            )
        }?;
        let info = adam.update(&mut params, &g.params);
        interval.1 += batch.shape.valid_frames();
        let done = step + 1;
        let logged = done % opts.log_every.max(1) == 0 || done == opts.steps;
        let elapsed = interval.0.elapsed().as_secs_f64().max(1e-9);
        let entry = StepLog {
            step: done,
            loss: f64::from(g.loss),
            lr: info.lr,
            grad_norm: info.grad_norm,
            frames_per_s: interval.1 as f64 / elapsed,
        };
        if !entry.loss.is_finite() {
            return Err(TrainError::run(
                run,
                format!(
                    "loss is {} at step {done}; stopping (last checkpoint kept)",
                    entry.loss
                ),
            ));
        }
        if logged {
            write_line(&Line::Train(entry.clone()))?;
            interval = (Instant::now(), 0);
        }
        on_event(Event::Step { log: entry, logged });
        if !val.1.is_empty() && (done % opts.val_every.max(1) == 0 || done == opts.steps) {
            let mut v = validate(
                &params,
                val.1,
                &skeleton,
                opts.threads,
                opts.val_perturb.as_ref(),
            )?;
            v.step = done;
            write_line(&Line::Val(v.clone()))?;
            on_event(Event::Val(v.clone()));
            record(&v, &params, on_event)?;
            last_val = Some(v);
        }
        if done % opts.checkpoint_every.max(1) == 0 || done == opts.steps {
            let path = checkpoint::save(run, &config, &params, &adam, &state(done))?;
            on_event(Event::Checkpoint(path));
        }
    }
    Ok((params, last_val))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::AdamConfig;
    use aagc_body::graph::NUM_NODES;
    use rand::Rng;

    fn toy_sequences(n: usize, frames: usize, seed: u64) -> Vec<Sequence> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| Sequence {
                name: format!("toy{i}"),
                frames,
                x: (0..frames * NUM_NODES * 12)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect(),
                y: (0..frames * NUM_NODES * 9)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect(),
                imu: None,
            })
            .collect()
    }

    fn opts(steps: u64) -> TrainOptions {
        TrainOptions {
            steps,
            batch: 2,
            window: 12,
            val_every: 3,
            checkpoint_every: 3,
            log_every: 1,
            ..TrainOptions::default()
        }
    }

    fn train_lines(run: &Path) -> Vec<(u64, f64, f64, f64)> {
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .filter_map(|l| match serde_json::from_str::<Line>(l).unwrap() {
                Line::Train(s) => Some((s.step, s.loss, s.lr, s.grad_norm)),
                Line::Val(_) => None,
            })
            .collect()
    }

    /// A run stopped after a checkpoint and resumed continues exactly as the uninterrupted run:
    /// same losses, gradient norms and final parameters, bit for bit (one thread).
    #[test]
    fn resumed_run_continues_identically() {
        resumes_identically(&ModelConfig::with_hidden("tiny", 4));
    }

    /// The same for a TransPose-style pipeline (three stages' parameters, Adam moments and
    /// dropout masks); its saved model reloads as the pipeline, bit for bit.
    #[test]
    fn a_resumed_pipeline_continues_identically() {
        let cfg = ModelConfig {
            pipeline: aagc_model::config::Pipeline::TransPose,
            ..ModelConfig::with_hidden("tiny-tp", 4)
        };
        let tmp = resumes_identically(&cfg);
        let (back_cfg, back) =
            Params::<f32>::load(&tmp.path().join("a/model.safetensors")).unwrap();
        assert_eq!(back_cfg, cfg);
        assert_eq!(back.stages.len(), 2);
        let (_, best) = Params::<f32>::load(&tmp.path().join("a/best/model.safetensors")).unwrap();
        assert!(best.is_tp());
    }

    fn resumes_identically(cfg: &ModelConfig) -> tempfile::TempDir {
        let cfg = cfg.clone();
        let data = toy_sequences(3, 20, 1);
        let val = toy_sequences(1, 15, 2);
        let tmp = tempfile::tempdir().unwrap();
        let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
        let none: &[PathBuf] = &[];
        let (pa, _) = train(
            &a,
            &cfg,
            &opts(9),
            (none, &data),
            (none, &val),
            false,
            &mut |_| {},
        )
        .unwrap();
        train(
            &b,
            &cfg,
            &opts(4),
            (none, &data),
            (none, &val),
            false,
            &mut |_| {},
        )
        .unwrap();
        // Steps 4 was checkpointed (the end); drop it to resume from the step-3 checkpoint as a
        // killed run would, with a log line (step 4) past the checkpoint.
        let ck = b.join("checkpoints");
        std::fs::remove_dir_all(ck.join("step-00000004")).unwrap();
        std::fs::write(ck.join("latest"), "step-00000003").unwrap();
        let (pb, _) = train(
            &b,
            &cfg,
            &opts(9),
            (none, &data),
            (none, &val),
            true,
            &mut |_| {},
        )
        .unwrap();
        assert!(pa == pb, "final parameters differ");
        assert_eq!(train_lines(&a), train_lines(&b));
        assert_eq!(train_lines(&b).len(), 9);
        // Without --resume an existing run is refused.
        let err = train(
            &b,
            &cfg,
            &opts(9),
            (none, &data),
            (none, &val),
            false,
            &mut |_| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("--resume"), "{err}");
        tmp
    }

    /// Every cell kind trains through the same loop (tiny sizes). For gcn-lstm and flat-lstm
    /// every `*.A` is bitwise unchanged after the Adam updates while the other tensors moved;
    /// for aagc-lstm and g-gru the `A` move (so the check can fail). Validation runs too.
    #[test]
    fn every_cell_kind_trains_and_frozen_adjacencies_stay() {
        use aagc_model::CellKind;
        let data = toy_sequences(2, 20, 7);
        let val = toy_sequences(1, 12, 8);
        let none: &[PathBuf] = &[];
        for kind in CellKind::ALL {
            let mut cfg = ModelConfig {
                cell: kind,
                ..ModelConfig::with_hidden("tiny", 4)
            };
            if kind == CellKind::FlatLstm {
                cfg = ModelConfig {
                    hidden: 5,
                    ..ModelConfig::preset("flat-lstm").unwrap()
                };
            }
            let init = Params::<f32>::init(&cfg, 1).unwrap();
            let tmp = tempfile::tempdir().unwrap();
            let (p, v) = train(
                tmp.path(),
                &cfg,
                &opts(4),
                (none, &data),
                (none, &val),
                false,
                &mut |_| {},
            )
            .unwrap();
            let v = v.expect("validated");
            assert!(
                v.loss.is_finite() && v.ang_err_deg.is_finite(),
                "{kind}: {v:?}"
            );
            for ((name, a), (_, b)) in init.tensors().into_iter().zip(p.tensors()) {
                let same = a == b;
                if name.ends_with(".A") {
                    assert_eq!(same, kind.frozen_adjacency(), "{kind} {name}");
                } else if name.ends_with(".W") {
                    assert!(!same, "{kind} {name} did not train");
                }
            }
            let (c2, p2) = checkpoint::load_init(tmp.path()).unwrap();
            assert_eq!((c2.cell, p2), (kind, p));
            println!("{kind}: 4 steps, val LLW loss {:.4}", v.loss);
        }
    }

    /// `llw = false` trains on the uniform loss: the first logged loss is the uniform loss of
    /// the init parameters on the batch and dropout of (seed, 0), recomputed here from the
    /// prediction, and the LLW run's is the LLW loss of the same prediction (`validate` has no
    /// weight option: it always reports the LLW loss).
    #[test]
    fn no_llw_trains_on_the_uniform_loss() {
        let cfg = ModelConfig::with_hidden("tiny", 4);
        let data = toy_sequences(2, 20, 1);
        let none: &[PathBuf] = &[];
        let tmp = tempfile::tempdir().unwrap();
        let o = TrainOptions {
            llw: false,
            ..opts(1)
        };
        train(
            &tmp.path().join("u"),
            &cfg,
            &o,
            (none, &data),
            (none, &[]),
            false,
            &mut |_| {},
        )
        .unwrap();
        train(
            &tmp.path().join("l"),
            &cfg,
            &opts(1),
            (none, &data),
            (none, &[]),
            false,
            &mut |_| {},
        )
        .unwrap();
        let init = Params::<f32>::init(&cfg, o.seed).unwrap();
        let (batch, dropout) = step_inputs(&data, &o, &cfg, &init.dims().unwrap(), 0);
        let pred =
            aagc_model::fast::forward(&init, &batch.x, &batch.shape, Some(&dropout), 1).unwrap();
        let uniform =
            crate::loss::weighted_loss(&pred, &batch.y, &batch.shape, &UNIFORM_WEIGHTS).unwrap();
        let llw = llw_loss(&pred, &batch.y, &batch.shape).unwrap();
        const LOSS_REL_TOL: f64 = 1e-6;
        let (lu, ll) = (
            train_lines(&tmp.path().join("u"))[0].1,
            train_lines(&tmp.path().join("l"))[0].1,
        );
        assert!(
            (lu - f64::from(uniform)).abs() < LOSS_REL_TOL * lu,
            "{lu} vs {uniform}"
        );
        assert!(
            (ll - f64::from(llw)).abs() < LOSS_REL_TOL * ll,
            "{ll} vs {llw}"
        );
        assert!(lu > 1.5 * ll, "uniform {lu} vs LLW {ll}");
        // Old state.json files (no `llw`) read as LLW.
        let mut j = serde_json::to_value(TrainOptions::default()).unwrap();
        j.as_object_mut().unwrap().remove("llw");
        assert!(serde_json::from_value::<TrainOptions>(j).unwrap().llw);
    }

    /// The loss on a fixed, learnable toy problem falls: the target is the identity rotation
    /// on every node (reachable through the output bias alone).
    #[test]
    fn loss_falls_on_a_learnable_problem() {
        let cfg = ModelConfig {
            dropout_input: 0.0,
            dropout_hidden: 0.0,
            ..ModelConfig::with_hidden("tiny", 6)
        };
        let mut data = toy_sequences(2, 16, 5);
        for s in &mut data {
            for (i, v) in s.y.iter_mut().enumerate() {
                *v = if [0, 4, 8].contains(&(i % 9)) {
                    1.0
                } else {
                    0.0
                };
            }
        }
        let tmp = tempfile::tempdir().unwrap();
        let none: &[PathBuf] = &[];
        let o = TrainOptions {
            steps: 60,
            batch: 2,
            window: 16,
            val_every: 1000,
            checkpoint_every: 1000,
            log_every: 1,
            cda: false,
            adam: AdamConfig {
                lr: 1e-2,
                ..AdamConfig::default()
            },
            ..TrainOptions::default()
        };
        let mut losses = vec![];
        train(
            tmp.path(),
            &cfg,
            &o,
            (none, &data),
            (none, &[]),
            false,
            &mut |e| {
                if let Event::Step { log, .. } = e {
                    losses.push(log.loss);
                }
            },
        )
        .unwrap();
        let first: f64 = losses[..5].iter().sum::<f64>() / 5.0;
        let last: f64 = losses[losses.len() - 5..].iter().sum::<f64>() / 5.0;
        assert!(last < 0.5 * first, "loss {first} -> {last}");
    }

    /// Fine-tuning (`init`): the run starts from the given parameters with a fresh Adam. Its
    /// first update equals one fresh-Adam step on the init parameters with the batch and dropout
    /// of (seed, step 0); its first logged loss is the init parameters' loss on that batch; the
    /// step-0 validation is the init parameters' validation. A configuration mismatch is refused.
    #[test]
    fn init_starts_from_given_parameters_with_fresh_adam() {
        let cfg = ModelConfig::with_hidden("tiny", 4);
        let data = toy_sequences(3, 20, 1);
        let val = toy_sequences(1, 15, 2);
        let tmp = tempfile::tempdir().unwrap();
        let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
        let none: &[PathBuf] = &[];
        train(
            &a,
            &cfg,
            &opts(3),
            (none, &data),
            (none, &val),
            false,
            &mut |_| {},
        )
        .unwrap();
        let (_, init) = checkpoint::load_init(&a).unwrap();
        let o = TrainOptions {
            init: Some(a.clone()),
            seed: 5,
            ..opts(1)
        };
        let mut vals = vec![];
        let (pb, _) = train(&b, &cfg, &o, (none, &data), (none, &val), false, &mut |e| {
            if let Event::Val(v) = e {
                vals.push(v);
            }
        })
        .unwrap();
        let (batch, dropout) = step_inputs(&data, &o, &cfg, &init.dims().unwrap(), 0);
        let g = crate::fast_grad::loss_and_grad(
            &init,
            &batch.x,
            &batch.y,
            &batch.shape,
            Some(&dropout),
            1,
        )
        .unwrap();
        let mut adam = Adam::new(o.adam.clone(), &init);
        let mut expected = init.clone();
        adam.update(&mut expected, &g.params);
        assert!(
            expected == pb,
            "one fresh Adam step from the init parameters"
        );
        assert_eq!(train_lines(&b)[0].1, f64::from(g.loss));
        let v0 = validate(&init, &val, &Skeleton::default(), 1, None).unwrap();
        assert_eq!(vals[0], v0, "step-0 validation of the init parameters");
        assert_eq!(vals.len(), 2);

        let other = ModelConfig::with_hidden("tiny", 5);
        let err = train(
            &tmp.path().join("c"),
            &other,
            &o,
            (none, &data),
            (none, &val),
            false,
            &mut |_| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("differs"), "{err}");
        let missing = TrainOptions {
            init: Some(tmp.path().join("nope")),
            ..o
        };
        let err = train(
            &tmp.path().join("d"),
            &cfg,
            &missing,
            (none, &data),
            (none, &val),
            false,
            &mut |_| {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("nope"), "{err}");
    }
}
