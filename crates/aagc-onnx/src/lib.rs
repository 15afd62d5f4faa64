//! ONNX export of the AAGC-LSTM network, and reading exported files back.
//!
//! One `.onnx` file serves two runtimes: onnxruntime runs it unmodified (each recurrent layer
//! direction is a call of the model-local function `ai.aagc::AagcLstm`, whose body is standard
//! opset-18 ops around a `Scan`), and `aagc-runtime` (tract) registers a native kernel for the
//! same op type. The protobuf types are tract's (`tract_onnx::pb`, prost).
//!
//! - [`op`]: the operator's signature and its function body;
//! - [`export`](mod@export): the whole graph ([`export::export`]), encoding, atomic writes,
//!   decoding, graph checks, parameters read back from initializers;
//! - [`metadata`]: the typed `metadata_props` (config, node and sensor order, units,
//!   normalisation, training summary);
//! - [`inline`]: the same model with the function calls inlined (standard ops only), for
//!   converters and runtimes without model-local functions (`aagc export --inline`).
//!
//! Shapes: input `imu [T, 15, 12]`, output `pose [T, 15, 9]` (symbolic `T`, 60 fps; layout in
//! [`metadata::INPUT_LAYOUT`] and [`metadata::OUTPUT_LAYOUT`]).

pub mod error;
pub mod export;
pub mod inline;
pub mod metadata;
pub mod op;
pub mod proto;

pub use error::{OnnxError, Result};
pub use metadata::ModelMetadata;
pub use tract_onnx::pb;
