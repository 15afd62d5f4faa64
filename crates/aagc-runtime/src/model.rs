//! Loading an exported model with tract and running it on whole sequences.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use aagc_body::translation::FusionOptions;
use aagc_model::Params;
use aagc_model::packed::{PackedNet, Precision};
use aagc_model::root::RootHead;
use aagc_onnx::export::{INPUT, OUTPUT};
use aagc_onnx::pb::ModelProto;
use aagc_onnx::pb::tensor_shape_proto::dimension;
use aagc_onnx::pb::type_proto;
use aagc_onnx::{ModelMetadata, OnnxError};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::Framework;

use crate::error::{Result, RuntimeError};

/// How the `AagcLstm` calls are executed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kernel {
    /// The native op ([`crate::op`], the kernel of [`crate::kernel::aagc_lstm`]). The default:
    /// faster in the offline rows of `cargo bench -p aagc-eval` (docs/benchmarks.md).
    #[default]
    Native,
    /// The model-local function bodies, inlined ([`crate::inline`]) and run by tract's own
    /// ops (`Scan` of `MatMul`s with constant weights).
    Function,
}

/// How far tract transforms the graph before running it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Optimization {
    /// The typed model as translated.
    Plain,
    /// Decluttered (tract's graph simplifications).
    Decluttered,
    /// Decluttered and mapped to tract's optimised kernels. The default.
    #[default]
    Optimized,
}

/// Options of [`Model::load`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Native op or function bodies.
    pub kernel: Kernel,
    /// Graph transformation level.
    pub optimization: Optimization,
    /// Run the two directions of each bidirectional layer side by side on two threads (native
    /// kernel only; [`crate::op::pair_directions`]). Outputs are bitwise those of one thread.
    pub parallel_directions: bool,
    /// How the recurrent cells store their weights (native kernel only): [`Precision::F32`]
    /// (the default), or [`Precision::Bf16`], half the bytes with f32 arithmetic
    /// ([`aagc_model::packed::Precision`]). Offline runs and sessions of the model both use it.
    pub precision: Precision,
}

/// A loaded model: its metadata, its parameters and a tract plan. Immutable and `Send + Sync`:
/// one model serves any number of threads.
#[derive(Clone, Debug)]
pub struct Model {
    path: PathBuf,
    meta: ModelMetadata,
    params: Arc<Params<f32>>,
    /// The root-motion head, if the file has one (outputs `contact`, `root_velocity`).
    root: Option<Arc<RootHead<f32>>>,
    /// The parameters packed for sessions, made by the first [`Model::packed`] call (offline
    /// runs use the plan's own packed copy) and shared by every clone.
    packed: Arc<OnceLock<Arc<PackedNet>>>,
    plan: Arc<TypedRunnableModel>,
    options: LoadOptions,
}

fn load_err(path: &Path, source: OnnxError) -> RuntimeError {
    RuntimeError::Load {
        path: path.to_path_buf(),
        source,
    }
}

/// Refuses an output with a non-finite value (weights that overflow on this input): an error
/// naming the frame and node rather than NaN poses.
pub(crate) fn check_output(pose: &[f32], per_frame: usize, path: &Path) -> Result<()> {
    match pose.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(RuntimeError::Tract {
            path: path.to_path_buf(),
            msg: format!(
                "the network's output is not finite ({} at frame {}, value {} of the frame): the \
                 model's weights overflow on this input",
                pose[i],
                i / per_frame.max(1),
                i % per_frame.max(1)
            ),
        }),
    }
}

fn tract_err(path: &Path, e: impl std::fmt::Debug) -> RuntimeError {
    RuntimeError::Tract {
        path: path.to_path_buf(),
        msg: format!("{e:?}"),
    }
}

/// Checks that the graph input is `imu [T, N, F_in]` and the output `pose [T, N, F_out]` for
/// the metadata's configuration.
/// With a root-motion head the outputs are `pose`, `contact`, `root_velocity`; only the first
/// is checked here, the others by [`aagc_onnx::export::check_structure`].
fn check_io(
    model: &ModelProto,
    meta: &ModelMetadata,
    root: bool,
) -> std::result::Result<(), OnnxError> {
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| OnnxError::Graph("no graph".into()))?;
    let c = &meta.config;
    let outputs = match (root, graph.output.len()) {
        (true, 3) => &graph.output[..1],
        _ => &graph.output[..],
    };
    for (values, name, features) in [
        (&graph.input[..], INPUT, c.input_features),
        (outputs, OUTPUT, c.output_features),
    ] {
        let [v] = values else {
            return Err(OnnxError::Graph(format!(
                "expected one graph {} `{name}`, found {}",
                if name == INPUT { "input" } else { "output" },
                values.len()
            )));
        };
        if v.name != name {
            return Err(OnnxError::Graph(format!(
                "graph value `{}`, expected `{name}`",
                v.name
            )));
        }
        let dims: Option<Vec<Option<i64>>> = match v.r#type.as_ref().and_then(|t| t.value.as_ref())
        {
            Some(type_proto::Value::TensorType(t)) => t.shape.as_ref().map(|s| {
                s.dim
                    .iter()
                    .map(|d| match d.value {
                        Some(dimension::Value::DimValue(v)) => Some(v),
                        _ => None,
                    })
                    .collect()
            }),
            None => None,
        };
        let want = [None, Some(c.nodes as i64), Some(features as i64)];
        if dims.as_deref() != Some(&want[..]) {
            return Err(OnnxError::Graph(format!(
                "`{name}` is declared {dims:?}, expected [T, {}, {features}] for config `{}`",
                c.nodes, c.name
            )));
        }
    }
    Ok(())
}

/// tract's runnable plan of a checked model.
fn build_plan(
    proto: &ModelProto,
    path: &Path,
    options: LoadOptions,
) -> Result<Arc<TypedRunnableModel>> {
    let mut onnx = tract_onnx::onnx();
    let inferred = match options.kernel {
        Kernel::Native => {
            crate::op::register(&mut onnx.op_register);
            onnx.model_for_proto_model(proto)
        }
        Kernel::Function => {
            let inlined = crate::inline::inline_functions(proto)
                .map_err(|m| load_err(path, OnnxError::Graph(m)))?;
            onnx.model_for_proto_model(&inlined)
        }
    }
    .map_err(|e| tract_err(path, e))?;
    let typed = inferred.into_typed().map_err(|e| tract_err(path, e))?;
    let typed = match options.optimization {
        Optimization::Plain => Ok(typed),
        Optimization::Decluttered => typed.into_decluttered(),
        Optimization::Optimized => typed.into_optimized(),
    }
    .map_err(|e| tract_err(path, e))?;
    let mut typed = typed;
    if options.precision != Precision::F32 {
        if options.kernel != Kernel::Native {
            return Err(RuntimeError::Input {
                what: "precision".into(),
                msg: format!(
                    "{} weights need the native kernel (the function bodies run tract's own \
                     f32 ops)",
                    options.precision.name()
                ),
            });
        }
        crate::op::set_precision(&mut typed, options.precision);
    }
    if options.parallel_directions && options.kernel == Kernel::Native {
        crate::op::pair_directions(&mut typed).map_err(|e| tract_err(path, e))?;
    }
    typed.into_runnable().map_err(|e| tract_err(path, e))
}

impl Model {
    /// Loads `path` (an `aagc export` file).
    ///
    /// # Errors
    /// [`RuntimeError::Load`] naming the file and the problem (unreadable, truncated, missing
    /// or bad metadata, wrong op domain or version, wrong input or output shape, missing
    /// parameter); [`RuntimeError::Tract`] if tract cannot type or optimise the graph.
    pub fn load(path: &Path, options: LoadOptions) -> Result<Model> {
        if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
            return Err(load_err(
                path,
                OnnxError::Io {
                    path: path.to_path_buf(),
                    source: std::io::Error::new(
                        std::io::ErrorKind::InvalidInput,
                        "not a regular file (a folder, FIFO or device is not read)",
                    ),
                },
            ));
        }
        let bytes = std::fs::read(path).map_err(|source| {
            load_err(
                path,
                OnnxError::Io {
                    path: path.to_path_buf(),
                    source,
                },
            )
        })?;
        Model::from_bytes(&bytes, path, options)
    }

    /// Loads a model from its bytes; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path, options: LoadOptions) -> Result<Model> {
        let proto = aagc_onnx::export::decode(bytes, path).map_err(|e| load_err(path, e))?;
        Model::from_proto(&proto, path, options)
    }

    /// Loads a decoded model; `path` names it in errors.
    pub fn from_proto(proto: &ModelProto, path: &Path, options: LoadOptions) -> Result<Model> {
        let meta = aagc_onnx::export::metadata(proto).map_err(|e| load_err(path, e))?;
        aagc_onnx::export::check_graph(proto).map_err(|e| load_err(path, e))?;
        let root = aagc_onnx::export::root_head(proto).map_err(|e| load_err(path, e))?;
        check_io(proto, &meta, root.is_some()).map_err(|e| load_err(path, e))?;
        let params = aagc_onnx::export::params(proto).map_err(|e| load_err(path, e))?;
        aagc_onnx::export::check_structure(proto, &params, root.as_ref(), &meta)
            .map_err(|e| load_err(path, e))?;
        // tract panics on some malformed graphs (a dangling output, say); such a file is not a
        // valid model, reported as an error like any other.
        let plan = aagc_body::isolate::catch(|| build_plan(proto, path, options)).unwrap_or_else(
            |text| {
                Err(RuntimeError::Tract {
                    path: path.to_path_buf(),
                    msg: format!("not a valid model: tract failed on its graph ({text})"),
                })
            },
        )?;
        Ok(Model {
            path: path.to_path_buf(),
            meta,
            params: Arc::new(params),
            root: root.map(Arc::new),
            packed: Arc::default(),
            plan,
            options,
        })
    }

    /// The metadata read from the file.
    pub fn metadata(&self) -> &ModelMetadata {
        &self.meta
    }

    /// The parameters read from the file's initializers.
    pub fn params(&self) -> &Arc<Params<f32>> {
        &self.params
    }

    /// The parameters packed for the streaming kernels (made on the first call, then shared).
    ///
    /// # Errors
    /// Parameters that do not form an AAGC-LSTM network of the metadata's node count.
    pub fn packed(&self) -> Result<Arc<PackedNet>> {
        if let Some(p) = self.packed.get() {
            return Ok(Arc::clone(p));
        }
        let mut p = PackedNet::new(&self.params, self.meta.config.nodes)?
            .with_precision(self.options.precision);
        if let Some(head) = &self.root {
            p = p.with_root(head)?;
        }
        let p = Arc::new(p);
        Ok(Arc::clone(self.packed.get_or_init(|| p)))
    }

    /// The root-motion head, if the model has one.
    pub fn root_head(&self) -> Option<&Arc<RootHead<f32>>> {
        self.root.as_ref()
    }

    /// How sessions of this model fuse the root trajectory: the contact probabilities at
    /// which they trust the planted foot and whether they hold it on a flat floor
    /// (`aagc.training.root.fusion` `{lower, upper, floor}`, chosen on validation by
    /// `aagc fit-root`), or the defaults (0.5, 0.9, no floor) when the file does not say or
    /// says something that is not a blend.
    pub fn fusion_options(&self) -> FusionOptions {
        let f = &self.meta.training["root"]["fusion"];
        match (f["lower"].as_f64(), f["upper"].as_f64()) {
            (Some(lower), Some(upper)) if 0.0 <= lower && lower < upper && upper <= 1.0 => {
                FusionOptions {
                    lower,
                    upper,
                    floor: f["floor"].as_bool().unwrap_or(false),
                }
            }
            _ => FusionOptions::default(),
        }
    }

    /// The options it was loaded with.
    pub fn options(&self) -> LoadOptions {
        self.options
    }

    /// The file it was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How many nodes of the plan run the op named `name` (`AagcLstm`, `AagcLstmPair`, …).
    pub fn plan_ops(&self, name: &str) -> usize {
        self.plan
            .model()
            .nodes()
            .iter()
            .filter(|n| n.op().name() == name)
            .count()
    }

    /// Runs the network on one whole sequence.
    ///
    /// # Shapes
    /// `imu [T, 15, 12]` row-major (the layout of `aagc.input`: pelvis-sensor frame, m/s²),
    /// returns `pose [T, 15, 9]` (row-major rotations, not projected to SO(3)). `T = 0` gives
    /// an empty output.
    ///
    /// # Errors
    /// A length that is not a whole number of frames, or a non-finite value (named by frame,
    /// node and feature); a tract failure.
    pub fn run(&self, imu: &[f32]) -> Result<Vec<f32>> {
        Ok(self.run_all(imu)?.pose)
    }

    /// [`Model::run`] with every output of the file: the pose, and with a root-motion head the
    /// contact probabilities `[T, 2]` and the pelvis-frame root velocity `[T, 3]` (m/s).
    ///
    /// # Errors
    /// Those of [`Model::run`].
    pub fn run_all(&self, imu: &[f32]) -> Result<Outputs> {
        let c = &self.meta.config;
        let per_frame = c.nodes * c.input_features;
        if !imu.len().is_multiple_of(per_frame) {
            return Err(RuntimeError::input(
                INPUT,
                format!(
                    "{} values is not [T, {}, {}] for any T ({per_frame} values per frame)",
                    imu.len(),
                    c.nodes,
                    c.input_features
                ),
            ));
        }
        if let Some(i) = imu.iter().position(|v| !v.is_finite()) {
            return Err(RuntimeError::input(
                INPUT,
                format!(
                    "value {} at frame {}, node {}, feature {} is not finite",
                    imu[i],
                    i / per_frame,
                    i % per_frame / c.input_features,
                    i % c.input_features
                ),
            ));
        }
        let frames = imu.len() / per_frame;
        if frames == 0 {
            return Ok(Outputs {
                pose: Vec::new(),
                root: self.root.as_ref().map(|_| (Vec::new(), Vec::new())),
            });
        }
        let input = Tensor::from_shape(&[frames, c.nodes, c.input_features], imu)
            .map_err(|e| tract_err(&self.path, e))?;
        let out = self
            .plan
            .run(tvec![input.into_tvalue()])
            .map_err(|e| tract_err(&self.path, e))?;
        let value = |k: usize, per_frame: usize| -> Result<Vec<f32>> {
            let v = out
                .get(k)
                .ok_or_else(|| tract_err(&self.path, format!("the plan has no output {k}")))?
                .try_as_plain_ram()
                .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
                .map_err(|e| tract_err(&self.path, e))?;
            check_output(&v, per_frame, &self.path)?;
            Ok(v)
        };
        let pose = value(0, c.nodes * c.output_features)?;
        let root = match self.root {
            Some(_) => Some((
                value(1, aagc_model::root::CONTACTS)?,
                value(2, aagc_model::root::VELOCITY)?,
            )),
            None => None,
        };
        Ok(Outputs { pose, root })
    }
}

/// Every output of one [`Model::run_all`] call.
#[derive(Clone, Debug, PartialEq)]
pub struct Outputs {
    /// `pose [T, 15, 9]`.
    pub pose: Vec<f32>,
    /// With a root-motion head: `(contact [T, 2], root_velocity [T, 3])`.
    pub root: Option<(Vec<f32>, Vec<f32>)>,
}
