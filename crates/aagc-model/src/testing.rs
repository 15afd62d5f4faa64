//! Random test cases shared by the fast-vs-reference suites of this crate (forward) and of
//! `aagc-train` (backward): parameters, inputs, targets and dropout masks drawn from one seed.
//! For tests (this crate's, and others' with the `testing` feature).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::reference::{Dropout, SeqShape};
use crate::{ModelConfig, Params};

/// How a case's parameters are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamDraw {
    /// The configuration's initialisation ([`Params::init`] with the case's seed).
    Init,
    /// The initialisation plus U(±v) noise on every value, so that adjacencies and biases are
    /// not the symmetric initial values.
    InitPlus(f32),
    /// Every value U(±v).
    Uniform(f32),
}

/// Which dropout masks a case carries (probabilities 0.2 on inputs, 0.3 on recurrent inputs,
/// as in training).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropDraw {
    /// No dropout.
    None,
    /// One mask per sequence, shared over time.
    Shared,
    /// One mask per frame.
    PerStep,
}

/// One random case: `x [B, T, N, F_in]` and `y [B, T, N, F_out]` uniform in ±1 (also on
/// padding frames), with `params` and `dropout` as drawn.
#[derive(Clone, Debug)]
pub struct Case {
    /// The network.
    pub params: Params<f32>,
    /// The input.
    pub x: Vec<f32>,
    /// The target.
    pub y: Vec<f32>,
    /// Batch, padded length and valid lengths.
    pub shape: SeqShape,
    /// The dropout masks, if any.
    pub dropout: Option<Dropout<f32>>,
}

impl Case {
    /// The input widened to f64 (exactly).
    pub fn x64(&self) -> Vec<f64> {
        self.x.iter().map(|v| f64::from(*v)).collect()
    }

    /// The target widened to f64 (exactly).
    pub fn y64(&self) -> Vec<f64> {
        self.y.iter().map(|v| f64::from(*v)).collect()
    }

    /// The dropout masks in f64.
    pub fn dropout64(&self) -> Option<Dropout<f64>> {
        self.dropout.as_ref().map(Dropout::cast::<f64>)
    }
}

/// Draws a case for `config`: `lengths.len()` sequences padded to `frames`, deterministic in
/// `seed` (draw order: parameters, x, y, masks).
///
/// # Panics
/// On an invalid configuration or lengths (a test's own mistake).
pub fn case(
    config: &ModelConfig,
    frames: usize,
    lengths: Vec<usize>,
    params: ParamDraw,
    drop: DropDraw,
    seed: u64,
) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let params = match params {
        ParamDraw::Init => Params::<f32>::init(config, seed).expect("valid test config"),
        ParamDraw::InitPlus(v) => Params::<f32>::init(config, seed)
            .expect("valid test config")
            .map(|p| p + rng.random_range(-v..v)),
        ParamDraw::Uniform(v) => Params::<f32>::zeros(config)
            .expect("valid test config")
            .map(|_| rng.random_range(-v..v)),
    };
    let shape = SeqShape::padded(frames, lengths).expect("valid test lengths");
    let mut uniform =
        |count: usize| -> Vec<f32> { (0..count).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let x = uniform(shape.batch * frames * config.nodes * config.input_features);
    let y = uniform(shape.batch * frames * config.nodes * config.output_features);
    let dims = params.dims().expect("valid test params");
    let dropout = match drop {
        DropDraw::None => None,
        DropDraw::Shared => Some(Dropout::sample(&mut rng, &dims, &shape, 0.2, 0.3, false)),
        DropDraw::PerStep => Some(Dropout::sample(&mut rng, &dims, &shape, 0.2, 0.3, true)),
    };
    Case {
        params,
        x,
        y,
        shape,
        dropout,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cases_are_deterministic_and_shaped() {
        let c = ModelConfig::with_hidden("t", 3);
        let a = case(
            &c,
            4,
            vec![4, 2],
            ParamDraw::InitPlus(0.1),
            DropDraw::PerStep,
            5,
        );
        let b = case(
            &c,
            4,
            vec![4, 2],
            ParamDraw::InitPlus(0.1),
            DropDraw::PerStep,
            5,
        );
        assert_eq!(a.x, b.x);
        assert_eq!(a.y, b.y);
        assert_eq!(a.params, b.params);
        assert_eq!(a.dropout, b.dropout);
        assert_eq!(a.x.len(), 2 * 4 * 15 * 12);
        assert_eq!(a.y.len(), 2 * 4 * 15 * 9);
        let init = case(&c, 4, vec![4], ParamDraw::Init, DropDraw::None, 5);
        assert_eq!(init.params, Params::<f32>::init(&c, 5).unwrap());
        assert!(init.dropout.is_none());
        let u = case(&c, 4, vec![4], ParamDraw::Uniform(0.5), DropDraw::None, 5);
        assert!(
            u.params
                .tensors()
                .iter()
                .all(|(_, t)| t.data.iter().all(|v| v.abs() < 0.5))
        );
    }
}
