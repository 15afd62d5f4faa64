//! The network configuration (serde, JSON), its presets, the parameter layout it implies and
//! the layer table `aagc info` prints.
//!
//! The network is `AAGC(F_in→H) → L × AAGC-LSTM(H→H) → AAGC(H→F_out)` on the 15-node graph
//! (DESIGN.md "The network"); every LSTM layer is bidirectional (directions merged by sum)
//! unless the config is causal (`bidirectional = false`: forward directions only).
//!
//! Tensor names and shapes (`In` = the cell's input features = `H` for every layer, since the
//! input AAGC maps to `H`):
//!
//! | name | shape | |
//! |---|---|---|
//! | `inp.A`, `inp.W`, `inp.b` | `[N,N]`, `[F_in,H]`, `[H]` | input AAGC |
//! | `l{k}f.A`, `l{k}f.W`, `l{k}f.b` | `[4,N,N]`, `[In+H,4H]`, `[4H]` | layer k forward cell |
//! | `l{k}b.*` | same | layer k backward cell (bidirectional only) |
//! | `out.A`, `out.W`, `out.b` | `[N,N]`, `[H,F_out]`, `[F_out]` | output AAGC |
//!
//! Gate order in the 4 blocks of a cell: i, f, g (cell candidate), o. These names are the
//! safetensors keys, the golden file's keys and the ONNX initializer names.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use aagc_body::graph::{NUM_NODES, adjacency_init, hop_distances, rest_distances};

/// How the adjacency matrices `A` are initialised.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdjacencyInit {
    /// Paper Eq. 2, `A_ij = 1 − d_ij / Σ_k d_ik`, with d the Euclidean distance (metres) of the
    /// SMPL neutral rest-pose joints.
    #[default]
    Distance,
    /// Eq. 2 with d the hop distance (bones) on the SMPL tree.
    Hop,
}

/// How the initial adjacency rows are scaled.
///
/// Paper Eq. 2 gives rows that sum to `N − 1 = 14`, so every AAGC amplifies by about 14 and the
/// gradient explodes through the recurrence: on a batch of procedural motion at init
/// (`small`, 2 × 64 frames) the LLW loss was 7,557 and the per-tensor gradient norms ran from
/// 1e4 (`out.W`) to 6e10 (`l1b.W`), so after global clipping the output layer's updates fall
/// below Adam's ε. Dividing each row by its sum (rows sum to 1, as Kipf's normalised
/// propagation rule that Eq. 1 follows) gave a loss of 24.7 and gradient norms of 2–60 for
/// every tensor. The default is therefore [`AdjacencyScale::Rows`]; `paper` keeps Eq. 2 as
/// printed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdjacencyScale {
    /// Eq. 2 divided by its row sum: every row sums to 1 (default).
    #[default]
    Rows,
    /// Eq. 2 exactly as printed (rows sum to `N − 1`).
    Paper,
}

/// The network configuration, stored as `config.json` beside a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// A name for the configuration (the preset name, or anything).
    pub name: String,
    /// Hidden features per node `H` (the paper's 512).
    pub hidden: usize,
    /// Both directions per LSTM layer (`true`), or forward only (`false`, the causal variant).
    #[serde(default = "default_true")]
    pub bidirectional: bool,
    /// Number of AAGC-LSTM layers (the paper's 2).
    #[serde(default = "default_layers")]
    pub layers: usize,
    /// Graph nodes; must be 15 (the adjacency init is defined on the 15-node graph).
    #[serde(default = "default_nodes")]
    pub nodes: usize,
    /// Input features per node (12: 9 rotation entries, 3 accelerations).
    #[serde(default = "default_input")]
    pub input_features: usize,
    /// Output features per node (9: a row-major 3×3 rotation).
    #[serde(default = "default_output")]
    pub output_features: usize,
    /// Adjacency initialisation.
    #[serde(default)]
    pub adjacency: AdjacencyInit,
    /// Scaling of the initial adjacency rows.
    #[serde(default)]
    pub adjacency_scale: AdjacencyScale,
    /// Dropout probability on each cell's input `x_t` (training only).
    #[serde(default = "default_dropout_input")]
    pub dropout_input: f64,
    /// Dropout probability on each cell's recurrent input `h_{t−1}` (training only).
    #[serde(default = "default_dropout_hidden")]
    pub dropout_hidden: f64,
}

fn default_true() -> bool {
    true
}
fn default_layers() -> usize {
    2
}
fn default_nodes() -> usize {
    NUM_NODES
}
fn default_input() -> usize {
    12
}
fn default_output() -> usize {
    9
}
fn default_dropout_input() -> f64 {
    0.2
}
fn default_dropout_hidden() -> f64 {
    0.3
}

/// Names of the presets of [`ModelConfig::preset`].
pub const PRESETS: [&str; 3] = ["paper", "small", "causal"];

impl Default for ModelConfig {
    /// The `small` preset (H = 64, bidirectional), the shipped default model.
    fn default() -> Self {
        ModelConfig::with_hidden("small", 64)
    }
}

/// One row of [`ModelConfig::layer_table`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LayerRow {
    /// The layer, e.g. `input AAGC`, `layer 1 forward`.
    pub layer: String,
    /// The tensor name, e.g. `l1f.W`.
    pub tensor: String,
    /// The tensor shape.
    pub shape: Vec<usize>,
    /// Number of scalars in the tensor.
    pub count: usize,
}

/// The name and shape of one parameter tensor.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// The tensor name, e.g. `l2b.A`.
    pub name: String,
    /// The tensor shape.
    pub shape: Vec<usize>,
}

impl TensorSpec {
    /// Number of scalars.
    pub fn count(&self) -> usize {
        self.shape.iter().product()
    }
}

/// The name prefix of cell `(layer, backward)`, `layer` 0-based: `l1f`, `l1b`, `l2f`, …
pub fn cell_prefix(layer: usize, backward: bool) -> String {
    format!("l{}{}", layer + 1, if backward { 'b' } else { 'f' })
}

impl ModelConfig {
    /// A named preset: `paper` (H = 512, bidirectional), `small` (H = 64, bidirectional),
    /// `causal` (H = 64, forward only). Other fields take their defaults (2 layers, distance
    /// adjacency, dropout 0.2 / 0.3).
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(ModelConfig::with_hidden("paper", 512)),
            "small" => Ok(ModelConfig::with_hidden("small", 64)),
            "causal" => Ok(ModelConfig {
                bidirectional: false,
                ..ModelConfig::with_hidden("causal", 64)
            }),
            other => Err(ModelError::Config(format!(
                "unknown preset `{other}`; known presets: {}",
                PRESETS.join(", ")
            ))),
        }
    }

    /// A bidirectional 2-layer configuration with hidden size `hidden` and default fields.
    pub fn with_hidden(name: &str, hidden: usize) -> Self {
        ModelConfig {
            name: name.to_string(),
            hidden,
            bidirectional: true,
            layers: default_layers(),
            nodes: NUM_NODES,
            input_features: default_input(),
            output_features: default_output(),
            adjacency: AdjacencyInit::Distance,
            adjacency_scale: AdjacencyScale::Rows,
            dropout_input: default_dropout_input(),
            dropout_hidden: default_dropout_hidden(),
        }
    }

    /// Checks that the configuration describes a buildable network.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.nodes != NUM_NODES {
            return bad(format!(
                "nodes = {}, but the graph has {NUM_NODES} nodes",
                self.nodes
            ));
        }
        for (what, v) in [
            ("hidden", self.hidden),
            ("layers", self.layers),
            ("input_features", self.input_features),
            ("output_features", self.output_features),
        ] {
            if v == 0 {
                return bad(format!("{what} must be at least 1"));
            }
        }
        for (what, p) in [
            ("dropout_input", self.dropout_input),
            ("dropout_hidden", self.dropout_hidden),
        ] {
            if !(0.0..1.0).contains(&p) {
                return bad(format!("{what} = {p}, must be in [0, 1)"));
            }
        }
        Ok(())
    }

    /// Directions per LSTM layer: 2 if bidirectional, else 1.
    pub fn directions(&self) -> usize {
        if self.bidirectional { 2 } else { 1 }
    }

    /// The initial adjacency `[15][15]`: paper Eq. 2 with the configured distance, rows
    /// scaled as [`ModelConfig::adjacency_scale`] says.
    pub fn adjacency_init(&self) -> [[f64; NUM_NODES]; NUM_NODES] {
        let a = match self.adjacency {
            AdjacencyInit::Distance => adjacency_init(&rest_distances(&aagc_body::Skeleton::smpl(
                aagc_body::Body::Neutral,
            ))),
            AdjacencyInit::Hop => adjacency_init(&hop_distances()),
        };
        match self.adjacency_scale {
            AdjacencyScale::Paper => a,
            AdjacencyScale::Rows => a.map(|row| {
                let s: f64 = row.iter().sum();
                row.map(|v| v / s)
            }),
        }
    }

    /// Every parameter tensor, in the canonical order (input AAGC, then per layer forward and
    /// backward cell, then output AAGC; within each `A`, `W`, `b`).
    pub fn tensor_specs(&self) -> Vec<TensorSpec> {
        self.layer_table()
            .into_iter()
            .map(|r| TensorSpec {
                name: r.tensor,
                shape: r.shape,
            })
            .collect()
    }

    /// The layer table: one row per tensor (layer, tensor, shape, count), canonical order.
    pub fn layer_table(&self) -> Vec<LayerRow> {
        let (n, h) = (self.nodes, self.hidden);
        let row = |layer: &str, tensor: String, shape: Vec<usize>| LayerRow {
            layer: layer.to_string(),
            count: shape.iter().product(),
            tensor,
            shape,
        };
        let mut rows = vec![
            row("input AAGC", "inp.A".into(), vec![n, n]),
            row("input AAGC", "inp.W".into(), vec![self.input_features, h]),
            row("input AAGC", "inp.b".into(), vec![h]),
        ];
        for l in 0..self.layers {
            for backward in [false, true] {
                if backward && !self.bidirectional {
                    continue;
                }
                let p = cell_prefix(l, backward);
                let label = format!(
                    "layer {} {}",
                    l + 1,
                    if backward { "backward" } else { "forward" }
                );
                let cell_in = h; // every layer's input has H features
                rows.push(row(&label, format!("{p}.A"), vec![4, n, n]));
                rows.push(row(&label, format!("{p}.W"), vec![cell_in + h, 4 * h]));
                rows.push(row(&label, format!("{p}.b"), vec![4 * h]));
            }
        }
        rows.push(row("output AAGC", "out.A".into(), vec![n, n]));
        rows.push(row(
            "output AAGC",
            "out.W".into(),
            vec![h, self.output_features],
        ));
        rows.push(row(
            "output AAGC",
            "out.b".into(),
            vec![self.output_features],
        ));
        rows
    }

    /// Number of trainable scalars.
    pub fn param_count(&self) -> usize {
        self.layer_table().iter().map(|r| r.count).sum()
    }

    /// Reads a `config.json`.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))?;
        let c: ModelConfig = serde_json::from_str(&text)
            .map_err(|e| ModelError::invalid(path, format!("bad model config: {e}")))?;
        c.validate()
            .map_err(|e| ModelError::invalid(path, e.to_string()))?;
        Ok(c)
    }

    /// Writes a `config.json` (pretty JSON, atomically: temp file + rename).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| ModelError::invalid(path, format!("serialising the config: {e}")))?;
        crate::params::write_atomic(path, json.as_bytes())
    }
}

/// Formats a layer table for a terminal: columns layer, tensor, shape, count, and a total.
pub fn format_layer_table(rows: &[LayerRow]) -> String {
    use std::fmt::Write;
    let shape = |s: &[usize]| {
        let v: Vec<String> = s.iter().map(|x| x.to_string()).collect();
        format!("[{}]", v.join(", "))
    };
    let wl = rows.iter().map(|r| r.layer.len()).max().unwrap_or(0).max(5);
    let wt = rows
        .iter()
        .map(|r| r.tensor.len())
        .max()
        .unwrap_or(0)
        .max(6);
    let ws = rows
        .iter()
        .map(|r| shape(&r.shape).len())
        .max()
        .unwrap_or(0)
        .max(5);
    let total: usize = rows.iter().map(|r| r.count).sum();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<wl$}  {:<wt$}  {:<ws$}  {:>12}",
        "layer", "tensor", "shape", "count"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:<wl$}  {:<wt$}  {:<ws$}  {:>12}",
            r.layer,
            r.tensor,
            shape(&r.shape),
            group_thousands(r.count)
        );
    }
    let _ = writeln!(
        out,
        "{:<wl$}  {:<wt$}  {:<ws$}  {:>12}",
        "total",
        "",
        "",
        group_thousands(total)
    );
    out
}

/// `8412123` → `8,412,123`.
pub fn group_thousands(v: usize) -> String {
    let s = v.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's count, and its decomposition as DESIGN.md states it (per-cell blocks
    /// `N² + (F_i + F_h)·F_o + F_o` with F = 512, written out independently of the table).
    #[test]
    fn paper_parameter_count_is_exact() {
        let c = ModelConfig::preset("paper").unwrap();
        let n = 15 * 15;
        let inp = n + 12 * 512 + 512;
        let gate = n + (512 + 512) * 512 + 512;
        let out = n + 512 * 9 + 9;
        assert_eq!((inp, gate, out), (6_881, 525_025, 4_842));
        assert_eq!(inp + 16 * gate + out, 8_412_123);
        assert_eq!(c.param_count(), 8_412_123);
        println!("paper: {} parameters", group_thousands(c.param_count()));
        print!("{}", format_layer_table(&c.layer_table()));
    }

    #[test]
    fn preset_counts() {
        // H = 64 by the same block formula: inp 225+768+64, cell 4·(225+128·64+64), out 225+576+9.
        let inp = 225 + 12 * 64 + 64;
        let cell = 4 * (225 + 128 * 64 + 64);
        let out = 225 + 64 * 9 + 9;
        let cases = [
            ("small", inp + 4 * cell + out),
            ("causal", inp + 2 * cell + out),
        ];
        for (name, want) in cases {
            let c = ModelConfig::preset(name).unwrap();
            assert_eq!(c.param_count(), want, "{name}");
            println!("{name}: {} parameters", group_thousands(c.param_count()));
        }
        assert_eq!(ModelConfig::preset("small").unwrap().param_count(), 137_563);
        assert_eq!(ModelConfig::preset("causal").unwrap().param_count(), 69_715);
    }

    #[test]
    fn unknown_preset_is_a_clear_error() {
        let e = ModelConfig::preset("huge").unwrap_err().to_string();
        assert!(
            e.contains("huge") && e.contains("paper, small, causal"),
            "{e}"
        );
    }

    #[test]
    fn names_follow_the_golden_layout() {
        let names: Vec<String> = ModelConfig::preset("causal")
            .unwrap()
            .tensor_specs()
            .into_iter()
            .map(|s| s.name)
            .collect();
        let want = [
            "inp.A", "inp.W", "inp.b", "l1f.A", "l1f.W", "l1f.b", "l2f.A", "l2f.W", "l2f.b",
            "out.A", "out.W", "out.b",
        ];
        assert_eq!(names, want);
        let specs = ModelConfig::with_hidden("t", 4).tensor_specs();
        let w = specs.iter().find(|s| s.name == "l2b.W").unwrap();
        assert_eq!(w.shape, vec![8, 16]);
    }

    #[test]
    fn json_round_trip_defaults_and_validation() {
        let c = ModelConfig::preset("causal").unwrap();
        let j = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<ModelConfig>(&j).unwrap(), c);
        let minimal: ModelConfig =
            serde_json::from_str(r#"{"name":"x","hidden":32,"adjacency":"hop"}"#).unwrap();
        assert_eq!(
            minimal,
            ModelConfig {
                adjacency: AdjacencyInit::Hop,
                ..ModelConfig::with_hidden("x", 32)
            }
        );
        assert!(
            serde_json::from_str::<ModelConfig>(r#"{"name":"x","hidden":3,"hiden":4}"#).is_err()
        );
        for bad in [
            ModelConfig {
                hidden: 0,
                ..ModelConfig::default()
            },
            ModelConfig {
                nodes: 14,
                ..ModelConfig::default()
            },
            ModelConfig {
                dropout_hidden: 1.0,
                ..ModelConfig::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
        ModelConfig::default().validate().unwrap();
    }

    #[test]
    fn thousands() {
        for (v, s) in [
            (0, "0"),
            (999, "999"),
            (1000, "1,000"),
            (8_412_123, "8,412,123"),
        ] {
            assert_eq!(group_thousands(v), s);
        }
    }
}
