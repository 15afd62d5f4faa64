//! Parameters of the network: named row-major tensors, their initialisation and their
//! safetensors files.
//!
//! Layout (shared by the reference forward, the fast forward, the trainer and the ONNX
//! exporter): every tensor is one contiguous row-major `Vec<T>` with its shape; names are those
//! of [`crate::config`] (`inp.A`, `l1f.W`, …). A cell's `W [In+H, 4H]` multiplies the row vector
//! `[x_t, h_{t−1}]` of one node; column block `k·H..(k+1)·H` and `A[k]` belong to gate k in the
//! order i, f, g, o; `b [4H]` likewise.
//!
//! Initialisation ([`Params::init`], deterministic in the seed, ChaCha8):
//! - every `A` (input AAGC, the four gates of every cell, output AAGC) = the adjacency init of
//!   the config ([`ModelConfig::initial_adjacency`]: paper Eq. 2 for `aagc-lstm`, `g-gru` and `gru`,
//!   the fixed Kipf `Â` for `gcn-lstm`, `[[1]]` for `flat-lstm`);
//! - every `W` Glorot-uniform, `U(−l, l)` with `l = √(6 / (fan_in + fan_out))`, where a cell's
//!   fan is that of one gate's block, `fan_in = In + H`, `fan_out = H` (each gate is its own
//!   AAGC in paper Eq. 3); AAGC `W [F_in, F_out]` uses `F_in + F_out`;
//! - every `b` zero, except the forget-gate block of each cell's `b` (entries `H..2H`) = 1.0,
//!   the usual LSTM choice (Jozefowicz et al. 2015; Keras `unit_forget_bias`) so that early
//!   training keeps the cell state. `gru` cells (`W [In+H, 3H]`, blocks r, z, n) use the
//!   same Glorot rule per block and a zero `b` (Keras's GRU default). `g-gru` cells are LSTM
//!   cells (same `W`, `b`, forget bias) whose hidden-state convolution has its `A` from the
//!   adjacency init, `Wg [H, H]` Glorot-uniform (`fan_in = fan_out = H`) and `bg` zero.
//!
//! [`Params::cell`] records the [`CellKind`]; the forward and backward passes dispatch on it.
//!
//! Files: [`Params::save`] writes `<path>` (safetensors, dtype of `T`, one metadata entry
//! `aagc-model` = `{"format", "version", "config"}` as JSON, so equal parameters give equal
//! bytes) and `config.json` in the same directory,
//! each atomically (temp file + rename). [`Params::load`] reads both and checks every tensor
//! (present, shape, dtype F32 or F64, finite) and that no unexpected tensor is present; every
//! error names the file and the tensor.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[cfg(any(test, feature = "train"))]
use rand::{Rng, SeedableRng};
#[cfg(any(test, feature = "train"))]
use rand_chacha::ChaCha8Rng;

use crate::config::{CellKind, ModelConfig, TensorSpec, cell_prefix, stage_prefix};
use crate::error::{ModelError, Result};
use crate::float::Float;

/// The `format` value in the safetensors metadata of a parameter file.
pub const FILE_FORMAT: &str = "aagc-model";
/// The `version` value in the safetensors metadata of a parameter file.
pub const FILE_VERSION: &str = "1";
/// File name of the config written beside a parameter file.
pub const CONFIG_FILE: &str = "config.json";

/// A dense row-major tensor.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor<T> {
    /// The shape.
    pub shape: Vec<usize>,
    /// `shape.iter().product()` values, row-major.
    pub data: Vec<T>,
}

impl<T: Float> Tensor<T> {
    /// A tensor of zeros.
    pub fn zeros(shape: &[usize]) -> Self {
        Tensor {
            shape: shape.to_vec(),
            data: vec![T::ZERO; shape.iter().product()],
        }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True if the tensor holds no values.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Converts every value to `U`.
    pub fn cast<U: Float>(&self) -> Tensor<U> {
        Tensor {
            shape: self.shape.clone(),
            data: self.data.iter().map(|v| U::from_f64(v.to_f64())).collect(),
        }
    }
}

/// An AAGC layer `Z = A (X W) + b` on `[N, F_in]` node features.
#[derive(Clone, Debug, PartialEq)]
pub struct Aagc<T> {
    /// Adjacency `[N, N]`.
    pub a: Tensor<T>,
    /// Weights `[F_in, F_out]`.
    pub w: Tensor<T>,
    /// Bias `[F_out]`, shared over nodes.
    pub b: Tensor<T>,
}

/// One recurrent cell (one direction of one layer). AAGC-LSTM kinds: four gates i, f, g, o,
/// `A [4, N, N]`, `W [In + H, 4H]`, `b [4H]`; `g-gru`: the same `W`, `b` (linear gates),
/// `A [1, N, N]` and [`Cell::hconv`]; `gru`: blocks r, z, n, `A [1, N, N]`, `W [In + H, 3H]`,
/// `b [3H]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell<T> {
    /// Adjacency per gate `[4, N, N]` (`g-gru`: the hidden-state convolution's, `gru`: the
    /// candidate's, both `[1, N, N]`).
    pub a: Tensor<T>,
    /// Weights `[In + H, 4H]` (`gru`: `[In + H, 3H]`; rows: input features, then hidden
    /// features).
    pub w: Tensor<T>,
    /// Bias `[4H]` (`gru`: `[3H]`).
    pub b: Tensor<T>,
    /// `g-gru` only: the rest of the hidden state's graph convolution
    /// `h̃ = A ((h ⊙ m_h) Wg) + bg`.
    pub hconv: Option<HiddenConv<T>>,
}

/// The weights of a `g-gru` cell's graph convolution of the hidden state (its adjacency is
/// the cell's `A [1, N, N]`).
#[derive(Clone, Debug, PartialEq)]
pub struct HiddenConv<T> {
    /// `Wg [H, H]` (tensor `{p}.Wg`).
    pub w: Tensor<T>,
    /// `bg [H]` (tensor `{p}.bg`), shared over nodes.
    pub b: Tensor<T>,
}

impl<T: Float> Cell<T> {
    /// A cell without a hidden-state convolution (every kind but `g-gru`).
    pub fn new(a: Tensor<T>, w: Tensor<T>, b: Tensor<T>) -> Self {
        Cell {
            a,
            w,
            b,
            hconv: None,
        }
    }

    /// Converts every value to `U`.
    pub fn cast<U: Float>(&self) -> Cell<U> {
        Cell {
            a: self.a.cast(),
            w: self.w.cast(),
            b: self.b.cast(),
            hconv: self.hconv.as_ref().map(|g| HiddenConv {
                w: g.w.cast(),
                b: g.b.cast(),
            }),
        }
    }

    /// The cell's tensors with their name suffixes (`A`, `W`, `b`, then `Wg`, `bg`).
    pub fn tensors(&self) -> Vec<(&'static str, &Tensor<T>)> {
        let mut v = vec![("A", &self.a), ("W", &self.w), ("b", &self.b)];
        if let Some(g) = &self.hconv {
            v.push(("Wg", &g.w));
            v.push(("bg", &g.b));
        }
        v
    }

    /// The cell's tensors, mutable, like [`Cell::tensors`].
    pub fn tensors_mut(&mut self) -> Vec<(&'static str, &mut Tensor<T>)> {
        let Cell { a, w, b, hconv } = self;
        let mut v = vec![("A", a), ("W", w), ("b", b)];
        if let Some(g) = hconv {
            v.push(("Wg", &mut g.w));
            v.push(("bg", &mut g.b));
        }
        v
    }
}

/// One AAGC-LSTM layer.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer<T> {
    /// The forward-in-time cell (`l{k}f`).
    pub fwd: Cell<T>,
    /// The backward-in-time cell (`l{k}b`), absent in the causal variant.
    pub bwd: Option<Cell<T>>,
}

impl<T> Layer<T> {
    /// The cells of this layer: forward, then backward if present.
    pub fn cells(&self) -> impl Iterator<Item = &Cell<T>> {
        std::iter::once(&self.fwd).chain(self.bwd.as_ref())
    }
}

/// Sizes of a network, read off its parameter shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    /// Graph nodes N.
    pub nodes: usize,
    /// Input features per node F_in.
    pub input: usize,
    /// Hidden features per node H.
    pub hidden: usize,
    /// Output features per node F_out.
    pub output: usize,
    /// LSTM layers.
    pub layers: usize,
    /// Both directions in every layer.
    pub bidirectional: bool,
    /// The cell kind.
    pub cell: CellKind,
}

/// All parameters of the network. `T` = `f32` for checkpoints and training, `f64` for
/// references and finite differences. The same struct holds gradients (same names, shapes).
#[derive(Clone, Debug, PartialEq)]
pub struct Params<T> {
    /// Input AAGC `F_in → H`.
    pub inp: Aagc<T>,
    /// The LSTM layers, first to last.
    pub layers: Vec<Layer<T>>,
    /// Output AAGC `H → F_out`.
    pub out: Aagc<T>,
    /// The cell kind (which recurrence the layers run, whether the `A` are frozen).
    pub cell: CellKind,
    /// The networks that feed this one in a TransPose-style pipeline (stages 1 and 2, each
    /// standalone; this network is stage 3), empty for a standalone network. See
    /// [`crate::tp`]: [`crate::fast::forward`] and [`crate::reference::forward`] run the whole
    /// chain; everything else that takes `Params` ([`Params::dims`], the traces) concerns this
    /// network alone.
    pub stages: Vec<Params<T>>,
}

/// A tensor as raw little-endian bytes, for safetensors serialisation.
pub(crate) struct Raw {
    pub(crate) dtype: safetensors::Dtype,
    pub(crate) shape: Vec<usize>,
    pub(crate) bytes: Vec<u8>,
}

impl safetensors::View for &Raw {
    fn dtype(&self) -> safetensors::Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes)
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// The tensors of one network's parts, mutable, unprefixed, canonical order.
fn tensors_mut_of<'a, T: Float>(
    inp: &'a mut Aagc<T>,
    layers: &'a mut [Layer<T>],
    out: &'a mut Aagc<T>,
) -> Vec<(String, &'a mut Tensor<T>)> {
    let mut v = vec![
        ("inp.A".to_string(), &mut inp.a),
        ("inp.W".to_string(), &mut inp.w),
        ("inp.b".to_string(), &mut inp.b),
    ];
    for (l, layer) in layers.iter_mut().enumerate() {
        let Layer { fwd, bwd } = layer;
        for (backward, c) in [(false, Some(fwd)), (true, bwd.as_mut())] {
            if let Some(c) = c {
                let p = cell_prefix(l, backward);
                v.extend(
                    c.tensors_mut()
                        .into_iter()
                        .map(|(k, t)| (format!("{p}.{k}"), t)),
                );
            }
        }
    }
    v.push(("out.A".to_string(), &mut out.a));
    v.push(("out.W".to_string(), &mut out.w));
    v.push(("out.b".to_string(), &mut out.b));
    v
}

fn memory() -> PathBuf {
    PathBuf::from("<memory>")
}

impl<T: Float> Params<T> {
    /// Fresh parameters for `config` (see the module doc for the scheme), deterministic in
    /// `seed`. Training code (feature `train`, which the runtime does not enable).
    #[cfg(any(test, feature = "train"))]
    pub fn init(config: &ModelConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        if config.is_tp() {
            // Stage k draws from seed + k.
            let mut nets = config
                .stage_configs()
                .iter()
                .enumerate()
                .map(|(k, c)| Self::init(c, seed.wrapping_add(k as u64)))
                .collect::<Result<Vec<_>>>()?;
            let mut last = nets.pop().expect("three stages");
            last.stages = nets;
            return Ok(last);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let adj = config.initial_adjacency();
        let n = config.nodes;
        let h = config.hidden;
        let kind = config.cell;
        let gates = kind.gates();
        // `blocks = None`: an AAGC's `[N, N]`; `Some(k)`: a cell's `[k, N, N]`.
        let adjacency = |blocks: Option<usize>| {
            let mut t = Tensor::zeros(&match blocks {
                None => vec![n, n],
                Some(k) => vec![k, n, n],
            });
            let blocks = blocks.unwrap_or(1);
            for k in 0..blocks {
                for i in 0..n {
                    for j in 0..n {
                        t.data[(k * n + i) * n + j] = T::from_f64(adj[i * n + j]);
                    }
                }
            }
            t
        };
        let mut glorot = |rows: usize, cols: usize, fan_in: usize, fan_out: usize| {
            let l = (6.0 / (fan_in + fan_out) as f64).sqrt();
            let mut t = Tensor::zeros(&[rows, cols]);
            for v in t.data.iter_mut() {
                *v = T::from_f64(rng.random_range(-l..l));
            }
            t
        };
        let inp = Aagc {
            a: adjacency(None),
            w: glorot(config.input_features, h, config.input_features, h),
            b: Tensor::zeros(&[h]),
        };
        let mut layers = Vec::with_capacity(config.layers);
        for _ in 0..config.layers {
            let mut cell = || {
                let mut b = Tensor::zeros(&[gates * h]);
                if kind.is_lstm() {
                    for v in &mut b.data[h..2 * h] {
                        *v = T::ONE;
                    }
                }
                let a = adjacency(Some(kind.cell_adjacencies()));
                let w = glorot(h + h, gates * h, h + h, h);
                let hconv = kind.hidden_conv().then(|| HiddenConv {
                    w: glorot(h, h, h, h),
                    b: Tensor::zeros(&[h]),
                });
                Cell { a, w, b, hconv }
            };
            let fwd = cell();
            let bwd = config.bidirectional.then(cell);
            layers.push(Layer { fwd, bwd });
        }
        let out = Aagc {
            a: adjacency(None),
            w: glorot(h, config.output_features, h, config.output_features),
            b: Tensor::zeros(&[config.output_features]),
        };
        Ok(Params {
            inp,
            layers,
            out,
            cell: kind,
            stages: Vec::new(),
        })
    }

    /// Zeros shaped like `config` (for gradients and optimiser moments).
    pub fn zeros(config: &ModelConfig) -> Result<Self> {
        config.validate()?;
        let named = config
            .tensor_specs()
            .into_iter()
            .map(|s| {
                let t = Tensor::zeros(&s.shape);
                (s.name, t)
            })
            .collect();
        Self::from_named(config, named)
    }

    /// Zeros shaped like `self`.
    pub fn zeros_like(&self) -> Self {
        self.map(|_| T::ZERO)
    }

    /// Builds parameters from named tensors (the golden file's or a safetensors file's), which
    /// must be exactly the tensors of `config` with its shapes.
    pub fn from_named(config: &ModelConfig, named: HashMap<String, Tensor<T>>) -> Result<Self> {
        Self::from_named_at(&memory(), config, named)
    }

    fn from_named_at(
        path: &Path,
        config: &ModelConfig,
        mut named: HashMap<String, Tensor<T>>,
    ) -> Result<Self> {
        config.validate()?;
        let specs = config.tensor_specs();
        for spec in &specs {
            let t = named
                .get(&spec.name)
                .ok_or_else(|| ModelError::tensor(path, &spec.name, "missing"))?;
            check_shape(path, spec, &t.shape, t.data.len())?;
        }
        if let Some(extra) = named
            .keys()
            .filter(|k| !specs.iter().any(|s| &s.name == *k))
            .min()
        {
            return Err(ModelError::tensor(
                path,
                extra,
                format!("not a tensor of config `{}`", config.name),
            ));
        }
        if config.is_tp() {
            // Names checked above; each stage takes the tensors of its prefix.
            let mut nets = config
                .stage_configs()
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let prefix = format!("{}.", stage_prefix(k));
                    let keys: Vec<String> = named
                        .keys()
                        .filter(|n| n.starts_with(&prefix))
                        .cloned()
                        .collect();
                    let sub = keys
                        .into_iter()
                        .map(|n| {
                            let t = named.remove(&n).expect("listed");
                            (n[prefix.len()..].to_string(), t)
                        })
                        .collect();
                    Self::from_named_at(path, c, sub)
                })
                .collect::<Result<Vec<_>>>()?;
            let mut last = nets.pop().expect("three stages");
            last.stages = nets;
            return Ok(last);
        }
        let mut take = |name: String| named.remove(&name).expect("checked above");
        let mut aagc = |p: &str| Aagc {
            a: take(format!("{p}.A")),
            w: take(format!("{p}.W")),
            b: take(format!("{p}.b")),
        };
        let inp = aagc("inp");
        let out = aagc("out");
        let hidden_conv = config.cell.hidden_conv();
        let mut cell = |p: String| Cell {
            a: take(format!("{p}.A")),
            w: take(format!("{p}.W")),
            b: take(format!("{p}.b")),
            hconv: hidden_conv.then(|| HiddenConv {
                w: take(format!("{p}.Wg")),
                b: take(format!("{p}.bg")),
            }),
        };
        let layers = (0..config.layers)
            .map(|l| Layer {
                fwd: cell(cell_prefix(l, false)),
                bwd: config.bidirectional.then(|| cell(cell_prefix(l, true))),
            })
            .collect();
        Ok(Params {
            inp,
            layers,
            out,
            cell: config.cell,
            stages: Vec::new(),
        })
    }

    /// The sizes read off the tensor shapes; an error if the tensors are inconsistent.
    pub fn dims(&self) -> Result<Dims> {
        let bad = |name: &str, msg: String| Err(ModelError::tensor(&memory(), name, msg));
        let s = |t: &Tensor<T>| t.shape.clone();
        let n = self.inp.a.shape.first().copied().unwrap_or(0);
        let (fin, h) = match s(&self.inp.w)[..] {
            [a, b] => (a, b),
            ref other => return bad("inp.W", format!("shape {other:?}, expected 2-D")),
        };
        let fout = self.out.b.shape.first().copied().unwrap_or(0);
        let dims = Dims {
            nodes: n,
            input: fin,
            hidden: h,
            output: fout,
            layers: self.layers.len(),
            bidirectional: self.layers.first().is_some_and(|l| l.bwd.is_some()),
            cell: self.cell,
        };
        if self
            .layers
            .iter()
            .any(|l| l.bwd.is_some() != dims.bidirectional)
        {
            return bad(
                "l1b.A",
                "some layers have a backward cell, some do not".into(),
            );
        }
        let config = ModelConfig {
            name: "params".into(),
            hidden: h,
            bidirectional: dims.bidirectional,
            layers: dims.layers,
            nodes: n,
            input_features: fin,
            output_features: fout,
            cell: self.cell,
            ..ModelConfig::default()
        };
        config.validate()?;
        for (spec, (name, t)) in config.tensor_specs().iter().zip(self.own_tensors()) {
            debug_assert_eq!(spec.name, name);
            check_shape(&memory(), spec, &t.shape, t.data.len())?;
        }
        Ok(dims)
    }

    /// True for stage 3 of a TransPose-style pipeline (it holds the other stages).
    pub fn is_tp(&self) -> bool {
        !self.stages.is_empty()
    }

    /// Every tensor with its name, in the canonical order of [`ModelConfig::tensor_specs`]:
    /// for a TransPose-style pipeline the stages' in order, each name with its stage's prefix.
    pub fn tensors(&self) -> Vec<(String, &Tensor<T>)> {
        if !self.is_tp() {
            return self.own_tensors();
        }
        let mut v = Vec::new();
        for (k, p) in self.stages.iter().chain([self]).enumerate() {
            let prefix = stage_prefix(k);
            v.extend(
                p.own_tensors()
                    .into_iter()
                    .map(|(n, t)| (format!("{prefix}.{n}"), t)),
            );
        }
        v
    }

    /// Every tensor of this network alone (not its [`Params::stages`]), unprefixed.
    pub fn own_tensors(&self) -> Vec<(String, &Tensor<T>)> {
        let mut v = vec![
            ("inp.A".to_string(), &self.inp.a),
            ("inp.W".to_string(), &self.inp.w),
            ("inp.b".to_string(), &self.inp.b),
        ];
        for (l, layer) in self.layers.iter().enumerate() {
            for (backward, c) in [(false, Some(&layer.fwd)), (true, layer.bwd.as_ref())] {
                if let Some(c) = c {
                    let p = cell_prefix(l, backward);
                    v.extend(
                        c.tensors()
                            .into_iter()
                            .map(|(k, t)| (format!("{p}.{k}"), t)),
                    );
                }
            }
        }
        v.push(("out.A".to_string(), &self.out.a));
        v.push(("out.W".to_string(), &self.out.w));
        v.push(("out.b".to_string(), &self.out.b));
        v
    }

    /// Every tensor with its name, mutable, in the canonical order of [`Params::tensors`].
    pub fn tensors_mut(&mut self) -> Vec<(String, &mut Tensor<T>)> {
        let Params {
            inp,
            layers,
            out,
            stages,
            ..
        } = self;
        if stages.is_empty() {
            return tensors_mut_of(inp, layers, out);
        }
        let mut v = Vec::new();
        let own = tensors_mut_of(inp, layers, out);
        let stage_tensors = stages.iter_mut().map(|p| p.own_tensors_mut());
        for (k, ts) in stage_tensors.chain([own]).enumerate() {
            let prefix = stage_prefix(k);
            v.extend(ts.into_iter().map(|(n, t)| (format!("{prefix}.{n}"), t)));
        }
        v
    }

    /// Every tensor of this network alone, mutable, unprefixed.
    pub fn own_tensors_mut(&mut self) -> Vec<(String, &mut Tensor<T>)> {
        tensors_mut_of(&mut self.inp, &mut self.layers, &mut self.out)
    }

    /// The tensor called `name`, if any.
    pub fn get(&self, name: &str) -> Option<&Tensor<T>> {
        self.tensors()
            .into_iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| t)
    }

    /// The tensor called `name`, mutable, if any.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut Tensor<T>> {
        self.tensors_mut()
            .into_iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| t)
    }

    /// Number of scalars in all tensors (frozen ones included).
    pub fn param_count(&self) -> usize {
        self.tensors().iter().map(|(_, t)| t.len()).sum()
    }

    /// Applies `f` to every value (same names and shapes).
    pub fn map(&self, mut f: impl FnMut(T) -> T) -> Self {
        let mut out = self.clone();
        for (_, t) in out.tensors_mut() {
            for v in t.data.iter_mut() {
                *v = f(*v);
            }
        }
        out
    }

    /// Converts every value to `U`.
    pub fn cast<U: Float>(&self) -> Params<U> {
        let aagc = |a: &Aagc<T>| Aagc {
            a: a.a.cast(),
            w: a.w.cast(),
            b: a.b.cast(),
        };
        let cell = |c: &Cell<T>| c.cast();
        Params {
            inp: aagc(&self.inp),
            layers: self
                .layers
                .iter()
                .map(|l| Layer {
                    fwd: cell(&l.fwd),
                    bwd: l.bwd.as_ref().map(cell),
                })
                .collect(),
            out: aagc(&self.out),
            cell: self.cell,
            stages: self.stages.iter().map(|p| p.cast()).collect(),
        }
    }

    /// Serialises to safetensors bytes (dtype of `T`), with `config` in the metadata.
    pub fn to_safetensors(&self, config: &ModelConfig) -> Result<Vec<u8>> {
        let path = memory();
        self.check_config(&path, config)?;
        let raws: Vec<(String, Raw)> = self
            .tensors()
            .into_iter()
            .map(|(name, t)| {
                let mut bytes = Vec::with_capacity(t.len() * T::BYTES);
                for v in &t.data {
                    v.write_le(&mut bytes);
                }
                (
                    name,
                    Raw {
                        dtype: T::DTYPE,
                        shape: t.shape.clone(),
                        bytes,
                    },
                )
            })
            .collect();
        let config_json = serde_json::to_string(config)
            .map_err(|e| ModelError::invalid(&path, format!("serialising the config: {e}")))?;
        // One metadata entry: safetensors takes a HashMap, and with several entries their
        // order (so the file's bytes) would change from run to run.
        let meta = serde_json::json!({
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "config": serde_json::from_str::<serde_json::Value>(&config_json).expect("valid JSON"),
        });
        let info: HashMap<String, String> = [(FILE_FORMAT.to_string(), meta.to_string())].into();
        safetensors::serialize(raws.iter().map(|(n, r)| (n.as_str(), r)), Some(info))
            .map_err(|e| ModelError::invalid(&path, format!("serialising safetensors: {e}")))
    }

    /// Writes `path` (safetensors) and `config.json` in the same directory, each atomically.
    pub fn save(&self, path: &Path, config: &ModelConfig) -> Result<()> {
        let bytes = self.to_safetensors(config).map_err(|e| match e {
            ModelError::Tensor { tensor, msg, .. } => ModelError::tensor(path, &tensor, msg),
            other => other,
        })?;
        aagc_body::atomic::write_atomic(path, &bytes)?;
        config.save(&config_path(path))
    }

    /// Reads `path` (safetensors) and the `config.json` beside it.
    pub fn load(path: &Path) -> Result<(ModelConfig, Self)> {
        let config = ModelConfig::load(&config_path(path))?;
        let params = Self::load_with_config(path, &config)?;
        Ok((config, params))
    }

    /// Reads `path` (safetensors, F32 or F64 tensors) and checks it against `config`.
    pub fn load_with_config(path: &Path, config: &ModelConfig) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
        Self::from_safetensors_at(path, &bytes, config)
    }

    /// Parses safetensors bytes and checks them against `config`.
    pub fn from_safetensors(bytes: &[u8], config: &ModelConfig) -> Result<Self> {
        Self::from_safetensors_at(&memory(), bytes, config)
    }

    fn from_safetensors_at(path: &Path, bytes: &[u8], config: &ModelConfig) -> Result<Self> {
        config.validate()?;
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| ModelError::invalid(path, format!("not a valid safetensors file: {e}")))?;
        let specs = config.tensor_specs();
        let mut named = HashMap::new();
        let mut names = st.names();
        names.sort_unstable();
        for name in names {
            if !specs.iter().any(|s| s.name == name) {
                return Err(ModelError::tensor(
                    path,
                    name,
                    format!("not a tensor of config `{}`", config.name),
                ));
            }
        }
        for spec in &specs {
            let view = st
                .tensor(&spec.name)
                .map_err(|_| ModelError::tensor(path, &spec.name, "missing from the file"))?;
            let data: Vec<T> = match view.dtype() {
                safetensors::Dtype::F32 => view
                    .data()
                    .chunks_exact(4)
                    .map(|c| T::from_f64(f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64))
                    .collect(),
                safetensors::Dtype::F64 => view
                    .data()
                    .chunks_exact(8)
                    .map(|c| T::from_f64(f64::from_le_bytes(c.try_into().expect("8-byte chunk"))))
                    .collect(),
                other => {
                    return Err(ModelError::tensor(
                        path,
                        &spec.name,
                        format!("dtype {other:?}, expected F32 or F64"),
                    ));
                }
            };
            check_shape(path, spec, view.shape(), data.len())?;
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(ModelError::tensor(
                    path,
                    &spec.name,
                    format!("value {i} is not finite"),
                ));
            }
            named.insert(
                spec.name.clone(),
                Tensor {
                    shape: view.shape().to_vec(),
                    data,
                },
            );
        }
        Self::from_named_at(path, config, named)
    }

    fn check_config(&self, path: &Path, config: &ModelConfig) -> Result<()> {
        config.validate()?;
        if self.cell != config.cell {
            return Err(ModelError::invalid(
                path,
                format!(
                    "parameters of cell {}, config `{}` has cell {}",
                    self.cell, config.name, config.cell
                ),
            ));
        }
        let specs = config.tensor_specs();
        let tensors = self.tensors();
        if specs.len() != tensors.len() {
            return Err(ModelError::invalid(
                path,
                format!(
                    "{} tensors, config `{}` has {}",
                    tensors.len(),
                    config.name,
                    specs.len()
                ),
            ));
        }
        for (spec, (name, t)) in specs.iter().zip(tensors) {
            debug_assert_eq!(spec.name, name);
            check_shape(path, spec, &t.shape, t.data.len())?;
        }
        Ok(())
    }
}

/// The `config.json` beside a parameter file.
pub fn config_path(params_path: &Path) -> PathBuf {
    params_path.with_file_name(CONFIG_FILE)
}

fn check_shape(path: &Path, spec: &TensorSpec, shape: &[usize], len: usize) -> Result<()> {
    if shape != spec.shape.as_slice() {
        return Err(ModelError::tensor(
            path,
            &spec.name,
            format!("shape {shape:?}, expected {:?}", spec.shape),
        ));
    }
    if len != spec.count() {
        return Err(ModelError::tensor(
            path,
            &spec.name,
            format!("{len} values for shape {shape:?}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_follows_the_stated_scheme() {
        let c = ModelConfig::with_hidden("t", 8);
        let p = Params::<f64>::init(&c, 7).unwrap();
        assert_eq!(p.param_count(), c.param_count());
        let adj = c.adjacency_init();
        // Every A equals Eq. 2 (all four gates of every cell and both AAGCs).
        for (name, t) in p.tensors() {
            if name.ends_with(".A") {
                for (i, v) in t.data.iter().enumerate() {
                    assert_eq!(*v, adj[(i / 15) % 15][i % 15], "{name}[{i}]");
                }
            }
        }
        // Rows of the default init sum to 1; the paper's as printed to N − 1.
        for row in adj {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        let paper = ModelConfig {
            adjacency_scale: crate::AdjacencyScale::Paper,
            ..c.clone()
        };
        for row in paper.adjacency_init() {
            assert!((row.iter().sum::<f64>() - 14.0).abs() < 1e-12);
        }
        // Biases: zero except the forget-gate block.
        let b = &p.layers[1].bwd.as_ref().unwrap().b.data;
        for (i, v) in b.iter().enumerate() {
            assert_eq!(*v, if (8..16).contains(&i) { 1.0 } else { 0.0 });
        }
        // Glorot bounds and a spread that fills them.
        let w = &p.layers[0].fwd.w.data;
        let l = (6.0_f64 / 24.0).sqrt();
        assert!(w.iter().all(|v| v.abs() < l));
        assert!(w.iter().any(|v| v.abs() > 0.9 * l));
        // Deterministic in the seed, different across seeds.
        assert_eq!(p, Params::<f64>::init(&c, 7).unwrap());
        assert_ne!(p, Params::<f64>::init(&c, 8).unwrap());
        assert_eq!(p.dims().unwrap().hidden, 8);
    }

    /// Every preset initialises, reads its sizes back, round-trips through safetensors with its
    /// cell kind, and puts the documented values into every `A`.
    #[test]
    fn every_preset_inits_and_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let kipf = crate::config::kipf_adjacency();
        for name in crate::config::PRESETS {
            if name == "paper" || name == "paper-tp" {
                continue; // same code as small and small-tp, 60× the size
            }
            let c = ModelConfig::preset(name).unwrap();
            let p = Params::<f32>::init(&c, 2).unwrap();
            assert_eq!(p.cell, c.cell);
            assert_eq!(p.param_count(), c.param_count(), "{name}");
            // `dims` is the last network's (for a pipeline, stage 3: 15 inputs per node).
            let d = p.dims().unwrap();
            let last = c.stage_configs().pop().unwrap();
            assert_eq!(
                (d.nodes, d.input, d.hidden, d.cell),
                (last.nodes, last.input_features, last.hidden, last.cell)
            );
            assert_eq!(p.is_tp(), c.is_tp(), "{name}");
            let path = dir.path().join(format!("{name}.safetensors"));
            p.save(&path, &c).unwrap();
            let (c2, p2) = Params::<f32>::load(&path).unwrap();
            assert_eq!((c2, p2), (c.clone(), p.clone()), "{name}");
            for (tn, t) in p.tensors() {
                if !tn.ends_with(".A") {
                    continue;
                }
                let n = c.nodes;
                for (i, v) in t.data.iter().enumerate() {
                    let (r, col) = ((i / n) % n, i % n);
                    let want = match c.cell {
                        CellKind::GcnLstm => kipf[r][col],
                        CellKind::FlatLstm => 1.0,
                        _ => c.adjacency_init()[r][col],
                    };
                    assert_eq!(*v, want as f32, "{name} {tn}[{i}]");
                }
            }
            if c.cell == CellKind::Gru {
                assert_eq!(p.layers[0].fwd.a.shape, vec![1, 15, 15]);
                assert!(p.layers[1].fwd.b.data.iter().all(|v| *v == 0.0));
            }
            if c.cell == CellKind::GGru {
                let cell = &p.layers[1].bwd.as_ref().unwrap();
                assert_eq!(cell.a.shape, vec![1, 15, 15]);
                let h = c.hidden;
                assert!(cell.b.data[h..2 * h].iter().all(|v| *v == 1.0));
                let g = cell.hconv.as_ref().unwrap();
                let l = (6.0 / (2 * h) as f64).sqrt() as f32;
                assert_eq!(g.w.shape, vec![h, h]);
                assert!(
                    g.w.data.iter().all(|v| v.abs() <= l) && g.w.data.iter().any(|v| *v != 0.0)
                );
                assert!(g.b.data.iter().all(|v| *v == 0.0));
            } else {
                assert!(
                    p.layers
                        .iter()
                        .all(|l| l.cells().all(|c| c.hconv.is_none()))
                );
            }
        }
        // Parameters of one cell kind do not save under another kind's config.
        let gcn = ModelConfig::preset("gcn-lstm").unwrap();
        let small = Params::<f32>::init(&ModelConfig::preset("small").unwrap(), 0).unwrap();
        let e = small.to_safetensors(&gcn).unwrap_err().to_string();
        assert!(e.contains("gcn-lstm") && e.contains("aagc-lstm"), "{e}");
    }

    #[test]
    fn hop_adjacency_option() {
        let c = ModelConfig {
            adjacency: crate::config::AdjacencyInit::Hop,
            adjacency_scale: crate::AdjacencyScale::Paper,
            ..ModelConfig::with_hidden("t", 2)
        };
        let p = Params::<f32>::init(&c, 0).unwrap();
        let d = aagc_body::graph::hop_distances();
        let s: f64 = d[0].iter().sum();
        assert_eq!(p.inp.a.data[1], (1.0 - d[0][1] / s) as f32);
    }

    #[test]
    fn save_load_round_trip_and_errors_name_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.safetensors");
        let c = ModelConfig::preset("causal").unwrap();
        let p = Params::<f32>::init(&c, 3).unwrap();
        p.save(&path, &c).unwrap();
        let (c2, p2) = Params::<f32>::load(&path).unwrap();
        assert_eq!((c2, p2), (c.clone(), p.clone()));
        // No temp files left behind.
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        // f32 file read as f64 is exact.
        let p64 = Params::<f64>::load_with_config(&path, &c).unwrap();
        assert_eq!(p64, p.cast::<f64>());

        // A bidirectional config wants l1b.*, absent from a causal file.
        let e = Params::<f32>::load_with_config(&path, &ModelConfig::preset("small").unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("l1b.A") && e.contains("model.safetensors"),
            "{e}"
        );
        // A different H: the first tensor's shape is wrong.
        let e = Params::<f32>::load_with_config(
            &path,
            &ModelConfig {
                hidden: 32,
                ..c.clone()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("inp.W") && e.contains("expected [12, 32]"),
            "{e}"
        );
        // A file with an extra tensor.
        let big = Params::<f32>::init(&ModelConfig::preset("small").unwrap(), 0).unwrap();
        let bytes = big
            .to_safetensors(&ModelConfig::preset("small").unwrap())
            .unwrap();
        let e = Params::<f32>::from_safetensors(
            &bytes,
            &ModelConfig {
                bidirectional: false,
                ..ModelConfig::preset("small").unwrap()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("l1b.A") && e.contains("not a tensor"), "{e}");
        // Truncated file.
        let good = std::fs::read(&path).unwrap();
        std::fs::write(&path, &good[..good.len() - 10]).unwrap();
        let e = Params::<f32>::load(&path).unwrap_err().to_string();
        assert!(e.contains("model.safetensors"), "{e}");
        // Missing config.json.
        std::fs::write(&path, &good).unwrap();
        std::fs::remove_file(dir.path().join(CONFIG_FILE)).unwrap();
        let e = Params::<f32>::load(&path).unwrap_err().to_string();
        assert!(e.contains(CONFIG_FILE), "{e}");
    }

    #[test]
    fn non_finite_values_are_rejected() {
        let c = ModelConfig::with_hidden("t", 2);
        let mut p = Params::<f32>::init(&c, 0).unwrap();
        p.get_mut("l2f.b").unwrap().data[3] = f32::NAN;
        let bytes = p.to_safetensors(&c).unwrap();
        let e = Params::<f32>::from_safetensors(&bytes, &c)
            .unwrap_err()
            .to_string();
        assert!(e.contains("l2f.b") && e.contains("value 3"), "{e}");
    }

    #[test]
    fn from_named_checks_shapes() {
        let c = ModelConfig::with_hidden("t", 2);
        let p = Params::<f64>::init(&c, 0).unwrap();
        let mut named: HashMap<String, Tensor<f64>> = p
            .tensors()
            .into_iter()
            .map(|(n, t)| (n, t.clone()))
            .collect();
        assert_eq!(Params::from_named(&c, named.clone()).unwrap(), p);
        named.get_mut("out.W").unwrap().shape = vec![9, 2];
        let e = Params::from_named(&c, named).unwrap_err().to_string();
        assert!(e.contains("out.W") && e.contains("[9, 2]"), "{e}");
        let z = Params::<f64>::zeros(&c).unwrap();
        assert_eq!(z, p.zeros_like());
    }
}
