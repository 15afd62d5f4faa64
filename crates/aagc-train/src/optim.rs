//! Adam with exponential learning-rate decay and global gradient-norm clipping (paper §4).
//!
//! Decisions: the update is Keras's Adam (the paper used TensorFlow 2.3):
//! `lr_t = lr(step) · √(1 − β₂ᵗ) / (1 − β₁ᵗ)`, `m ← β₁ m + (1 − β₁) g`, `v ← β₂ v + (1 − β₂) g²`,
//! `θ ← θ − lr_t · m / (√v + ε)` with ε = 1e-7 (Keras's default). The learning rate decays
//! continuously, `lr(step) = lr₀ · 0.96^(step / 2000)` (Keras `ExponentialDecay`, not
//! staircase). Gradients are scaled by `min(1, clip / ‖g‖)` with ‖g‖ the global norm over every
//! parameter tensor.

use aagc_model::{Params, Tensor};
use serde::{Deserialize, Serialize};

/// Optimiser settings (defaults: the paper's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdamConfig {
    /// Initial learning rate.
    pub lr: f64,
    /// First-moment decay β₁.
    pub beta1: f64,
    /// Second-moment decay β₂.
    pub beta2: f64,
    /// ε added to √v.
    pub eps: f64,
    /// Learning-rate decay factor per `decay_steps`.
    pub decay_rate: f64,
    /// Steps per decay factor.
    pub decay_steps: f64,
    /// Global gradient-norm clip (∞ disables).
    pub clip_norm: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-7,
            decay_rate: 0.96,
            decay_steps: 2000.0,
            clip_norm: 1.0,
        }
    }
}

impl AdamConfig {
    /// The learning rate at `step` (0-based count of updates already made).
    pub fn lr_at(&self, step: u64) -> f64 {
        self.lr * self.decay_rate.powf(step as f64 / self.decay_steps)
    }
}

/// What one update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateInfo {
    /// Learning rate used.
    pub lr: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
}

/// Adam state: the moments (same names and shapes as the parameters) and the update count.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Settings.
    pub config: AdamConfig,
    /// First moments.
    pub m: Params<f32>,
    /// Second moments.
    pub v: Params<f32>,
    /// Updates made so far.
    pub t: u64,
}

/// The global L2 norm over every tensor of `g`, accumulated in f64 in canonical tensor order.
pub fn global_norm(g: &Params<f32>) -> f64 {
    norm(g.tensors().into_iter().map(|(_, t)| t))
}

fn norm<'a>(tensors: impl Iterator<Item = &'a Tensor<f32>>) -> f64 {
    tensors
        .flat_map(|t| t.data.iter())
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt()
}

impl Adam {
    /// Fresh state for parameters shaped like `params`.
    pub fn new(config: AdamConfig, params: &Params<f32>) -> Self {
        Adam {
            config,
            m: params.zeros_like(),
            v: params.zeros_like(),
            t: 0,
        }
    }

    /// Clips `grads` to the global norm and applies one update to `params`.
    pub fn update(&mut self, params: &mut Params<f32>, grads: &Params<f32>) -> UpdateInfo {
        let ps = params.tensors_mut().into_iter().map(|(_, t)| t).collect();
        let gs = grads.tensors().into_iter().map(|(_, t)| t).collect();
        let ms = self.m.tensors_mut().into_iter().map(|(_, t)| t).collect();
        let vs = self.v.tensors_mut().into_iter().map(|(_, t)| t).collect();
        adam_update(&self.config, &mut self.t, ps, gs, ms, vs)
    }
}

/// One Adam update (module doc) of the tensors `params` with gradients `grads` and moments
/// `m`, `v` (all in the same order and shapes), clipped to the global norm of `grads`; `t`
/// counts the updates made. [`Adam::update`] and the root head's fit run this.
pub fn adam_update(
    c: &AdamConfig,
    t: &mut u64,
    mut params: Vec<&mut Tensor<f32>>,
    grads: Vec<&Tensor<f32>>,
    mut m: Vec<&mut Tensor<f32>>,
    mut v: Vec<&mut Tensor<f32>>,
) -> UpdateInfo {
    let grad_norm = norm(grads.iter().copied());
    let scale = if grad_norm > c.clip_norm {
        c.clip_norm / grad_norm
    } else {
        1.0
    };
    let lr = c.lr_at(*t);
    *t += 1;
    let tf = *t as f64;
    let lr_t = lr * (1.0 - c.beta2.powf(tf)).sqrt() / (1.0 - c.beta1.powf(tf));
    let (b1, b2, eps) = (c.beta1, c.beta2, c.eps);
    for i in 0..params.len() {
        let p = &mut params[i].data;
        let g = &grads[i].data;
        let m = &mut m[i].data;
        let v = &mut v[i].data;
        for k in 0..p.len() {
            let gk = f64::from(g[k]) * scale;
            let mk = b1 * f64::from(m[k]) + (1.0 - b1) * gk;
            let vk = b2 * f64::from(v[k]) + (1.0 - b2) * gk * gk;
            m[k] = mk as f32;
            v[k] = vk as f32;
            p[k] = (f64::from(p[k]) - lr_t * mk / (vk.sqrt() + eps)) as f32;
        }
    }
    UpdateInfo { lr, grad_norm }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_model::ModelConfig;

    #[test]
    fn learning_rate_decays_by_0_96_per_2000_steps() {
        let c = AdamConfig::default();
        assert_eq!(c.lr_at(0), 1e-3);
        assert!((c.lr_at(2000) - 0.96e-3).abs() < 1e-15);
        assert!((c.lr_at(4000) - 0.96 * 0.96e-3).abs() < 1e-15);
        assert!(c.lr_at(1000) < 1e-3 && c.lr_at(1000) > 0.96e-3);
    }

    /// The first Adam step: with `m = (1 − β₁) g`, `v = (1 − β₂) g²` and Keras's bias
    /// correction, every parameter moves by `−lr · sign(g) · s|g| / (s|g| + ε)` with
    /// `s = √(1 − β₂)`, i.e. by ≈ lr against its (clipped) gradient whatever its size.
    #[test]
    fn first_step_moves_by_lr_against_the_gradient_and_clips() {
        let cfg = ModelConfig::with_hidden("tiny", 4);
        let p0 = aagc_model::Params::<f32>::init(&cfg, 1).unwrap();
        let mut i = 0.0f32;
        let g = p0.map(|_| {
            i += 1.0;
            if (i as i32) % 3 == 0 { -5.0 } else { 0.25 }
        });
        let c = AdamConfig::default();
        let mut adam = Adam::new(c.clone(), &p0);
        let mut p = p0.clone();
        let info = adam.update(&mut p, &g);
        assert!(
            info.grad_norm > 1.0,
            "the test gradient is above the clip norm"
        );
        let scale = c.clip_norm / info.grad_norm;
        let s = (1.0 - c.beta2).sqrt();
        // f32 parameters: the step is computed in f64 and rounded once into a value of |p| < 2.
        const F32_STEP_TOL: f64 = 5e-7 * 1e-3 + 2.5e-7;
        for ((_, a), ((_, b), (_, gg))) in p0
            .tensors()
            .iter()
            .zip(p.tensors().iter().zip(g.tensors().iter()))
        {
            for k in 0..a.data.len() {
                let step = f64::from(b.data[k]) - f64::from(a.data[k]);
                let gk = f64::from(gg.data[k]) * scale;
                let want = -c.lr * gk.signum() * s * gk.abs() / (s * gk.abs() + c.eps);
                assert!((step - want).abs() < F32_STEP_TOL, "{step} vs {want}");
                assert!((want / -c.lr / gk.signum() - 1.0).abs() < 0.01, "≈ lr");
            }
        }
        // Clipping: the moments saw the gradient scaled to norm 1.
        let m_norm = global_norm(&adam.m) / (1.0 - 0.9);
        assert!((m_norm - 1.0).abs() < 1e-5, "{m_norm}");
    }
}
