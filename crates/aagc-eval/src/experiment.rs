//! The comparison of every variant (AAGC-LSTM, the baselines, the ablations) at the same budget
//! on the same data with several seeds, evaluated on held-out datasets, in the shape of the
//! paper's Tables 1 and 2.
//!
//! Every run is an ordinary training run folder under `OUT/<variant>/seed<k>/` ([`run_dir`]);
//! a finished run leaves `eval.json` there ([`RunResult`]), so an interrupted experiment
//! continues where it stopped: finished runs are skipped ([`finished_run`]), unfinished ones
//! resume from their newest checkpoint ([`should_resume`]). Runs are taken from one queue by
//! [`ExperimentOptions::jobs`] workers; the first failure stops the workers from taking more.
//! Cells of the tables are mean ± std over seeds of the per-seed value, which is itself the
//! mean over the dataset's sequences of the per-sequence frame means ([`crate::score`]).
//! [`Experiment::write_results`] writes the tables to `OUT/results.md` and everything to
//! `OUT/results.json`.
//!
//! Progress goes through [`Progress`] (the CLI draws progress bars with it).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use aagc_body::metrics::MeanStd;
use aagc_body::{Body, Skeleton};
use aagc_model::ModelConfig;
use aagc_model::config::AdjacencyInit;
use aagc_train::batch::Sequence;
use aagc_train::options::TrainOptions;
use aagc_train::train::{Event, train};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::error::{EvalError, Result};
use crate::evaluate::{EvalSeq, evaluate, load_dataset};
use crate::predict::Predictor;
use crate::score::{SeqScores, Summary, pm};

/// One trained variant of the comparison.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Variant {
    /// Folder name and selection key.
    pub key: &'static str,
    /// Row label in the tables.
    pub label: &'static str,
    /// Network preset.
    pub preset: &'static str,
    /// Longitudinal loss weighting.
    pub llw: bool,
    /// Contralateral data augmentation.
    pub cda: bool,
    /// Which table: 1 (cells) or 2 (ablations); the full model is in both.
    pub tables: &'static [u8],
    /// The adjacency initialisation, when not the preset's.
    pub adjacency: Option<AdjacencyInit>,
}

/// The variants, in table order.
pub const VARIANTS: [Variant; 10] = [
    Variant {
        key: "aagc-lstm",
        label: "AAGC-LSTM (ours)",
        preset: "small",
        llw: true,
        cda: true,
        tables: &[1, 2],
        adjacency: None,
    },
    Variant {
        key: "flat-lstm",
        label: "flat BiLSTM (DIP-style)",
        preset: "flat-lstm",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "gcn-lstm",
        label: "GCN-LSTM (fixed Kipf A)",
        preset: "gcn-lstm",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "g-gru",
        label: "G-GRU (paper's count)",
        preset: "g-gru",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "gru",
        label: "graph GRU (3 gates)",
        preset: "gru",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "no-llw",
        label: "AAGC-LSTM without LLW",
        preset: "small",
        llw: false,
        cda: true,
        tables: &[2],
        adjacency: None,
    },
    Variant {
        key: "no-cda",
        label: "AAGC-LSTM without CDA",
        preset: "small",
        llw: true,
        cda: false,
        tables: &[2],
        adjacency: None,
    },
    Variant {
        key: "aagc-kipf-init",
        label: "AAGC-LSTM, A initialised as Kipf Â (diagnostic)",
        preset: "small",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: Some(AdjacencyInit::Kipf),
    },
    Variant {
        key: "tp",
        label: "AAGC-LSTM, TransPose-style (TP)",
        preset: "small-tp",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: None,
    },
    Variant {
        key: "tp-kipf-init",
        label: "AAGC-LSTM TP, A initialised as Kipf Â",
        preset: "small-tp",
        llw: true,
        cda: true,
        tables: &[1],
        adjacency: Some(AdjacencyInit::Kipf),
    },
];

/// What an experiment runs.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentOptions {
    /// Training dataset folders (the same for every variant).
    pub data: Vec<PathBuf>,
    /// Validation dataset folders (monitoring only: the final parameters are evaluated).
    pub val: Vec<PathBuf>,
    /// Held-out evaluation dataset folders; one column group per folder.
    pub test: Vec<PathBuf>,
    /// Experiment folder (run folders, results.md, results.json).
    pub out: PathBuf,
    /// Updates per run.
    pub steps: u64,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Variant keys to run (empty: all of [`VARIANTS`]).
    pub variants: Vec<String>,
    /// Windows per batch.
    pub batch: usize,
    /// Frames per window.
    pub window: usize,
    /// Runs trained at the same time.
    pub jobs: usize,
    /// Worker threads per run (training and evaluation).
    pub threads: usize,
}

impl Default for ExperimentOptions {
    /// `runs/experiment`, 1,000 steps, seeds 1, 2, 3, every variant, batch 8 × 128 frames, one
    /// job of one thread; no data.
    fn default() -> Self {
        ExperimentOptions {
            data: Vec::new(),
            val: Vec::new(),
            test: Vec::new(),
            out: PathBuf::from("runs/experiment"),
            steps: 1000,
            seeds: vec![1, 2, 3],
            variants: Vec::new(),
            batch: 8,
            window: 128,
            jobs: 1,
            threads: 1,
        }
    }
}

/// What a finished run leaves in `eval.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The variant key.
    pub variant: String,
    /// The seed.
    pub seed: u64,
    /// Updates trained.
    pub steps: u64,
    /// Parameters of the network.
    pub params: usize,
    /// Trainable parameters.
    pub trainable: usize,
    /// Wall time of training (this session of it, when resumed), seconds.
    pub train_seconds: f64,
    /// Per test dataset, in the order of [`ExperimentOptions::test`].
    pub datasets: Vec<DatasetResult>,
}

/// One test dataset's means over its sequences.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetResult {
    /// The dataset folder as given.
    pub data: String,
    /// Sequences scored.
    pub sequences: usize,
    /// DIP Err, degrees.
    pub dip_err_deg: f64,
    /// Ang Err, degrees.
    pub ang_err_deg: f64,
    /// Pos Err, cm.
    pub pos_err_cm: f64,
    /// Jerk Err, km/s³.
    pub jerk_err_km_s3: f64,
}

impl DatasetResult {
    /// The means of a dataset's sequence scores.
    pub fn of(data: &Path, scores: &[SeqScores]) -> Self {
        let s = Summary::of(scores);
        DatasetResult {
            data: data.display().to_string(),
            sequences: scores.len(),
            dip_err_deg: s.dip.mean,
            ang_err_deg: s.ang.mean,
            pos_err_cm: s.pos.mean,
            jerk_err_km_s3: s.jerk.mean,
        }
    }
}

/// Reports an experiment's progress; called from the worker threads.
pub trait Progress: Sync {
    /// What follows one run.
    type Run: RunProgress;
    /// A worker takes the run `variant` × `seed` of `steps` updates (also a finished one, which
    /// is then skipped).
    fn run_started(&self, variant: &Variant, seed: u64, steps: u64) -> Self::Run;
    /// The run ended: with its result, or `None` when it failed (the error is returned by
    /// [`Experiment::run`]).
    fn run_finished(
        &self,
        run: Self::Run,
        variant: &Variant,
        seed: u64,
        result: Option<&RunResult>,
    );
}

/// Reports one run's training updates.
pub trait RunProgress {
    /// Update `step` (1-based) is done with training loss `loss`.
    fn step(&mut self, step: u64, loss: f64);
}

/// No progress reports.
pub struct NoProgress;

impl RunProgress for () {
    fn step(&mut self, _: u64, _: f64) {}
}

impl Progress for NoProgress {
    type Run = ();
    fn run_started(&self, _: &Variant, _: u64, _: u64) {}
    fn run_finished(&self, _: (), _: &Variant, _: u64, _: Option<&RunResult>) {}
}

/// The variants of `keys` in the given order (all of [`VARIANTS`] when empty).
pub fn selected(keys: &[String]) -> Result<Vec<Variant>> {
    if keys.is_empty() {
        return Ok(VARIANTS.to_vec());
    }
    keys.iter()
        .map(|k| {
            VARIANTS
                .iter()
                .find(|v| v.key == k)
                .cloned()
                .ok_or_else(|| {
                    EvalError::Options(format!(
                        "--variants: unknown variant `{k}`; known: {}",
                        VARIANTS.map(|v| v.key).join(", ")
                    ))
                })
        })
        .collect()
}

/// The run folder of `variant` with `seed`: `OUT/<key>/seed<seed>`.
pub fn run_dir(out: &Path, variant: &Variant, seed: u64) -> PathBuf {
    out.join(variant.key).join(format!("seed{seed}"))
}

/// The result a finished run left in `dir/eval.json`, if it is for the same number of steps
/// and test datasets (otherwise the run is trained on or evaluated again).
pub fn finished_run(dir: &Path, steps: u64, tests: usize) -> Option<RunResult> {
    let text = std::fs::read_to_string(dir.join("eval.json")).ok()?;
    let r = serde_json::from_str::<RunResult>(&text).ok()?;
    (r.steps == steps && r.datasets.len() == tests).then_some(r)
}

/// Whether training in `dir` continues from a checkpoint (there is a loadable one) rather
/// than starting afresh.
pub fn should_resume(dir: &Path) -> bool {
    dir.join("checkpoints").is_dir() && aagc_train::checkpoint::load_latest(dir).is_ok()
}

/// An experiment with its data loaded.
pub struct Experiment {
    options: ExperimentOptions,
    variants: Vec<Variant>,
    train: Vec<Sequence>,
    val: Vec<Sequence>,
    tests: Vec<(PathBuf, Vec<EvalSeq>)>,
}

impl Experiment {
    /// Checks the options and loads the training, validation and test sets.
    pub fn load(options: ExperimentOptions) -> Result<Experiment> {
        let variants = selected(&options.variants)?;
        if options.seeds.is_empty() {
            return Err(EvalError::Options(
                "--seeds: give at least one seed".to_string(),
            ));
        }
        let train = aagc_train::batch::load_sequences(&options.data)?;
        let val = aagc_train::batch::load_sequences(&options.val)?;
        let mut tests = Vec::new();
        for t in &options.test {
            tests.push((t.clone(), load_dataset(t)?));
        }
        Ok(Experiment {
            options,
            variants,
            train,
            val,
            tests,
        })
    }

    /// The options.
    pub fn options(&self) -> &ExperimentOptions {
        &self.options
    }

    /// The selected variants, in table order of the selection.
    pub fn variants(&self) -> &[Variant] {
        &self.variants
    }

    /// One line: folder, variants × seeds, steps, batch, training and test data.
    pub fn summary(&self) -> String {
        let o = &self.options;
        let frames: usize = self.train.iter().map(|s| s.frames).sum();
        format!(
            "experiment in {}: {} variant(s) × {} seed(s), {} steps each (batch {} × {} frames), \
             training on {} sequences ({:.1} min), testing on {}",
            o.out.display(),
            self.variants.len(),
            o.seeds.len(),
            o.steps,
            o.batch,
            o.window,
            self.train.len(),
            frames as f64 / 3600.0,
            o.test
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }

    /// The queue: every selected variant with every seed, variant-major.
    pub fn jobs(&self) -> Vec<(Variant, u64)> {
        self.variants
            .iter()
            .flat_map(|v| self.options.seeds.iter().map(move |&s| (v.clone(), s)))
            .collect()
    }

    /// Runs the queue on [`ExperimentOptions::jobs`] workers; the results of the runs in the
    /// order they finished. The first failure (naming variant and seed) stops the workers
    /// from taking further runs and is returned.
    pub fn run<P: Progress>(&self, progress: &P) -> Result<Vec<RunResult>> {
        let queue = Mutex::new(self.jobs().into_iter());
        let results: Mutex<Vec<RunResult>> = Mutex::new(Vec::new());
        let failure: Mutex<Option<EvalError>> = Mutex::new(None);
        let skeleton = Skeleton::smpl(Body::Neutral);
        std::thread::scope(|scope| {
            for _ in 0..self.options.jobs.max(1) {
                scope.spawn(|| {
                    loop {
                        if failure.lock().expect("lock").is_some() {
                            return;
                        }
                        let Some((variant, seed)) = queue.lock().expect("lock").next() else {
                            return;
                        };
                        let mut run = progress.run_started(&variant, seed, self.options.steps);
                        let r = self.one_run(&variant, seed, &skeleton, &mut run);
                        progress.run_finished(run, &variant, seed, r.as_ref().ok());
                        match r {
                            Ok(r) => results.lock().expect("lock").push(r),
                            Err(e) => {
                                *failure.lock().expect("lock") = Some(EvalError::Run {
                                    variant: variant.key.to_string(),
                                    seed,
                                    source: Box::new(e),
                                });
                            }
                        }
                    }
                });
            }
        });
        if let Some(e) = failure.into_inner().expect("lock") {
            return Err(e);
        }
        Ok(results.into_inner().expect("lock"))
    }

    /// Trains (or resumes, or skips when finished) one run and evaluates it on the test sets;
    /// writes its `eval.json`.
    pub fn one_run(
        &self,
        variant: &Variant,
        seed: u64,
        skeleton: &Skeleton,
        progress: &mut impl RunProgress,
    ) -> Result<RunResult> {
        let o = &self.options;
        let dir = run_dir(&o.out, variant, seed);
        if let Some(r) = finished_run(&dir, o.steps, self.tests.len()) {
            return Ok(r);
        }
        let mut config = ModelConfig::preset(variant.preset)?;
        if let Some(a) = variant.adjacency {
            config.adjacency = a;
        }
        let options = TrainOptions {
            steps: o.steps,
            batch: o.batch,
            window: o.window,
            seed,
            threads: o.threads,
            val_every: (o.steps / 4).max(1),
            checkpoint_every: (o.steps / 4).max(1),
            log_every: 10,
            cda: variant.cda,
            llw: variant.llw,
            ..TrainOptions::default()
        };
        let resume = should_resume(&dir);
        let t0 = Instant::now();
        let mut on_event = |e: Event| {
            if let Event::Step { log, .. } = e {
                progress.step(log.step, log.loss);
            }
        };
        train(
            &dir,
            &config,
            &options,
            (&o.data, &self.train),
            (&o.val, &self.val),
            resume,
            &mut on_event,
        )
        .map_err(|source| EvalError::Training {
            dir: dir.clone(),
            source,
        })?;
        let train_seconds = t0.elapsed().as_secs_f64();
        let predictor = Predictor::load(&dir)?;
        let mut datasets = Vec::new();
        for (path, seqs) in &self.tests {
            let (scores, _) = evaluate(&predictor, seqs.clone(), None, o.threads, skeleton)?;
            datasets.push(DatasetResult::of(path, &scores));
        }
        let r = RunResult {
            variant: variant.key.to_string(),
            seed,
            steps: o.steps,
            params: config.param_count(),
            trainable: config.trainable_count(),
            train_seconds,
            datasets,
        };
        aagc_body::atomic::write_atomic(
            &dir.join("eval.json"),
            serde_json::to_string_pretty(&r)?.as_bytes(),
        )?;
        Ok(r)
    }

    /// The Markdown tables of `results` ([`tables`] with this experiment's options).
    pub fn tables(&self, results: &[RunResult]) -> String {
        tables(&self.options, &self.variants, results)
    }

    /// Writes `OUT/results.md` (a title, the `command` that ran, the wall time `wall_s` and
    /// the tables) and `OUT/results.json` (`{"runs": results}`); returns the two paths.
    pub fn write_results(
        &self,
        results: &[RunResult],
        command: &str,
        wall_s: f64,
    ) -> Result<(PathBuf, PathBuf)> {
        let out = &self.options.out;
        let header = format!(
            "# `aagc experiment` results\n\nCommand: `aagc experiment {command}`\n\nWall time \
             {:.1} min.\n\n",
            wall_s / 60.0
        );
        let (md, js) = (out.join("results.md"), out.join("results.json"));
        aagc_body::atomic::write_atomic(
            &md,
            format!("{header}{}", self.tables(results)).as_bytes(),
        )?;
        aagc_body::atomic::write_atomic(
            &js,
            serde_json::to_string_pretty(&json!({ "runs": results }))?.as_bytes(),
        )?;
        Ok((md, js))
    }
}

/// The Markdown tables: Table 1 (cells) and Table 2 (ablations) of the `variants` that belong
/// to them, one column group per test dataset of `options`, each cell mean ± std over the
/// seeds found in `results`.
pub fn tables(options: &ExperimentOptions, variants: &[Variant], results: &[RunResult]) -> String {
    let mut md = String::new();
    for (table, title) in [
        (
            1u8,
            "Table 1 shape: recurrent cells (same data, steps and seeds)",
        ),
        (2u8, "Table 2 shape: ablations of the standalone network"),
    ] {
        let rows: Vec<&Variant> = variants
            .iter()
            .filter(|v| v.tables.contains(&table))
            .collect();
        if rows.is_empty() {
            continue;
        }
        md.push_str(&format!("### {title}\n\n"));
        for test in &options.test {
            let data = test.display().to_string();
            md.push_str(&format!(
                "Test data `{data}`; mean ± std over seeds {:?}, {} steps each:\n\n",
                options.seeds, options.steps
            ));
            md.push_str(
                "| variant | trainable params | DIP Err (°) | Ang Err (°) | Pos Err (cm) | Jerk Err (km/s³) | train s/run |\n|---|---:|---:|---:|---:|---:|---:|\n",
            );
            for v in &rows {
                let runs: Vec<&RunResult> = results.iter().filter(|r| r.variant == v.key).collect();
                let col = |f: fn(&DatasetResult) -> f64| {
                    pm(MeanStd::of(runs.iter().filter_map(|r| {
                        r.datasets.iter().find(|d| d.data == data).map(f)
                    })))
                };
                let trainable = runs.first().map_or(0, |r| r.trainable);
                let secs = MeanStd::of(runs.iter().map(|r| r.train_seconds)).mean;
                md.push_str(&format!(
                    "| {} ({} seeds) | {} | {} | {} | {} | {} | {:.0} |\n",
                    v.label,
                    runs.len(),
                    aagc_model::config::group_thousands(trainable),
                    col(|d| d.dip_err_deg),
                    col(|d| d.ang_err_deg),
                    col(|d| d.pos_err_cm),
                    col(|d| d.jerk_err_km_s3),
                    secs
                ));
            }
            md.push('\n');
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(variant: &str, seed: u64, steps: u64, ang: f64, data: &str) -> RunResult {
        RunResult {
            variant: variant.to_string(),
            seed,
            steps,
            params: 1000,
            trainable: 900,
            train_seconds: 2.0,
            datasets: vec![DatasetResult {
                data: data.to_string(),
                sequences: 3,
                dip_err_deg: ang * 2.0,
                ang_err_deg: ang,
                pos_err_cm: 1.0,
                jerk_err_km_s3: 0.5,
            }],
        }
    }

    #[test]
    fn selection_keeps_the_order_and_names_unknown_keys() {
        let keys = |k: &[&str]| k.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        // (keys, selected keys or the error's unknown key)
        type Case<'a> = (&'a [&'a str], std::result::Result<&'a [&'a str], &'a str>);
        let cases: [Case; 4] = [
            (&[], Ok(&VARIANTS.map(|v| v.key))),
            (&["no-cda", "aagc-lstm"], Ok(&["no-cda", "aagc-lstm"])),
            (&["g-gru"], Ok(&["g-gru"])),
            (&["aagc-lstm", "nope"], Err("nope")),
        ];
        for (k, want) in cases {
            match (selected(&keys(k)), want) {
                (Ok(v), Ok(w)) => assert_eq!(v.iter().map(|v| v.key).collect::<Vec<_>>(), w),
                (Err(e), Err(w)) => {
                    let msg = e.to_string();
                    assert!(
                        msg.contains(&format!("`{w}`")) && msg.contains("aagc-lstm"),
                        "{msg}"
                    );
                }
                (got, want) => panic!("{k:?}: {:?} vs {want:?}", got.map(|v| v.len())),
            }
        }
    }

    /// Resume logic: a run is finished only with an `eval.json` for the same steps and number
    /// of test sets; it resumes only from a loadable checkpoint.
    #[test]
    fn finished_runs_are_skipped_and_others_resume() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = run_dir(tmp.path(), &VARIANTS[1], 2);
        assert!(dir.ends_with("flat-lstm/seed2"), "{}", dir.display());
        assert_eq!(finished_run(&dir, 10, 1), None, "no folder");
        assert!(!should_resume(&dir), "no folder");
        std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
        assert!(!should_resume(&dir), "an empty checkpoints folder");
        let r = result("flat-lstm", 2, 10, 20.0, "test");
        std::fs::write(dir.join("eval.json"), serde_json::to_string(&r).unwrap()).unwrap();
        // (steps asked, test sets, finished?)
        let cases = [(10, 1, true), (20, 1, false), (10, 2, false)];
        for (steps, tests, done) in cases {
            assert_eq!(
                finished_run(&dir, steps, tests).is_some(),
                done,
                "{steps} steps, {tests} test sets"
            );
        }
        assert_eq!(finished_run(&dir, 10, 1).unwrap(), r);
        std::fs::write(dir.join("eval.json"), "{ truncated").unwrap();
        assert_eq!(finished_run(&dir, 10, 1), None, "a corrupt eval.json");
    }

    /// A queue of finished runs completes without training, on several workers, and the
    /// tables hold mean ± std over the seeds.
    #[test]
    fn a_finished_experiment_resumes_to_its_tables() {
        let tmp = tempfile::tempdir().unwrap();
        let options = ExperimentOptions {
            out: tmp.path().to_path_buf(),
            steps: 10,
            seeds: vec![1, 2],
            variants: vec!["aagc-lstm".into(), "no-llw".into()],
            test: vec![PathBuf::from("test")],
            jobs: 2,
            ..ExperimentOptions::default()
        };
        let exp = Experiment {
            variants: selected(&options.variants).unwrap(),
            options,
            train: Vec::new(),
            val: Vec::new(),
            tests: vec![(PathBuf::from("test"), Vec::new())],
        };
        let jobs: Vec<(&str, u64)> = exp.jobs().iter().map(|(v, s)| (v.key, *s)).collect();
        assert_eq!(
            jobs,
            [
                ("aagc-lstm", 1),
                ("aagc-lstm", 2),
                ("no-llw", 1),
                ("no-llw", 2)
            ]
        );
        for (v, seed) in exp.jobs() {
            let dir = run_dir(tmp.path(), &v, seed);
            std::fs::create_dir_all(&dir).unwrap();
            let r = result(v.key, seed, 10, 10.0 * seed as f64, "test");
            std::fs::write(dir.join("eval.json"), serde_json::to_string(&r).unwrap()).unwrap();
        }
        let results = exp.run(&NoProgress).unwrap();
        assert_eq!(results.len(), 4);
        let md = exp.tables(&results);
        // Ang Err over seeds 10 and 20: 15 ± 5; DIP Err twice that.
        let row = md
            .lines()
            .find(|l| l.starts_with("| AAGC-LSTM (ours) (2 seeds)"))
            .unwrap_or_else(|| panic!("{md}"));
        assert!(
            row.contains("| 30.00 ± 10.00 | 15.00 ± 5.00 | 1.00 ± 0.00 |"),
            "{row}"
        );
        assert!(
            md.contains("### Table 1 shape") && md.contains("### Table 2 shape"),
            "{md}"
        );
        assert!(md.contains("| AAGC-LSTM without LLW (2 seeds)"), "{md}");
        let (m, j) = exp.write_results(&results, "--steps 10", 60.0).unwrap();
        let text = std::fs::read_to_string(m).unwrap();
        assert!(text.contains("Command: `aagc experiment --steps 10`") && text.contains("1.0 min"));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(j).unwrap()).unwrap();
        assert_eq!(v["runs"].as_array().map(Vec::len), Some(4));
    }
}
