//! The golden file `../shared/golden/aagc_lstm_tiny.npz`: forward output, LLW loss and every
//! gradient of a tiny network from an independent float64 JAX implementation (see its README),
//! in this crate's parameter layout. For tests (this crate's, and others' with the `golden`
//! feature).

use crate::params::Tensor;
use crate::reference::SeqShape;
use crate::{ModelConfig, Params};
use std::collections::HashMap;
use std::path::PathBuf;

/// The golden case.
#[derive(Clone, Debug)]
pub struct Golden {
    /// Its configuration (hidden size from the file).
    pub config: ModelConfig,
    /// Its parameters.
    pub params: Params<f64>,
    /// Input `[B, T, 15, 12]`.
    pub x: Vec<f64>,
    /// Target `[B, T, 15, 9]`.
    pub y: Vec<f64>,
    /// Expected prediction `[B, T, 15, 9]`.
    pub pred: Vec<f64>,
    /// Expected LLW loss.
    pub loss: f64,
    /// Expected parameter gradients.
    pub grads: Params<f64>,
    /// Expected input gradient `[B, T, 15, 12]`.
    pub grad_x: Vec<f64>,
    /// Batch and frames (no padding).
    pub shape: SeqShape,
}

/// Where the golden file is expected (beside the workspace, in `../shared`).
pub fn path() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/golden/aagc_lstm_tiny.npz"
    ))
}

/// Reads the golden file, or `None` after printing `skipped: <path> not found`. Panics on a
/// malformed file (it is a test fixture).
pub fn load() -> Option<Golden> {
    let path = path();
    if !path.exists() {
        println!("skipped: {} not found", path.display());
        return None;
    }
    let mut npz =
        ndarray_npy::NpzReader::new(std::fs::File::open(&path).expect("golden file opens"))
            .expect("golden file is an npz");
    let mut read = |k: &str| -> (Vec<usize>, Vec<f64>) {
        let a: ndarray::ArrayD<f64> = npz
            .by_name(k)
            .unwrap_or_else(|e| panic!("golden `{k}`: {e}"));
        (a.shape().to_vec(), a.iter().copied().collect())
    };
    let (xs, x) = read("x");
    let (_, y) = read("y");
    let (_, pred) = read("pred");
    let (_, loss) = read("loss");
    let (_, grad_x) = read("grad_x");
    let (ws, _) = read("inp.W");
    let config = ModelConfig::with_hidden("golden", ws[1]);
    let (mut named, mut gnamed) = (HashMap::new(), HashMap::new());
    for s in config.tensor_specs() {
        let (shape, data) = read(&s.name);
        named.insert(s.name.clone(), Tensor { shape, data });
        let (shape, data) = read(&format!("grad.{}", s.name));
        gnamed.insert(s.name.clone(), Tensor { shape, data });
    }
    Some(Golden {
        params: Params::from_named(&config, named).expect("golden parameters fit the layout"),
        grads: Params::from_named(&config, gnamed).expect("golden gradients fit the layout"),
        config,
        x,
        y,
        pred,
        loss: loss[0],
        grad_x,
        shape: SeqShape::full(xs[0], xs[1]),
    })
}
