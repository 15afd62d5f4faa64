//! The AAGC-LSTM network (Puchert & Ropinski): configuration ([`config`]), parameters and
//! their safetensors files ([`params`]), and the plain reference forward pass ([`reference`](mod@reference))
//! that every faster implementation is tested against.
//!
//! Conventions (stated once, here): node features are row-major `[N, F]` per frame with
//! N = 15 graph nodes in the order of `aagc_body::graph::NODE_JOINTS`; sequences are
//! `[B, T, N, F]` row-major; input features are the pelvis-normalised IMU features of
//! `aagc_body::normalize` (9 rotation entries row-major, then 3 accelerations in m/s²), outputs
//! the 9 entries of a row-major 3×3 global joint rotation in the pelvis frame. Gate order is
//! i, f, g, o everywhere.

pub mod batch;
pub mod config;
pub mod error;
pub mod fast;
pub mod float;
#[cfg(any(test, feature = "testing"))]
pub mod golden;
pub mod kernels;
pub mod packed;
pub mod params;
pub mod reference;
pub mod root;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod tp;

pub use config::{AdjacencyInit, AdjacencyScale, CellKind, LayerRow, ModelConfig};
pub use error::{ModelError, Result};
pub use float::Float;
pub use params::{Aagc, Cell, Dims, HiddenConv, Layer, Params, Tensor};
pub use reference::{Dropout, Mask, SeqShape, Trace};
