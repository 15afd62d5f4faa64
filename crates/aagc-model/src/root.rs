//! The root-motion head: per frame, from the last recurrent layer's output `u_L [N, H]`
//! (flattened to `D = N·H` values, the sum of the directions as the output AAGC reads it),
//! a small MLP gives the two feet's ground-contact probabilities and the root's velocity in
//! the root's own frame, which `aagc_body::translation` fuses into a root trajectory
//! (docs/decisions.md, "Root translation").
//!
//! ```text
//! a = u W1 + b1 [K],  r = max(a, 0),
//! contact  = σ(r Wc + bc) [2]     (SMPL L_Foot, R_Foot)
//! velocity = r Wv + bv     [3]    (m/s, pelvis frame: R_pelvisᵀ v_world)
//! ```
//! Tensors `root.W1 [D, K]`, `root.b1 [K]`, `root.Wc [K, 2]`, `root.bc [2]`, `root.Wv [K, 3]`,
//! `root.bv [3]`, stored beside the network's own in the ONNX file (and in a safetensors file
//! of their own, [`RootHead::to_safetensors`]). The head reads the network's features but the
//! network does not depend on it: a trained model gains a head without any pose changing.
//!
//! [`forward_reference`] is the plain twin (loops, any float type) of the packed
//! [`crate::packed::PackedRoot`] that sessions run.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{ModelError, Result};
use crate::float::{Float, sigmoid};
use crate::params::{Raw, Tensor};

/// Contact outputs (left foot, right foot).
pub const CONTACTS: usize = 2;
/// Velocity outputs (x, y, z).
pub const VELOCITY: usize = 3;
/// The `format` of a head's safetensors metadata.
pub const FILE_FORMAT: &str = "aagc-root-head";

/// The head's parameters (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct RootHead<T> {
    /// `[D, K]`.
    pub w1: Tensor<T>,
    /// `[K]`.
    pub b1: Tensor<T>,
    /// `[K, 2]`.
    pub wc: Tensor<T>,
    /// `[2]`.
    pub bc: Tensor<T>,
    /// `[K, 3]`.
    pub wv: Tensor<T>,
    /// `[3]`.
    pub bv: Tensor<T>,
}

/// The tensor names in file order.
pub const NAMES: [&str; 6] = [
    "root.W1", "root.b1", "root.Wc", "root.bc", "root.Wv", "root.bv",
];

fn bad(what: impl Into<String>) -> ModelError {
    ModelError::input("root head", what)
}

impl<T: Float> RootHead<T> {
    /// Zero parameters for `inputs` features and `hidden` units.
    pub fn zeros(inputs: usize, hidden: usize) -> Self {
        RootHead {
            w1: Tensor::zeros(&[inputs, hidden]),
            b1: Tensor::zeros(&[hidden]),
            wc: Tensor::zeros(&[hidden, CONTACTS]),
            bc: Tensor::zeros(&[CONTACTS]),
            wv: Tensor::zeros(&[hidden, VELOCITY]),
            bv: Tensor::zeros(&[VELOCITY]),
        }
    }

    /// Input features `D`.
    pub fn inputs(&self) -> usize {
        self.w1.shape.first().copied().unwrap_or(0)
    }

    /// Hidden units `K`.
    pub fn hidden(&self) -> usize {
        self.b1.len()
    }

    /// Parameters in all.
    pub fn param_count(&self) -> usize {
        self.tensors().iter().map(|(_, t)| t.len()).sum()
    }

    /// `(name, tensor)` in [`NAMES`] order.
    pub fn tensors(&self) -> Vec<(&'static str, &Tensor<T>)> {
        NAMES
            .into_iter()
            .zip([&self.w1, &self.b1, &self.wc, &self.bc, &self.wv, &self.bv])
            .collect()
    }

    /// [`RootHead::tensors`], mutable.
    pub fn tensors_mut(&mut self) -> Vec<(&'static str, &mut Tensor<T>)> {
        NAMES
            .into_iter()
            .zip([
                &mut self.w1,
                &mut self.b1,
                &mut self.wc,
                &mut self.bc,
                &mut self.wv,
                &mut self.bv,
            ])
            .collect()
    }

    /// Checks that the shapes form a head (`W1 [D, K]` with `D, K ≥ 1`, and the rest to
    /// match) of `inputs` features when given, and that every value is finite. Errors name the
    /// tensor.
    pub fn check(&self, inputs: Option<usize>) -> Result<()> {
        let (d, k) = match self.w1.shape[..] {
            [d, k] if d > 0 && k > 0 => (d, k),
            _ => {
                return Err(bad(format!(
                    "root.W1 has shape {:?}, expected [D, K]",
                    self.w1.shape
                )));
            }
        };
        if let Some(want) = inputs
            && want != d
        {
            return Err(bad(format!(
                "root.W1 reads {d} features, the network's last layer gives {want} (N·H)"
            )));
        }
        let want: [Vec<usize>; 6] = [
            vec![d, k],
            vec![k],
            vec![k, CONTACTS],
            vec![CONTACTS],
            vec![k, VELOCITY],
            vec![VELOCITY],
        ];
        for ((name, t), shape) in self.tensors().into_iter().zip(want) {
            if t.shape != shape || t.data.len() != shape.iter().product::<usize>() {
                return Err(bad(format!(
                    "{name} has shape {:?} ({} values), expected {shape:?}",
                    t.shape,
                    t.data.len()
                )));
            }
            if let Some(i) = t.data.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!("{name}: value {i} is not finite")));
            }
        }
        Ok(())
    }

    /// The head from tensors by name ([`NAMES`]), checked.
    ///
    /// # Errors
    /// A missing tensor or a shape that does not fit (named).
    pub fn from_named(mut named: HashMap<String, Tensor<T>>) -> Result<Self> {
        let mut take = |name: &str| {
            named
                .remove(name)
                .ok_or_else(|| bad(format!("tensor {name} is missing")))
        };
        let head = RootHead {
            w1: take(NAMES[0])?,
            b1: take(NAMES[1])?,
            wc: take(NAMES[2])?,
            bc: take(NAMES[3])?,
            wv: take(NAMES[4])?,
            bv: take(NAMES[5])?,
        };
        head.check(None)?;
        Ok(head)
    }

    /// The same head in another float type.
    pub fn cast<U: Float>(&self) -> RootHead<U> {
        RootHead {
            w1: self.w1.cast(),
            b1: self.b1.cast(),
            wc: self.wc.cast(),
            bc: self.bc.cast(),
            wv: self.wv.cast(),
            bv: self.bv.cast(),
        }
    }
}

impl RootHead<f32> {
    /// Safetensors bytes (F32), with `info` (a JSON object: how the head was fitted) in the
    /// metadata under [`FILE_FORMAT`].
    pub fn to_safetensors(&self, info: &serde_json::Value) -> Result<Vec<u8>> {
        let raws: Vec<(&str, Raw)> = self
            .tensors()
            .into_iter()
            .map(|(name, t)| {
                let bytes = t.data.iter().flat_map(|v| v.to_le_bytes()).collect();
                (
                    name,
                    Raw {
                        dtype: safetensors::Dtype::F32,
                        shape: t.shape.clone(),
                        bytes,
                    },
                )
            })
            .collect();
        let meta: HashMap<String, String> = [(FILE_FORMAT.to_string(), info.to_string())].into();
        safetensors::serialize(raws.iter().map(|(n, r)| (*n, r)), Some(meta)).map_err(|e| {
            ModelError::invalid(
                Path::new("<memory>"),
                format!("serialising safetensors: {e}"),
            )
        })
    }

    /// Reads a head written by [`RootHead::to_safetensors`]; returns it and its `info`.
    /// `path` names the file in errors.
    pub fn from_safetensors(bytes: &[u8], path: &Path) -> Result<(Self, serde_json::Value)> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| ModelError::invalid(path, format!("not a valid safetensors file: {e}")))?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| ModelError::invalid(path, format!("not a valid safetensors file: {e}")))?;
        let info = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get(FILE_FORMAT))
            .ok_or_else(|| {
                ModelError::invalid(
                    path,
                    format!("no `{FILE_FORMAT}` metadata: not a root head written by aagc"),
                )
            })?;
        let info: serde_json::Value = serde_json::from_str(info)
            .map_err(|e| ModelError::invalid(path, format!("`{FILE_FORMAT}` metadata: {e}")))?;
        let mut named = HashMap::new();
        for name in NAMES {
            let view = st
                .tensor(name)
                .map_err(|_| ModelError::tensor(path, name, "missing from the file"))?;
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(ModelError::tensor(
                    path,
                    name,
                    format!("dtype {:?}, expected F32", view.dtype()),
                ));
            }
            let data = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            named.insert(
                name.to_string(),
                Tensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        let head = Self::from_named(named).map_err(|e| ModelError::invalid(path, e.to_string()))?;
        Ok((head, info))
    }
}

/// What the head computes on `L` frames (row-major).
#[derive(Clone, Debug, PartialEq)]
pub struct RootOut<T> {
    /// `[L, K]` pre-activation `a` (kept for the backward pass).
    pub pre: Vec<T>,
    /// `[L, 2]` contact logits.
    pub logits: Vec<T>,
    /// `[L, 2]` contact probabilities `σ(logits)`.
    pub contact: Vec<T>,
    /// `[L, 3]` velocity, m/s, pelvis frame.
    pub velocity: Vec<T>,
}

/// The plain twin: the head on `x [L, D]` by loops, summing in `k` order.
///
/// # Errors
/// A length that is not a whole number of `D`-value frames.
pub fn forward_reference<T: Float>(head: &RootHead<T>, x: &[T]) -> Result<RootOut<T>> {
    let (d, k) = (head.inputs(), head.hidden());
    let frames = frames_of(x.len(), d)?;
    let zero = T::ZERO;
    let mut out = RootOut {
        pre: vec![zero; frames * k],
        logits: vec![zero; frames * CONTACTS],
        contact: vec![zero; frames * CONTACTS],
        velocity: vec![zero; frames * VELOCITY],
    };
    for t in 0..frames {
        let xt = &x[t * d..(t + 1) * d];
        let pre = &mut out.pre[t * k..(t + 1) * k];
        for (j, p) in pre.iter_mut().enumerate() {
            let mut s = head.b1.data[j];
            for (i, &xi) in xt.iter().enumerate() {
                s += xi * head.w1.data[i * k + j];
            }
            *p = s;
        }
        for c in 0..CONTACTS {
            let mut s = head.bc.data[c];
            for (j, &a) in pre.iter().enumerate() {
                s += relu(a) * head.wc.data[j * CONTACTS + c];
            }
            out.logits[t * CONTACTS + c] = s;
            out.contact[t * CONTACTS + c] = sigmoid(s);
        }
        for v in 0..VELOCITY {
            let mut s = head.bv.data[v];
            for (j, &a) in pre.iter().enumerate() {
                s += relu(a) * head.wv.data[j * VELOCITY + v];
            }
            out.velocity[t * VELOCITY + v] = s;
        }
    }
    Ok(out)
}

/// `max(a, 0)`, the head's activation.
pub fn relu<T: Float>(a: T) -> T {
    if a > T::ZERO { a } else { T::ZERO }
}

pub(crate) fn frames_of(len: usize, d: usize) -> Result<usize> {
    if d == 0 || !len.is_multiple_of(d) {
        return Err(ModelError::input(
            "root head input",
            format!("{len} values is not a whole number of {d}-value frames"),
        ));
    }
    Ok(len / d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_head(d: usize, k: usize, seed: u64) -> RootHead<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut head = RootHead::<f32>::zeros(d, k);
        // Weights of the scale an initialised or fitted head has (fan-in 1/√fan_in), so that
        // the sums stay of order one as in use.
        for (name, t) in head.tensors_mut() {
            let fan_in = if name == "root.W1" { d } else { k };
            let s = 1.0 / (fan_in as f32).sqrt();
            t.data.iter_mut().for_each(|v| *v = rng.random_range(-s..s));
        }
        head
    }

    /// By hand: D = 2, K = 2, one frame; one hidden unit is cut by the ReLU.
    #[test]
    fn reference_by_hand() {
        let mut head = RootHead::<f64>::zeros(2, 2);
        head.w1.data = vec![1.0, -1.0, 2.0, 0.5]; // a = [x0 + 2 x1, −x0 + 0.5 x1]
        head.b1.data = vec![0.0, 0.0];
        head.wc.data = vec![1.0, 0.0, 0.0, 1.0];
        head.bc.data = vec![0.0, -1.0];
        head.wv.data = vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        head.bv.data = vec![0.5, 0.0, 0.0];
        let out = forward_reference(&head, &[1.0, 1.0]).unwrap();
        // a = [3, −0.5], r = [3, 0]
        assert_eq!(out.pre, vec![3.0, -0.5]);
        assert_eq!(out.logits, vec![3.0, -1.0]);
        assert!((out.contact[0] - 1.0 / (1.0 + (-3.0f64).exp())).abs() < 1e-15);
        assert_eq!(out.velocity, vec![3.5, 6.0, 9.0]);
    }

    #[test]
    fn safetensors_round_trip_and_bad_files_are_named() {
        let head = random_head(6, 4, 1);
        let info = serde_json::json!({"steps": 3});
        let bytes = head.to_safetensors(&info).unwrap();
        let (back, got) = RootHead::from_safetensors(&bytes, Path::new("h.safetensors")).unwrap();
        assert_eq!(back, head);
        assert_eq!(got, info);
        let e = RootHead::from_safetensors(b"nonsense", Path::new("h.safetensors")).unwrap_err();
        assert!(e.to_string().contains("h.safetensors"), "{e}");
        let mut wrong = head.clone();
        wrong.bv = Tensor::zeros(&[4]);
        let e = wrong.check(None).unwrap_err().to_string();
        assert!(e.contains("root.bv") && e.contains("[3]"), "{e}");
        let e = head.check(Some(7)).unwrap_err().to_string();
        assert!(e.contains("6 features") && e.contains("7"), "{e}");
    }
}
