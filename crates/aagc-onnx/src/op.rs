//! The custom operator `ai.aagc::AagcLstm` (version 1): one direction of one AAGC-LSTM layer
//! over a whole sequence, and its model-local function body in standard ONNX ops.
//!
//! # Signature (modelled on the standard ONNX `LSTM`)
//! Inputs:
//! 0. `X [T, N, H]` float: the layer input sequence (`In = H` in this network);
//! 1. `W [2H, 4H]`: rows `0..H` act on `x_t`, rows `H..2H` on `h_{t−1}`; column block `k`
//!    belongs to gate `k` in the order i, f, g, o;
//! 2. `A [4, N, N]`: the per-gate learnable adjacency;
//! 3. `B [4H]`: the per-gate bias, shared over nodes;
//! 4. `initial_h [N, H]` (optional in our runtime, zero when absent);
//! 5. `initial_c [N, H]` (likewise).
//!
//! Outputs: `Y [T, N, H]` = `tanh(h_t)` at each frame's own index (the paper's Eq. 4 output
//! `O_t`), then optionally `Y_h [N, H]` and `Y_c [N, H]`, the state after the last visited frame.
//!
//! Attributes: `hidden_size` (int, H) and `direction` (int, the step of the time axis: `1` =
//! forward in time, `−1` = backward, frames `T−1 … 0`). The standard `LSTM` names the
//! direction with a string; an ONNX function body (IR 8, opset 18) cannot branch on a string
//! attribute, so the direction is an integer here, and never 0: the protobuf encoder drops
//! zero-valued integers, which ONNX (proto2 presence) would read as a missing attribute
//! (docs/decisions.md).
//!
//! Per step `z = [x_t, h_{t−1}] W`, `pre_k = A[k] z_k + B_k`, `i, f, o = σ(pre)`,
//! `g = tanh(pre_g)`, `c_t = f ⊙ c_{t−1} + i ⊙ g`, `h_t = tanh(c_t) ⊙ o`, output `tanh(h_t)`.
//!
//! # Function body
//! [`function`] gives the body onnxruntime inlines (tract never reads it: its loader registers a
//! native kernel for `AagcLstm`). The input projection is hoisted out of the recurrence
//! (`XW = X W[0..H]` once, then `Scan` adds `h_{t−1} W[H..2H]` per step); the direction is a
//! `Gather` along time by `start + direction · Range(0, T, 1)` before and after a forward
//! `Scan` (a negative-step `Slice` or `Range` would be shorter, but tract cannot type either on
//! a symbolic axis, and the inlined body is our second runtime path). In the function form
//! `initial_h` and `initial_c` must be given (a `Scan` needs its initial state; the exporter
//! always passes a zero state): only our runtime treats them as optional.

use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::{FunctionProto, GraphProto};

use crate::proto::{
    attr_graph, attr_int, attr_ints, attr_ref, const_i64, const_scalar_i64, float_value, node,
    node_with, opset,
};

/// The operator domain.
pub const DOMAIN: &str = "ai.aagc";
/// The operator set version of [`DOMAIN`] this crate writes and reads.
pub const DOMAIN_VERSION: i64 = 1;
/// The operator type.
pub const OP_TYPE: &str = "AagcLstm";
/// The default-domain operator set of exported models and of the function body.
pub const OPSET: i64 = 18;
/// Formal inputs, in order.
pub const INPUTS: [&str; 6] = ["X", "W", "A", "B", "initial_h", "initial_c"];
/// Formal outputs, in order.
pub const OUTPUTS: [&str; 3] = ["Y", "Y_h", "Y_c"];
/// Attribute: hidden features per node H (int).
pub const ATTR_HIDDEN: &str = "hidden_size";
/// Attribute: the time step of the direction, `1` forward, `−1` backward (int).
pub const ATTR_DIRECTION: &str = "direction";
/// [`ATTR_DIRECTION`] of a forward cell.
pub const FORWARD: i64 = 1;
/// [`ATTR_DIRECTION`] of a backward cell.
pub const BACKWARD: i64 = -1;

/// The `Scan` body: one step. Inputs `h_prev [N, H]`, `c_prev [N, H]`, `xw_t [N, 4H]`;
/// outputs `h`, `c` (carried) and `y = tanh(h)` (scanned). Reads `Wh [H, 4H]`, `A [4, N, N]`
/// and `Bk [4, 1, H]` from the enclosing function body.
fn step_body() -> GraphProto {
    let nodes = vec![
        node("MatMul", "hw", &["h_prev", "Wh"], &["hw"]),
        node("Add", "z", &["xw_t", "hw"], &["z"]),
        const_i64("z3.shape", &[0, 4, -1]),
        node("Reshape", "z3", &["z", "z3.shape"], &["z3"]),
        node_with(
            "Transpose",
            "zk",
            &["z3"],
            &["zk"],
            vec![attr_ints("perm", &[1, 0, 2])],
        ),
        node("MatMul", "mixed", &["A", "zk"], &["mixed"]),
        node("Add", "pre", &["mixed", "Bk"], &["pre"]),
        node_with(
            "Split",
            "gates",
            &["pre"],
            &["pi", "pf", "pg", "po"],
            vec![attr_int("num_outputs", 4)],
        ),
        const_i64("gate_axis", &[0]),
        node("Squeeze", "si", &["pi", "gate_axis"], &["si"]),
        node("Squeeze", "sf", &["pf", "gate_axis"], &["sf"]),
        node("Squeeze", "sg", &["pg", "gate_axis"], &["sg"]),
        node("Squeeze", "so", &["po", "gate_axis"], &["so"]),
        node("Sigmoid", "gi", &["si"], &["gi"]),
        node("Sigmoid", "gf", &["sf"], &["gf"]),
        node("Tanh", "gg", &["sg"], &["gg"]),
        node("Sigmoid", "go", &["so"], &["go"]),
        node("Mul", "fc", &["gf", "c_prev"], &["fc"]),
        node("Mul", "ig", &["gi", "gg"], &["ig"]),
        node("Add", "c", &["fc", "ig"], &["c"]),
        node("Tanh", "tc", &["c"], &["tc"]),
        node("Mul", "h", &["tc", "go"], &["h"]),
        node("Tanh", "y", &["h"], &["y"]),
    ];
    GraphProto {
        node: nodes,
        name: "aagc_lstm_step".into(),
        input: vec![
            float_value("h_prev", None, "h_{t-1} [N, H]"),
            float_value("c_prev", None, "c_{t-1} [N, H]"),
            float_value("xw_t", None, "x_t W[0..H] [N, 4H]"),
        ],
        output: vec![
            float_value("h", None, "h_t [N, H]"),
            float_value("c", None, "c_t [N, H]"),
            float_value("y", None, "tanh(h_t) [N, H]"),
        ],
        ..GraphProto::default()
    }
}

/// The model-local function `ai.aagc::AagcLstm` in standard opset-18 ops (see the module doc).
pub fn function() -> FunctionProto {
    let nodes = vec![
        // Direction d = ±1: frame order = start + d · Range(0, T, 1) with start = 0 (d = 1) or
        // T − 1 (d = −1), i.e. start = −half (T − 1), half = (d − 1) / 2 ∈ {0, −1}; Gather(X,
        // order) is the identity or the time reversal (and its own inverse on the way out).
        node_with(
            "Constant",
            "direction",
            &[],
            &["d"],
            vec![attr_ref("value_int", AttributeType::Int, ATTR_DIRECTION)],
        ),
        const_scalar_i64("zero", 0),
        const_scalar_i64("one", 1),
        const_scalar_i64("two", 2),
        node("Shape", "X.shape", &["X"], &["X.shape"]),
        node("Gather", "T", &["X.shape", "zero"], &["T"]),
        node("Sub", "d_minus_1", &["d", "one"], &["d_minus_1"]),
        node("Div", "half", &["d_minus_1", "two"], &["half"]),
        node("Neg", "neg_half", &["half"], &["neg_half"]),
        node("Sub", "T_minus_1", &["T", "one"], &["T_minus_1"]),
        node("Mul", "start", &["neg_half", "T_minus_1"], &["start"]),
        node("Range", "frames", &["zero", "T", "one"], &["frames"]),
        node("Mul", "steps", &["frames", "d"], &["steps"]),
        node("Add", "order", &["steps", "start"], &["order"]),
        node("Gather", "Xd", &["X", "order"], &["Xd"]),
        // Hoisted input projection.
        node_with(
            "Split",
            "W.split",
            &["W"],
            &["Wx", "Wh"],
            vec![attr_int("num_outputs", 2)],
        ),
        node("MatMul", "XW", &["Xd", "Wx"], &["XW"]),
        const_i64("Bk.shape", &[4, 1, -1]),
        node("Reshape", "Bk", &["B", "Bk.shape"], &["Bk"]),
        node_with(
            "Scan",
            "scan",
            &["initial_h", "initial_c", "XW"],
            &["h_last", "c_last", "Yd"],
            vec![
                attr_graph("body", step_body()),
                attr_int("num_scan_inputs", 1),
            ],
        ),
        node("Gather", "Y", &["Yd", "order"], &["Y"]),
        node("Identity", "Y_h", &["h_last"], &["Y_h"]),
        node("Identity", "Y_c", &["c_last"], &["Y_c"]),
    ];
    FunctionProto {
        name: Some(OP_TYPE.into()),
        domain: Some(DOMAIN.into()),
        input: INPUTS.iter().map(|s| s.to_string()).collect(),
        output: OUTPUTS.iter().map(|s| s.to_string()).collect(),
        attribute: vec![ATTR_HIDDEN.into(), ATTR_DIRECTION.into()],
        node: nodes,
        doc_string: Some(
            "One direction of one AAGC-LSTM layer (Puchert & Ropinski); see the aagc-onnx \
             crate documentation."
                .into(),
        ),
        opset_import: vec![opset("", OPSET)],
    }
}
