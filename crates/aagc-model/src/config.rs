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
//!
//! # Cell kinds (the baselines of DESIGN.md "Variants", [`CellKind`])
//! One network skeleton serves every kind; only the cell and the adjacencies change, and the
//! tensor names stay the same:
//! - `aagc-lstm` (default): the paper's network above; every `A` learnable.
//! - `gcn-lstm`: the same computation, but every `A` (input AAGC, each gate of each cell, output
//!   AAGC) is the fixed Kipf-normalised skeleton adjacency `Â = D̃^{-1/2} (A + I) D̃^{-1/2}`
//!   ([`kipf_adjacency`]), never trained (frozen: its gradient is zero).
//! - `flat-lstm` (DIP-style flat BiLSTM): one "node" holding all 15 nodes' features
//!   (`nodes = 1`, `input_features = 15·12 = 180`, `output_features = 15·9 = 135`), every
//!   `A = [[1]]` (shapes `[1,1]` and `[4,1,1]`), frozen. The batch layout `[B,T,15,12]` is
//!   bitwise `[B,T,1,180]` (and `[B,T,15,9]` is `[B,T,1,135]`), so data, loss and metrics are
//!   unchanged. The cell keeps the output squash `tanh(h_t)` (Eq. 4), so the only difference
//!   from AAGC-LSTM is the graph (none) — DIP's BiLSTM has no such squash.
//! - `g-gru` (G-GRU as the paper counts it, Sec. 3 "Number of Parameters Compared": Li et
//!   al.'s formulation applied to an LSTM cell): the four gates are linear (no adjacency) and
//!   one adjacency adaptive graph convolution acts on the hidden state before them,
//!   `h̃ = A_g ((h_{t−1} ⊙ m_h) W_g) + b_g`, `z = [x_t ⊙ m_x, h̃] W + b`, then the LSTM update
//!   and output `tanh(h_t)` of AAGC-LSTM. Tensors `l{k}{f,b}.A [1,N,N]` (= `A_g`),
//!   `.W [In+H, 4H]`, `.b [4H]`, `.Wg [H,H]`, `.bg [H]`: per cell `N² + H² + H − 4N²` more than
//!   AAGC-LSTM, 9,460,047 in all at the paper's size (preset `paper-g-gru`).
//! - `gru` (a 3-gate graph GRU, our earlier reading of G-GRU, kept as a baseline): per layer
//!   and direction, `r = σ(x W_xr + h W_hr + b_r)`, `z = σ(x W_xz + h W_hz + b_z)` (linear
//!   gates, no graph), `n = tanh(x W_xn + A ((r ⊙ h) W_hn) + b_n)` (one adaptive graph
//!   convolution on the hidden state), `h_t = (1 − z) ⊙ n + z ⊙ h_{t−1}`, layer output `h_t`
//!   (no squash). Tensors `l{k}{f,b}.A [1,N,N]`, `.W [In+H, 3H]` (column blocks r, z, n),
//!   `.b [3H]`. Input and output layers are the usual AAGCs.
//!
//! Frozen tensors ([`LayerRow::trainable`] = false) count in [`ModelConfig::param_count`] ("all
//! tensors") but not in [`ModelConfig::trainable_count`].
//!
//! # The TransPose-style pipeline ([`Pipeline::TransPose`], presets `small-tp`, `paper-tp`)
//! The paper's "Ours (TP)" (Sec. 3): three networks of the configured size in a chain
//! ([`ModelConfig::stage_configs`]): stage 1 `12 → 3` (positions of the outermost graph joints),
//! stage 2 `15 → 3` (all 15 joint positions), stage 3 `15 → 9` (the rotations). Their tensors
//! carry the stage's prefix: `s1.inp.A`, …, `s3.out.b`. The pipeline's input and output are
//! the standalone network's (`12` and `9` features per node); [`crate::tp`] runs it.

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
    /// The Kipf-normalised skeleton adjacency of `gcn-lstm` ([`kipf_adjacency`]), learnable
    /// here; not row-scaled ([`ModelConfig::adjacency_scale`] does not apply). Eq. 2 gives
    /// nearly uniform rows (SMPL neutral, rows scaled: diagonal 0.071, off-diagonal
    /// 0.060–0.071), so every AAGC starts close to the mean over nodes; this init keeps each
    /// node's identity (a diagnostic variant of `aagc experiment`).
    Kipf,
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

/// The recurrent cell of the network (and with it how the adjacencies are treated); see the
/// module doc. JSON names are kebab-case (`"aagc-lstm"`, `"gcn-lstm"`, `"flat-lstm"`,
/// `"g-gru"`, `"gru"`); a `config.json` without `cell` is `aagc-lstm`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CellKind {
    /// The paper's AAGC-LSTM: four gates, each with a learnable `A`.
    #[default]
    AagcLstm,
    /// AAGC-LSTM computation with every `A` the fixed Kipf-normalised skeleton adjacency.
    GcnLstm,
    /// DIP-style flat LSTM: one node of 180 inputs / 135 outputs, `A = [[1]]` fixed.
    FlatLstm,
    /// G-GRU as the paper counts it: linear LSTM gates after one adaptive graph convolution
    /// of the hidden state (`A [1, N, N]`, `Wg [H, H]`, `bg [H]`).
    GGru,
    /// A 3-gate graph GRU: linear r, z gates, one adaptive graph convolution in the candidate.
    Gru,
}

impl CellKind {
    /// Every kind, in the order of the presets.
    pub const ALL: [CellKind; 5] = [
        CellKind::AagcLstm,
        CellKind::GcnLstm,
        CellKind::FlatLstm,
        CellKind::GGru,
        CellKind::Gru,
    ];

    /// The kebab-case name (`aagc-lstm`, …), as in `config.json`.
    pub fn name(self) -> &'static str {
        match self {
            CellKind::AagcLstm => "aagc-lstm",
            CellKind::GcnLstm => "gcn-lstm",
            CellKind::FlatLstm => "flat-lstm",
            CellKind::GGru => "g-gru",
            CellKind::Gru => "gru",
        }
    }

    /// Gate blocks per cell: 4 (i, f, g, o) for the LSTM kinds, 3 (r, z, n) for `gru`.
    pub fn gates(self) -> usize {
        match self {
            CellKind::Gru => 3,
            _ => 4,
        }
    }

    /// Number of adjacency matrices per cell (`A [k, N, N]`): one per gate for the AAGC-LSTM
    /// kinds, one for `g-gru` (the hidden state's graph convolution) and `gru` (the
    /// candidate's).
    pub fn cell_adjacencies(self) -> usize {
        match self {
            CellKind::Gru | CellKind::GGru => 1,
            _ => 4,
        }
    }

    /// True if each cell has a graph convolution of its hidden state before linear gates
    /// (`g-gru`: tensors `Wg [H, H]`, `bg [H]` besides `A [1, N, N]`).
    pub fn hidden_conv(self) -> bool {
        matches!(self, CellKind::GGru)
    }

    /// True if every `*.A` tensor is fixed (never trained, zero gradient).
    pub fn frozen_adjacency(self) -> bool {
        matches!(self, CellKind::GcnLstm | CellKind::FlatLstm)
    }

    /// True for the LSTM kinds (LSTM update, output `tanh(h_t)`; `g-gru` included).
    pub fn is_lstm(self) -> bool {
        !matches!(self, CellKind::Gru)
    }
}

impl std::fmt::Display for CellKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Input features of the `flat-lstm` preset: 15 nodes × 12.
pub const FLAT_INPUT_FEATURES: usize = NUM_NODES * 12;
/// Output features of the `flat-lstm` preset: 15 nodes × 9.
pub const FLAT_OUTPUT_FEATURES: usize = NUM_NODES * 9;
/// Hidden size of the `flat-lstm` preset: the H whose parameter count (139,477) is closest to
/// `small`'s 137,563 (H = 60 gives 135,273).
pub const FLAT_HIDDEN: usize = 61;

/// The edges of the 15-node skeleton graph: the SMPL kinematic tree restricted to the nodes,
/// with the non-node pelvis contracted (its three node children L_Hip, R_Hip and Spine1 are
/// joined pairwise). Ankles, feet, wrists and hands are leaves beyond the nodes and add no edge.
/// `[15][15]`, symmetric, zero diagonal, 15 edges (12 tree edges, 3 pairs of pelvis children).
pub fn skeleton_adjacency() -> [[f64; NUM_NODES]; NUM_NODES] {
    use aagc_body::graph::NODE_JOINTS;
    use aagc_body::skeleton::PARENTS;
    // The nearest ancestor of each node's joint that is a node (None: reached the root).
    let node_parent = |i: usize| {
        let mut j = NODE_JOINTS[i];
        while let Some(p) = PARENTS[j] {
            if let Some(k) = NODE_JOINTS.iter().position(|&x| x == p) {
                return Some(k);
            }
            j = p;
        }
        None
    };
    let mut a = [[0.0; NUM_NODES]; NUM_NODES];
    let roots: Vec<usize> = (0..NUM_NODES)
        .filter(|&i| node_parent(i).is_none())
        .collect();
    for i in 0..NUM_NODES {
        if let Some(p) = node_parent(i) {
            a[i][p] = 1.0;
            a[p][i] = 1.0;
        }
    }
    for &i in &roots {
        for &j in &roots {
            if i != j {
                a[i][j] = 1.0;
            }
        }
    }
    a
}

/// Kipf & Welling's normalised adjacency `Â = D̃^{-1/2} (A + I) D̃^{-1/2}` of the skeleton graph
/// ([`skeleton_adjacency`]; `D̃` the degree matrix of `A + I`), `[15][15]`, symmetric. The fixed
/// adjacency of every layer of `gcn-lstm`.
pub fn kipf_adjacency() -> [[f64; NUM_NODES]; NUM_NODES] {
    let a = skeleton_adjacency();
    let deg: [f64; NUM_NODES] = std::array::from_fn(|i| 1.0 + a[i].iter().sum::<f64>());
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let v = if i == j { 1.0 } else { a[i][j] };
            v / (deg[i] * deg[j]).sqrt()
        })
    })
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
    /// The recurrent cell (`aagc-lstm` when absent, so older files load unchanged).
    #[serde(default)]
    pub cell: CellKind,
    /// One network or the TransPose-style chain of three (`standalone` when absent).
    #[serde(default, skip_serializing_if = "Pipeline::is_standalone")]
    pub pipeline: Pipeline,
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

/// One network, or the TransPose-style three-stage chain (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pipeline {
    /// One network `12 → 9` per node (the paper's "Ours").
    #[default]
    Standalone,
    /// Three networks: leaf-joint positions, all joint positions, rotations ("Ours (TP)").
    TransPose,
}

impl Pipeline {
    /// True for [`Pipeline::Standalone`] (serde leaves the field out then, so the files of
    /// standalone networks are unchanged).
    pub fn is_standalone(&self) -> bool {
        *self == Pipeline::Standalone
    }
}

/// The stages of a TransPose-style pipeline (module doc).
pub const TP_STAGES: usize = 3;

/// Output features of each TransPose-style stage: a position (3), a position, a rotation (9).
pub const TP_STAGE_OUTPUTS: [usize; TP_STAGES] = [3, 3, 9];

/// The name prefix of stage `k` (0-based) of a TransPose-style pipeline: `s1`, `s2`, `s3`.
pub fn stage_prefix(k: usize) -> String {
    format!("s{}", k + 1)
}

/// Names of the presets of [`ModelConfig::preset`].
pub const PRESETS: [&str; 11] = [
    "paper",
    "medium",
    "small",
    "causal",
    "gcn-lstm",
    "flat-lstm",
    "g-gru",
    "paper-g-gru",
    "gru",
    "small-tp",
    "paper-tp",
];

impl Default for ModelConfig {
    /// The `small` preset (H = 64, bidirectional).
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
    /// False for tensors that are fixed by the cell kind (the `A` of `gcn-lstm` and
    /// `flat-lstm`): counted by [`ModelConfig::param_count`], not trained.
    pub trainable: bool,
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
    /// A named preset: `paper` (H = 512, bidirectional), `medium` (H = 128, bidirectional, Kipf
    /// adjacency init: the shipped model's network, chosen on validation; docs/decisions.md),
    /// `small` (H = 64, bidirectional),
    /// `causal` (H = 64, forward only), and the baselines, each bidirectional with 2 layers
    /// like `small`: `gcn-lstm` (H = 64), `flat-lstm` (H = [`FLAT_HIDDEN`] = 61, one node of
    /// 180 → 135 features), `g-gru` (H = 64; `paper-g-gru` the same cell at H = 512, the
    /// paper's 9,460,047 parameters) and `gru` (H = 64); `small-tp` (H = 64) and `paper-tp`
    /// (H = 512), the TransPose-style pipeline of three such networks. Other fields take
    /// their defaults (2 layers, distance adjacency, dropout 0.2 / 0.3).
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(ModelConfig::with_hidden("paper", 512)),
            "medium" => Ok(ModelConfig {
                adjacency: AdjacencyInit::Kipf,
                ..ModelConfig::with_hidden("medium", 128)
            }),
            "small" => Ok(ModelConfig::with_hidden("small", 64)),
            "causal" => Ok(ModelConfig {
                bidirectional: false,
                ..ModelConfig::with_hidden("causal", 64)
            }),
            "gcn-lstm" => Ok(ModelConfig {
                cell: CellKind::GcnLstm,
                ..ModelConfig::with_hidden("gcn-lstm", 64)
            }),
            "flat-lstm" => Ok(ModelConfig {
                cell: CellKind::FlatLstm,
                nodes: 1,
                input_features: FLAT_INPUT_FEATURES,
                output_features: FLAT_OUTPUT_FEATURES,
                ..ModelConfig::with_hidden("flat-lstm", FLAT_HIDDEN)
            }),
            "g-gru" => Ok(ModelConfig {
                cell: CellKind::GGru,
                ..ModelConfig::with_hidden("g-gru", 64)
            }),
            "paper-g-gru" => Ok(ModelConfig {
                cell: CellKind::GGru,
                ..ModelConfig::with_hidden("paper-g-gru", 512)
            }),
            "gru" => Ok(ModelConfig {
                cell: CellKind::Gru,
                ..ModelConfig::with_hidden("gru", 64)
            }),
            "small-tp" => Ok(ModelConfig {
                pipeline: Pipeline::TransPose,
                ..ModelConfig::with_hidden("small-tp", 64)
            }),
            "paper-tp" => Ok(ModelConfig {
                pipeline: Pipeline::TransPose,
                ..ModelConfig::with_hidden("paper-tp", 512)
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
            cell: CellKind::AagcLstm,
            pipeline: Pipeline::Standalone,
        }
    }

    /// True for a TransPose-style pipeline.
    pub fn is_tp(&self) -> bool {
        self.pipeline == Pipeline::TransPose
    }

    /// The networks of the pipeline, first to last: `[self]` for a standalone network; for a
    /// TransPose-style one, three standalone networks of this size, `12 → 3`, `15 → 3`,
    /// `15 → 9` (named `NAME/s1`, …).
    pub fn stage_configs(&self) -> Vec<ModelConfig> {
        if !self.is_tp() {
            return vec![self.clone()];
        }
        (0..TP_STAGES)
            .map(|k| ModelConfig {
                name: format!("{}/{}", self.name, stage_prefix(k)),
                input_features: if k == 0 {
                    self.input_features
                } else {
                    self.input_features + TP_STAGE_OUTPUTS[k - 1]
                },
                output_features: TP_STAGE_OUTPUTS[k],
                pipeline: Pipeline::Standalone,
                ..self.clone()
            })
            .collect()
    }

    /// Checks that the configuration describes a buildable network.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(ModelError::Config(m));
        if self.is_tp()
            && (self.cell == CellKind::FlatLstm
                || (self.input_features, self.output_features) != (12, 9))
        {
            return bad(format!(
                "the transpose pipeline needs a graph cell (not flat-lstm), input_features = \
                 12 and output_features = 9 (got {}, {}, {})",
                self.cell, self.input_features, self.output_features
            ));
        }
        if self.cell == CellKind::FlatLstm {
            if (self.nodes, self.input_features, self.output_features)
                != (1, FLAT_INPUT_FEATURES, FLAT_OUTPUT_FEATURES)
            {
                return bad(format!(
                    "cell flat-lstm needs nodes = 1, input_features = {FLAT_INPUT_FEATURES}, \
                     output_features = {FLAT_OUTPUT_FEATURES} (got {}, {}, {})",
                    self.nodes, self.input_features, self.output_features
                ));
            }
        } else if self.nodes != NUM_NODES {
            return bad(format!(
                "nodes = {}, but the graph has {NUM_NODES} nodes (nodes = 1 only with cell \
                 flat-lstm)",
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
            AdjacencyInit::Kipf => return kipf_adjacency(),
        };
        match self.adjacency_scale {
            AdjacencyScale::Paper => a,
            AdjacencyScale::Rows => a.map(|row| {
                let s: f64 = row.iter().sum();
                row.map(|v| v / s)
            }),
        }
    }

    /// The initial value of every `A` of this configuration, row-major `[N·N]` (`N` =
    /// [`ModelConfig::nodes`]): [`ModelConfig::adjacency_init`] for `aagc-lstm`, `g-gru`
    /// and `gru`, [`kipf_adjacency`] for `gcn-lstm` (fixed), `[1]` for `flat-lstm` (fixed).
    pub fn initial_adjacency(&self) -> Vec<f64> {
        match self.cell {
            CellKind::AagcLstm | CellKind::GGru | CellKind::Gru => {
                self.adjacency_init().iter().flatten().copied().collect()
            }
            CellKind::GcnLstm => kipf_adjacency().iter().flatten().copied().collect(),
            CellKind::FlatLstm => vec![1.0],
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
    /// A TransPose-style pipeline lists its stages in order, with their prefixes (`s1.inp.A`,
    /// layer `stage 1 input AAGC`).
    pub fn layer_table(&self) -> Vec<LayerRow> {
        if self.is_tp() {
            return self
                .stage_configs()
                .iter()
                .enumerate()
                .flat_map(|(k, c)| {
                    c.layer_table().into_iter().map(move |r| LayerRow {
                        layer: format!("stage {} {}", k + 1, r.layer),
                        tensor: format!("{}.{}", stage_prefix(k), r.tensor),
                        ..r
                    })
                })
                .collect();
        }
        let (n, h) = (self.nodes, self.hidden);
        let frozen = self.cell.frozen_adjacency();
        let row = |layer: &str, tensor: String, shape: Vec<usize>| LayerRow {
            layer: layer.to_string(),
            count: shape.iter().product(),
            trainable: !(frozen && tensor.ends_with(".A")),
            tensor,
            shape,
        };
        let (gates, adj) = (self.cell.gates(), self.cell.cell_adjacencies());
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
                rows.push(row(&label, format!("{p}.A"), vec![adj, n, n]));
                rows.push(row(&label, format!("{p}.W"), vec![cell_in + h, gates * h]));
                rows.push(row(&label, format!("{p}.b"), vec![gates * h]));
                if self.cell.hidden_conv() {
                    rows.push(row(&label, format!("{p}.Wg"), vec![h, h]));
                    rows.push(row(&label, format!("{p}.bg"), vec![h]));
                }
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

    /// Number of scalars in all tensors (frozen ones included).
    pub fn param_count(&self) -> usize {
        self.layer_table().iter().map(|r| r.count).sum()
    }

    /// Number of trainable scalars: [`ModelConfig::param_count`] without the frozen tensors
    /// (the `A` of `gcn-lstm` and `flat-lstm`).
    pub fn trainable_count(&self) -> usize {
        self.layer_table()
            .iter()
            .filter(|r| r.trainable)
            .map(|r| r.count)
            .sum()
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
        Ok(aagc_body::atomic::write_atomic(path, json.as_bytes())?)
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
        let line = format!(
            "{:<wl$}  {:<wt$}  {:<ws$}  {:>12}{}",
            r.layer,
            r.tensor,
            shape(&r.shape),
            group_thousands(r.count),
            if r.trainable { "" } else { "  frozen" }
        );
        let _ = writeln!(out, "{}", line.trim_end());
    }
    let _ = writeln!(
        out,
        "{:<wl$}  {:<wt$}  {:<ws$}  {:>12}",
        "total",
        "",
        "",
        group_thousands(total)
    );
    let trainable: usize = rows.iter().filter(|r| r.trainable).map(|r| r.count).sum();
    if trainable != total {
        let _ = writeln!(
            out,
            "{:<wl$}  {:<wt$}  {:<ws$}  {:>12}",
            "trainable",
            "",
            "",
            group_thousands(trainable)
        );
    }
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

    /// The TransPose-style pipeline at paper size: three paper networks, stage 1 with 3
    /// outputs per node instead of 9 (`out.W`, `out.b`: −6·512 − 6), stages 2 and 3 with 15
    /// inputs instead of 12 (`inp.W`: +3·512).
    #[test]
    fn paper_tp_is_three_paper_networks() {
        let c = ModelConfig::preset("paper-tp").unwrap();
        let paper = 8_412_123;
        let stage = [
            paper - 6 * 512 - 6,
            paper - 6 * 512 - 6 + 3 * 512,
            paper + 3 * 512,
        ];
        assert_eq!(stage, [8_409_045, 8_410_581, 8_413_659]);
        let counts: Vec<usize> = c.stage_configs().iter().map(|s| s.param_count()).collect();
        assert_eq!(counts, stage);
        assert_eq!(c.param_count(), 25_233_285);
        let table = c.layer_table();
        assert_eq!(
            table.len(),
            3 * ModelConfig::preset("paper").unwrap().layer_table().len()
        );
        assert_eq!(table[0].tensor, "s1.inp.A");
        assert_eq!(table.last().unwrap().tensor, "s3.out.b");
        assert!(table.iter().all(|r| r.layer.starts_with("stage ")));
        // A pipeline of flat networks, or with other input or output sizes, is refused.
        for bad in [
            ModelConfig {
                input_features: 13,
                ..c.clone()
            },
            ModelConfig {
                cell: CellKind::FlatLstm,
                ..ModelConfig::preset("flat-lstm").unwrap()
            },
        ] {
            let bad = ModelConfig {
                pipeline: Pipeline::TransPose,
                ..bad
            };
            assert!(
                bad.validate()
                    .unwrap_err()
                    .to_string()
                    .contains("transpose")
            );
        }
        // A standalone config's JSON has no `pipeline` field; a pipeline's has.
        let json = serde_json::to_string(&ModelConfig::preset("small").unwrap()).unwrap();
        assert!(!json.contains("pipeline"), "{json}");
        let json = serde_json::to_string(&c).unwrap();
        assert!(json.contains(r#""pipeline":"transpose""#), "{json}");
    }

    /// G-GRU as the paper counts it (Sec. 3): per cell the AAGC-LSTM cell's count with the four
    /// gate adjacencies removed and one graph convolution of the hidden state added,
    /// `+ N² + F_h² + F_h − 4N²`, which over the 4 cells of the paper network gives 9,460,047.
    #[test]
    fn paper_g_gru_parameter_count_is_the_papers() {
        let c = ModelConfig::preset("paper-g-gru").unwrap();
        let (n, h) = (15 * 15, 512);
        let per_cell = n + h * h + h - 4 * n;
        assert_eq!(8_412_123 + 4 * per_cell, 9_460_047);
        assert_eq!(c.param_count(), 9_460_047);
        assert_eq!(c.trainable_count(), 9_460_047);
        let table = c.layer_table();
        for p in ["l1f", "l1b", "l2f", "l2b"] {
            let shape = |t: &str| {
                let name = format!("{p}.{t}");
                table
                    .iter()
                    .find(|r| r.tensor == name)
                    .map(|r| r.shape.clone())
            };
            assert_eq!(shape("A"), Some(vec![1, 15, 15]), "{p}");
            assert_eq!(shape("W"), Some(vec![1024, 2048]), "{p}");
            assert_eq!(shape("b"), Some(vec![2048]), "{p}");
            assert_eq!(shape("Wg"), Some(vec![512, 512]), "{p}");
            assert_eq!(shape("bg"), Some(vec![512]), "{p}");
        }
        // The H = 64 preset is the same cell.
        let small = ModelConfig::preset("g-gru").unwrap();
        let cell = 225 + 128 * 256 + 256 + 64 * 64 + 64;
        assert_eq!(
            small.param_count(),
            (225 + 768 + 64) + 4 * cell + (225 + 576 + 9)
        );
        println!(
            "paper-g-gru: {} parameters",
            group_thousands(c.param_count())
        );
        print!("{}", format_layer_table(&table));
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
        // medium, H = 128: inp 225 + 12·128 + 128, 4 cells of 4·(225 + 256·128 + 128), out
        // 225 + 128·9 + 9.
        let medium = ModelConfig::preset("medium").unwrap();
        let want = (225 + 12 * 128 + 128) + 4 * 4 * (225 + 256 * 128 + 128) + (225 + 128 * 9 + 9);
        assert_eq!(medium.param_count(), want);
        assert_eq!(medium.param_count(), 533_211);
        assert_eq!(medium.adjacency, AdjacencyInit::Kipf);
        assert_eq!(ModelConfig::preset("causal").unwrap().param_count(), 69_715);
    }

    /// Baseline presets against the block formulas written out by hand; frozen tensors count
    /// in `param_count` but not in `trainable_count`.
    #[test]
    fn baseline_preset_counts() {
        let small = 137_563;
        // gcn-lstm: small's tensors, 18 frozen A of 225 (inp, 16 gates, out).
        let gcn = ModelConfig::preset("gcn-lstm").unwrap();
        assert_eq!(gcn.param_count(), small);
        assert_eq!(gcn.trainable_count(), small - 18 * 225);
        // flat-lstm, H = 61: inp 1 + 180·61 + 61, 4 cells of 4 + 122·244 + 244, out 1 + 61·135
        // + 135; 18 frozen scalars.
        let h = 61;
        let flat_want = (1 + 180 * h + h) + 4 * (4 + 2 * h * 4 * h + 4 * h) + (1 + h * 135 + 135);
        let flat = ModelConfig::preset("flat-lstm").unwrap();
        assert_eq!(flat.param_count(), flat_want);
        assert_eq!(flat.param_count(), 139_477);
        assert_eq!(flat.trainable_count(), 139_477 - 18);
        // H = 61 is the closest to small's count: H = 60 and 62 are farther.
        for other in [60, 62] {
            let c = ModelConfig {
                hidden: other,
                ..flat.clone()
            };
            assert!(c.param_count().abs_diff(small) > flat.param_count().abs_diff(small));
        }
        // gru: inp 225 + 768 + 64, 4 cells of 225 + 128·192 + 192, out 225 + 576 + 9.
        let gru = ModelConfig::preset("gru").unwrap();
        let gru_want = (225 + 768 + 64) + 4 * (225 + 128 * 192 + 192) + (225 + 576 + 9);
        assert_eq!(gru.param_count(), gru_want);
        assert_eq!(gru.trainable_count(), gru_want);
        for name in PRESETS {
            let c = ModelConfig::preset(name).unwrap();
            c.validate().unwrap();
            println!(
                "{name}: cell {}, H {}, {} parameters, {} trainable",
                c.cell,
                c.hidden,
                group_thousands(c.param_count()),
                group_thousands(c.trainable_count())
            );
        }
        let table = format_layer_table(&gcn.layer_table());
        assert_eq!(table.matches("frozen").count(), 6, "{table}"); // inp.A, 4 cells, out.A
        assert!(table.contains("trainable"), "{table}");
        assert!(!format_layer_table(&gru.layer_table()).contains("frozen"));
        let w = gru
            .tensor_specs()
            .into_iter()
            .filter(|s| s.name.starts_with("l2b."))
            .map(|s| s.shape)
            .collect::<Vec<_>>();
        assert_eq!(w, vec![vec![1, 15, 15], vec![128, 192], vec![192]]);
    }

    /// The Kipf init of a learnable AAGC-LSTM is the gcn-lstm matrix, unscaled, and far from
    /// Eq. 2's nearly uniform rows (whose diagonal barely stands out).
    #[test]
    fn kipf_init_keeps_node_identity() {
        let mut c = ModelConfig::preset("small").unwrap();
        let eq2 = c.initial_adjacency();
        c.adjacency = AdjacencyInit::Kipf;
        let k = c.initial_adjacency();
        let expected: Vec<f64> = kipf_adjacency().iter().flatten().copied().collect();
        assert_eq!(k, expected);
        c.validate().unwrap();
        // Eq. 2 rows: diagonal within 20 % of the largest off-diagonal entry.
        for i in 0..NUM_NODES {
            let row = &eq2[i * NUM_NODES..(i + 1) * NUM_NODES];
            let off = (0..NUM_NODES)
                .filter(|&j| j != i)
                .map(|j| row[j])
                .fold(0.0, f64::max);
            assert!(row[i] < 1.2 * off, "Eq. 2 row {i}: {} vs {off}", row[i]);
        }
        // Kipf: non-neighbours are exactly zero.
        assert!(k.iter().filter(|&&v| v == 0.0).count() > NUM_NODES * NUM_NODES / 2);
    }

    /// The skeleton graph and its Kipf normalisation, against hand counts: L_Hip (node 0) has 3
    /// neighbours (R_Hip and Spine1 through the contracted pelvis, L_Knee), Spine2 (node 5) two
    /// (Spine1, Spine3), L_Knee (node 3) one; `Â_ii = 1 / (deg + 1)`,
    /// `Â_ij = 1 / √((deg_i + 1)(deg_j + 1))`.
    #[test]
    fn kipf_adjacency_matches_hand_counts() {
        let a = skeleton_adjacency();
        let edges: f64 = a.iter().flatten().sum::<f64>() / 2.0;
        assert_eq!(edges, 15.0);
        let deg = |i: usize| a[i].iter().sum::<f64>();
        assert_eq!((deg(0), deg(5), deg(3), deg(6)), (3.0, 2.0, 1.0, 4.0));
        let k = kipf_adjacency();
        const KIPF_TOL: f64 = 1e-15;
        for i in 0..15 {
            for j in 0..15 {
                assert_eq!(k[i][j], k[j][i], "symmetric at {i},{j}");
                assert_eq!(k[i][j] == 0.0, i != j && a[i][j] == 0.0);
            }
        }
        assert!((k[5][5] - 1.0 / 3.0).abs() < KIPF_TOL);
        assert!((k[0][0] - 0.25).abs() < KIPF_TOL);
        assert!((k[0][3] - 1.0 / 8.0_f64.sqrt()).abs() < KIPF_TOL);
        assert!((k[0][1] - 0.25).abs() < KIPF_TOL);
        // Connected: 14 steps of (A + I) reach every node from node 0.
        let mut reach = [false; 15];
        reach[0] = true;
        for _ in 0..14 {
            let prev = reach;
            for i in 0..15 {
                reach[i] = prev[i] || (0..15).any(|j| prev[j] && a[i][j] > 0.0);
            }
        }
        assert!(reach.iter().all(|r| *r));
        // The gcn-lstm init puts Â in every A.
        let c = ModelConfig::preset("gcn-lstm").unwrap();
        assert_eq!(c.initial_adjacency()[5 * 15 + 5], k[5][5]);
        assert_eq!(
            ModelConfig::preset("flat-lstm")
                .unwrap()
                .initial_adjacency(),
            [1.0]
        );
    }

    /// `cell` is optional in JSON (old files load as aagc-lstm), kebab-case, and the flat-lstm
    /// shape rules are enforced both ways.
    #[test]
    fn cell_kind_json_and_validation() {
        let old: ModelConfig = serde_json::from_str(r#"{"name":"x","hidden":8}"#).unwrap();
        assert_eq!(old.cell, CellKind::AagcLstm);
        for kind in CellKind::ALL {
            let j = format!(r#"{{"name":"x","hidden":8,"cell":"{}"}}"#, kind.name());
            let c: ModelConfig = serde_json::from_str(&j).unwrap();
            assert_eq!(c.cell, kind);
            assert!(serde_json::to_string(&c).unwrap().contains(kind.name()));
        }
        assert!(
            serde_json::from_str::<ModelConfig>(r#"{"name":"x","hidden":8,"cell":"lstm"}"#)
                .is_err()
        );
        let flat = ModelConfig::preset("flat-lstm").unwrap();
        for bad in [
            ModelConfig {
                nodes: 15,
                ..flat.clone()
            },
            ModelConfig {
                input_features: 12,
                ..flat.clone()
            },
            ModelConfig {
                cell: CellKind::AagcLstm,
                ..flat.clone()
            },
            ModelConfig {
                nodes: 1,
                ..ModelConfig::preset("g-gru").unwrap()
            },
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains("nodes") || e.contains("flat-lstm"), "{e}");
        }
    }

    /// The shipped model's network (`models/config.json`) is the `medium` preset; only the
    /// stored name differs (it was trained as `--config small --hidden 128 --adjacency kipf`).
    #[test]
    fn shipped_model_is_the_medium_preset() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/config.json");
        let text = std::fs::read_to_string(path).unwrap();
        let shipped: ModelConfig = serde_json::from_str(&text).unwrap();
        let medium = ModelConfig::preset("medium").unwrap();
        assert_eq!(
            ModelConfig {
                name: medium.name.clone(),
                ..shipped
            },
            medium
        );
    }

    #[test]
    fn unknown_preset_is_a_clear_error() {
        let e = ModelConfig::preset("huge").unwrap_err().to_string();
        assert!(
            e.contains("huge") && e.contains("paper, medium, small, causal"),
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
