//! The exported graph, and reading it back.
//!
//! # Graph (IR 8, default-domain opset 18, `ai.aagc` version 1)
//! ```text
//! imu [T,15,12] ─ MatMul inp.W ─ MatMul inp.A (left) ─ Add inp.b ─► u0 [T,15,H]
//! u0 ─┬─ AagcLstm l1f (direction=1) ──┐
//!     └─ AagcLstm l1b (direction=−1) ─┴─ Add ─► u1 … (layer 2 alike) ─► u2
//! u2 ─ MatMul out.W ─ MatMul out.A (left) ─ Add out.b ─► pose [T,15,9]
//! ```
//! With a root-motion head (`aagc_model::root`, [`export_with_root`]) two more outputs read
//! the last layer:
//! ```text
//! u2 ─ Reshape [T, 15·H] ─ MatMul root.W1 ─ Add root.b1 ─ Relu ─┬─ MatMul root.Wc ─ Add root.bc ─ Sigmoid ─► contact [T,2]
//!                                                               └─ MatMul root.Wv ─ Add root.bv ─► root_velocity [T,3]
//! ```
//! A TransPose-style pipeline (`aagc_model::tp`) is three such networks in one graph, node
//! and tensor names prefixed `s1.`, `s2.`, `s3.`, with the scaling, mask and concatenations
//! between them (`tp_nodes`).
//!
//! `MatMul(A [N,N], Z [T,N,F])` broadcasts A over time: `A (X W) = (A X) W` per frame, the
//! AAGC of the paper. Each cell's initial state is one shared zero tensor `[N, H]`
//! (`ConstantOfShape`). Initializers carry the parameter names of `aagc_model` (`inp.A`,
//! `l1f.W`, …), float32, so the safetensors file and the ONNX file name the same tensors.
//! The time axis is the symbolic dimension `T`; there is no batch axis (one sequence per
//! call; docs/decisions.md).

use std::collections::HashMap;
use std::path::Path;

use aagc_model::root::RootHead;
use aagc_model::{Params, Tensor};
use prost::Message;
use tract_onnx::pb::{GraphProto, ModelProto, NodeProto, StringStringEntryProto};

use crate::error::{OnnxError, Result};
use crate::metadata::ModelMetadata;
use crate::op::{
    self, ATTR_DIRECTION, ATTR_HIDDEN, BACKWARD, DOMAIN, DOMAIN_VERSION, FORWARD, OP_TYPE, OPSET,
};
use crate::proto::{Dim, attr_int, attr_tensor, float_value, node, node_with, opset, tensor_f32};

/// Name of the graph input.
pub const INPUT: &str = "imu";
/// Name of the graph output.
pub const OUTPUT: &str = "pose";
/// Name of the contact output of a model with a root-motion head.
pub const CONTACT: &str = "contact";
/// Name of the root-velocity output of a model with a root-motion head.
pub const ROOT_VELOCITY: &str = "root_velocity";
/// Layout of [`CONTACT`].
pub const CONTACT_LAYOUT: &str = "contact [T, 2] float32: probability that the SMPL L_Foot \
    (column 0) and R_Foot (column 1) are planted on the ground";
/// Layout of [`ROOT_VELOCITY`].
pub const ROOT_VELOCITY_LAYOUT: &str = "root_velocity [T, 3] float32: the root's velocity in \
    the pelvis frame, m/s (world velocity = R_pelvis · v; the root's translation fuses it \
    with the planted foot, aagc_body::translation)";
/// The symbolic time dimension.
pub const TIME: &str = "T";
/// The ONNX IR version written.
pub const IR_VERSION: i64 = 8;
/// `producer_name` of exported files.
pub const PRODUCER: &str = "libaagc";

/// An AAGC `Z = A (X W) + b` over a `[T, N, F]` sequence: three nodes, output `{prefix}.Z` or
/// `output`.
fn aagc_nodes(prefix: &str, input: &str, output: &str) -> Vec<NodeProto> {
    let xw = format!("{prefix}.XW");
    let axw = format!("{prefix}.AXW");
    vec![
        node("MatMul", &xw, &[input, &format!("{prefix}.W")], &[&xw]),
        node("MatMul", &axw, &[&format!("{prefix}.A"), &xw], &[&axw]),
        node("Add", output, &[&axw, &format!("{prefix}.b")], &[output]),
    ]
}

/// One network's nodes (the graph of the module doc) from `input` to `output`, every node and
/// tensor name with `prefix` (`""` for a standalone network, `s1.` … for a pipeline stage);
/// the cells read the shared `zero_state`, whose node the first network defines (`first`)
/// after its input AAGC (the node order of every file exported so far). Returns the name of
/// the last layer's output.
fn network_nodes(
    prefix: &str,
    dims: &aagc_model::Dims,
    (input, output): (&str, &str),
    first: bool,
    nodes: &mut Vec<NodeProto>,
) -> String {
    let h = dims.hidden as i64;
    let u0 = format!("{prefix}u0");
    nodes.extend(aagc_nodes(&format!("{prefix}inp"), input, &u0));
    if first {
        nodes.push(node_with(
            "ConstantOfShape",
            "zero_state",
            &["zero_state.shape"],
            &["zero_state"],
            vec![attr_tensor("value", tensor_f32("", &[1], &[0.0]))],
        ));
    }
    let mut current = u0;
    for l in 0..dims.layers {
        let mut outs = Vec::new();
        for backward in [false, true] {
            if backward && !dims.bidirectional {
                continue;
            }
            let p = format!("{prefix}{}", aagc_model::config::cell_prefix(l, backward));
            let y = format!("{p}.Y");
            let mut lstm = node_with(
                OP_TYPE,
                &p,
                &[
                    &current,
                    &format!("{p}.W"),
                    &format!("{p}.A"),
                    &format!("{p}.b"),
                    "zero_state",
                    "zero_state",
                ],
                &[&y, &format!("{p}.Y_h"), &format!("{p}.Y_c")],
                vec![
                    attr_int(ATTR_HIDDEN, h),
                    attr_int(ATTR_DIRECTION, if backward { BACKWARD } else { FORWARD }),
                ],
            );
            lstm.domain = DOMAIN.into();
            nodes.push(lstm);
            outs.push(y);
        }
        let next = format!("{prefix}u{}", l + 1);
        if outs.len() == 2 {
            nodes.push(node("Add", &next, &[&outs[0], &outs[1]], &[&next]));
        } else {
            nodes.push(node("Identity", &next, &[&outs[0]], &[&next]));
        }
        current = next;
    }
    nodes.extend(aagc_nodes(&format!("{prefix}out"), &current, output));
    current
}

/// Name of the scaled input of a TransPose-style pipeline (accelerations × 1/30).
pub const TP_SCALED_INPUT: &str = "tp.x";

/// The TransPose-style pipeline's nodes (`aagc_model::tp`): the input's accelerations scaled
/// in the graph (`Mul` by `tp.scale [12]`), the three stages (`s1.*`, `s2.*`, `s3.*`), stage
/// 1's positions masked to the leaf nodes (`Mul` by `tp.leaf_mask [15, 1]`) and each position
/// output concatenated to the scaled input (`Concat` on the feature axis) for the next stage:
/// ```text
/// imu ─ Mul tp.scale ─► tp.x ─ stage 1 ─► s1.Y [T,15,3] ─ Mul tp.leaf_mask ─► s1.leaf
/// Concat(tp.x, s1.leaf) ─► s2.X [T,15,15] ─ stage 2 ─► s2.Y [T,15,3]
/// Concat(tp.x, s2.Y) ─► s3.X [T,15,15] ─ stage 3 ─► pose [T,15,9]
/// ```
/// The graph's input is the standalone network's (metadata `acc_scale` 1): onnxruntime, the
/// runtime and sessions feed it the same features. Returns stage 3's last layer output.
fn tp_nodes(
    dims: &aagc_model::Dims,
    nodes: &mut Vec<NodeProto>,
    initializers: &mut Vec<crate::pb::TensorProto>,
) -> String {
    use aagc_model::tp::{ACC_SCALE, INPUT_FEATURES, leaf_weights};
    let scale: Vec<f32> = (0..INPUT_FEATURES)
        .map(|i| if i >= 9 { ACC_SCALE as f32 } else { 1.0 })
        .collect();
    initializers.push(tensor_f32("tp.scale", &[INPUT_FEATURES], &scale));
    let mask: Vec<f32> = leaf_weights().iter().map(|&w| w as f32).collect();
    initializers.push(tensor_f32("tp.leaf_mask", &[mask.len(), 1], &mask));
    nodes.push(node(
        "Mul",
        TP_SCALED_INPUT,
        &[INPUT, "tp.scale"],
        &[TP_SCALED_INPUT],
    ));
    let mut input = TP_SCALED_INPUT.to_string();
    let mut last = String::new();
    for k in 0..aagc_model::config::TP_STAGES {
        let sp = aagc_model::config::stage_prefix(k);
        let output = if k + 1 == aagc_model::config::TP_STAGES {
            OUTPUT.to_string()
        } else {
            format!("{sp}.Y")
        };
        last = network_nodes(&format!("{sp}."), dims, (&input, &output), k == 0, nodes);
        if k + 1 < aagc_model::config::TP_STAGES {
            let prev = if k == 0 {
                let leaf = format!("{sp}.leaf");
                nodes.push(node("Mul", &leaf, &[&output, "tp.leaf_mask"], &[&leaf]));
                leaf
            } else {
                output
            };
            let next = format!("{}.X", aagc_model::config::stage_prefix(k + 1));
            nodes.push(node_with(
                "Concat",
                &next,
                &[TP_SCALED_INPUT, &prev],
                &[&next],
                vec![attr_int("axis", 2)],
            ));
            input = next;
        }
    }
    last
}

/// Builds the ONNX model of `params` (the graph in the module doc), with `meta` in
/// `metadata_props` and the `AagcLstm` function.
///
/// # Errors
/// If `meta.config` does not describe `params` (hidden size, layers, directions, features), or
/// the cell is not `aagc-lstm` (baselines are evaluated from their run folder).
pub fn export(params: &Params<f32>, meta: &ModelMetadata) -> Result<ModelProto> {
    export_with_root(params, None, meta)
}

/// [`export`] with an optional root-motion head (outputs `contact` and `root_velocity`, the
/// module doc).
///
/// # Errors
/// Those of [`export`], and a head that does not read the last layer's `N·H` features.
pub fn export_with_root(
    params: &Params<f32>,
    root: Option<&RootHead<f32>>,
    meta: &ModelMetadata,
) -> Result<ModelProto> {
    if params.is_tp() != meta.config.is_tp() {
        return Err(OnnxError::metadata(
            "aagc.config",
            if meta.config.is_tp() {
                format!(
                    "config `{}` is a transpose pipeline, the parameters one network",
                    meta.config.name
                )
            } else {
                format!(
                    "config `{}` is one network, the parameters a transpose pipeline",
                    meta.config.name
                )
            },
        ));
    }
    if params.is_tp() && root.is_some() {
        return Err(OnnxError::metadata(
            "root head",
            "a transpose pipeline takes no root-motion head (fit one on a standalone network)",
        ));
    }
    if params.is_tp() {
        // Every stage must be what its stage configuration says.
        let nets = aagc_model::tp::stages(params)?;
        for (k, (net, sc)) in nets.iter().zip(meta.config.stage_configs()).enumerate() {
            let d = net.dims()?;
            if (d.hidden, d.layers, d.bidirectional, d.input, d.output)
                != (
                    sc.hidden,
                    sc.layers,
                    sc.bidirectional,
                    sc.input_features,
                    sc.output_features,
                )
            {
                return Err(OnnxError::metadata(
                    "aagc.config",
                    format!(
                        "stage {} of config {sc:?} does not describe the parameters ({d:?})",
                        k + 1
                    ),
                ));
            }
        }
    }
    for cell in [params.cell, meta.config.cell] {
        if cell != aagc_model::CellKind::AagcLstm {
            return Err(OnnxError::metadata(
                "aagc.config",
                format!(
                    "cell {cell} cannot be exported: only aagc-lstm networks have an ONNX form; \
                     baselines are evaluated from their run folder"
                ),
            ));
        }
    }
    let dims = params.dims()?;
    // The configuration of the last (for a standalone network: the only) network.
    let c = &meta
        .config
        .stage_configs()
        .pop()
        .expect("one network at least");
    if (
        c.hidden,
        c.layers,
        c.bidirectional,
        c.input_features,
        c.output_features,
    ) != (
        dims.hidden,
        dims.layers,
        dims.bidirectional,
        dims.input,
        dims.output,
    ) {
        return Err(OnnxError::metadata(
            "aagc.config",
            format!("config {c:?} does not describe the parameters ({dims:?})"),
        ));
    }
    let (n, h) = (dims.nodes as i64, dims.hidden as i64);
    let mut nodes = Vec::new();
    let mut initializers = vec![crate::proto::tensor_i64("zero_state.shape", &[2], &[n, h])];
    let current = if params.is_tp() {
        tp_nodes(&dims, &mut nodes, &mut initializers)
    } else {
        network_nodes("", &dims, (INPUT, OUTPUT), true, &mut nodes)
    };
    for (name, t) in params.tensors() {
        initializers.push(tensor_f32(&name, &t.shape, &t.data));
    }
    let (nn, fin, fout) = (dims.nodes, meta.config.input_features, dims.output);
    let mut outputs = vec![float_value(
        OUTPUT,
        Some(&[Dim::Symbol(TIME), Dim::Fixed(nn), Dim::Fixed(fout)]),
        crate::metadata::OUTPUT_LAYOUT,
    )];
    if let Some(head) = root {
        head.check(Some(dims.nodes * dims.hidden))
            .map_err(|e| OnnxError::metadata("root head", e.to_string()))?;
        let flat = "root.X";
        initializers.push(crate::proto::tensor_i64(
            "root.shape",
            &[2],
            &[-1, (dims.nodes * dims.hidden) as i64],
        ));
        nodes.push(node("Reshape", flat, &[&current, "root.shape"], &[flat]));
        nodes.push(node(
            "MatMul",
            "root.XW1",
            &[flat, "root.W1"],
            &["root.XW1"],
        ));
        nodes.push(node("Add", "root.A", &["root.XW1", "root.b1"], &["root.A"]));
        nodes.push(node("Relu", "root.R", &["root.A"], &["root.R"]));
        nodes.push(node(
            "MatMul",
            "root.RWc",
            &["root.R", "root.Wc"],
            &["root.RWc"],
        ));
        nodes.push(node(
            "Add",
            "root.Zc",
            &["root.RWc", "root.bc"],
            &["root.Zc"],
        ));
        nodes.push(node("Sigmoid", CONTACT, &["root.Zc"], &[CONTACT]));
        nodes.push(node(
            "MatMul",
            "root.RWv",
            &["root.R", "root.Wv"],
            &["root.RWv"],
        ));
        nodes.push(node(
            "Add",
            ROOT_VELOCITY,
            &["root.RWv", "root.bv"],
            &[ROOT_VELOCITY],
        ));
        for (name, t) in head.tensors() {
            initializers.push(tensor_f32(name, &t.shape, &t.data));
        }
        outputs.push(float_value(
            CONTACT,
            Some(&[Dim::Symbol(TIME), Dim::Fixed(aagc_model::root::CONTACTS)]),
            CONTACT_LAYOUT,
        ));
        outputs.push(float_value(
            ROOT_VELOCITY,
            Some(&[Dim::Symbol(TIME), Dim::Fixed(aagc_model::root::VELOCITY)]),
            ROOT_VELOCITY_LAYOUT,
        ));
    }
    let graph = GraphProto {
        node: nodes,
        name: format!("aagc_lstm_{}", meta.config.name),
        initializer: initializers,
        doc_string: format!(
            "AAGC-LSTM ({}{}, H = {}, {} layers, {}): IMU features to node rotations.",
            meta.config.name,
            if params.is_tp() {
                ", TransPose-style: three networks"
            } else {
                ""
            },
            dims.hidden,
            dims.layers,
            if dims.bidirectional {
                "bidirectional"
            } else {
                "causal"
            }
        ),
        input: vec![float_value(
            INPUT,
            Some(&[Dim::Symbol(TIME), Dim::Fixed(nn), Dim::Fixed(fin)]),
            crate::metadata::INPUT_LAYOUT,
        )],
        output: outputs,
        ..GraphProto::default()
    };
    Ok(ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![opset("", OPSET), opset(DOMAIN, DOMAIN_VERSION)],
        producer_name: PRODUCER.into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        domain: "ai.aagc".into(),
        model_version: 1,
        doc_string: "Full-body pose from six IMUs (AAGC-LSTM, Puchert & Ropinski); see \
                     metadata_props for the input and output layout."
            .into(),
        graph: Some(graph),
        metadata_props: meta
            .to_props()?
            .into_iter()
            .map(|(key, value)| StringStringEntryProto { key, value })
            .collect(),
        functions: vec![op::function()],
        ..ModelProto::default()
    })
}

/// The protobuf bytes of `model`.
pub fn encode(model: &ModelProto) -> Vec<u8> {
    model.encode_to_vec()
}

/// Writes `model` to `path` atomically ([`aagc_body::atomic::write_atomic`]).
pub fn write(path: &Path, model: &ModelProto) -> Result<()> {
    aagc_body::atomic::write_atomic(path, &encode(model)).map_err(|e| OnnxError::Io {
        path: e.path,
        source: e.source,
    })
}

/// Decodes a model from `bytes` (`path` names the source in errors) and checks that it has a
/// graph.
pub fn decode(bytes: &[u8], path: &Path) -> Result<ModelProto> {
    let model = ModelProto::decode(bytes).map_err(|e| OnnxError::Decode {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    if model.graph.is_none() {
        return Err(OnnxError::Decode {
            path: path.to_path_buf(),
            msg: "the model has no graph".into(),
        });
    }
    Ok(model)
}

/// Reads and decodes the model file `path`.
pub fn read(path: &Path) -> Result<ModelProto> {
    let bytes = std::fs::read(path).map_err(|source| OnnxError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes, path)
}

/// The metadata of a model (see [`crate::metadata`]).
pub fn metadata(model: &ModelProto) -> Result<ModelMetadata> {
    let props: Vec<(String, String)> = model
        .metadata_props
        .iter()
        .map(|e| (e.key.clone(), e.value.clone()))
        .collect();
    ModelMetadata::from_props(&props)
}

/// Checks the operator-set imports (default domain ≤ 18 and ≥ 13, `ai.aagc` version 1) and that
/// every `AagcLstm` node is in the `ai.aagc` domain with integer attributes `hidden_size ≥ 1`
/// and `direction ∈ {1, −1}`. Errors name the node.
pub fn check_graph(model: &ModelProto) -> Result<()> {
    let version = |domain: &str| {
        model
            .opset_import
            .iter()
            .find(|o| o.domain == domain || (domain.is_empty() && o.domain == "ai.onnx"))
            .map(|o| o.version)
    };
    match version("") {
        Some(v) if (13..=OPSET).contains(&v) => {}
        other => {
            return Err(OnnxError::Graph(format!(
                "default-domain opset {other:?}; this runtime reads 13 to {OPSET}"
            )));
        }
    }
    match version(DOMAIN) {
        Some(DOMAIN_VERSION) => {}
        None if model.functions.is_empty()
            && model.metadata_props.iter().any(|p| p.key == "aagc.format") =>
        {
            return Err(OnnxError::Graph(
                "an inlined copy (`aagc export --inline`: standard ops only, for onnxruntime \
                 and converters); libaagc's runtime loads the regular export of the model"
                    .into(),
            ));
        }
        other => {
            return Err(OnnxError::Graph(format!(
                "operator set `{DOMAIN}` version {other:?}; this runtime reads version \
                 {DOMAIN_VERSION}"
            )));
        }
    }
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| OnnxError::Graph("no graph".into()))?;
    for n in graph.node.iter().filter(|n| n.op_type == OP_TYPE) {
        if n.domain != DOMAIN {
            return Err(OnnxError::Graph(format!(
                "node `{}`: op {OP_TYPE} is in domain `{}`, expected `{DOMAIN}`",
                n.name, n.domain
            )));
        }
        let attr = |name: &str| n.attribute.iter().find(|a| a.name == name).map(|a| a.i);
        if attr(ATTR_HIDDEN).is_none_or(|v| v < 1) {
            return Err(OnnxError::Graph(format!(
                "node `{}`: attribute `{ATTR_HIDDEN}` missing or < 1",
                n.name
            )));
        }
        if !matches!(attr(ATTR_DIRECTION), Some(FORWARD | BACKWARD)) {
            return Err(OnnxError::Graph(format!(
                "node `{}`: attribute `{ATTR_DIRECTION}` must be {FORWARD} or {BACKWARD}",
                n.name
            )));
        }
    }
    Ok(())
}

/// Checks that `model`'s graph is the one [`export`] writes for its own metadata and
/// parameters: the same nodes, inputs, outputs, function bodies and non-parameter initializers
/// (the shape constants of the zero states, the axes). Only the weights and the metadata may
/// differ. A runtime that loads only such graphs cannot be led into an allocation or an op
/// that a mutated graph asks for (a zero-state shape of 10¹¹ elements, a dangling output).
pub fn check_structure(
    model: &ModelProto,
    params: &Params<f32>,
    root: Option<&RootHead<f32>>,
    meta: &ModelMetadata,
) -> Result<()> {
    let fresh = export_with_root(params, root, meta)?;
    let weights: Vec<String> = meta
        .config
        .tensor_specs()
        .into_iter()
        .map(|s| s.name)
        .chain(aagc_model::root::NAMES.map(String::from))
        .collect();
    let (Some(a), Some(b)) = (model.graph.as_ref(), fresh.graph.as_ref()) else {
        return Err(OnnxError::Graph("no graph".into()));
    };
    let others = |g: &crate::pb::GraphProto| -> Vec<crate::pb::TensorProto> {
        g.initializer
            .iter()
            .filter(|t| !weights.contains(&t.name))
            .cloned()
            .collect()
    };
    let differs = if a.node != b.node {
        Some("its nodes")
    } else if a.input != b.input || a.output != b.output {
        Some("its inputs or outputs")
    } else if others(a) != others(b) {
        Some("its constant (non-weight) initializers")
    } else if model.functions != fresh.functions {
        Some("its function bodies")
    } else {
        None
    };
    match differs {
        None => Ok(()),
        Some(what) => Err(OnnxError::Graph(format!(
            "{what} differ from the graph aagc's exporter writes for config `{}`: not a model \
             this runtime runs (export it again with `aagc export`)",
            meta.config.name
        ))),
    }
}

/// The network parameters stored as initializers (names of `aagc_model`), for the
/// configuration in the model's metadata. Errors name the missing or misshapen tensor.
pub fn params(model: &ModelProto) -> Result<Params<f32>> {
    let meta = metadata(model)?;
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| OnnxError::Graph("no graph".into()))?;
    let wanted: Vec<String> = meta
        .config
        .tensor_specs()
        .into_iter()
        .map(|s| s.name)
        .collect();
    let mut named = HashMap::new();
    for t in graph
        .initializer
        .iter()
        .filter(|t| wanted.contains(&t.name))
    {
        let (shape, data) = crate::proto::read_f32(t).ok_or_else(|| {
            OnnxError::Graph(format!(
                "initializer `{}` is not an inline float32 tensor",
                t.name
            ))
        })?;
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(OnnxError::Graph(format!(
                "initializer `{}` holds a non-finite weight ({} at flat index {i}): not a \
                 usable model",
                t.name, data[i]
            )));
        }
        named.insert(t.name.clone(), Tensor { shape, data });
    }
    Ok(Params::from_named(&meta.config, named)?)
}

/// The root-motion head stored in `model`'s initializers (`root.W1`, …), if it has one
/// (`root.W1` present). Errors name the missing or misshapen tensor.
pub fn root_head(model: &ModelProto) -> Result<Option<RootHead<f32>>> {
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| OnnxError::Graph("no graph".into()))?;
    if !graph
        .initializer
        .iter()
        .any(|t| t.name == aagc_model::root::NAMES[0])
    {
        return Ok(None);
    }
    let mut named = HashMap::new();
    for t in graph
        .initializer
        .iter()
        .filter(|t| aagc_model::root::NAMES.contains(&t.name.as_str()))
    {
        let (shape, data) = crate::proto::read_f32(t).ok_or_else(|| {
            OnnxError::Graph(format!(
                "initializer `{}` is not an inline float32 tensor",
                t.name
            ))
        })?;
        named.insert(t.name.clone(), Tensor { shape, data });
    }
    RootHead::from_named(named)
        .map(Some)
        .map_err(|e| OnnxError::Graph(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_model::ModelConfig;
    use serde_json::json;

    fn small() -> (Params<f32>, ModelMetadata) {
        let config = ModelConfig::preset("small").unwrap();
        let params = Params::<f32>::init(&config, 7).unwrap();
        (params, ModelMetadata::new(config, json!({"data": "test"})))
    }

    /// Baseline cells are refused with an error naming the cell and the run folder.
    #[test]
    fn baselines_are_refused() {
        for preset in ["gcn-lstm", "flat-lstm", "g-gru", "gru"] {
            let config = ModelConfig::preset(preset).unwrap();
            let params = Params::<f32>::init(&config, 1).unwrap();
            let meta = ModelMetadata::new(config.clone(), json!({}));
            let e = export(&params, &meta).unwrap_err().to_string();
            assert!(
                e.contains(config.cell.name()) && e.contains("run folder"),
                "{preset}: {e}"
            );
        }
    }

    #[test]
    fn round_trip_through_bytes() {
        for preset in ["small", "causal"] {
            let config = ModelConfig::preset(preset).unwrap();
            let params = Params::<f32>::init(&config, 3).unwrap();
            let meta = ModelMetadata::new(config, json!({"steps": 5}));
            let model = export(&params, &meta).unwrap();
            let back = decode(&encode(&model), Path::new("mem.onnx")).unwrap();
            check_graph(&back).unwrap();
            assert_eq!(metadata(&back).unwrap(), meta);
            assert_eq!(super::params(&back).unwrap(), params);
            if let Ok(dir) = std::env::var("AAGC_ONNX_DUMP") {
                write(&Path::new(&dir).join(format!("{preset}.onnx")), &model).unwrap();
            }
        }
    }

    /// A TransPose-style pipeline: one file with twelve `AagcLstm` nodes, its parameters read
    /// back with their stage prefixes; a changed leaf mask or acceleration scale, or a root
    /// head, is refused.
    #[test]
    fn a_pipeline_round_trips_and_its_constants_are_checked() {
        let config = ModelConfig {
            pipeline: aagc_model::config::Pipeline::TransPose,
            ..ModelConfig::with_hidden("tp", 4)
        };
        let params = Params::<f32>::init(&config, 5).unwrap();
        let meta = ModelMetadata::new(config.clone(), json!({}));
        let model = export(&params, &meta).unwrap();
        let back = decode(&encode(&model), Path::new("tp.onnx")).unwrap();
        check_graph(&back).unwrap();
        let graph = back.graph.as_ref().unwrap();
        assert_eq!(
            graph.node.iter().filter(|n| n.op_type == OP_TYPE).count(),
            12
        );
        let read = super::params(&back).unwrap();
        assert_eq!(read, params);
        check_structure(&back, &read, None, &meta).unwrap();
        for name in ["tp.leaf_mask", "tp.scale"] {
            let mut m = back.clone();
            let t = m
                .graph
                .as_mut()
                .unwrap()
                .initializer
                .iter_mut()
                .find(|t| t.name == name)
                .unwrap();
            let v: Vec<f32> = t.float_data.iter().map(|_| 1.0).collect();
            if v.is_empty() {
                // Raw little-endian bytes.
                t.raw_data = t
                    .raw_data
                    .chunks(4)
                    .flat_map(|_| 1.0f32.to_le_bytes())
                    .collect();
            } else {
                t.float_data = v;
            }
            let e = check_structure(&m, &read, None, &meta).unwrap_err();
            assert!(e.to_string().contains("constant"), "{name}: {e}");
        }
        let head = aagc_model::root::RootHead::<f32>::zeros(15 * 4, 3);
        let e = export_with_root(&params, Some(&head), &meta).unwrap_err();
        assert!(e.to_string().contains("root"), "{e}");
        // The config must say pipeline when the parameters are one.
        let one = ModelMetadata::new(ModelConfig::with_hidden("tp", 4), json!({}));
        let e = export(&params, &one).unwrap_err();
        assert!(e.to_string().contains("transpose"), "{e}");
    }

    #[test]
    fn config_must_describe_the_parameters() {
        let (params, mut meta) = small();
        meta.config.hidden = 32;
        let e = export(&params, &meta).unwrap_err();
        assert!(e.to_string().contains("aagc.config"), "{e}");
    }

    #[test]
    fn truncated_bytes_are_a_decode_error() {
        let (params, meta) = small();
        let bytes = encode(&export(&params, &meta).unwrap());
        let e = decode(&bytes[..bytes.len() / 2], Path::new("cut.onnx")).unwrap_err();
        assert!(matches!(e, OnnxError::Decode { .. }), "{e}");
        assert!(e.to_string().contains("cut.onnx"), "{e}");
    }

    #[test]
    fn graph_checks_name_the_problem() {
        let (params, meta) = small();
        let good = export(&params, &meta).unwrap();
        type Edit = fn(&mut ModelProto);
        let cases: [(Edit, &str); 4] = [
            (
                |m| m.graph.as_mut().unwrap().node[5].domain = "com.example".into(),
                "com.example",
            ),
            (|m| m.opset_import.retain(|o| o.domain != DOMAIN), "ai.aagc"),
            (|m| m.opset_import[0].version = 19, "opset"),
            (
                |m| {
                    let n = m.graph.as_mut().unwrap().node.iter_mut();
                    let lstm = n.filter(|n| n.op_type == OP_TYPE).last().unwrap();
                    lstm.attribute.retain(|a| a.name != ATTR_DIRECTION);
                },
                "direction",
            ),
        ];
        for (edit, needle) in cases {
            let mut m = good.clone();
            edit(&mut m);
            let e = check_graph(&m).unwrap_err();
            assert!(e.to_string().contains(needle), "{needle}: {e}");
        }
    }

    #[test]
    fn missing_or_bad_metadata_is_named() {
        let (params, meta) = small();
        let good = export(&params, &meta).unwrap();
        for key in crate::metadata::KEYS {
            let mut m = good.clone();
            m.metadata_props.retain(|e| e.key != key);
            let e = metadata(&m).unwrap_err();
            assert!(e.to_string().contains(key), "{key}: {e}");
        }
        let mut m = good.clone();
        let nodes = m
            .metadata_props
            .iter_mut()
            .find(|e| e.key == "aagc.nodes")
            .unwrap();
        nodes.value = nodes.value.replacen("[1,2,", "[2,1,", 1);
        let e = metadata(&m).unwrap_err();
        assert!(e.to_string().contains("differ"), "{e}");
    }
}
