//! The options of a training run ([`TrainOptions`]), kept in every checkpoint.

use crate::optim::AdamConfig;
use aagc_data::perturb::SensorNoise;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Options of a training run (`RUN/checkpoints/*/state.json` keeps them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Total updates.
    pub steps: u64,
    /// Windows per batch.
    pub batch: usize,
    /// Frames per window.
    pub window: usize,
    /// Seed of initialisation, batches and dropout.
    pub seed: u64,
    /// Worker threads for the gradient (results are identical for a given count).
    pub threads: usize,
    /// Validate every this many updates (and at the end).
    pub val_every: u64,
    /// Checkpoint every this many updates (and at the end).
    pub checkpoint_every: u64,
    /// Log a training line every this many updates.
    pub log_every: u64,
    /// Contralateral augmentation.
    pub cda: bool,
    /// Optimiser.
    pub adam: AdamConfig,
    /// Fine-tuning: start from these parameters ([`crate::checkpoint::load_init`]: a run folder or a
    /// `.safetensors` file) instead of a fresh initialisation; Adam starts fresh at step 0.
    #[serde(default)]
    pub init: Option<PathBuf>,
    /// Train on the LLW-weighted loss (paper Eq. 5, default); `false`: weight 1.0 on every node
    /// (the no-LLW ablation). Validation reports the LLW loss either way.
    #[serde(default = "default_llw")]
    pub llw: bool,
    /// Sensor-error augmentation of the training windows ([`crate::batch`], module doc);
    /// `None` = off.
    #[serde(default)]
    pub perturb: Option<SensorNoise>,
    /// Also validate on sensor data with these errors (one fixed draw per validation sequence,
    /// [`crate::train::VAL_PERTURB_SEED`]); the best model ([`crate::train::BEST_DIR`]) is then chosen on the perturbed Ang
    /// Err. `None`: clean validation only.
    #[serde(default)]
    pub val_perturb: Option<SensorNoise>,
}

fn default_llw() -> bool {
    true
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            steps: 2000,
            batch: 8,
            window: 128,
            seed: 1,
            threads: 1,
            val_every: 100,
            checkpoint_every: 100,
            log_every: 10,
            cda: true,
            adam: AdamConfig::default(),
            init: None,
            llw: true,
            perturb: None,
            val_perturb: None,
        }
    }
}
