//! Fitting the root-motion head ([`aagc_model::root`]) to a trained network, the network
//! frozen: its poses do not change, and any model gains translation afterwards.
//!
//! - **Features**: the network's last recurrent layer output `u_L` of every frame, offline
//!   (both directions over the whole sequence, [`aagc_model::fast::forward_features`]).
//! - **Targets** ([`root_targets`], from a prepared dataset's `global` and `pelvis` tracks):
//!   per foot the TransPose contact label ([`aagc_body::translation::foot_contacts`], forward
//!   kinematics of the sequence's own body), and the root velocity
//!   `R_pelvis,tᵀ (p_t − p_{t−1}) · fps` in the pelvis frame (frame 0 has none and is left
//!   out).
//! - **Loss** per frame: binary cross-entropy of the two contacts plus
//!   `velocity_weight · ‖v − v̂‖²` (m²/s²), averaged over the batch. [`loss_and_grad`] uses
//!   GEMMs; [`loss_and_grad_reference`] is its plain twin (loops, any float type), itself
//!   checked against finite differences.
//! - **Optimiser**: Adam ([`crate::optim::adam_update`]), minibatches of frames drawn with
//!   replacement; the head with the lowest validation loss is kept.

use std::path::Path;

use aagc_body::skeleton::{Body, Skeleton};
use aagc_body::translation::foot_contacts;
use aagc_data::pipeline::shard::{Dataset, SequenceData};
use aagc_model::kernels::{gemm, view, view_mut};
use aagc_model::reference::SeqShape;
use aagc_model::root::{CONTACTS, RootHead, VELOCITY, forward_reference, relu};
use aagc_model::{Float, Params};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::error::{Result, TrainError};
use crate::optim::{AdamConfig, adam_update};

/// Frames of features and targets, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RootData {
    /// Features per frame `D`.
    pub dim: usize,
    /// `[F, D]`.
    pub features: Vec<f32>,
    /// `[F, 2]` contact labels (0 or 1).
    pub contact: Vec<f32>,
    /// `[F, 3]` root velocity, pelvis frame, m/s.
    pub velocity: Vec<f32>,
    /// Sequences read.
    pub sequences: usize,
    /// Seconds of motion read (before any stride).
    pub seconds: f64,
}

impl RootData {
    /// Frames held `F`.
    pub fn frames(&self) -> usize {
        self.contact.len() / CONTACTS
    }
}

/// Per frame the contact labels `[T, 2]` and the pelvis-frame root velocity `[T, 3]` of a
/// prepared sequence at `fps` (module doc; frame 0's velocity is zero and is not a target).
pub fn root_targets(data: &SequenceData, body: Body, fps: f64) -> (Vec<f32>, Vec<f32>) {
    let motion = data.to_motion(Skeleton::smpl(body));
    let t = motion.frames();
    let contact = foot_contacts(&motion.joint_positions(), fps)
        .into_iter()
        .flat_map(|c| c.map(|b| if b { 1.0 } else { 0.0 }))
        .collect();
    let mut velocity = vec![0.0; t * VELOCITY];
    for i in 1..t {
        let r = motion.global[i][0];
        let v = r.transpose() * (motion.pelvis[i] - motion.pelvis[i - 1]) * fps;
        for (o, x) in velocity[i * VELOCITY..(i + 1) * VELOCITY]
            .iter_mut()
            .zip(v.iter())
        {
            *o = *x as f32;
        }
    }
    (contact, velocity)
}

/// Features and targets of every sequence of the prepared datasets `dirs`, every `stride`-th
/// frame (from frame 1), the network `params` run on `threads` threads. `progress` is called
/// with (sequences done, sequences in all).
///
/// # Errors
/// A dataset that cannot be read, a network that does not take its frames.
pub fn collect(
    params: &Params<f32>,
    dirs: &[&Path],
    stride: usize,
    threads: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<RootData> {
    if stride == 0 {
        return Err(TrainError::Options(
            "the frame stride must be at least 1".into(),
        ));
    }
    let dims = params.dims()?;
    let dim = dims.nodes * dims.hidden;
    let sets = dirs
        .iter()
        .map(|d| Dataset::open(d))
        .collect::<aagc_data::Result<Vec<_>>>()?;
    let total: usize = sets.iter().map(|d| d.manifest().sequences.len()).sum();
    let mut out = RootData {
        dim,
        ..RootData::default()
    };
    let mut done = 0;
    for ds in &sets {
        for (i, meta) in ds.manifest().sequences.iter().enumerate() {
            let data = ds.load(i)?;
            let t = data.frames;
            if t >= 2 {
                let shape = SeqShape::full(1, t);
                let (_, mut features) =
                    aagc_model::fast::forward_features(params, &data.x, &shape, threads)?;
                let features = features.pop().unwrap_or_default();
                let (contact, velocity) = root_targets(&data, meta.body, meta.fps);
                for f in (1..t).step_by(stride) {
                    out.features
                        .extend_from_slice(&features[f * dim..(f + 1) * dim]);
                    out.contact
                        .extend_from_slice(&contact[f * CONTACTS..(f + 1) * CONTACTS]);
                    out.velocity
                        .extend_from_slice(&velocity[f * VELOCITY..(f + 1) * VELOCITY]);
                }
                out.sequences += 1;
                out.seconds += t as f64 / meta.fps;
            }
            done += 1;
            progress(done, total);
        }
    }
    Ok(out)
}

/// The loss terms of a batch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RootLoss {
    /// The objective: `bce + velocity_weight · velocity_mse`.
    pub loss: f64,
    /// Binary cross-entropy summed over the two feet, mean over frames.
    pub bce: f64,
    /// `‖v − v̂‖²` (m²/s²), mean over frames.
    pub velocity_mse: f64,
}

/// `ln(1 + e^x)`, stable.
fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// The plain twin of [`loss_and_grad`]: the head's loss on frames `x [F, D]` with targets
/// `contact [F, 2]`, `velocity [F, 3]`, and its gradient, by loops in `T`.
///
/// # Errors
/// Inputs that are not whole frames of the head.
pub fn loss_and_grad_reference<T: Float>(
    head: &RootHead<T>,
    x: &[T],
    contact: &[T],
    velocity: &[T],
    velocity_weight: f64,
) -> Result<(RootLoss, RootHead<T>)> {
    let out = forward_reference(head, x)?;
    let (d, k) = (head.inputs(), head.hidden());
    let frames = x.len() / d.max(1);
    let inv = 1.0 / frames.max(1) as f64;
    let mut g = RootHead::<T>::zeros(d, k);
    let mut loss = RootLoss::default();
    for f in 0..frames {
        let mut dr = vec![T::ZERO; k];
        for c in 0..CONTACTS {
            let z = out.logits[f * CONTACTS + c].to_f64();
            let y = contact[f * CONTACTS + c].to_f64();
            loss.bce += (softplus(z) - y * z) * inv;
            let dz = T::from_f64((out.contact[f * CONTACTS + c].to_f64() - y) * inv);
            g.bc.data[c] += dz;
            for j in 0..k {
                let r = relu(out.pre[f * k + j]);
                g.wc.data[j * CONTACTS + c] += r * dz;
                dr[j] += head.wc.data[j * CONTACTS + c] * dz;
            }
        }
        for v in 0..VELOCITY {
            let e = out.velocity[f * VELOCITY + v].to_f64() - velocity[f * VELOCITY + v].to_f64();
            loss.velocity_mse += e * e * inv;
            let dv = T::from_f64(2.0 * velocity_weight * e * inv);
            g.bv.data[v] += dv;
            for j in 0..k {
                let r = relu(out.pre[f * k + j]);
                g.wv.data[j * VELOCITY + v] += r * dv;
                dr[j] += head.wv.data[j * VELOCITY + v] * dv;
            }
        }
        for j in 0..k {
            if out.pre[f * k + j] > T::ZERO {
                g.b1.data[j] += dr[j];
                for i in 0..d {
                    g.w1.data[i * k + j] += x[f * d + i] * dr[j];
                }
            }
        }
    }
    loss.loss = loss.bce + velocity_weight * loss.velocity_mse;
    Ok((loss, g))
}

/// The head's loss and gradient on frames `x [F, D]` (module doc), by GEMMs: the fast form of
/// [`loss_and_grad_reference`].
///
/// # Errors
/// Inputs that are not whole frames of the head.
pub fn loss_and_grad(
    head: &RootHead<f32>,
    x: &[f32],
    contact: &[f32],
    velocity: &[f32],
    velocity_weight: f64,
) -> Result<(RootLoss, RootHead<f32>)> {
    let (d, k) = (head.inputs(), head.hidden());
    if d == 0 || !x.len().is_multiple_of(d) {
        return Err(TrainError::Options(format!(
            "{} feature values is not a whole number of {d}-value frames",
            x.len()
        )));
    }
    let frames = x.len() / d;
    if contact.len() != frames * CONTACTS || velocity.len() != frames * VELOCITY {
        return Err(TrainError::Options(format!(
            "targets of {} / {} values for {frames} frames",
            contact.len(),
            velocity.len()
        )));
    }
    let inv = 1.0 / frames.max(1) as f64;
    // a = x W1 + b1, r = relu(a)
    let mut r = vec![0.0f32; frames * k];
    gemm(
        view_mut(&mut r, frames, k, k),
        false,
        view(x, frames, d, d),
        view(&head.w1.data, d, k, k),
    );
    for row in r.chunks_exact_mut(k) {
        for (v, b) in row.iter_mut().zip(&head.b1.data) {
            *v = (*v + b).max(0.0);
        }
    }
    let mut zc = vec![0.0f32; frames * CONTACTS];
    gemm(
        view_mut(&mut zc, frames, CONTACTS, CONTACTS),
        false,
        view(&r, frames, k, k),
        view(&head.wc.data, k, CONTACTS, CONTACTS),
    );
    let mut zv = vec![0.0f32; frames * VELOCITY];
    gemm(
        view_mut(&mut zv, frames, VELOCITY, VELOCITY),
        false,
        view(&r, frames, k, k),
        view(&head.wv.data, k, VELOCITY, VELOCITY),
    );
    let mut loss = RootLoss::default();
    let mut g = RootHead::<f32>::zeros(d, k);
    let mut dzc = vec![0.0f32; frames * CONTACTS];
    for (i, (dz, z)) in dzc.iter_mut().zip(&zc).enumerate() {
        let z = f64::from(*z + head.bc.data[i % CONTACTS]);
        let y = f64::from(contact[i]);
        loss.bce += (softplus(z) - y * z) * inv;
        let p = aagc_model::float::sigmoid(z);
        *dz = ((p - y) * inv) as f32;
        g.bc.data[i % CONTACTS] += *dz;
    }
    let mut dzv = vec![0.0f32; frames * VELOCITY];
    for (i, (dv, z)) in dzv.iter_mut().zip(&zv).enumerate() {
        let e = f64::from(*z + head.bv.data[i % VELOCITY]) - f64::from(velocity[i]);
        loss.velocity_mse += e * e * inv;
        *dv = (2.0 * velocity_weight * e * inv) as f32;
        g.bv.data[i % VELOCITY] += *dv;
    }
    loss.loss = loss.bce + velocity_weight * loss.velocity_mse;
    let rt = view(&r, frames, k, k).transpose();
    gemm(
        view_mut(&mut g.wc.data, k, CONTACTS, CONTACTS),
        false,
        rt,
        view(&dzc, frames, CONTACTS, CONTACTS),
    );
    gemm(
        view_mut(&mut g.wv.data, k, VELOCITY, VELOCITY),
        false,
        rt,
        view(&dzv, frames, VELOCITY, VELOCITY),
    );
    // dr = dzc Wcᵀ + dzv Wvᵀ, masked by a > 0 (r > 0)
    let mut dr = vec![0.0f32; frames * k];
    gemm(
        view_mut(&mut dr, frames, k, k),
        false,
        view(&dzc, frames, CONTACTS, CONTACTS),
        view(&head.wc.data, k, CONTACTS, CONTACTS).transpose(),
    );
    gemm(
        view_mut(&mut dr, frames, k, k),
        true,
        view(&dzv, frames, VELOCITY, VELOCITY),
        view(&head.wv.data, k, VELOCITY, VELOCITY).transpose(),
    );
    for (dv, rv) in dr.iter_mut().zip(&r) {
        if *rv <= 0.0 {
            *dv = 0.0;
        }
    }
    for row in dr.chunks_exact(k) {
        for (b, v) in g.b1.data.iter_mut().zip(row) {
            *b += v;
        }
    }
    gemm(
        view_mut(&mut g.w1.data, d, k, k),
        false,
        view(x, frames, d, d).transpose(),
        view(&dr, frames, k, k),
    );
    Ok((loss, g))
}

/// A fresh head: `W1`, `Wc`, `Wv` Glorot-uniform, biases zero, deterministic in `seed`.
pub fn init_head(inputs: usize, hidden: usize, seed: u64) -> RootHead<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut head = RootHead::<f32>::zeros(inputs, hidden);
    for (_, t) in head.tensors_mut() {
        if let [fan_in, fan_out] = t.shape[..] {
            let s = (6.0 / (fan_in + fan_out) as f64).sqrt() as f32;
            t.data.iter_mut().for_each(|v| *v = rng.random_range(-s..s));
        }
    }
    head
}

/// Settings of [`fit`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitOptions {
    /// Hidden units `K`.
    pub hidden: usize,
    /// Updates.
    pub steps: usize,
    /// Frames per minibatch.
    pub batch: usize,
    /// Weight of the velocity term.
    pub velocity_weight: f64,
    /// Validation every this many updates (and after the last).
    pub val_every: usize,
    /// Seed of the initialisation and the minibatches.
    pub seed: u64,
    /// Adam settings.
    pub adam: AdamConfig,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            hidden: 64,
            steps: 4000,
            batch: 512,
            velocity_weight: 1.0,
            val_every: 250,
            seed: 1,
            adam: AdamConfig {
                clip_norm: f64::INFINITY,
                ..AdamConfig::default()
            },
        }
    }
}

/// Scores of a head on a [`RootData`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RootScores {
    /// The loss terms (mean over all frames).
    pub loss: RootLoss,
    /// Share of foot-frames whose contact is right at p = 0.5.
    pub contact_accuracy: f64,
    /// Root-mean-square velocity error, m/s.
    pub velocity_rmse: f64,
    /// Root-mean-square target speed, m/s (what a head that always says 0 would miss by).
    pub speed_rms: f64,
}

/// Scores `head` on every frame of `data` (in chunks).
///
/// # Errors
/// Data that does not fit the head.
pub fn score(head: &RootHead<f32>, data: &RootData, velocity_weight: f64) -> Result<RootScores> {
    let packed = aagc_model::packed::PackedRoot::new(head)?;
    let d = data.dim;
    let frames = data.frames();
    let mut s = RootScores::default();
    let mut right = 0usize;
    let mut sq = 0.0;
    let mut speed = 0.0;
    let mut bce = 0.0;
    for start in (0..frames).step_by(4096) {
        let end = (start + 4096).min(frames);
        let (p, v) = packed.run(
            aagc_model::packed::Isa::Best,
            &data.features[start * d..end * d],
        )?;
        for (i, &pi) in p.iter().enumerate() {
            let y = f64::from(data.contact[start * CONTACTS + i]);
            let pi = f64::from(pi).clamp(1e-7, 1.0 - 1e-7);
            bce -= y * pi.ln() + (1.0 - y) * (1.0 - pi).ln();
            right += usize::from((pi > 0.5) == (y > 0.5));
        }
        for (i, &vi) in v.iter().enumerate() {
            let y = f64::from(data.velocity[start * VELOCITY + i]);
            sq += (f64::from(vi) - y).powi(2);
            speed += y * y;
        }
    }
    let n = frames.max(1) as f64;
    s.loss.bce = bce / n;
    s.loss.velocity_mse = sq / n;
    s.loss.loss = s.loss.bce + velocity_weight * s.loss.velocity_mse;
    s.contact_accuracy = right as f64 / (n * CONTACTS as f64);
    s.velocity_rmse = (sq / n).sqrt();
    s.speed_rms = (speed / n).sqrt();
    Ok(s)
}

/// What [`fit`] did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitReport {
    /// The options.
    pub options: FitOptions,
    /// The update whose head is returned (lowest validation loss).
    pub best_step: usize,
    /// Validation scores of the returned head.
    pub val: RootScores,
    /// `(step, train loss of the last minibatch, validation scores)` at every validation.
    pub curve: Vec<(usize, f64, RootScores)>,
    /// Training frames and validation frames.
    pub frames: (usize, usize),
}

/// Fits a head on `train`, keeping the one with the lowest loss on `val`; `progress` is
/// called at every validation with the step and the scores.
///
/// # Errors
/// Empty data, data of different feature sizes, or options that do not describe a fit.
pub fn fit(
    train: &RootData,
    val: &RootData,
    opts: &FitOptions,
    mut progress: impl FnMut(usize, f64, &RootScores),
) -> Result<(RootHead<f32>, FitReport)> {
    if train.frames() == 0 || val.frames() == 0 {
        return Err(TrainError::Options(
            "fitting a root head needs training and validation frames (got none)".into(),
        ));
    }
    if train.dim != val.dim {
        return Err(TrainError::Options(format!(
            "training features have {} values per frame, validation {}",
            train.dim, val.dim
        )));
    }
    if opts.hidden == 0 || opts.batch == 0 || opts.val_every == 0 {
        return Err(TrainError::Options(
            "hidden units, batch and validation interval must be at least 1".into(),
        ));
    }
    let d = train.dim;
    let mut head = init_head(d, opts.hidden, opts.seed);
    let mut m = RootHead::<f32>::zeros(d, opts.hidden);
    let mut v = RootHead::<f32>::zeros(d, opts.hidden);
    let mut t = 0u64;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5EED);
    let mut best = (0, score(&head, val, opts.velocity_weight)?, head.clone());
    let mut curve = Vec::new();
    let (mut bx, mut bc, mut bv) = (Vec::new(), Vec::new(), Vec::new());
    for step in 1..=opts.steps {
        bx.clear();
        bc.clear();
        bv.clear();
        for _ in 0..opts.batch {
            let f = rng.random_range(0..train.frames());
            bx.extend_from_slice(&train.features[f * d..(f + 1) * d]);
            bc.extend_from_slice(&train.contact[f * CONTACTS..(f + 1) * CONTACTS]);
            bv.extend_from_slice(&train.velocity[f * VELOCITY..(f + 1) * VELOCITY]);
        }
        let (loss, g) = loss_and_grad(&head, &bx, &bc, &bv, opts.velocity_weight)?;
        adam_update(
            &opts.adam,
            &mut t,
            head.tensors_mut().into_iter().map(|(_, t)| t).collect(),
            g.tensors().into_iter().map(|(_, t)| t).collect(),
            m.tensors_mut().into_iter().map(|(_, t)| t).collect(),
            v.tensors_mut().into_iter().map(|(_, t)| t).collect(),
        );
        if step % opts.val_every == 0 || step == opts.steps {
            let s = score(&head, val, opts.velocity_weight)?;
            progress(step, loss.loss, &s);
            curve.push((step, loss.loss, s));
            if s.loss.loss < best.1.loss.loss {
                best = (step, s, head.clone());
            }
        }
    }
    let (best_step, val_scores, head) = best;
    Ok((
        head,
        FitReport {
            options: opts.clone(),
            best_step,
            val: val_scores,
            curve,
            frames: (train.frames(), val.frames()),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(len: usize, rng: &mut ChaCha8Rng, s: f64) -> Vec<f64> {
        (0..len).map(|_| rng.random_range(-s..s)).collect()
    }

    fn case(
        d: usize,
        k: usize,
        frames: usize,
        seed: u64,
    ) -> (RootHead<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut head = RootHead::<f64>::zeros(d, k);
        for (_, t) in head.tensors_mut() {
            t.data = random(t.data.len(), &mut rng, 0.7);
        }
        let x = random(frames * d, &mut rng, 1.5);
        let contact = (0..frames * CONTACTS)
            .map(|_| if rng.random_bool(0.5) { 1.0 } else { 0.0 })
            .collect();
        let velocity = random(frames * VELOCITY, &mut rng, 2.0);
        (head, x, contact, velocity)
    }

    /// The reference gradient against central finite differences of the reference loss (f64),
    /// every parameter entry.
    #[test]
    fn reference_gradient_matches_finite_differences() {
        let (head, x, contact, velocity) = case(5, 7, 6, 1);
        let w = 0.7;
        let (_, g) = loss_and_grad_reference(&head, &x, &contact, &velocity, w).unwrap();
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        let mut entries = 0;
        for (ti, (name, t)) in head.tensors().into_iter().enumerate() {
            for i in 0..t.data.len() {
                let at = |delta: f64| {
                    let mut p = head.clone();
                    p.tensors_mut()[ti].1.data[i] += delta;
                    loss_and_grad_reference(&p, &x, &contact, &velocity, w)
                        .unwrap()
                        .0
                        .loss
                };
                let fd = (at(h) - at(-h)) / (2.0 * h);
                let an = g.tensors()[ti].1.data[i];
                let err = (fd - an).abs() / fd.abs().max(an.abs()).max(1e-3);
                worst = worst.max(err);
                entries += 1;
                assert!(err < 1e-6, "{name}[{i}]: analytic {an} vs fd {fd}");
            }
        }
        assert_eq!(entries, 5 * 7 + 7 + 7 * 2 + 2 + 7 * 3 + 3);
        eprintln!("root head: max relative error {worst:.1e} over {entries} entries");
    }

    /// The GEMM form against the reference (f64), loss and every gradient entry.
    #[test]
    fn fast_matches_reference() {
        for (d, k, frames, seed) in [(5, 7, 6, 2), (40, 33, 19, 3), (1, 1, 1, 4)] {
            let (head, x, contact, velocity) = case(d, k, frames, seed);
            let f = |v: &[f64]| v.iter().map(|&a| a as f32).collect::<Vec<f32>>();
            let head32 = head.cast::<f32>();
            // The reference (f64) on the f32-rounded values, so that only the arithmetic differs.
            let w = |v: &[f64]| f(v).iter().map(|&a| f64::from(a)).collect::<Vec<f64>>();
            let (want_loss, want) = loss_and_grad_reference(
                &head32.cast::<f64>(),
                &w(&x),
                &w(&contact),
                &w(&velocity),
                1.3,
            )
            .unwrap();
            let (loss, g) =
                loss_and_grad(&head32, &f(&x), &f(&contact), &f(&velocity), 1.3).unwrap();
            assert!((loss.loss - want_loss.loss).abs() < 1e-5 * want_loss.loss.abs().max(1.0));
            for ((name, a), (_, b)) in g.tensors().into_iter().zip(want.tensors()) {
                let scale = b.data.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-3);
                for (i, (x, y)) in a.data.iter().zip(&b.data).enumerate() {
                    assert!(
                        (f64::from(*x) - y).abs() < 1e-5 * scale,
                        "{name}[{i}] d {d} k {k}: {x} vs {y}"
                    );
                }
            }
        }
    }

    /// Synthetic frames whose contacts and velocity follow from the features.
    fn learnable(frames: usize, seed: u64) -> RootData {
        let d = 6;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut data = RootData {
            dim: d,
            ..RootData::default()
        };
        for _ in 0..frames {
            let x: Vec<f32> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
            data.contact.push(f32::from(x[0] > 0.0));
            data.contact.push(f32::from(x[1] + x[2] > 0.0));
            data.velocity
                .extend([2.0 * x[3], x[4] - x[5], (x[3] * x[4]).abs()]);
            data.features.extend(x);
        }
        data
    }

    /// The fit learns a problem it can learn (well past the constant guess), keeps the head
    /// of its best validation loss, and refuses data of two feature sizes.
    #[test]
    fn fit_learns_and_keeps_the_best_validation_head() {
        let (train, val) = (learnable(4000, 1), learnable(1000, 2));
        let opts = FitOptions {
            hidden: 32,
            steps: 1500,
            batch: 128,
            val_every: 100,
            ..FitOptions::default()
        };
        let mut seen = 0;
        let (head, report) = fit(&train, &val, &opts, |_, _, _| seen += 1).unwrap();
        assert_eq!(seen, 15);
        let s = score(&head, &val, 1.0).unwrap();
        assert_eq!(s, report.val);
        let best = report
            .curve
            .iter()
            .map(|c| c.2.loss.loss)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(report.val.loss.loss, best);
        assert!(s.contact_accuracy > 0.95, "{s:?}");
        assert!(s.velocity_rmse < 0.25 * s.speed_rms, "{s:?}");
        let other = RootData {
            dim: 5,
            features: vec![0.0; 5],
            contact: vec![0.0; 2],
            velocity: vec![0.0; 3],
            ..RootData::default()
        };
        let e = fit(&train, &other, &opts, |_, _, _| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("6") && e.contains("5"), "{e}");
    }

    /// Targets of a sequence moving at constant velocity with a turned pelvis: the
    /// pelvis-frame velocity is the world velocity turned back, and feet that move with the
    /// root at 1 m/s are not planted.
    #[test]
    fn targets_of_a_turned_constant_walk() {
        let t = 5;
        let fps = 60.0;
        let turn = aagc_body::rotation::axis_angle_to_matrix(aagc_body::Vec3::new(
            0.0,
            0.5 * std::f64::consts::PI,
            0.0,
        ));
        let mut data = SequenceData {
            frames: t,
            x: vec![0.0; t * 15 * 12],
            y: vec![0.0; t * 15 * 9],
            imu_ori: vec![0.0; t * 6 * 9],
            imu_acc: vec![0.0; t * 6 * 3],
            global: Vec::new(),
            pelvis: Vec::new(),
        };
        for i in 0..t {
            for _ in 0..aagc_body::skeleton::NUM_JOINTS {
                data.global
                    .extend(turn.transpose().iter().map(|&v| v as f32));
            }
            data.pelvis.extend([i as f32 / 60.0, 0.9, 0.0]);
        }
        let (contact, velocity) = root_targets(&data, Body::Neutral, fps);
        assert!(contact.iter().all(|&c| c == 0.0), "{contact:?}");
        assert_eq!(&velocity[..3], &[0.0, 0.0, 0.0]);
        // nalgebra iterates column-major, so the stored row-major pelvis rotation is `turn`
        // and the pelvis-frame velocity is turnᵀ (1, 0, 0) m/s.
        let want = turn.transpose() * aagc_body::Vec3::new(1.0, 0.0, 0.0);
        for f in 1..t {
            for c in 0..3 {
                assert!(
                    (f64::from(velocity[f * 3 + c]) - want[c]).abs() < 1e-4,
                    "{velocity:?}"
                );
            }
        }
    }
}
