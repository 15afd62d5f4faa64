//! The TransPose-style pipeline (paper Sec. 3, "Ours (TP)"; config
//! [`crate::config::Pipeline::TransPose`]): three networks of one size in a chain.
//!
//! With `x [B, T, 15, 12]` the standalone network's input and `x̂` the same with the
//! accelerations (features 9..12) times [`ACC_SCALE`] = 1/30 (TransPose's scale; the standalone
//! model uses none):
//! 1. stage 1 reads `x̂` and predicts `p̂₁ [B, T, 15, 3]`; its loss counts only the
//!    [`LEAF_NODES`] (elbows, knees, head: the outermost graph joints, which carry the sensors);
//! 2. stage 2 reads `[x̂, m ⊙ p̂₁]` per node (15 features; `m` is 1 on the leaf nodes, 0
//!    elsewhere, so only the leaf positions go on, as TransPose's stage 2 reads leaf joints) and
//!    predicts all 15 positions `p̂₂`;
//! 3. stage 3 reads `[x̂, p̂₂]` and predicts the 15 rotations: the pipeline's output.
//!
//! Positions are metres, root at the origin, in the pelvis frame (the frame of the rotation
//! targets), by FK on the neutral SMPL skeleton from the true node rotations
//! ([`position_targets`]): the positions the Pos Err metric compares. Stage 3's parameters
//! are the outer [`Params`]; stages 1 and 2 are its [`Params::stages`]. Dropout masks follow
//! the same shape: the outer [`Dropout`] is stage 3's, [`Dropout::stages`] the others'.
//!
//! [`forward_with`] is the one forward chain; the reference and the fast forward pass their
//! own stage runner to it, and the trainer's chain (`aagc_train::tp`) one that keeps each
//! stage's input and trace for the backward pass.

use aagc_body::Mat3;
use aagc_body::graph::NUM_NODES;
use aagc_body::metrics::node_positions;
use aagc_body::sensors::SENSOR_NODES;
use aagc_body::skeleton::Skeleton;

use crate::batch::{Dropout, SeqShape};
use crate::config::{TP_STAGE_OUTPUTS, TP_STAGES};
use crate::error::{ModelError, Result};
use crate::float::Float;
use crate::params::Params;

/// The factor on the accelerations of the pipeline's input (TransPose's 1/30).
pub const ACC_SCALE: f64 = 1.0 / 30.0;

/// The nodes whose positions stage 1 predicts: the sensor nodes (elbows, knees, head).
pub const LEAF_NODES: [usize; 5] = SENSOR_NODES;

/// Features per node of the pipeline's input (9 rotation entries, 3 accelerations).
pub const INPUT_FEATURES: usize = 12;

/// Node weights of stage 1's loss: 1 on the [`LEAF_NODES`], 0 elsewhere.
pub fn leaf_weights() -> [f64; NUM_NODES] {
    std::array::from_fn(|n| if LEAF_NODES.contains(&n) { 1.0 } else { 0.0 })
}

/// `x [·, 15, 12]` with its accelerations times [`ACC_SCALE`].
pub fn scaled_input<T: Float>(x: &[T]) -> Vec<T> {
    let s = T::from_f64(ACC_SCALE);
    let mut out = x.to_vec();
    for node in out.chunks_exact_mut(INPUT_FEATURES) {
        for v in &mut node[9..] {
            *v *= s;
        }
    }
    out
}

/// Stage `k`'s (1 or 2, 0-based) input: per node the scaled input `xs [·, 15, 12]` then the
/// previous stage's position `prev [·, 15, 3]`, masked to the leaf nodes for `k = 1`.
pub fn stage_input<T: Float>(xs: &[T], prev: &[T], k: usize) -> Vec<T> {
    let leaf = leaf_weights();
    let mut out = Vec::with_capacity(xs.len() / INPUT_FEATURES * (INPUT_FEATURES + 3));
    for (i, (xn, pn)) in xs
        .chunks_exact(INPUT_FEATURES)
        .zip(prev.chunks_exact(3))
        .enumerate()
    {
        out.extend_from_slice(xn);
        let keep = k != 1 || leaf[i % NUM_NODES] == 1.0;
        out.extend(pn.iter().map(|&v| if keep { v } else { T::ZERO }));
    }
    out
}

/// The gradient reaching the previous stage's output from stage `k`'s input gradient
/// `dx [·, 15, 15]` (the transpose of [`stage_input`] on its `prev` part).
pub fn stage_input_grad<T: Float>(dx: &[T], k: usize) -> Vec<T> {
    let leaf = leaf_weights();
    let f = INPUT_FEATURES + 3;
    dx.chunks_exact(f)
        .enumerate()
        .flat_map(|(i, d)| {
            let keep = k != 1 || leaf[i % NUM_NODES] == 1.0;
            d[INPUT_FEATURES..]
                .iter()
                .map(move |&v| if keep { v } else { T::ZERO })
        })
        .collect()
}

/// The position targets `[B, T, 15, 3]` of rotation targets `y [B, T, 15, 9]` (module doc);
/// zero on padding frames.
pub fn position_targets<T: Float>(y: &[T], shape: &SeqShape) -> Vec<T> {
    let skeleton = Skeleton::default();
    let per = NUM_NODES * 9;
    let mut out = vec![T::ZERO; y.len() / 9 * 3];
    for b in 0..shape.batch {
        for t in 0..shape.lengths[b] {
            let f = b * shape.frames + t;
            let nodes: [Mat3; NUM_NODES] = std::array::from_fn(|n| {
                let r = &y[f * per + n * 9..][..9];
                Mat3::from_fn(|i, j| r[i * 3 + j].to_f64())
            });
            let p = node_positions(&nodes, &skeleton);
            for n in 0..NUM_NODES {
                for c in 0..3 {
                    out[(f * NUM_NODES + n) * 3 + c] = T::from_f64(p[n][c]);
                }
            }
        }
    }
    out
}

/// The dropout masks of stage `k` of `dropout` (module doc); an error if a pipeline's masks
/// lack the stages.
pub fn stage_dropout<T>(dropout: Option<&Dropout<T>>, k: usize) -> Result<Option<&Dropout<T>>> {
    match dropout {
        None => Ok(None),
        Some(d) if k + 1 == TP_STAGES => Ok(Some(d)),
        Some(d) => d.stages.get(k).map(Some).ok_or_else(|| {
            ModelError::input(
                "dropout",
                format!(
                    "masks for {} position stages, the pipeline has {}",
                    d.stages.len(),
                    TP_STAGES - 1
                ),
            )
        }),
    }
}

/// The stages of `params`, first to last (`[s1, s2, params]`).
pub fn stages<T>(params: &Params<T>) -> Result<Vec<&Params<T>>> {
    if params.stages.len() != TP_STAGES - 1 {
        return Err(ModelError::input(
            "params",
            format!(
                "a transpose pipeline has {} stages, these parameters {}",
                TP_STAGES,
                params.stages.len() + 1
            ),
        ));
    }
    Ok(params.stages.iter().chain([params]).collect())
}

/// Runs the chain on `x [B, T, 15, 12]` with `run(stage params, stage input, stage masks)` as
/// each stage's forward; returns every stage's output, `[p̂₁, p̂₂, rotations]`. `run` must be
/// a one-network forward (a trace function), not [`crate::fast::forward`] or
/// [`crate::reference::forward`]: stage 3 is the outer [`Params`], which those run as the
/// whole pipeline.
pub fn forward_with<T: Float>(
    params: &Params<T>,
    x: &[T],
    dropout: Option<&Dropout<T>>,
    mut run: impl FnMut(&Params<T>, &[T], Option<&Dropout<T>>) -> Result<Vec<T>>,
) -> Result<Vec<Vec<T>>> {
    let nets = stages(params)?;
    if !x.len().is_multiple_of(NUM_NODES * INPUT_FEATURES) {
        return Err(ModelError::input(
            "x",
            format!(
                "{} values, not a whole number of frames of [15, {INPUT_FEATURES}]",
                x.len()
            ),
        ));
    }
    let xs = scaled_input(x);
    let mut outs: Vec<Vec<T>> = Vec::with_capacity(TP_STAGES);
    for (k, net) in nets.into_iter().enumerate() {
        let input = match outs.last() {
            None => xs.clone(),
            Some(prev) => stage_input(&xs, prev, k),
        };
        let out = run(net, &input, stage_dropout(dropout, k)?)?;
        debug_assert_eq!(out.len(), x.len() / INPUT_FEATURES * TP_STAGE_OUTPUTS[k]);
        outs.push(out);
    }
    Ok(outs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ModelConfig;

    #[test]
    fn the_stage_input_is_the_transpose_of_its_gradient() {
        // <stage_input(xs, p), d> = <xs, d_x> + <p, stage_input_grad(d)> for any d.
        let frames = 2 * NUM_NODES;
        let xs: Vec<f64> = (0..frames * 12).map(|i| (i as f64 * 0.37).sin()).collect();
        let p: Vec<f64> = (0..frames * 3).map(|i| (i as f64 * 0.11).cos()).collect();
        let d: Vec<f64> = (0..frames * 15).map(|i| (i as f64 * 0.23).sin()).collect();
        for k in [1, 2] {
            let z = stage_input(&xs, &p, k);
            let lhs: f64 = z.iter().zip(&d).map(|(a, b)| a * b).sum();
            let dx: f64 = (0..frames)
                .flat_map(|f| (0..12).map(move |c| (f, c)))
                .map(|(f, c)| xs[f * 12 + c] * d[f * 15 + c])
                .sum();
            let g = stage_input_grad(&d, k);
            let rhs = dx + p.iter().zip(&g).map(|(a, b)| a * b).sum::<f64>();
            assert!((lhs - rhs).abs() < 1e-12, "k = {k}: {lhs} vs {rhs}");
        }
        // Stage 2 sees only the leaf positions.
        let z = stage_input(&xs, &p, 1);
        assert_eq!(
            z[12..15],
            p[0..3].iter().map(|_| 0.0).collect::<Vec<_>>()[..]
        );
        let leaf = LEAF_NODES[0];
        assert_eq!(z[leaf * 15 + 12..leaf * 15 + 15], p[leaf * 3..leaf * 3 + 3]);
    }

    #[test]
    fn accelerations_are_scaled_and_rotations_kept() {
        let x: Vec<f32> = (0..2 * NUM_NODES * 12).map(|i| i as f32).collect();
        let s = scaled_input(&x);
        for (i, (a, b)) in x.iter().zip(&s).enumerate() {
            let want = if i % 12 >= 9 { a / 30.0 } else { *a };
            assert!((b - want).abs() < 1e-6, "{i}");
        }
    }

    #[test]
    fn identity_rotations_give_the_rest_pose() {
        let mut y = vec![0.0_f64; NUM_NODES * 9];
        for n in 0..NUM_NODES {
            for i in 0..3 {
                y[n * 9 + i * 4] = 1.0;
            }
        }
        let p = position_targets(&y, &SeqShape::full(1, 1));
        let rest = Skeleton::default();
        let off = rest.offsets();
        // The head (node 10, SMPL joint 15) sits above the root by the spine chain's offsets.
        let chain = [3, 6, 9, 12, 15];
        let want: f64 = chain.iter().map(|&j| off[j][1]).sum();
        assert!((p[10 * 3 + 1] - want).abs() < 1e-12, "{} vs {want}", p[31]);
        assert!(want > 0.4, "the head is above the pelvis");
    }

    #[test]
    fn the_presets_chain_three_networks_of_one_size() {
        let c = ModelConfig::preset("small-tp").unwrap();
        let s = c.stage_configs();
        let io: Vec<(usize, usize)> = s
            .iter()
            .map(|c| (c.input_features, c.output_features))
            .collect();
        assert_eq!(io, [(12, 3), (15, 3), (15, 9)]);
        assert!(s.iter().all(|s| s.hidden == 64 && !s.is_tp()));
        let p = Params::<f64>::init(&c, 3).unwrap();
        assert_eq!(p.param_count(), c.param_count());
        let total: usize = s.iter().map(|s| s.param_count()).sum();
        assert_eq!(c.param_count(), total);
        assert!(p.tensors().iter().any(|(n, _)| n == "s2.l1b.W"));
    }
}
