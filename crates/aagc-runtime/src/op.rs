//! The `ai.aagc::AagcLstm` op in tract: the loader hook ([`register`]), its inference rules
//! (an [`Expansion`]) and the typed op that runs [`crate::kernel::aagc_lstm`].
//!
//! tract matches ONNX ops by `op_type` alone; [`build`] checks the node's domain and refuses
//! any other. When `W`, `A` and `B` are constants (always, in exported files), the typed op
//! takes them into itself at wiring time, packed once for the kernel (one `Arc`'d
//! [`PackedCell`], shared by every plan built from the model), so only `X` and the optional
//! state are inputs at run time. Weights given as inputs are packed at every run.

use std::sync::Arc;

use aagc_model::packed::{PackedCell, Precision};
use aagc_model::{Cell, Tensor};
use aagc_onnx::op::{ATTR_DIRECTION, ATTR_HIDDEN, BACKWARD, DOMAIN, FORWARD, OP_TYPE};
use aagc_onnx::pb::NodeProto;
use tract_onnx::model::{OnnxOpRegister, ParsingContext};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::*;

/// Registers the native `AagcLstm` builder in an ONNX op register.
pub fn register(reg: &mut OnnxOpRegister) {
    reg.insert(OP_TYPE, build);
}

/// Builds the op from an ONNX node: checks the domain, the attributes and the optional
/// inputs and outputs (initial state: both or neither; outputs `Y[, Y_h[, Y_c]]`).
pub fn build(
    _ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    if node.domain != DOMAIN {
        bail!(
            "node `{}`: op type {OP_TYPE} in domain `{}`; this runtime implements {OP_TYPE} of \
             domain `{DOMAIN}` only",
            node.name,
            node.domain
        );
    }
    let hidden: i64 = node.get_attr(ATTR_HIDDEN)?;
    let direction: i64 = node.get_attr(ATTR_DIRECTION)?;
    if hidden < 1 {
        bail!("node `{}`: {ATTR_HIDDEN} = {hidden}", node.name);
    }
    let backward = match direction {
        FORWARD => false,
        BACKWARD => true,
        d => bail!(
            "node `{}`: {ATTR_DIRECTION} = {d}, expected {FORWARD} or {BACKWARD}",
            node.name
        ),
    };
    let given = |i: usize| node.input.get(i).is_some_and(|s| !s.is_empty());
    if (0..4).any(|i| !given(i)) {
        bail!("node `{}`: inputs X, W, A, B are required", node.name);
    }
    let with_state = match (given(4), given(5)) {
        (true, true) => true,
        (false, false) => false,
        _ => bail!(
            "node `{}`: give both initial_h and initial_c, or neither",
            node.name
        ),
    };
    if node.input.len() > 6 {
        bail!("node `{}`: at most 6 inputs", node.name);
    }
    let outputs = node.output.iter().take_while(|s| !s.is_empty()).count();
    if outputs == 0 || outputs > 3 || node.output[outputs..].iter().any(|s| !s.is_empty()) {
        bail!(
            "node `{}`: outputs must be Y, then optionally Y_h, then Y_c",
            node.name
        );
    }
    Ok((
        expand(AagcLstmExpansion {
            hidden: hidden as usize,
            backward,
            with_state,
            outputs,
        }),
        vec![],
    ))
}

/// The inference-time form of the op (shape rules, then wiring of [`AagcLstmOp`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AagcLstmExpansion {
    /// H.
    pub hidden: usize,
    /// Runs `t = T−1 … 0`.
    pub backward: bool,
    /// Inputs 4 and 5 (initial state) are present.
    pub with_state: bool,
    /// Number of outputs (1 to 3).
    pub outputs: usize,
}

impl Expansion for AagcLstmExpansion {
    fn name(&self) -> StaticName {
        OP_TYPE.into()
    }

    fn nboutputs(&self) -> TractResult<usize> {
        Ok(self.outputs)
    }

    fn rules<'r, 'p: 'r, 's: 'r>(
        &'s self,
        s: &mut Solver<'r>,
        inputs: &'p [TensorProxy],
        outputs: &'p [TensorProxy],
    ) -> InferenceResult {
        check_input_arity(inputs, if self.with_state { 6 } else { 4 })?;
        check_output_arity(outputs, self.outputs)?;
        let h = self.hidden.to_dim();
        s.equals(&inputs[0].datum_type, f32::datum_type())?;
        s.equals(&inputs[0].rank, 3)?;
        s.equals(&inputs[0].shape[2], h.clone())?;
        s.equals(
            &inputs[1].shape,
            shapefactoid![(2 * self.hidden), (4 * self.hidden)],
        )?;
        s.equals(&inputs[2].rank, 3)?;
        s.equals(&inputs[2].shape[0], 4.to_dim())?;
        s.equals(&inputs[2].shape[1], &inputs[0].shape[1])?;
        s.equals(&inputs[2].shape[2], &inputs[0].shape[1])?;
        s.equals(&inputs[3].shape, shapefactoid![(4 * self.hidden)])?;
        if self.with_state {
            for i in [4, 5] {
                s.equals(&inputs[i].rank, 2)?;
                s.equals(&inputs[i].shape[0], &inputs[0].shape[1])?;
                s.equals(&inputs[i].shape[1], h.clone())?;
            }
        }
        for o in outputs {
            s.equals(&o.datum_type, f32::datum_type())?;
        }
        s.equals(&outputs[0].rank, 3)?;
        s.equals(&outputs[0].shape[0], &inputs[0].shape[0])?;
        s.equals(&outputs[0].shape[1], &inputs[0].shape[1])?;
        s.equals(&outputs[0].shape[2], h.clone())?;
        for o in &outputs[1..] {
            s.equals(&o.rank, 2)?;
            s.equals(&o.shape[0], &inputs[0].shape[1])?;
            s.equals(&o.shape[1], h.clone())?;
        }
        Ok(())
    }

    fn wire(
        &self,
        prefix: &str,
        model: &mut TypedModel,
        inputs: &[OutletId],
    ) -> TractResult<TVec<OutletId>> {
        let konst = |i: usize| -> TractResult<Option<Arc<Tensor<f32>>>> {
            let fact = model.outlet_fact(inputs[i])?;
            let Some(k) = fact.konst.as_ref() else {
                return Ok(None);
            };
            let k = k.cast_to::<f32>()?;
            let data = k.try_as_plain_ram()?.as_slice::<f32>()?.to_vec();
            Ok(Some(Arc::new(Tensor {
                shape: k.shape().to_vec(),
                data,
            })))
        };
        let weights = match (konst(1)?, konst(2)?, konst(3)?) {
            (Some(w), Some(a), Some(b)) => {
                let n = a.shape.get(1).copied().unwrap_or(0);
                let cell = Cell {
                    w: Arc::unwrap_or_clone(w),
                    a: Arc::unwrap_or_clone(a),
                    b: Arc::unwrap_or_clone(b),
                    hconv: None,
                };
                let packed = PackedCell::new(&cell, n, self.hidden)
                    .map_err(|e| anyhow!("{OP_TYPE} `{prefix}`: {e}"))?;
                Some(Arc::new(packed))
            }
            _ => None,
        };
        let op = AagcLstmOp {
            hidden: self.hidden,
            backward: self.backward,
            with_state: self.with_state,
            outputs: self.outputs,
            weights: weights.clone(),
        };
        let wired: TVec<OutletId> = if weights.is_some() {
            let mut v = tvec![inputs[0]];
            if self.with_state {
                v.extend_from_slice(&inputs[4..6]);
            }
            v
        } else {
            inputs.into()
        };
        model.wire_node(prefix, op, &wired)
    }
}

/// The typed, runnable op: runs [`crate::kernel::aagc_lstm`]. Inputs: `X` (then `W`, `A`, `B`
/// when not taken in as constants), then the initial state when given.
#[derive(Clone, Debug)]
pub struct AagcLstmOp {
    /// H.
    pub hidden: usize,
    /// Runs `t = T−1 … 0`.
    pub backward: bool,
    /// The initial state is an input.
    pub with_state: bool,
    /// Number of outputs (1 to 3).
    pub outputs: usize,
    /// The constant weights, packed, when taken in at wiring time.
    pub weights: Option<Arc<PackedCell>>,
}

impl PartialEq for AagcLstmOp {
    fn eq(&self, o: &Self) -> bool {
        (self.hidden, self.backward, self.with_state, self.outputs)
            == (o.hidden, o.backward, o.with_state, o.outputs)
            && match (&self.weights, &o.weights) {
                (Some(a), Some(b)) => Arc::ptr_eq(a, b) || a == b,
                (None, None) => true,
                _ => false,
            }
    }
}
impl Eq for AagcLstmOp {}

fn plain_f32(t: &tract_onnx::prelude::Tensor) -> TractResult<Vec<f32>> {
    Ok(t.try_as_plain_ram()?.as_slice::<f32>()?.to_vec())
}

fn to_cell(w: &TValue, a: &TValue, b: &TValue) -> TractResult<Cell<f32>> {
    let t = |v: &TValue| -> TractResult<Tensor<f32>> {
        Ok(Tensor {
            shape: v.shape().to_vec(),
            data: plain_f32(v)?,
        })
    };
    Ok(Cell {
        w: t(w)?,
        a: t(a)?,
        b: t(b)?,
        hconv: None,
    })
}

impl Op for AagcLstmOp {
    fn name(&self) -> StaticName {
        OP_TYPE.into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!(
            "H = {}, {}, weights {}",
            self.hidden,
            if self.backward { "backward" } else { "forward" },
            if self.weights.is_some() {
                "constant"
            } else {
                "inputs"
            }
        )])
    }

    op_as_typed_op!();
}

impl EvalOp for AagcLstmOp {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        self.run(&inputs)
    }
}

impl AagcLstmOp {
    /// The op on its run-time inputs (`X`, then `W`, `A`, `B` unless constant, then the state).
    fn run(&self, inputs: &[TValue]) -> TractResult<TVec<TValue>> {
        let x = &inputs[0];
        let (frames, n, h) = match *x.shape() {
            [t, n, h] if h == self.hidden => (t, n, h),
            ref s => bail!(
                "{OP_TYPE}: X has shape {s:?}, expected [T, N, {}]",
                self.hidden
            ),
        };
        let owned;
        let (cell, rest) = match &self.weights {
            Some(c) => (&**c, &inputs[1..]),
            None => {
                let cell = to_cell(&inputs[1], &inputs[2], &inputs[3])?;
                owned = PackedCell::new(&cell, n, h).map_err(|e| anyhow!("{OP_TYPE}: {e}"))?;
                (&owned, &inputs[4..])
            }
        };
        let state = if self.with_state {
            Some((plain_f32(&rest[0])?, plain_f32(&rest[1])?))
        } else {
            None
        };
        let init = state.as_ref().map(|(a, b)| (&a[..], &b[..]));
        let xs = x.try_as_plain_ram()?.as_slice::<f32>()?;
        let run = crate::kernel::aagc_lstm(cell, xs, self.backward, init)
            .map_err(|e| anyhow!("{OP_TYPE}: {e}"))?;
        let mut out = tvec![
            // The kernel's buffer becomes the tensor (no copy).
            tract_onnx::prelude::Tensor::from(tract_ndarray::Array3::from_shape_vec(
                (frames, n, h),
                run.out
            )?)
            .into_tvalue()
        ];
        for v in [&run.h_last, &run.c_last]
            .into_iter()
            .take(self.outputs - 1)
        {
            out.push(tract_onnx::prelude::Tensor::from_shape(&[n, h], v)?.into_tvalue());
        }
        Ok(out)
    }

    /// Can run as one half of an [`AagcLstmPairOp`]: constant weights.
    fn pairable(&self) -> bool {
        self.weights.is_some()
    }

    /// Run-time inputs: `X`, then the state when given (weights are constant).
    fn runtime_inputs(&self) -> usize {
        1 + if self.with_state { 2 } else { 0 }
    }
}

/// The two directions of one bidirectional layer on the same input `X`, run side by side on
/// two threads: what [`pair_directions`] puts in place of two [`AagcLstmOp`]s when a model is
/// loaded with `parallel_directions`. Inputs: the forward op's run-time inputs, then the
/// backward op's; outputs: the forward op's, then the backward op's. Each direction runs the
/// same kernel as alone, so the outputs are bitwise those of the two separate ops.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AagcLstmPairOp {
    /// The forward direction.
    pub fwd: AagcLstmOp,
    /// The backward direction.
    pub bwd: AagcLstmOp,
}

impl Op for AagcLstmPairOp {
    fn name(&self) -> StaticName {
        "AagcLstmPair".into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!(
            "H = {}, forward and backward on two threads",
            self.fwd.hidden
        )])
    }

    op_as_typed_op!();
}

impl EvalOp for AagcLstmPairOp {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let (fi, bi) = inputs.split_at(self.fwd.runtime_inputs());
        let (f, b) = std::thread::scope(|scope| {
            let b = scope.spawn(|| self.bwd.run(bi));
            let f = self.fwd.run(fi);
            let b = b.join().unwrap_or_else(|_| {
                Err(anyhow!(
                    "{OP_TYPE}: the backward direction's thread panicked"
                ))
            });
            (f, b)
        });
        let mut out = f?;
        out.extend(b?);
        Ok(out)
    }
}

impl TypedOp for AagcLstmPairOp {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let (fi, bi) = inputs.split_at(self.fwd.runtime_inputs());
        let mut facts = self.fwd.output_facts(fi)?;
        facts.extend(self.bwd.output_facts(bi)?);
        Ok(facts)
    }
}

/// Replaces every pair of [`AagcLstmOp`]s that read the same `X` in opposite directions, both
/// with constant weights (a bidirectional layer as exported), by one [`AagcLstmPairOp`].
/// Returns how many pairs it made.
///
/// # Errors
/// tract's patching errors (an internal bug).
pub fn pair_directions(model: &mut TypedModel) -> TractResult<usize> {
    let mut pairs = Vec::new();
    for node in model.nodes() {
        let Some(f) = node
            .op_as::<AagcLstmOp>()
            .filter(|o| !o.backward && o.pairable())
        else {
            continue;
        };
        let sibling = model
            .outlet_successors(node.inputs[0])
            .iter()
            .find_map(|inlet| {
                let other = model.node(inlet.node);
                let b = other.op_as::<AagcLstmOp>()?;
                (inlet.slot == 0 && b.backward && b.pairable() && b.hidden == f.hidden)
                    .then_some(other.id)
            });
        if let Some(b) = sibling {
            pairs.push((node.id, b));
        }
    }
    for &(f_id, b_id) in &pairs {
        let (f_node, b_node) = (model.node(f_id), model.node(b_id));
        let op = AagcLstmPairOp {
            fwd: f_node.op_as::<AagcLstmOp>().expect("paired above").clone(),
            bwd: b_node.op_as::<AagcLstmOp>().expect("paired above").clone(),
        };
        let mut patch = TypedModelPatch::default();
        let mut taps = TVec::new();
        for &i in f_node.inputs.iter().chain(&b_node.inputs) {
            taps.push(patch.tap_model(model, i)?);
        }
        let (nf, name) = (op.fwd.outputs, format!("{}.pair", f_node.name));
        let outs = patch.wire_node(name, op, &taps)?;
        for (k, &o) in outs.iter().enumerate() {
            let (id, slot) = if k < nf { (f_id, k) } else { (b_id, k - nf) };
            patch.shunt_outside(model, OutletId::new(id, slot), o)?;
        }
        patch.apply(model)?;
    }
    model.compact()?;
    Ok(pairs.len())
}

/// Stores the constant weights of every `AagcLstm` node of `model` in `precision`
/// ([`PackedCell::to_precision`]); nodes that take their weights as inputs keep f32. Returns
/// the number of nodes changed.
pub fn set_precision(model: &mut TypedModel, precision: Precision) -> usize {
    let mut changed = 0;
    for node in model.nodes_mut() {
        let Some(op) = node.op_as::<AagcLstmOp>() else {
            continue;
        };
        let Some(weights) = &op.weights else {
            continue;
        };
        if weights.precision() == precision {
            continue;
        }
        let op = AagcLstmOp {
            weights: Some(Arc::new(weights.to_precision(precision))),
            ..op.clone()
        };
        node.op = Box::new(op);
        changed += 1;
    }
    changed
}

impl TypedOp for AagcLstmOp {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let x = inputs[0];
        if x.rank() != 3 {
            bail!("{OP_TYPE}: X must be [T, N, H], has rank {}", x.rank());
        }
        let (t, n) = (x.shape[0].clone(), x.shape[1].clone());
        let h = self.hidden.to_dim();
        let mut facts = tvec![f32::fact([t, n.clone(), h.clone()])];
        for _ in 1..self.outputs {
            facts.push(f32::fact([n.clone(), h.clone()]));
        }
        Ok(facts)
    }
}
