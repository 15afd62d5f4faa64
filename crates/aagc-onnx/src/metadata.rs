//! The model metadata stored in an exported file's `metadata_props`: what a program needs to
//! feed the network and read its output without our source code.
//!
//! Keys (every value a string; JSON where structured):
//!
//! | key | value |
//! |---|---|
//! | `aagc.format` | `"aagc-onnx"` |
//! | `aagc.format_version` | `"1"` |
//! | `aagc.config` | the [`ModelConfig`] as JSON |
//! | `aagc.nodes` | JSON: the 15 graph nodes, `{"smpl_joints": [1, 2, …], "names": [...]}` |
//! | `aagc.sensors` | JSON: `{"names": [...], "smpl_joints": [18, 19, 4, 5, 15, 0], "nodes": [13, 14, 3, 4, 10, null]}` |
//! | `aagc.input` | text: the layout of input `imu` |
//! | `aagc.output` | text: the layout of output `pose` |
//! | `aagc.units` | JSON: `{"fps": 60, "acceleration": "m/s^2", "rotation": "row-major 3x3, child-to-parent-frame", "quaternion": "wxyz"}` |
//! | `aagc.normalization` | JSON: `{"frame": "pelvis sensor", "acc_scale": 1.0, "gravity": "removed"}` |
//! | `aagc.training` | JSON object: a free-form summary of the training run (data, steps, validation) |
//!
//! [`ModelMetadata::from_props`] reads them back and rejects a file whose node or sensor order
//! or units differ from this build's, naming the key.

use aagc_body::graph::NODE_JOINTS;
use aagc_body::sensors::{NUM_SENSORS, SENSOR_JOINTS, SENSOR_NAMES, SENSOR_NODES};
use aagc_body::skeleton::JOINT_NAMES;
use aagc_model::ModelConfig;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::error::{OnnxError, Result};

/// `aagc.format` value.
pub const FORMAT: &str = "aagc-onnx";
/// `aagc.format_version` value written by this build (and the only one it reads).
pub const FORMAT_VERSION: u32 = 1;
/// Frames per second the network was trained at.
pub const FPS: f64 = 60.0;

/// The metadata keys, in the order they are written.
pub const KEYS: [&str; 10] = [
    "aagc.format",
    "aagc.format_version",
    "aagc.config",
    "aagc.nodes",
    "aagc.sensors",
    "aagc.input",
    "aagc.output",
    "aagc.units",
    "aagc.normalization",
    "aagc.training",
];

/// Text of `aagc.input`.
pub const INPUT_LAYOUT: &str = "imu [T, 15, 12] float32: per graph node (order of aagc.nodes) \
    the 9 entries of R_p^T R_s row-major, then the 3 values of R_p^T (a_s - a_p) in m/s^2 \
    times acc_scale, where s is the sensor feeding the node and p the pelvis sensor (sensor \
    rotations map sensor to world, accelerations are world-frame and gravity-free); nodes \
    without a sensor are all zero. 60 frames per second.";
/// Text of `aagc.output`.
pub const OUTPUT_LAYOUT: &str = "pose [T, 15, 9] float32: per graph node the 9 entries, \
    row-major, of R_p^T R_j, the global rotation of the node's SMPL joint relative to the \
    pelvis sensor; not exactly orthonormal: project to SO(3) (SVD) before use.";

/// Sizes and facts of one exported network, read back from `metadata_props`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelMetadata {
    /// The network configuration.
    pub config: ModelConfig,
    /// SMPL joint of each graph node (`[15]`).
    pub node_joints: Vec<usize>,
    /// Sensor names, in input order (`[6]`).
    pub sensor_names: Vec<String>,
    /// SMPL joint each sensor is attached to (`[6]`).
    pub sensor_joints: Vec<usize>,
    /// The graph node each sensor feeds (`None` for the pelvis, the reference frame).
    pub sensor_nodes: Vec<Option<usize>>,
    /// Frames per second.
    pub fps: f64,
    /// Factor applied to the normalised accelerations (m/s²) before they enter the network.
    pub acc_scale: f64,
    /// The training summary (free-form JSON object).
    pub training: Value,
}

impl ModelMetadata {
    /// The metadata of a network of `config` built by this crate, with a training summary.
    pub fn new(config: ModelConfig, training: Value) -> Self {
        ModelMetadata {
            config,
            node_joints: NODE_JOINTS.to_vec(),
            sensor_names: SENSOR_NAMES.iter().map(|s| s.to_string()).collect(),
            sensor_joints: SENSOR_JOINTS.to_vec(),
            sensor_nodes: (0..NUM_SENSORS)
                .map(|k| SENSOR_NODES.get(k).copied())
                .collect(),
            fps: FPS,
            acc_scale: 1.0,
            training,
        }
    }

    /// The `(key, value)` pairs of `metadata_props`, in [`KEYS`] order.
    pub fn to_props(&self) -> Result<Vec<(String, String)>> {
        let config = serde_json::to_string(&self.config)
            .map_err(|e| OnnxError::metadata("aagc.config", e.to_string()))?;
        let values = [
            FORMAT.to_string(),
            FORMAT_VERSION.to_string(),
            config,
            json!({
                "smpl_joints": self.node_joints,
                "names": self.node_joints.iter()
                    .map(|&j| JOINT_NAMES.get(j).copied().unwrap_or("?"))
                    .collect::<Vec<_>>(),
            })
            .to_string(),
            json!({
                "names": self.sensor_names,
                "smpl_joints": self.sensor_joints,
                "nodes": self.sensor_nodes,
            })
            .to_string(),
            INPUT_LAYOUT.to_string(),
            OUTPUT_LAYOUT.to_string(),
            json!({
                "fps": self.fps,
                "acceleration": "m/s^2",
                "rotation": "row-major 3x3",
                "quaternion": "wxyz",
                "position": "m",
            })
            .to_string(),
            json!({
                "frame": "pelvis sensor",
                "acc_scale": self.acc_scale,
                "gravity": "removed",
            })
            .to_string(),
            self.training.to_string(),
        ];
        Ok(KEYS
            .iter()
            .zip(values)
            .map(|(k, v)| (k.to_string(), v))
            .collect())
    }

    /// Reads and checks the metadata. Errors name the missing or bad key; a file whose node or
    /// sensor order, frame rate or format version differs from this build's is rejected.
    pub fn from_props(props: &[(String, String)]) -> Result<Self> {
        let get = |key: &str| -> Result<&str> {
            props
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
                .ok_or_else(|| {
                    OnnxError::metadata(key, "missing (not a file written by aagc export?)")
                })
        };
        let parse = |key: &str| -> Result<Value> {
            serde_json::from_str(get(key)?)
                .map_err(|e| OnnxError::metadata(key, format!("not valid JSON: {e}")))
        };
        for key in KEYS {
            get(key)?;
        }
        if get("aagc.format")? != FORMAT {
            return Err(OnnxError::metadata(
                "aagc.format",
                format!("is `{}`, expected `{FORMAT}`", get("aagc.format")?),
            ));
        }
        let version = get("aagc.format_version")?;
        if version != FORMAT_VERSION.to_string() {
            return Err(OnnxError::metadata(
                "aagc.format_version",
                format!("is `{version}`; this build reads version {FORMAT_VERSION}"),
            ));
        }
        let config: ModelConfig = serde_json::from_str(get("aagc.config")?)
            .map_err(|e| OnnxError::metadata("aagc.config", e.to_string()))?;
        config
            .validate()
            .map_err(|e| OnnxError::metadata("aagc.config", e.to_string()))?;
        let field = |key: &str, v: &Value, name: &str| -> Result<Value> {
            v.get(name)
                .cloned()
                .ok_or_else(|| OnnxError::metadata(key, format!("has no field `{name}`")))
        };
        let nodes = parse("aagc.nodes")?;
        let node_joints: Vec<usize> =
            serde_json::from_value(field("aagc.nodes", &nodes, "smpl_joints")?)
                .map_err(|e| OnnxError::metadata("aagc.nodes", e.to_string()))?;
        let sensors = parse("aagc.sensors")?;
        let sensor_names: Vec<String> =
            serde_json::from_value(field("aagc.sensors", &sensors, "names")?)
                .map_err(|e| OnnxError::metadata("aagc.sensors", e.to_string()))?;
        let sensor_joints: Vec<usize> =
            serde_json::from_value(field("aagc.sensors", &sensors, "smpl_joints")?)
                .map_err(|e| OnnxError::metadata("aagc.sensors", e.to_string()))?;
        let sensor_nodes: Vec<Option<usize>> =
            serde_json::from_value(field("aagc.sensors", &sensors, "nodes")?)
                .map_err(|e| OnnxError::metadata("aagc.sensors", e.to_string()))?;
        let units = parse("aagc.units")?;
        let fps = field("aagc.units", &units, "fps")?
            .as_f64()
            .ok_or_else(|| OnnxError::metadata("aagc.units", "`fps` is not a number"))?;
        let norm = parse("aagc.normalization")?;
        let acc_scale = field("aagc.normalization", &norm, "acc_scale")?
            .as_f64()
            .ok_or_else(|| {
                OnnxError::metadata("aagc.normalization", "`acc_scale` is not a number")
            })?;
        let training = parse("aagc.training")?;
        let meta = ModelMetadata {
            config,
            node_joints,
            sensor_names,
            sensor_joints,
            sensor_nodes,
            fps,
            acc_scale,
            training,
        };
        meta.check_compatible()?;
        Ok(meta)
    }

    /// Checks that node order, sensor order and frame rate are this build's.
    pub fn check_compatible(&self) -> Result<()> {
        let ours = ModelMetadata::new(self.config.clone(), Value::Null);
        if self.node_joints != ours.node_joints {
            return Err(OnnxError::metadata(
                "aagc.nodes",
                format!(
                    "node joints {:?} differ from this build's {:?}",
                    self.node_joints, ours.node_joints
                ),
            ));
        }
        if self.sensor_joints != ours.sensor_joints || self.sensor_nodes != ours.sensor_nodes {
            return Err(OnnxError::metadata(
                "aagc.sensors",
                format!(
                    "sensor joints {:?} / nodes {:?} differ from this build's {:?} / {:?}",
                    self.sensor_joints, self.sensor_nodes, ours.sensor_joints, ours.sensor_nodes
                ),
            ));
        }
        if self.fps != FPS {
            return Err(OnnxError::metadata(
                "aagc.units",
                format!("fps = {}, this build runs at {FPS}", self.fps),
            ));
        }
        if !(self.acc_scale.is_finite() && self.acc_scale > 0.0) {
            return Err(OnnxError::metadata(
                "aagc.normalization",
                format!("acc_scale = {} is not a positive number", self.acc_scale),
            ));
        }
        Ok(())
    }
}
