//! The golden file `tests/golden/aagc_lstm_tiny.npz` of this crate (a copy of
//! `../shared/golden/aagc_lstm_tiny.npz`, see the README beside it): forward output, LLW loss
//! and every gradient of a tiny network from an independent float64 JAX implementation, in this
//! crate's parameter layout. For tests (this crate's, and others' with the `testing` feature);
//! committed, so the golden tests always run.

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

/// The golden file (committed in this crate).
pub fn path() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/golden/aagc_lstm_tiny.npz"
    ))
}

/// Reads the golden file. Panics on a missing or malformed file (it is a committed fixture).
pub fn load() -> Golden {
    let path = path();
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
    Golden {
        params: Params::from_named(&config, named).expect("golden parameters fit the layout"),
        grads: Params::from_named(&config, gnamed).expect("golden gradients fit the layout"),
        config,
        x,
        y,
        pred,
        loss: loss[0],
        grad_x,
        shape: SeqShape::full(xs[0], xs[1]),
    }
}

#[cfg(test)]
mod tests {
    //! The reference forward against the golden values (kept here rather than in
    //! `reference`'s tests, so that `reference` does not depend on this module).
    use super::*;
    use crate::reference;
    use aagc_testkit::max_rel;

    /// Golden values (independent float64 JAX implementation) vs our float64 reference:
    /// relative to the largest magnitude of each reference tensor.
    const GOLDEN_REL_TOL: f64 = 1e-10;
    /// f32 vs f64 forward on the same parameters (f32 rounding through ~10 layers of ops).
    const F32_REL_TOL: f64 = 1e-4;

    #[test]
    fn golden_forward() {
        let Golden {
            config,
            params,
            x,
            pred,
            shape,
            ..
        } = load();
        assert_eq!(config.hidden, 4);
        let ours = reference::forward(&params, &x, &shape, None).unwrap();
        let e = max_rel(&ours, &pred);
        println!("golden pred max rel err {e:.3e}");
        assert!(e < GOLDEN_REL_TOL, "pred rel err {e}");
        // The same in f32.
        let p32 = params.cast::<f32>();
        let x32: Vec<f32> = x.iter().map(|v| *v as f32).collect();
        let o32: Vec<f64> = reference::forward(&p32, &x32, &shape, None)
            .unwrap()
            .iter()
            .map(|v| *v as f64)
            .collect();
        let e32 = max_rel(&o32, &pred);
        println!("golden pred f32 max rel err {e32:.3e}");
        assert!(e32 < F32_REL_TOL, "f32 rel err {e32}");
    }
}
