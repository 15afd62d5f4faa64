//! Resumable checkpoints in a run folder.
//!
//! Layout of `RUN/`:
//! - `config.json`, `model.safetensors`: the latest parameters (what `aagc export` reads);
//! - `metrics.jsonl`: one JSON object per logged step and per validation;
//! - `checkpoints/step-NNNNNNNN/`: `params.safetensors`, `adam_m.safetensors`,
//!   `adam_v.safetensors`, `config.json`, `state.json` (step, options, data folders);
//! - `checkpoints/latest`: the name of the newest complete checkpoint.
//!
//! A checkpoint is written into a temporary folder that is renamed into place when complete,
//! then `latest` is replaced atomically; a crash at any moment leaves the previous checkpoint
//! intact and named by `latest`. The two newest checkpoints are kept.

use crate::error::{Result, TrainError};
use crate::optim::Adam;
use crate::options::TrainOptions;
use aagc_body::atomic::write_atomic;
use aagc_model::{ModelConfig, Params};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Checkpoints kept in `checkpoints/`.
pub const KEEP: usize = 2;

/// What a checkpoint records besides tensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Updates made.
    pub step: u64,
    /// The options of the run.
    pub options: TrainOptions,
    /// Training dataset folders.
    pub data: Vec<PathBuf>,
    /// Validation dataset folders.
    pub val: Vec<PathBuf>,
    /// The program that wrote it.
    pub created_by: String,
}

/// A loaded checkpoint.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// Network configuration.
    pub config: ModelConfig,
    /// Parameters.
    pub params: Params<f32>,
    /// Optimiser state.
    pub adam: Adam,
    /// Step, options, data.
    pub state: TrainState,
}

fn checkpoints_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

fn step_name(step: u64) -> String {
    format!("step-{step:08}")
}

/// Removes the temporary folders (`.<name>.<pid>.tmp`) in `dir` that a killed process left:
/// those whose process no longer runs. Returns how many.
pub(crate) fn remove_stale_dirs(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let pid = name
            .strip_prefix('.')
            .and_then(|n| n.strip_suffix(".tmp"))
            .and_then(|n| n.rsplit_once('.'))
            .and_then(|(_, pid)| pid.parse::<u32>().ok());
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        if let Some(pid) = pid
            && is_dir
            && !aagc_body::atomic::process_is_running(pid)
            && std::fs::remove_dir_all(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// Saves a checkpoint of `step` into `run/checkpoints/` and updates `run/model.safetensors`.
pub fn save(
    run: &Path,
    config: &ModelConfig,
    params: &Params<f32>,
    adam: &Adam,
    state: &TrainState,
) -> Result<PathBuf> {
    let root = checkpoints_dir(run);
    std::fs::create_dir_all(&root).map_err(|e| TrainError::io(&root, e))?;
    remove_stale_dirs(&root);
    let name = step_name(state.step);
    let tmp = root.join(format!(".{name}.{}.tmp", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    params.save(&tmp.join("params.safetensors"), config)?;
    adam.m.save(&tmp.join("adam_m.safetensors"), config)?;
    adam.v.save(&tmp.join("adam_v.safetensors"), config)?;
    let json = serde_json::to_vec_pretty(state).expect("state serialises");
    write_atomic(&tmp.join("state.json"), &json)?;
    let dst = root.join(&name);
    if dst.exists() {
        std::fs::remove_dir_all(&dst).map_err(|e| TrainError::io(&dst, e))?;
    }
    std::fs::rename(&tmp, &dst).map_err(|e| TrainError::io(&dst, e))?;
    write_atomic(&root.join("latest"), name.as_bytes())?;
    params.save(&run.join("model.safetensors"), config)?;
    // Keep the newest KEEP checkpoints.
    let mut all: Vec<String> = std::fs::read_dir(&root)
        .map_err(|e| TrainError::io(&root, e))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.starts_with("step-"))
        .collect();
    all.sort();
    for old in all.iter().rev().skip(KEEP) {
        let _ = std::fs::remove_dir_all(root.join(old));
    }
    Ok(dst)
}

/// The parameters a fine-tuning run starts from (`aagc train --init`): `path` is a run folder
/// (its newest checkpoint, else its `model.safetensors`) or a `.safetensors` file with its
/// `config.json` beside it.
pub fn load_init(path: &Path) -> Result<(ModelConfig, Params<f32>)> {
    if path.is_dir() {
        if checkpoints_dir(path).join("latest").exists() {
            let ck = load_latest(path)?;
            return Ok((ck.config, ck.params));
        }
        let model = path.join("model.safetensors");
        if model.exists() {
            return Ok(Params::<f32>::load(&model)?);
        }
        return Err(TrainError::run(
            path,
            "holds neither a checkpoint (checkpoints/latest) nor model.safetensors to start from",
        ));
    }
    if !path.exists() {
        return Err(TrainError::run(
            path,
            "no such run folder or parameter file",
        ));
    }
    Ok(Params::<f32>::load(path)?)
}

/// The folder of the newest complete checkpoint of `run`.
fn latest_dir(run: &Path) -> Result<PathBuf> {
    let root = checkpoints_dir(run);
    let latest = root.join("latest");
    let name = std::fs::read_to_string(&latest).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            TrainError::run(
                run,
                "no checkpoint to resume from (checkpoints/latest is missing)",
            )
        } else {
            TrainError::io(&latest, e)
        }
    })?;
    Ok(root.join(name.trim()))
}

/// The network configuration of the newest checkpoint of `run` (its `config.json`), without
/// loading its parameters.
pub fn latest_config(run: &Path) -> Result<ModelConfig> {
    Ok(ModelConfig::load(&latest_dir(run)?.join("config.json"))?)
}

/// Loads the newest complete checkpoint of `run`.
pub fn load_latest(run: &Path) -> Result<Checkpoint> {
    let dir = latest_dir(run)?;
    let state_path = dir.join("state.json");
    let text = std::fs::read_to_string(&state_path).map_err(|e| TrainError::io(&state_path, e))?;
    let state: TrainState =
        serde_json::from_str(&text).map_err(|e| TrainError::run(&state_path, e.to_string()))?;
    let (config, params) = Params::<f32>::load(&dir.join("params.safetensors"))?;
    let m = Params::load_with_config(&dir.join("adam_m.safetensors"), &config)?;
    let v = Params::load_with_config(&dir.join("adam_v.safetensors"), &config)?;
    let adam = Adam {
        config: state.options.adam.clone(),
        m,
        v,
        t: state.step,
    };
    Ok(Checkpoint {
        config,
        params,
        adam,
        state,
    })
}
