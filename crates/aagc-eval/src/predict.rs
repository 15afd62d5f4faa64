//! Predictors: a network that turns one sequence into projected node rotations.
//!
//! A model is an exported ONNX file (run by the tract runtime, [`aagc_runtime::Model`]) or a
//! training run folder / a `.safetensors` file (run by the trainer's fast forward,
//! [`aagc_model::fast::forward`]: this is how the baselines, which have no ONNX form, are
//! evaluated). A sequence is predicted as a whole (offline, from the network input
//! `x [T, 15, 12]`) or streamed frame by frame from the sensor frames through a
//! [`Session`] with a lookahead of `L` frames ([`stream`]); either way the output
//! `[T, 15, 9]` is projected onto SO(3) before anything else looks at it.

use std::path::Path;
use std::sync::OnceLock;

use aagc_body::graph::NUM_NODES;
use aagc_body::normalize::{INPUT_FEATURES, OUTPUT_FEATURES, mat_from_row_major};
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_model::reference::SeqShape;
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization, Session};
use serde_json::json;

use crate::error::{EvalError, Result};

/// One frame of the six sensors (order of [`aagc_body::sensors::SENSOR_LABELS`]): bone
/// rotations (sensor → world) and free accelerations (world frame, m/s²).
pub type SensorFrame = ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]);

/// A network to evaluate.
pub enum Predictor {
    /// An exported model in the tract runtime.
    Onnx(Box<Model>),
    /// Trainer parameters (a run folder or safetensors), run by `aagc_model::fast`.
    Network {
        /// The configuration.
        config: ModelConfig,
        /// The parameters.
        params: Box<Params<f32>>,
        /// The same network in the runtime, built on the first streamed sequence (AAGC-LSTM
        /// cells only; the error says why not).
        streaming: OnceLock<std::result::Result<Box<Model>, String>>,
    },
}

/// How evaluation loads ONNX models: the native `AagcLstm` kernel, optimised plan.
pub fn runtime_options() -> LoadOptions {
    LoadOptions {
        kernel: Kernel::Native,
        optimization: Optimization::Optimized,
        ..LoadOptions::default()
    }
}

impl Predictor {
    /// Loads an `.onnx` file (tract, [`runtime_options`]), a run folder or a `.safetensors`
    /// file (its newest checkpoint, else its parameters; `config.json` beside it).
    pub fn load(path: &Path) -> Result<Predictor> {
        Self::load_with(path, runtime_options())
    }

    /// [`Predictor::load`] with an `.onnx` file loaded with `options` (its weight precision,
    /// say). A run folder or `.safetensors` file takes the default options only: its offline
    /// forward is `aagc_model`'s f32 code.
    ///
    /// # Errors
    /// As [`Predictor::load`]; options other than [`runtime_options`] for a model that is not
    /// an `.onnx` file.
    pub fn load_with(path: &Path, options: LoadOptions) -> Result<Predictor> {
        if path.extension().is_some_and(|e| e == "onnx") {
            let model = Model::load(path, options)?;
            return Ok(Predictor::Onnx(Box::new(model)));
        }
        if options != runtime_options() {
            let what = if options.precision == runtime_options().precision {
                "these load options apply".to_string()
            } else {
                format!("{} weights apply", options.precision.name())
            };
            return Err(EvalError::Options(format!(
                "{}: {what} to exported models only; give the .onnx file (`aagc export \
                 --model {} -o model.onnx`)",
                path.display(),
                path.display()
            )));
        }
        if !path.exists() {
            return Err(EvalError::NoModel {
                path: path.to_path_buf(),
            });
        }
        let (config, params) =
            aagc_train::checkpoint::load_init(path).map_err(|source| EvalError::LoadRun {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Predictor::Network {
            config,
            params: Box::new(params),
            streaming: OnceLock::new(),
        })
    }

    /// ONNX bytes (an embedded model) as a predictor; `name` is what errors call it.
    pub fn from_onnx_bytes(bytes: &[u8], name: &Path) -> Result<Predictor> {
        Ok(Predictor::Onnx(Box::new(Model::from_bytes(
            bytes,
            name,
            runtime_options(),
        )?)))
    }

    /// The network configuration.
    pub fn config(&self) -> &ModelConfig {
        match self {
            Predictor::Onnx(m) => &m.metadata().config,
            Predictor::Network { config, .. } => config,
        }
    }

    /// The runtime model that streams this network: the ONNX model itself, or a run's
    /// parameters exported in memory once (only AAGC-LSTM networks have an ONNX form).
    fn runtime(&self) -> Result<&Model> {
        match self {
            Predictor::Onnx(m) => Ok(m),
            Predictor::Network {
                config,
                params,
                streaming,
            } => streaming
                .get_or_init(|| {
                    let meta = ModelMetadata::new(config.clone(), json!({ "run": "in memory" }));
                    aagc_onnx::export::export(params, &meta)
                        .map_err(|e| e.to_string())
                        .and_then(|proto| {
                            Model::from_proto(&proto, Path::new("<in memory>"), runtime_options())
                                .map_err(|e| e.to_string())
                        })
                        .map(Box::new)
                })
                .as_deref()
                .map_err(|reason| EvalError::NoStreaming {
                    config: config.name.clone(),
                    cell: config.cell.to_string(),
                    reason: reason.clone(),
                }),
        }
    }

    /// Projected node rotations `[T, 15, 9]` (pelvis frame, row-major) of one sequence:
    /// offline from `x [T, 15, 12]` when `lookahead` is `None`, else streamed from `sensors`
    /// (`[T]`) through a session with that lookahead (frames).
    pub fn predict(
        &self,
        x: &[f32],
        sensors: &[SensorFrame],
        lookahead: Option<usize>,
    ) -> Result<Vec<f32>> {
        if let Some(l) = lookahead {
            return stream(self.runtime()?, l, sensors);
        }
        let mut pose = match self {
            Predictor::Onnx(m) => m.run(x)?,
            Predictor::Network { params, .. } => {
                let frames = x.len() / (NUM_NODES * INPUT_FEATURES);
                aagc_model::fast::forward(params, x, &SeqShape::full(1, frames), None, 1)?
            }
        };
        aagc_runtime::project_so3(&mut pose);
        Ok(pose)
    }
}

/// The sensor frames `[T]` of a prepared sequence: `imu_ori [T, 6, 3, 3]` (row-major,
/// sensor → world) and `imu_acc [T, 6, 3]` (world frame, m/s²), flat f32.
pub fn sensor_frames(ori: &[f32], acc: &[f32]) -> Vec<SensorFrame> {
    ori.chunks_exact(NUM_SENSORS * 9)
        .zip(acc.chunks_exact(NUM_SENSORS * 3))
        .map(|(o, a)| {
            (
                std::array::from_fn(|k| mat_from_row_major(&o[9 * k..9 * k + 9])),
                std::array::from_fn(|k| {
                    Vec3::new(a[3 * k].into(), a[3 * k + 1].into(), a[3 * k + 2].into())
                }),
            )
        })
        .collect()
}

/// Streams `frames` through a fresh [`Session`] with lookahead `l` and flushes it: projected
/// node rotations `[T, 15, 9]` (pelvis frame, row-major), one per frame pushed.
pub fn stream(model: &Model, l: usize, frames: &[SensorFrame]) -> Result<Vec<f32>> {
    let mut session = Session::new(model, l)?;
    let mut poses = Vec::with_capacity(frames.len());
    for (t, (o, a)) in frames.iter().enumerate() {
        poses.extend(
            session
                .push(o, a)
                .map_err(|source| EvalError::Frame { frame: t, source })?,
        );
    }
    poses.extend(session.flush()?);
    let mut out = Vec::with_capacity(poses.len() * NUM_NODES * OUTPUT_FEATURES);
    for p in poses {
        for r in p.nodes {
            for i in 0..3 {
                for j in 0..3 {
                    out.push(r[(i, j)] as f32);
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::axis_angle_to_matrix;

    /// f32 storage of unit-scale values read back in f64.
    const F32_TOL: f64 = 1e-6;
    /// A projected rotation stored in f32 and read back: `RᵀR = I` and `det R = 1` to this.
    const ROTATION_TOL: f64 = 1e-5;

    #[test]
    fn sensor_frames_read_the_layout() {
        let frames = 3;
        let rot = |t: usize, k: usize| {
            axis_angle_to_matrix(Vec3::new(0.1 * t as f64, 0.2, -0.1 * k as f64))
        };
        let mut ori = Vec::new();
        let mut acc = Vec::new();
        for t in 0..frames {
            for k in 0..NUM_SENSORS {
                let r = rot(t, k);
                for i in 0..3 {
                    for j in 0..3 {
                        ori.push(r[(i, j)] as f32);
                    }
                }
                acc.extend([t as f32, k as f32, -1.5]);
            }
        }
        let got = sensor_frames(&ori, &acc);
        assert_eq!(got.len(), frames);
        for (t, (o, a)) in got.iter().enumerate() {
            for k in 0..NUM_SENSORS {
                assert!(
                    (o[k] - rot(t, k)).abs().max() < F32_TOL,
                    "frame {t} sensor {k}"
                );
                assert_eq!(a[k], Vec3::new(t as f64, k as f64, -1.5));
            }
        }
    }

    /// Offline and streamed predictions of an untrained network are rotations of the right
    /// shape; a network without an ONNX form predicts offline and names why it cannot stream.
    #[test]
    fn predictors_offline_and_streamed() {
        let frames = 8;
        let sensors: Vec<SensorFrame> = (0..frames)
            .map(|t| {
                let s = t as f64 / 60.0;
                (
                    std::array::from_fn(|k| {
                        axis_angle_to_matrix(Vec3::new(0.3, 0.1 * k as f64, s.sin()))
                    }),
                    std::array::from_fn(|k| Vec3::new(s.cos(), k as f64 * 0.1, 0.0)),
                )
            })
            .collect();
        let imu = aagc_body::imu::Imu {
            fps: 60.0,
            ori: sensors.iter().map(|f| f.0).collect(),
            acc: sensors.iter().map(|f| f.1).collect(),
        };
        let x = aagc_body::normalize::network_input(&imu);
        // (preset, streams)
        for (preset, streams) in [("small", true), ("g-gru", false)] {
            let config = ModelConfig::preset(preset).unwrap();
            let params = Params::<f32>::init(&config, 1).unwrap();
            let p = Predictor::Network {
                config,
                params: Box::new(params),
                streaming: OnceLock::new(),
            };
            let offline = p.predict(&x, &sensors, None).unwrap();
            assert_eq!(
                offline.len(),
                frames * NUM_NODES * OUTPUT_FEATURES,
                "{preset}"
            );
            for r in aagc_body::normalize::output_rotations(&offline, false) {
                for m in r {
                    assert!(
                        aagc_body::rotation::is_rotation(&m, ROTATION_TOL),
                        "{preset}: {m}"
                    );
                }
            }
            match p.predict(&x, &sensors, Some(2)) {
                Ok(s) => {
                    assert!(streams, "{preset} streamed");
                    assert_eq!(s.len(), offline.len());
                }
                Err(e) => {
                    assert!(!streams, "{preset}: {e}");
                    let msg = e.to_string();
                    assert!(msg.contains(preset) && msg.contains("offline"), "{msg}");
                }
            }
        }
    }
}
