//! The recurrent kernel behind the `ai.aagc::AagcLstm` op: one direction of one AAGC-LSTM layer
//! over a sequence, from an optional initial state.
//!
//! Two implementations, run against each other by this module's tests:
//! - [`aagc_lstm`]: the fast kernel on weights packed once ([`PackedCell`], built when a model
//!   loads): input projection of all frames in one packed GEMM, per step the recurrent packed
//!   GEMM, the per-gate adjacency mixing and the LSTM update (`aagc_model::packed`, f32, AVX2 +
//!   FMA where the CPU has them);
//! - [`aagc_lstm_reference`]: plain loops in f64 (`aagc_model::reference::cell_sequence`),
//!   rounded to f32 at the end.
//!
//! # Shapes
//! `x [T, N, H]` row-major, `init` = `(h_0, c_0)` each `[N, H]` (zero when `None`); the cell's
//! `W [2H, 4H]`, `A [4, N, N]`, `b [4H]` (gate order i, f, g, o). Output `Y [T, N, H]` =
//! `tanh(h_t)` at each frame's own index, and the state after the last visited frame.

use aagc_model::Cell;
use aagc_model::fast::{self, CellRun};
use aagc_model::kernels::Mixing;
use aagc_model::packed::{Isa, PackedCell};

use crate::error::Result;

/// The fast kernel (see the module doc) on a packed cell.
///
/// # Errors
/// Lengths of `x` or `init` that do not fit `[·, N, H]`.
pub fn aagc_lstm(
    cell: &PackedCell,
    x: &[f32],
    backward: bool,
    init: Option<(&[f32], &[f32])>,
) -> Result<CellRun> {
    Ok(cell.run(Isa::Best, x, backward, init)?)
}

/// The reference kernel: the same function by plain f64 loops (slow; for tests).
///
/// # Errors
/// As [`aagc_lstm`] (the same checks run first).
pub fn aagc_lstm_reference(
    cell: &Cell<f32>,
    n: usize,
    h: usize,
    x: &[f32],
    backward: bool,
    init: Option<(&[f32], &[f32])>,
) -> Result<CellRun> {
    // The fast kernel's argument checks, on an empty sequence (no arithmetic).
    fast::cell_sequence(cell, n, h, &[], backward, init, Mixing::Loop)?;
    if !x.len().is_multiple_of(n * h) {
        fast::cell_sequence(cell, n, h, x, backward, init, Mixing::Loop)?;
    }
    let wide = |v: &[f32]| v.iter().map(|&a| f64::from(a)).collect::<Vec<f64>>();
    let init64 = init.map(|(h0, c0)| (wide(h0), wide(c0)));
    let (out, h_last, c_last) = aagc_model::reference::cell_sequence(
        &cell.cast::<f64>(),
        n,
        h,
        &wide(x),
        backward,
        init64.as_ref().map(|(a, b)| (&a[..], &b[..])),
    );
    let narrow = |v: Vec<f64>| v.into_iter().map(|a| a as f32).collect::<Vec<f32>>();
    Ok(CellRun {
        out: narrow(out),
        h_last: narrow(h_last),
        c_last: narrow(c_last),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_model::{ModelConfig, Params};
    use aagc_testkit::max_rel;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Fast vs reference kernel, max abs difference relative to the largest reference value.
    const KERNEL_REL_TOL: f64 = 1e-5;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        #[test]
        fn fast_kernel_matches_reference(
            h in 1usize..24,
            t in 0usize..9,
            backward in any::<bool>(),
            with_init in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let config = ModelConfig::with_hidden("k", h);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let params = Params::<f32>::init(&config, seed)
                .unwrap()
                .map(|v| v + rng.random_range(-0.3..0.3));
            let cell = &params.layers[0].fwd;
            let mut rand = |k: usize| -> Vec<f32> {
                (0..k).map(|_| rng.random_range(-1.5..1.5)).collect()
            };
            let (x, h0, c0) = (rand(t * 15 * h), rand(15 * h), rand(15 * h));
            let init = with_init.then_some((&h0[..], &c0[..]));
            let packed = PackedCell::new(cell, 15, h).unwrap();
            let a = aagc_lstm(&packed, &x, backward, init).unwrap();
            let b = aagc_lstm_reference(cell, 15, h, &x, backward, init).unwrap();
            prop_assert!(max_rel(&a.out, &b.out) <= KERNEL_REL_TOL);
            prop_assert!(max_rel(&a.h_last, &b.h_last) <= KERNEL_REL_TOL);
            prop_assert!(max_rel(&a.c_last, &b.c_last) <= KERNEL_REL_TOL);
        }
    }

    #[test]
    fn both_kernels_reject_bad_lengths() {
        let config = ModelConfig::with_hidden("k", 4);
        let params = Params::<f32>::init(&config, 1).unwrap();
        let cell = &params.layers[0].fwd;
        let x = vec![0.0; 2 * 15 * 4 + 1];
        let packed = PackedCell::new(cell, 15, 4).unwrap();
        for r in [
            aagc_lstm(&packed, &x, false, None),
            aagc_lstm_reference(cell, 15, 4, &x, false, None),
        ] {
            let e = r.unwrap_err().to_string();
            assert!(e.contains("input"), "{e}");
        }
    }
}
