//! The training objective (paper Eq. 5): the LLW-weighted squared error over valid frames,
//! and the uniform weights of the no-LLW ablation. Its gradient is
//! [`crate::grad::weighted_loss_grad`].

use aagc_body::graph::{LLW_WEIGHTS, NUM_NODES};
use aagc_model::reference::SeqShape;
use aagc_model::{Float, ModelError, Result};

/// The LLW loss (paper Eq. 5) over valid frames:
/// `(1 / Σ_b len_b) Σ_{b, t < len_b} Σ_n λ_n Σ_f (pred − y)²`, λ = [`LLW_WEIGHTS`]. With no
/// padding this is the mean over batch and frames.
///
/// # Shapes
/// `pred`, `y`: `[B, T, 15, F]` (a `flat-lstm`'s `[B, T, 1, 15·F]` is the same memory);
/// padding frames are ignored (any value).
pub fn llw_loss<T: Float>(pred: &[T], y: &[T], shape: &SeqShape) -> Result<T> {
    weighted_loss(pred, y, shape, &LLW_WEIGHTS)
}

/// Node weights of the uniform loss (the no-LLW ablation): 1.0 on every node.
pub const UNIFORM_WEIGHTS: [f64; NUM_NODES] = [1.0; NUM_NODES];

/// [`llw_loss`] with any node weights λ (e.g. [`UNIFORM_WEIGHTS`]):
/// `(1 / Σ_b len_b) Σ_{b, t < len_b} Σ_n λ_n Σ_f (pred − y)²`.
pub fn weighted_loss<T: Float>(
    pred: &[T],
    y: &[T],
    shape: &SeqShape,
    weights: &[f64; NUM_NODES],
) -> Result<T> {
    let per_frame = check_targets(pred, y, shape)?;
    let f = per_frame / NUM_NODES;
    let mut total = T::ZERO;
    for b in 0..shape.batch {
        for t in 0..shape.lengths[b] {
            let o = (b * shape.frames + t) * per_frame;
            for n in 0..NUM_NODES {
                let mut s = T::ZERO;
                for k in 0..f {
                    let d = pred[o + n * f + k] - y[o + n * f + k];
                    s += d * d;
                }
                total += T::from_f64(weights[n]) * s;
            }
        }
    }
    Ok(total / T::from_f64(shape.valid_frames() as f64))
}

/// Checks `pred` and `y` against `shape` (15 nodes); returns the values per frame (`15·F`).
pub fn check_targets<T: Float>(pred: &[T], y: &[T], shape: &SeqShape) -> Result<usize> {
    shape.check()?;
    let frames = shape.batch * shape.frames;
    if frames == 0 || !pred.len().is_multiple_of(frames * NUM_NODES) {
        return Err(ModelError::input(
            "pred",
            format!(
                "{} values is not [B={}, T={}, {NUM_NODES}, F]",
                pred.len(),
                shape.batch,
                shape.frames
            ),
        ));
    }
    if y.len() != pred.len() {
        return Err(ModelError::input(
            "y",
            format!("{} values, the prediction has {}", y.len(), pred.len()),
        ));
    }
    if shape.valid_frames() == 0 {
        return Err(ModelError::input("lengths", "no valid frame in the batch"));
    }
    Ok(pred.len() / frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_targets_are_errors() {
        let shape = SeqShape::padded(3, vec![3, 2]).unwrap();
        let pred = vec![0.5_f64; 2 * 3 * 15 * 9];
        assert!(llw_loss(&pred, &pred[1..], &shape).is_err());
        assert!(llw_loss(&pred, &pred, &SeqShape::padded(3, vec![0, 0]).unwrap()).is_err());
        assert!(llw_loss(&pred[..15 * 9 + 1], &pred[..15 * 9 + 1], &shape).is_err());
        assert_eq!(llw_loss(&pred, &pred, &shape).unwrap(), 0.0);
    }

    /// The LLW loss against a hand count: one frame, error 1 on every output of node n gives
    /// 9 λ_n.
    #[test]
    fn llw_loss_weights() {
        let shape = SeqShape::padded(2, vec![1]).unwrap();
        for n in [0, 2, 8] {
            let mut pred = vec![0.0; 2 * 15 * 9];
            for k in 0..9 {
                pred[n * 9 + k] = 1.0;
                pred[15 * 9 + n * 9 + k] = 5.0; // padding frame, ignored
            }
            let y = vec![0.0; pred.len()];
            let want = 9.0 * [1.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5][n];
            assert_eq!(llw_loss(&pred, &y, &shape).unwrap(), want);
        }
    }
}
