//! The loss and gradients of the TransPose-style pipeline ([`aagc_model::tp`]), trained
//! combined (the paper, Sec. 4: "we trained our Transpose-like model combined").
//!
//! The loss is the sum of the three stages' losses, each the weighted squared error of
//! [`crate::loss::weighted_loss`] (summed over a frame's nodes and features, mean over valid
//! frames):
//! - stage 1: positions, weight 1 on the leaf nodes ([`aagc_model::tp::leaf_weights`]), 0
//!   elsewhere;
//! - stage 2: positions, weight 1 on every node;
//! - stage 3: rotations, the LLW weights (or the weights the caller passes, e.g. the no-LLW
//!   ablation's).
//!
//! The gradient flows end to end: stage 3's input gradient reaches stage 2's output (and,
//! through the leaf mask, stage 1's), so each position stage learns from its own loss and from
//! every later one. One chain ([`loss_and_grad_chain`]) serves the f64 reference (finite
//! differences test it) and the fast f32 kernels (the trainer), through [`Stage`].

use aagc_body::graph::NUM_NODES;
use aagc_model::fast::{self, FastTrace};
use aagc_model::reference::{self, Dropout, SeqShape, Trace};
use aagc_model::tp::{
    INPUT_FEATURES, leaf_weights, position_targets, scaled_input, stage_dropout, stage_input_grad,
    stages,
};
use aagc_model::{Float, Params, Result};

use crate::grad::{Gradients, weighted_loss_grad};

/// One stage's forward with a trace and its backward from `∂L/∂pred`.
pub trait Stage<T> {
    /// What the forward keeps for the backward.
    type Trace;
    /// The stage's prediction on `x` and its trace.
    fn forward(
        &self,
        params: &Params<T>,
        x: &[T],
        shape: &SeqShape,
        dropout: Option<&Dropout<T>>,
    ) -> Result<(Vec<T>, Self::Trace)>;
    /// The gradients from `∂L/∂pred` (loss zero).
    fn backward(
        &self,
        params: &Params<T>,
        x: &[T],
        trace: Self::Trace,
        dpred: &[T],
        dropout: Option<&Dropout<T>>,
    ) -> Result<Gradients<T>>;
}

/// The reference forward and backward ([`aagc_model::reference`], [`crate::grad`]).
pub struct ReferenceStage;

impl<T: Float> Stage<T> for ReferenceStage {
    type Trace = Trace<T>;
    fn forward(
        &self,
        params: &Params<T>,
        x: &[T],
        shape: &SeqShape,
        dropout: Option<&Dropout<T>>,
    ) -> Result<(Vec<T>, Trace<T>)> {
        let trace = reference::forward_trace(params, x, shape, dropout)?;
        Ok((trace.pred.clone(), trace))
    }
    fn backward(
        &self,
        params: &Params<T>,
        x: &[T],
        trace: Trace<T>,
        dpred: &[T],
        dropout: Option<&Dropout<T>>,
    ) -> Result<Gradients<T>> {
        crate::grad::backward_from(params, x, &trace, dpred, dropout)
    }
}

/// The fast forward and backward ([`aagc_model::fast`], [`crate::fast_grad`]) with `threads`
/// workers.
pub struct FastStage {
    /// Workers, ≥ 1.
    pub threads: usize,
}

impl Stage<f32> for FastStage {
    type Trace = FastTrace;
    fn forward(
        &self,
        params: &Params<f32>,
        x: &[f32],
        shape: &SeqShape,
        dropout: Option<&Dropout<f32>>,
    ) -> Result<(Vec<f32>, FastTrace)> {
        let trace = fast::forward_trace(params, x, shape, dropout, self.threads)?;
        Ok((trace.pred.clone(), trace))
    }
    fn backward(
        &self,
        params: &Params<f32>,
        x: &[f32],
        trace: FastTrace,
        dpred: &[f32],
        dropout: Option<&Dropout<f32>>,
    ) -> Result<Gradients<f32>> {
        crate::fast_grad::backward_from(params, x, trace, dpred, dropout, self.threads)
    }
}

/// The pipeline's loss (module doc) of its prediction against rotation targets
/// `y [B, T, 15, 9]`, with `weights` on stage 3's nodes, and every gradient: the stages'
/// parameters (stage 3's in the outer [`Params`], the others in its `stages`) and `∂L/∂x`.
pub fn loss_and_grad_chain<T: Float, S: Stage<T>>(
    stage: &S,
    params: &Params<T>,
    x: &[T],
    y: &[T],
    shape: &SeqShape,
    dropout: Option<&Dropout<T>>,
    weights: &[f64; NUM_NODES],
) -> Result<Gradients<T>> {
    let nets = stages(params)?;
    // The forward chain, keeping each stage's input and trace for the backward pass.
    let mut inputs: Vec<Vec<T>> = Vec::with_capacity(nets.len());
    let mut traces = Vec::with_capacity(nets.len());
    let preds = aagc_model::tp::forward_with(params, x, dropout, |net, input, d| {
        let (pred, trace) = stage.forward(net, input, shape, d)?;
        inputs.push(input.to_vec());
        traces.push(trace);
        Ok(pred)
    })?;
    let pos = position_targets(y, shape);
    let stage_weights = [leaf_weights(), [1.0; NUM_NODES], *weights];
    let targets: [&[T]; 3] = [&pos, &pos, y];
    let mut loss = T::ZERO;
    let mut own = Vec::with_capacity(nets.len());
    for k in 0..nets.len() {
        let (l, d) = weighted_loss_grad(&preds[k], targets[k], shape, &stage_weights[k])?;
        loss += l;
        own.push(d);
    }
    // Backward, last stage first; `from_next` is what stage k+1's input gradient sends back.
    let mut grads: Vec<Gradients<T>> = Vec::with_capacity(nets.len());
    let mut from_next: Option<Vec<T>> = None;
    let mut dxs = vec![T::ZERO; x.len()];
    for k in (0..nets.len()).rev() {
        let mut dpred = std::mem::take(&mut own[k]);
        if let Some(back) = from_next.take() {
            for (d, b) in dpred.iter_mut().zip(back) {
                *d += b;
            }
        }
        let trace = traces.pop().expect("one trace per stage");
        let g = stage.backward(
            nets[k],
            &inputs[k],
            trace,
            &dpred,
            stage_dropout(dropout, k)?,
        )?;
        let fin = if k == 0 {
            INPUT_FEATURES
        } else {
            INPUT_FEATURES + 3
        };
        for (dst, src) in dxs
            .chunks_exact_mut(INPUT_FEATURES)
            .zip(g.x.chunks_exact(fin))
        {
            for (d, s) in dst.iter_mut().zip(src) {
                *d += *s;
            }
        }
        if k > 0 {
            from_next = Some(stage_input_grad(&g.x, k));
        }
        grads.push(g);
    }
    // x̂ = x with accelerations scaled (a diagonal map): ∂L/∂x = ∂L/∂x̂ scaled alike.
    let dx = scaled_input(&dxs);
    // `grads` is stage 3, 2, 1: stage 3's gradient holds the others as its stages.
    let mut params_grad = grads.remove(0).params;
    params_grad.stages = grads.into_iter().rev().map(|g| g.params).collect();
    Ok(Gradients {
        loss,
        params: params_grad,
        x: dx,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grad::tests::{FD_PARAM_RANGE, FD_REL_TOL, fd, rel_err};
    use aagc_model::ModelConfig;
    use aagc_model::config::Pipeline;
    use aagc_testkit::max_rel;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Entries checked per tensor: all of tensors up to this size, this many random ones of
    /// larger tensors (57 tensors in three stages; the one-network test checks more per
    /// tensor).
    const ENTRIES: usize = 16;

    fn entries(len: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
        rand::seq::index::sample(rng, len, len.min(ENTRIES)).into_vec()
    }

    /// A tiny TransPose-style pipeline (H = 3) with random parameters, a padded batch
    /// (lengths 5 and 3), random inputs and targets, and dropout masks for every stage.
    struct Case {
        config: ModelConfig,
        params: Params<f64>,
        x: Vec<f64>,
        y: Vec<f64>,
        shape: SeqShape,
        dropout: Dropout<f64>,
        /// The position targets of `y`.
        pos: Vec<f64>,
    }

    fn case(seed: u64) -> Case {
        let config = ModelConfig {
            pipeline: Pipeline::TransPose,
            ..ModelConfig::with_hidden("fd-tp", 3)
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let params = Params::<f64>::zeros(&config)
            .unwrap()
            .map(|_| rng.random_range(-FD_PARAM_RANGE..FD_PARAM_RANGE));
        let shape = SeqShape::padded(5, vec![5, 3]).unwrap();
        let x = (0..2 * 5 * 15 * 12)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let y: Vec<f64> = (0..2 * 5 * 15 * 9)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let dims = params.dims().unwrap();
        let mut dropout = Dropout::sample(&mut rng, &dims, &shape, 0.2, 0.3, false);
        dropout.stages = (0..2)
            .map(|_| Dropout::sample(&mut rng, &dims, &shape, 0.2, 0.3, true))
            .collect();
        let pos = position_targets(&y, &shape);
        Case {
            config,
            params,
            x,
            y,
            shape,
            dropout,
            pos,
        }
    }

    /// The chain's loss and gradients with the f64 reference stages, LLW on stage 3.
    fn reference_grad(c: &Case) -> Result<Gradients<f64>> {
        let llw = &aagc_body::graph::LLW_WEIGHTS;
        loss_and_grad_chain(
            &ReferenceStage,
            &c.params,
            &c.x,
            &c.y,
            &c.shape,
            Some(&c.dropout),
            llw,
        )
    }

    /// The combined loss written out independently of the code under test: each stage's
    /// output by the reference forward, then Σ over valid frames of Σ_n w_n Σ_k (p − t)², over
    /// the valid frames, summed over the stages.
    fn combined_loss(c: &Case, p: &Params<f64>, x: &[f64]) -> f64 {
        // The stage runner is the one-network forward (`forward_trace`; `forward` would run
        // the outer parameters, stage 3, as the whole pipeline again).
        let outs = aagc_model::tp::forward_with(p, x, Some(&c.dropout), |q, xi, d| {
            Ok(reference::forward_trace(q, xi, &c.shape, d)?.pred)
        })
        .unwrap();
        let pos = &c.pos;
        let leaf = [13, 14, 3, 4, 10];
        let llw = aagc_body::graph::LLW_WEIGHTS;
        let weight = |k: usize, n: usize| match k {
            0 => f64::from(u8::from(leaf.contains(&n))),
            1 => 1.0,
            _ => llw[n],
        };
        let mut total = 0.0;
        for (k, (out, target)) in outs.iter().zip([pos, pos, &c.y]).enumerate() {
            let f = out.len() / (c.shape.batch * c.shape.frames * 15);
            for b in 0..c.shape.batch {
                for t in 0..c.shape.lengths[b] {
                    for n in 0..15 {
                        let o = ((b * c.shape.frames + t) * 15 + n) * f;
                        let s: f64 = (o..o + f).map(|i| (out[i] - target[i]).powi(2)).sum();
                        total += weight(k, n) * s;
                    }
                }
            }
        }
        total / c.shape.valid_frames() as f64
    }

    /// Finite differences (f64) of the combined loss against the chain's analytic gradient:
    /// every tensor of every stage (all entries of small tensors, a random subset of large
    /// ones) and the input, including padding entries whose gradient must be exactly zero.
    #[test]
    fn combined_gradient_matches_finite_differences() {
        let c = case(11);
        let g = reference_grad(&c).unwrap();
        let want = combined_loss(&c, &c.params, &c.x);
        assert!((g.loss - want).abs() < 1e-12 * want, "{} vs {want}", g.loss);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut worst, mut checked) = (0.0_f64, 0);
        let names: Vec<String> = c.params.tensors().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names.len(), c.config.tensor_specs().len());
        for name in &names {
            let len = c.params.get(name).unwrap().len();
            for i in entries(len, &mut rng) {
                let mut p = c.params.clone();
                let v = p.get(name).unwrap().data[i];
                let num = fd(
                    |val| {
                        p.get_mut(name).unwrap().data[i] = val;
                        combined_loss(&c, &p, &c.x)
                    },
                    v,
                );
                let an = g.params.get(name).unwrap().data[i];
                let e = rel_err(an, num);
                assert!(e < FD_REL_TOL, "{name}[{i}]: {an:e} vs fd {num:e}");
                worst = worst.max(e);
                checked += 1;
            }
        }
        let mut idx = entries(c.x.len(), &mut rng);
        let pad = c.x.len() - 1; // the last frame of sequence 1 is padding
        idx.push(pad);
        for i in idx {
            let mut xx = c.x.clone();
            let num = fd(
                |val| {
                    xx[i] = val;
                    combined_loss(&c, &c.params, &xx)
                },
                c.x[i],
            );
            let e = rel_err(g.x[i], num);
            assert!(e < FD_REL_TOL, "x[{i}]: {:e} vs fd {num:e}", g.x[i]);
            worst = worst.max(e);
            checked += 1;
        }
        assert_eq!(g.x[pad], 0.0);
        // Stage 1 learns from the later stages too: with its own loss weights all zero its
        // gradient would still be non-zero. Here: every stage has a non-zero gradient.
        for k in 0..3 {
            let p = format!("s{}.", k + 1);
            let norm: f64 = g
                .params
                .tensors()
                .iter()
                .filter(|(n, _)| n.starts_with(&p))
                .flat_map(|(_, t)| t.data.iter().map(|v| v * v))
                .sum();
            assert!(norm > 0.0, "stage {} has no gradient", k + 1);
        }
        println!("transpose chain: {checked} entries, worst rel err {worst:.2e}");
    }

    /// The fast f32 chain (the trainer's) against the f64 reference chain, 1 and 2 threads.
    #[test]
    fn fast_chain_matches_the_reference() {
        let c = case(12);
        let want = reference_grad(&c).unwrap();
        let p32 = c.params.cast::<f32>();
        let x32: Vec<f32> = c.x.iter().map(|v| *v as f32).collect();
        let y32: Vec<f32> = c.y.iter().map(|v| *v as f32).collect();
        let d32 = c.dropout.cast::<f32>();
        let mut by_threads = vec![];
        for threads in [1, 2] {
            let stage = FastStage { threads };
            let llw = &aagc_body::graph::LLW_WEIGHTS;
            let g =
                loss_and_grad_chain(&stage, &p32, &x32, &y32, &c.shape, Some(&d32), llw).unwrap();
            let el = (f64::from(g.loss) - want.loss).abs() / want.loss;
            assert!(el < 1e-5, "loss {} vs {}", g.loss, want.loss);
            for ((name, a), (_, b)) in g.params.tensors().into_iter().zip(want.params.tensors()) {
                let e = max_rel(&a.data, &b.data);
                assert!(e < 1e-4, "{name}: rel err {e:e}");
            }
            assert!(max_rel(&g.x, &want.x) < 1e-4);
            by_threads.push(g);
        }
        assert_eq!(by_threads[0], by_threads[1], "threads change nothing");
        // The fast forward of the pipeline is the reference chain's last stage.
        let pred = aagc_model::fast::forward(&p32, &x32, &c.shape, None, 1).unwrap();
        let pref = reference::forward(&c.params, &c.x, &c.shape, None).unwrap();
        assert_eq!(pred.len(), c.y.len());
        assert!(max_rel(&pred, &pref) < 1e-5);
    }

    /// Masks without the position stages' are refused, naming the dropout.
    #[test]
    fn a_pipeline_needs_masks_for_every_stage() {
        let mut c = case(13);
        c.dropout.stages.clear();
        let e = reference_grad(&c).unwrap_err().to_string();
        assert!(e.contains("dropout") && e.contains("stages"), "{e}");
        // The one-network gradients refuse a pipeline rather than train its stage 3 alone.
        let e = crate::grad::loss_and_grad(&c.params, &c.x, &c.y, &c.shape, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("transpose"), "{e}");
        let p32 = c.params.cast::<f32>();
        let x32: Vec<f32> = c.x.iter().map(|v| *v as f32).collect();
        let y32: Vec<f32> = c.y.iter().map(|v| *v as f32).collect();
        let e = crate::fast_grad::loss_and_grad(&p32, &x32, &y32, &c.shape, None, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("transpose"), "{e}");
    }
}
