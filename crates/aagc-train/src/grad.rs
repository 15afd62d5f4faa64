//! Backward pass through time of the reference network (`aagc_model::reference`), written by
//! hand: gradients of the LLW loss with respect to every parameter tensor and the input `x`.
//!
//! The loss is `L = (1/V) Σ_{b, t < len_b} Σ_n λ_n Σ_f (P − Y)²` with V = Σ_b len_b the number
//! of valid frames (the frame mask is the prefix `t < len_b` of each sequence, [`SeqShape`]);
//! padding frames contribute nothing and get zero gradient. Dropout masks, when given, are the
//! same fixed multipliers as in the forward pass, so the gradient is that of the masked network.
//!
//! Derivation, per cell step (forward quantities from [`StepTrace`], `τ = tanh(c_t)`,
//! `δh = ∂L/∂h_t` = `∂L/∂out_t ⊙ (1 − out_t²)` + the recurrent gradient from the next step the
//! direction visits, `δc` = the cell-state gradient from that step):
//! - `δc ← δc + δh ⊙ o ⊙ (1 − τ²)`; `δc_{t−1} = δc ⊙ f`;
//! - pre-activation gradients `δi = δc g i(1−i)`, `δf = δc c_{t−1} f(1−f)`,
//!   `δg = δc i (1−g²)`, `δo = δh τ o(1−o)`, laid out `[N, 4H]` like `z`;
//! - gate k: `∂b_k += Σ_n δ_k`, `∂A_k += δ_k z_kᵀ`, `δz_k = A_kᵀ δ_k`;
//! - `∂W += xhᵀ δz`, `δxh = δz Wᵀ`; the input part times `m_x` goes to the layer input, the
//!   hidden part times `m_h` is the recurrent gradient of `h_{t−1}`.
//!
//! Each direction is swept in the reverse of the order it ran; a layer's input gradient is the
//! sum over its directions; the AAGC layers are `Z = A (X W) + b` with `∂A = δZ (XW)ᵀ`,
//! `δ(XW) = Aᵀ δZ`, `∂W = Xᵀ δ(XW)`, `∂b = Σ_n δZ`, `δX = δ(XW) Wᵀ`.
//!
//! `g-gru` step ([`ggru_step_backward`], forward in `aagc_model::reference::ggru_step`): the
//! LSTM step above with linear gates (`δz = δpre`, no `∂A_k`) on `[x_t ⊙ m_x, h̃]`, whose
//! `δh̃` goes back through the hidden state's AAGC `h̃ = A_g (hm W_g) + b_g` like any AAGC
//! (`∂A_g`, `∂W_g`, `∂b_g`, `δhm`).
//!
//! `gru` step ([`gru_step_backward`], forward in `aagc_model::reference::gru_step`), with
//! `δh = ∂L/∂h_t` (output path, derivative 1 since the output is `h_t`, plus recurrence):
//! `δn = δh (1 − z)`, `δpre_z = δh (h_{t−1} − n) z(1−z)`, `δh_{t−1} ⊇ δh z` (unmasked state
//! path); `δpre_n = δn (1 − n²)`, `∂A += δpre_n qᵀ`, `δq = Aᵀ δpre_n`, `∂W_hn += (r⊙hm)ᵀ δq`,
//! `δ(r⊙hm) = δq W_hnᵀ`, `δr = δ(r⊙hm) ⊙ hm`, `δhm ⊇ δ(r⊙hm) ⊙ r`, `δpre_r = δr r(1−r)`;
//! `∂W_{r,z} += xhᵀ δpre_{r,z}`, `∂W_xn += xmᵀ δpre_n`, and `δxh` from the same products.
//!
//! Frozen adjacencies (`gcn-lstm`, `flat-lstm`): every `*.A` gradient is set to zero
//! ([`zero_frozen`]), so Adam leaves them unchanged.
//!
//! Loss weights: the LLW weights by default; [`loss_and_grad_weighted`] takes any node weights
//! (the no-LLW ablation uses `UNIFORM_WEIGHTS`, 1.0 on every node).

use aagc_body::graph::{LLW_WEIGHTS, NUM_NODES};
use aagc_model::config::CellKind;
use aagc_model::float::Float;
use aagc_model::params::{Aagc, Cell, Params};
use aagc_model::reference::{Dropout, SeqShape, StepTrace, Trace, check_input, forward_trace};
use aagc_model::{ModelError, Result};

use crate::loss::{check_targets, weighted_loss};

/// The loss and its gradients.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradients<T> {
    /// The LLW loss (mean over valid frames).
    pub loss: T,
    /// `∂L/∂θ` for every parameter tensor, same names and shapes as the parameters.
    pub params: Params<T>,
    /// `∂L/∂x`, `[B, T, N, F_in]` (zero on padding frames).
    pub x: Vec<T>,
}

/// Runs the reference forward (with a trace) and the backward pass: the LLW loss of the
/// prediction against `y [B, T, 15, F_out]` and its gradients.
pub fn loss_and_grad<T: Float>(
    params: &Params<T>,
    x: &[T],
    y: &[T],
    shape: &SeqShape,
    dropout: Option<&Dropout<T>>,
) -> Result<Gradients<T>> {
    loss_and_grad_weighted(params, x, y, shape, dropout, &LLW_WEIGHTS)
}

/// [`loss_and_grad`] with node weights `weights` in place of the LLW weights (e.g.
/// [`crate::loss::UNIFORM_WEIGHTS`] for the no-LLW ablation).
pub fn loss_and_grad_weighted<T: Float>(
    params: &Params<T>,
    x: &[T],
    y: &[T],
    shape: &SeqShape,
    dropout: Option<&Dropout<T>>,
    weights: &[f64; NUM_NODES],
) -> Result<Gradients<T>> {
    refuse_pipeline(params)?;
    let trace = forward_trace(params, x, shape, dropout)?;
    backward_weighted(params, x, &trace, y, dropout, weights)
}

/// Refuses a TransPose-style pipeline, whose loss is the chain's ([`crate::tp`]): these
/// functions are one network's.
pub(crate) fn refuse_pipeline<T: Float>(params: &Params<T>) -> Result<()> {
    if params.is_tp() {
        return Err(ModelError::input(
            "params",
            "a transpose pipeline: its loss and gradients are aagc_train::tp's",
        ));
    }
    Ok(())
}

/// Checks that `∂L/∂pred` has as many values as the prediction (`dpred`, `pred` lengths).
pub(crate) fn check_dpred(dpred: usize, pred: usize) -> Result<()> {
    if dpred != pred {
        return Err(ModelError::input(
            "dpred",
            format!("{dpred} values, the prediction has {pred}"),
        ));
    }
    Ok(())
}

/// Sets the gradient of every `*.A` tensor to zero if the cell kind of `grad` freezes its
/// adjacencies (`gcn-lstm`, `flat-lstm`); otherwise does nothing.
pub fn zero_frozen<T: Float>(grad: &mut Params<T>) {
    if !grad.cell.frozen_adjacency() {
        return;
    }
    for (name, t) in grad.tensors_mut() {
        if name.ends_with(".A") {
            t.data.fill(T::ZERO);
        }
    }
}

/// The LLW loss and `∂L/∂pred` (`[B, T, 15, F]`, zero on padding frames).
pub fn llw_loss_grad<T: Float>(pred: &[T], y: &[T], shape: &SeqShape) -> Result<(T, Vec<T>)> {
    weighted_loss_grad(pred, y, shape, &LLW_WEIGHTS)
}

/// The weighted loss ([`crate::loss::weighted_loss`], node weights `weights`) and
/// `∂L/∂pred` (`[B, T, 15, F]`, zero on padding frames).
pub fn weighted_loss_grad<T: Float>(
    pred: &[T],
    y: &[T],
    shape: &SeqShape,
    weights: &[f64; NUM_NODES],
) -> Result<(T, Vec<T>)> {
    let per_frame = check_targets(pred, y, shape)?;
    let loss = weighted_loss(pred, y, shape, weights)?;
    let f = per_frame / NUM_NODES;
    let scale = T::from_f64(2.0 / shape.valid_frames() as f64);
    let mut d = vec![T::ZERO; pred.len()];
    for b in 0..shape.batch {
        for t in 0..shape.lengths[b] {
            let o = (b * shape.frames + t) * per_frame;
            for n in 0..NUM_NODES {
                let w = scale * T::from_f64(weights[n]);
                for k in 0..f {
                    let i = o + n * f + k;
                    d[i] = w * (pred[i] - y[i]);
                }
            }
        }
    }
    Ok((loss, d))
}

/// Backward of the AAGC kernel `Z = A (X W) + b` on one frame; accumulates into `ga`, `gw`,
/// `gb` and, if given, `dx`.
///
/// # Shapes
/// `a [N, N]`, `w [F_in, F_out]`, `x [N, F_in]`, `xw [N, F_out]` (= `X W` from the forward),
/// `dz [N, F_out]`; `ga [N, N]`, `gw [F_in, F_out]`, `gb [F_out]`, `dx [N, F_in]`.
pub fn aagc_backward<T: Float>(
    a: &[T],
    w: &[T],
    x: &[T],
    xw: &[T],
    dz: &[T],
    n: usize,
    f_in: usize,
    f_out: usize,
    ga: &mut [T],
    gw: &mut [T],
    gb: &mut [T],
    dx: Option<&mut [T]>,
) {
    let mut dxw = vec![T::ZERO; n * f_out];
    for r in 0..n {
        for o in 0..f_out {
            let g = dz[r * f_out + o];
            gb[o] += g;
            for m in 0..n {
                ga[r * n + m] += g * xw[m * f_out + o];
                dxw[m * f_out + o] += a[r * n + m] * g;
            }
        }
    }
    for m in 0..n {
        for i in 0..f_in {
            for o in 0..f_out {
                gw[i * f_out + o] += x[m * f_in + i] * dxw[m * f_out + o];
            }
        }
    }
    if let Some(dx) = dx {
        for m in 0..n {
            for i in 0..f_in {
                let mut s = T::ZERO;
                for o in 0..f_out {
                    s += dxw[m * f_out + o] * w[i * f_out + o];
                }
                dx[m * f_in + i] += s;
            }
        }
    }
}

/// Backward of one cell step ([`aagc_model::reference::cell_step`]); accumulates the cell's
/// parameter gradients into `grad`.
///
/// # Shapes
/// `st` the step's trace, `dh [N, H]` = `∂L/∂h_t` (output path and recurrence combined),
/// `dc [N, H]` = `∂L/∂c_t` from the next step the direction visits. Returns
/// (`∂L/∂xh [N, In + H]` w.r.t. the *masked* `[x_t, h_{t−1}]`, `∂L/∂c_{t−1} [N, H]`).
pub fn cell_step_backward<T: Float>(
    cell: &Cell<T>,
    st: &StepTrace<T>,
    dh: &[T],
    dc: &[T],
    n: usize,
    h: usize,
    grad: &mut Cell<T>,
) -> (Vec<T>, Vec<T>) {
    lstm_step_backward(cell, true, st, dh, dc, n, h, grad)
}

/// Backward of one `g-gru` step ([`aagc_model::reference::ggru_step`]); accumulates the
/// cell's parameter gradients (`A`, `W`, `b`, `Wg`, `bg`) into `grad`. Shapes and returns as
/// [`cell_step_backward`]: `∂L/∂xh` is w.r.t. the masked `[x_t, h_{t−1}]`.
///
/// # Panics
/// If `cell` or `grad` has no `hconv` (not a `g-gru` cell).
pub fn ggru_step_backward<T: Float>(
    cell: &Cell<T>,
    st: &StepTrace<T>,
    dh: &[T],
    dc: &[T],
    n: usize,
    h: usize,
    grad: &mut Cell<T>,
) -> (Vec<T>, Vec<T>) {
    let (mut dxh, dc_prev) = lstm_step_backward(cell, false, st, dh, dc, n, h, grad);
    let k_in = st.xh.len() / n;
    let fin = k_in - h;
    let mut dht = vec![T::ZERO; n * h];
    for m in 0..n {
        dht[m * h..(m + 1) * h].copy_from_slice(&dxh[m * k_in + fin..(m + 1) * k_in]);
    }
    let g = cell.hconv.as_ref().expect("a g-gru cell has Wg and bg");
    let Cell { a: ga, hconv, .. } = grad;
    let gg = hconv.as_mut().expect("a g-gru gradient has Wg and bg");
    let mut dhm = vec![T::ZERO; n * h];
    aagc_backward(
        &cell.a.data[..n * n],
        &g.w.data,
        &st.rh,
        &st.q,
        &dht,
        n,
        h,
        h,
        &mut ga.data[..n * n],
        &mut gg.w.data,
        &mut gg.b.data,
        Some(&mut dhm),
    );
    for m in 0..n {
        dxh[m * k_in + fin..(m + 1) * k_in].copy_from_slice(&dhm[m * h..(m + 1) * h]);
    }
    (dxh, dc_prev)
}

/// The LSTM step backward of [`cell_step_backward`]; `mixed = false`: linear gates (no `A`,
/// `δz = δpre`, `grad.a` untouched).
fn lstm_step_backward<T: Float>(
    cell: &Cell<T>,
    mixed: bool,
    st: &StepTrace<T>,
    dh: &[T],
    dc: &[T],
    n: usize,
    h: usize,
    grad: &mut Cell<T>,
) -> (Vec<T>, Vec<T>) {
    let g4 = 4 * h;
    let k_in = st.xh.len() / n;
    let mut dpre = vec![T::ZERO; n * g4];
    let mut dc_prev = vec![T::ZERO; n * h];
    for r in 0..n {
        for j in 0..h {
            let q = r * h + j;
            let i_g = st.gates[r * g4 + j];
            let f_g = st.gates[r * g4 + h + j];
            let g_g = st.gates[r * g4 + 2 * h + j];
            let o_g = st.gates[r * g4 + 3 * h + j];
            let tau = st.c[q].tanh();
            let dct = dc[q] + dh[q] * o_g * (T::ONE - tau * tau);
            dpre[r * g4 + j] = dct * g_g * i_g * (T::ONE - i_g);
            dpre[r * g4 + h + j] = dct * st.c_prev[q] * f_g * (T::ONE - f_g);
            dpre[r * g4 + 2 * h + j] = dct * i_g * (T::ONE - g_g * g_g);
            dpre[r * g4 + 3 * h + j] = dh[q] * tau * o_g * (T::ONE - o_g);
            dc_prev[q] = dct * f_g;
        }
    }
    let mut dz = vec![T::ZERO; n * g4];
    for k in 0..4 {
        for r in 0..n {
            for j in 0..h {
                let col = k * h + j;
                let g = dpre[r * g4 + col];
                grad.b.data[col] += g;
                if mixed {
                    let row = k * n * n + r * n;
                    for m in 0..n {
                        grad.a.data[row + m] += g * st.z[m * g4 + col];
                        dz[m * g4 + col] += cell.a.data[row + m] * g;
                    }
                } else {
                    dz[r * g4 + col] += g;
                }
            }
        }
    }
    let w = &cell.w.data;
    let mut dxh = vec![T::ZERO; n * k_in];
    for m in 0..n {
        for row in 0..k_in {
            let xv = st.xh[m * k_in + row];
            let mut s = T::ZERO;
            for col in 0..g4 {
                let g = dz[m * g4 + col];
                grad.w.data[row * g4 + col] += xv * g;
                s += g * w[row * g4 + col];
            }
            dxh[m * k_in + row] = s;
        }
    }
    (dxh, dc_prev)
}

/// Backward of one `g-gru` step ([`aagc_model::reference::gru_step`]); accumulates the cell's
/// parameter gradients into `grad`.
///
/// # Shapes
/// `st` the step's trace, `dh [N, H]` = `∂L/∂h_t` (output path and recurrence combined).
/// Returns (`∂L/∂xh [N, In + H]` w.r.t. the *masked* `[x_t, h_{t−1}]`, `∂L/∂h_{t−1} [N, H]`
/// through the unmasked state path `z ⊙ h_{t−1}` only).
pub fn gru_step_backward<T: Float>(
    cell: &Cell<T>,
    st: &StepTrace<T>,
    dh: &[T],
    n: usize,
    h: usize,
    grad: &mut Cell<T>,
) -> (Vec<T>, Vec<T>) {
    let g3 = 3 * h;
    let k_in = st.xh.len() / n;
    let fin = k_in - h;
    let w = &cell.w.data;
    let a = &cell.a.data[..n * n];
    let mut dpre = vec![T::ZERO; n * g3];
    let mut dh_prev = vec![T::ZERO; n * h];
    for r in 0..n {
        for j in 0..h {
            let q = r * h + j;
            let zg = st.gates[r * g3 + h + j];
            let nv = st.gates[r * g3 + 2 * h + j];
            let d = dh[q];
            dpre[r * g3 + 2 * h + j] = d * (T::ONE - zg) * (T::ONE - nv * nv);
            dpre[r * g3 + h + j] = d * (st.h_prev[q] - nv) * zg * (T::ONE - zg);
            dh_prev[q] = d * zg;
        }
    }
    // Candidate: pre_n = xn + A q + b_n.
    let ga = &mut grad.a.data[..n * n];
    let mut dq = vec![T::ZERO; n * h];
    for r in 0..n {
        for j in 0..h {
            let g = dpre[r * g3 + 2 * h + j];
            for m in 0..n {
                ga[r * n + m] += g * st.q[m * h + j];
                dq[m * h + j] += a[r * n + m] * g;
            }
        }
    }
    // q = rh W_hn.
    let mut drh = vec![T::ZERO; n * h];
    for m in 0..n {
        for i in 0..h {
            let rv = st.rh[m * h + i];
            let mut s = T::ZERO;
            for j in 0..h {
                let row = (fin + i) * g3 + 2 * h + j;
                grad.w.data[row] += rv * dq[m * h + j];
                s += dq[m * h + j] * w[row];
            }
            drh[m * h + i] = s;
        }
    }
    // rh = r ⊙ hm.
    let mut dxh = vec![T::ZERO; n * k_in];
    for m in 0..n {
        for j in 0..h {
            let rg = st.gates[m * g3 + j];
            let hm = st.xh[m * k_in + fin + j];
            dpre[m * g3 + j] = drh[m * h + j] * hm * rg * (T::ONE - rg);
            dxh[m * k_in + fin + j] += drh[m * h + j] * rg;
        }
    }
    for m in 0..n {
        for col in 0..g3 {
            grad.b.data[col] += dpre[m * g3 + col];
        }
    }
    // z = xh W (r, z blocks over all rows; the n block over the input rows).
    for m in 0..n {
        for row in 0..k_in {
            let xv = st.xh[m * k_in + row];
            let cols = if row < fin { g3 } else { 2 * h };
            let mut s = T::ZERO;
            for col in 0..cols {
                let g = dpre[m * g3 + col];
                grad.w.data[row * g3 + col] += xv * g;
                s += g * w[row * g3 + col];
            }
            dxh[m * k_in + row] += s;
        }
    }
    (dxh, dh_prev)
}

/// The backward pass through time from a forward [`Trace`] of `params` on `x`: the LLW loss
/// against `y` and all gradients. `dropout` must be the masks the trace was made with.
pub fn backward<T: Float>(
    params: &Params<T>,
    x: &[T],
    trace: &Trace<T>,
    y: &[T],
    dropout: Option<&Dropout<T>>,
) -> Result<Gradients<T>> {
    backward_weighted(params, x, trace, y, dropout, &LLW_WEIGHTS)
}

/// [`backward`] with node weights `weights` in place of the LLW weights.
pub fn backward_weighted<T: Float>(
    params: &Params<T>,
    x: &[T],
    trace: &Trace<T>,
    y: &[T],
    dropout: Option<&Dropout<T>>,
    weights: &[f64; NUM_NODES],
) -> Result<Gradients<T>> {
    let (loss, dpred) = weighted_loss_grad(&trace.pred, y, &trace.shape, weights)?;
    let mut g = backward_from(params, x, trace, &dpred, dropout)?;
    g.loss = loss;
    Ok(g)
}

/// The backward pass from `∂L/∂pred` (`[B, T, N, F_out]`, like the trace's prediction): every
/// parameter gradient and `∂L/∂x`; the returned `loss` is zero (the caller's loss made
/// `dpred`). What the TransPose-style chain runs per stage ([`crate::tp`]).
pub fn backward_from<T: Float>(
    params: &Params<T>,
    x: &[T],
    trace: &Trace<T>,
    dpred: &[T],
    dropout: Option<&Dropout<T>>,
) -> Result<Gradients<T>> {
    let dims = params.dims()?;
    check_dpred(dpred.len(), trace.pred.len())?;
    if dims != trace.dims {
        return Err(ModelError::input(
            "trace",
            format!("made for {:?}, the parameters are {dims:?}", trace.dims),
        ));
    }
    let shape = &trace.shape;
    check_input(&dims, shape, x, dropout)?;
    let (n, fin, h, fout) = (dims.nodes, dims.input, dims.hidden, dims.output);
    let (bsz, frames) = (shape.batch, shape.frames);
    let gru = params.cell == CellKind::Gru;
    let mut grad = params.zeros_like();
    let frame = |b: usize, t: usize| b * frames + t;
    let nh = n * h;

    // Output AAGC.
    let mut dseq = vec![T::ZERO; bsz * frames * nh];
    {
        let last = trace.seqs.last().expect("trace has the input sequence");
        let Aagc { a, w, b } = &mut grad.out;
        for bi in 0..bsz {
            for t in 0..shape.lengths[bi] {
                let f = frame(bi, t);
                aagc_backward(
                    &params.out.a.data,
                    &params.out.w.data,
                    &last[f * nh..(f + 1) * nh],
                    &trace.out_xw[f * n * fout..(f + 1) * n * fout],
                    &dpred[f * n * fout..(f + 1) * n * fout],
                    n,
                    h,
                    fout,
                    &mut a.data,
                    &mut w.data,
                    &mut b.data,
                    Some(&mut dseq[f * nh..(f + 1) * nh]),
                );
            }
        }
    }

    // LSTM layers, last to first.
    for l in (0..dims.layers).rev() {
        let mut dinput = vec![T::ZERO; bsz * frames * nh];
        let layer = &params.layers[l];
        let cells: Vec<&Cell<T>> = layer.cells().collect();
        let glayer = &mut grad.layers[l];
        let mut gcells: Vec<&mut Cell<T>> = std::iter::once(&mut glayer.fwd)
            .chain(glayer.bwd.as_mut())
            .collect();
        for (d, cell) in cells.iter().enumerate() {
            let gcell = &mut *gcells[d];
            let masks = dropout.map(|dr| &dr.cells[l][d]);
            let steps = &trace.steps[l][d];
            for bi in 0..bsz {
                let mut dh_next = vec![T::ZERO; nh];
                let mut dc_next = vec![T::ZERO; nh];
                for t in shape.order(bi, d == 1).into_iter().rev() {
                    let f = frame(bi, t);
                    let st = &steps[f];
                    let mut dh = dh_next;
                    for q in 0..nh {
                        let o = st.out[q];
                        let dout = if gru { T::ONE } else { T::ONE - o * o };
                        dh[q] += dseq[f * nh + q] * dout;
                    }
                    let (dxh, dc_prev, mut next) = if gru {
                        let (dxh, direct) = gru_step_backward(cell, st, &dh, n, h, gcell);
                        (dxh, Vec::new(), direct)
                    } else {
                        let step_backward = if params.cell == CellKind::GGru {
                            ggru_step_backward
                        } else {
                            cell_step_backward
                        };
                        let (dxh, dc_prev) = step_backward(cell, st, &dh, &dc_next, n, h, gcell);
                        (dxh, dc_prev, vec![T::ZERO; nh])
                    };
                    for m in 0..n {
                        for j in 0..h {
                            let (mx, mh) = match masks {
                                Some(cm) => (
                                    cm.x.slice(bi, t, frames, nh)[m * h + j],
                                    cm.h.slice(bi, t, frames, nh)[m * h + j],
                                ),
                                None => (T::ONE, T::ONE),
                            };
                            dinput[f * nh + m * h + j] += dxh[m * 2 * h + j] * mx;
                            next[m * h + j] += dxh[m * 2 * h + h + j] * mh;
                        }
                    }
                    dh_next = next;
                    dc_next = dc_prev;
                }
            }
        }
        dseq = dinput;
    }

    // Input AAGC.
    let mut dx = vec![T::ZERO; x.len()];
    {
        let Aagc { a, w, b } = &mut grad.inp;
        for bi in 0..bsz {
            for t in 0..shape.lengths[bi] {
                let f = frame(bi, t);
                aagc_backward(
                    &params.inp.a.data,
                    &params.inp.w.data,
                    &x[f * n * fin..(f + 1) * n * fin],
                    &trace.inp_xw[f * nh..(f + 1) * nh],
                    &dseq[f * nh..(f + 1) * nh],
                    n,
                    fin,
                    h,
                    &mut a.data,
                    &mut w.data,
                    &mut b.data,
                    Some(&mut dx[f * n * fin..(f + 1) * n * fin]),
                );
            }
        }
    }
    zero_frozen(&mut grad);
    Ok(Gradients {
        loss: T::ZERO,
        params: grad,
        x: dx,
    })
}

/// Test helper shared by the reference and fast backward tests: the golden case in the shape
/// those tests use (from `aagc_model::golden`).
#[cfg(test)]
pub(crate) mod golden {
    use super::Gradients;
    use aagc_model::Params;
    use aagc_model::reference::SeqShape;

    /// The golden network, its input, target and expected loss and gradients.
    pub(crate) struct Golden {
        pub params: Params<f64>,
        pub x: Vec<f64>,
        pub y: Vec<f64>,
        pub shape: SeqShape,
        pub want: Gradients<f64>,
    }

    /// The golden case (committed in `aagc-model`).
    pub(crate) fn load() -> Golden {
        let g = aagc_model::golden::load();
        Golden {
            params: g.params,
            x: g.x,
            y: g.y,
            shape: g.shape,
            want: Gradients {
                loss: g.loss,
                params: g.grads,
                x: g.grad_x,
            },
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::loss::{UNIFORM_WEIGHTS, llw_loss};
    use aagc_model::ModelConfig;
    use aagc_model::reference::forward;
    use aagc_testkit::max_rel;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Golden gradients (independent float64 JAX) vs ours, relative to each tensor's largest
    /// golden magnitude.
    const GOLDEN_GRAD_REL_TOL: f64 = 1e-8;
    /// f32 backward vs f64 golden gradients, same measure (f32 rounding over ~100 ops deep).
    const F32_GRAD_REL_TOL: f64 = 1e-4;
    /// Finite differences vs analytic gradient, per entry:
    /// `|g − fd| / max(|g|, |fd|, FD_FLOOR)`.
    pub(crate) const FD_REL_TOL: f64 = 1e-6;
    /// Gradient magnitude below which the FD comparison becomes absolute (`FD_REL_TOL ·
    /// FD_FLOOR` = 1e-10). The FD noise floor is the forward's rounding, ~ ε·|L|·(≈2)/h ≈ 1e-12
    /// at |L| ≈ 30, h = 1e-2 (measured: at h = 1e-3 an entry of 7e-6 was off by 1.4e-11).
    const FD_FLOOR: f64 = 1e-4;
    /// FD step of the 6th-order central stencil (truncation O(h⁶) ≈ 1e-12 here; measured max
    /// rel err vs h: 2e-2 → 1.9e-6, 1e-2 → 7.9e-7, 5e-3 → 3.6e-6, 2e-3 → 8.9e-6 with a 1e-6
    /// floor, the small-h end dominated by rounding).
    const FD_STEP: f64 = 1e-2;
    /// Tensors with at most this many entries are checked in full; larger ones on
    /// FD_SUBSET random entries.
    const FD_FULL_MAX: usize = 128;
    /// Random entries checked per large tensor (≥ 50 by the brief).
    const FD_SUBSET: usize = 64;
    /// Parameters of the FD test are uniform in ±this.
    pub(crate) const FD_PARAM_RANGE: f64 = 0.4;
    /// Sums over a handful of frames of values of order 1–100: a few ulps of the largest term.
    const SUM_TOL: f64 = 1e-12;

    #[test]
    fn golden_gradients() {
        let golden::Golden {
            params,
            x,
            y,
            shape,
            want,
        } = golden::load();
        let (loss, grad_x, want) = (vec![want.loss], want.x, want.params);
        let g = loss_and_grad(&params, &x, &y, &shape, None).unwrap();
        assert!((g.loss - loss[0]).abs() < GOLDEN_GRAD_REL_TOL * loss[0].abs());
        let g32 = loss_and_grad(
            &params.cast::<f32>(),
            &x.iter().map(|v| *v as f32).collect::<Vec<_>>(),
            &y.iter().map(|v| *v as f32).collect::<Vec<_>>(),
            &shape,
            None,
        )
        .unwrap();
        let g32p = g32.params.cast::<f64>();
        let mut worst: f64 = 0.0;
        let mut worst32: f64 = 0.0;
        for ((name, ours), ((_, theirs), (_, o32))) in g
            .params
            .tensors()
            .into_iter()
            .zip(want.tensors().into_iter().zip(g32p.tensors()))
        {
            let e = max_rel(&ours.data, &theirs.data);
            let e32 = max_rel(&o32.data, &theirs.data);
            println!("grad.{name}: rel err f64 {e:.2e}, f32 {e32:.2e}");
            assert!(e < GOLDEN_GRAD_REL_TOL, "grad.{name}: {e}");
            assert!(e32 < F32_GRAD_REL_TOL, "grad.{name} f32: {e32}");
            worst = worst.max(e);
            worst32 = worst32.max(e32);
        }
        let ex = max_rel(&g.x, &grad_x);
        let g32x: Vec<f64> = g32.x.iter().map(|v| *v as f64).collect();
        let ex32 = max_rel(&g32x, &grad_x);
        println!("grad_x: rel err f64 {ex:.2e}, f32 {ex32:.2e}");
        println!(
            "golden gradients: worst rel err f64 {:.2e}, f32 {:.2e}",
            worst.max(ex),
            worst32.max(ex32)
        );
        assert!(ex < GOLDEN_GRAD_REL_TOL, "grad_x: {ex}");
        assert!(ex32 < F32_GRAD_REL_TOL, "grad_x f32: {ex32}");
    }

    /// The entries of a tensor of `len` values to check: all, or FD_SUBSET random ones.
    pub(crate) fn entries(len: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
        if len <= FD_FULL_MAX {
            (0..len).collect()
        } else {
            rand::seq::index::sample(rng, len, FD_SUBSET).into_vec()
        }
    }

    /// 6th-order central difference of `f` at `v`:
    /// `(f₃ − 9f₂ + 45f₁ − 45f₋₁ + 9f₋₂ − f₋₃) / 60h`, `f_k = f(v + k h)`, h = FD_STEP.
    pub(crate) fn fd(mut f: impl FnMut(f64) -> f64, v: f64) -> f64 {
        let h = FD_STEP;
        let mut at = |k: f64| f(v + k * h);
        (at(3.0) - 9.0 * at(2.0) + 45.0 * at(1.0) - 45.0 * at(-1.0) + 9.0 * at(-2.0) - at(-3.0))
            / (60.0 * h)
    }

    pub(crate) fn rel_err(g: f64, n: f64) -> f64 {
        (g - n).abs() / g.abs().max(n.abs()).max(FD_FLOOR)
    }

    #[derive(Clone, Copy, Debug)]
    enum Drop {
        None,
        PerStep,
        Shared,
    }

    /// Central finite differences in f64 on H = 4, T = 6, B = 2, lengths 6 and 4, random
    /// parameters, inputs and targets: every parameter tensor (all entries of tensors up to
    /// FD_FULL_MAX values, FD_SUBSET random ones of larger tensors) and the input (FD_SUBSET
    /// random entries plus two padding entries, whose gradient must be exactly zero).
    fn finite_differences(bidirectional: bool, drop: Drop, seed: u64) {
        let config = ModelConfig {
            bidirectional,
            ..ModelConfig::with_hidden("fd", 4)
        };
        finite_differences_of(config, drop, seed, false);
    }

    /// A plain uniform loss, written independently of the code under test: the mean over valid
    /// frames of the sum of squared errors (weight 1 on every node and feature).
    fn uniform_loss(pred: &[f64], y: &[f64], shape: &SeqShape) -> f64 {
        let per = pred.len() / (shape.batch * shape.frames);
        let mut total = 0.0;
        for b in 0..shape.batch {
            for t in 0..shape.lengths[b] {
                let o = (b * shape.frames + t) * per;
                total += (o..o + per).map(|i| (pred[i] - y[i]).powi(2)).sum::<f64>();
            }
        }
        total / shape.valid_frames() as f64
    }

    /// The FD check of [`finite_differences`] for any configuration (`config.cell` any kind).
    /// Frozen `*.A` tensors (gcn-lstm, flat-lstm) must have an exactly zero gradient and are
    /// not finite-differenced. `uniform`: the no-LLW loss (weight 1.0 on every node), analytic
    /// gradient from [`loss_and_grad_weighted`], FD of [`uniform_loss`].
    fn finite_differences_of(config: ModelConfig, drop: Drop, seed: u64, uniform: bool) {
        let bidirectional = config.bidirectional;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Fully random parameters (not the init, whose A rows sum to 14 and make the loss
        // ~1e3): gates away from saturation.
        let params = Params::<f64>::zeros(&config)
            .unwrap()
            .map(|_| rng.random_range(-FD_PARAM_RANGE..FD_PARAM_RANGE));
        let shape = SeqShape::padded(6, vec![6, 4]).unwrap();
        let x: Vec<f64> = (0..2 * 6 * 15 * 12)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let y: Vec<f64> = (0..2 * 6 * 15 * 9)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let dims = params.dims().unwrap();
        let dropout = match drop {
            Drop::None => None,
            Drop::PerStep => Some(Dropout::sample(&mut rng, &dims, &shape, 0.2, 0.3, true)),
            Drop::Shared => Some(Dropout::sample(&mut rng, &dims, &shape, 0.2, 0.3, false)),
        };
        let dr = dropout.as_ref();
        let g = if uniform {
            loss_and_grad_weighted(&params, &x, &y, &shape, dr, &UNIFORM_WEIGHTS).unwrap()
        } else {
            loss_and_grad(&params, &x, &y, &shape, dr).unwrap()
        };
        let loss_at = |p: &Params<f64>, x: &[f64]| {
            let pred = forward(p, x, &shape, dr).unwrap();
            if uniform {
                uniform_loss(&pred, &y, &shape)
            } else {
                llw_loss(&pred, &y, &shape).unwrap()
            }
        };
        if uniform {
            let pred = forward(&params, &x, &shape, dr).unwrap();
            assert!((g.loss - uniform_loss(&pred, &y, &shape)).abs() < SUM_TOL * g.loss);
        }
        let frozen = config.cell.frozen_adjacency();
        let mut worst: f64 = 0.0;
        let mut checked = 0;
        let mut floored = 0;
        let names: Vec<String> = params.tensors().into_iter().map(|(n, _)| n).collect();
        for name in &names {
            let len = params.get(name).unwrap().len();
            if frozen && name.ends_with(".A") {
                let ga = &g.params.get(name).unwrap().data;
                assert!(ga.iter().all(|v| *v == 0.0), "frozen {name} has a gradient");
                continue;
            }
            for i in entries(len, &mut rng) {
                let v = params.get(name).unwrap().data[i];
                let mut p = params.clone();
                let num = fd(
                    |val| {
                        p.get_mut(name).unwrap().data[i] = val;
                        loss_at(&p, &x)
                    },
                    v,
                );
                let an = g.params.get(name).unwrap().data[i];
                let e = rel_err(an, num);
                assert!(
                    e < FD_REL_TOL,
                    "{name}[{i}]: analytic {an:e}, fd {num:e}, rel {e:e}"
                );
                worst = worst.max(e);
                checked += 1;
                floored += usize::from(an.abs().max(num.abs()) < FD_FLOOR);
            }
        }
        let mut worst_x: f64 = 0.0;
        let mut idx = entries(x.len(), &mut rng);
        idx.extend([x.len() - 1, x.len() - 2 * 15 * 12]); // padding frames 5 and 4 of sequence 1
        for &i in &idx {
            let mut xx = x.clone();
            let num = fd(
                |val| {
                    xx[i] = val;
                    loss_at(&params, &xx)
                },
                x[i],
            );
            let e = rel_err(g.x[i], num);
            assert!(
                e < FD_REL_TOL,
                "x[{i}]: analytic {:e}, fd {num:e}, rel {e:e}",
                g.x[i]
            );
            worst_x = worst_x.max(e);
        }
        assert_eq!(g.x[x.len() - 1], 0.0);
        assert_eq!(g.x[x.len() - 2 * 15 * 12], 0.0);
        println!(
            "FD cell={} bidirectional={bidirectional} dropout={drop:?} uniform={uniform}: loss \
             {:.4}, {checked} parameter \
             entries ({floored} below the floor) max rel err {worst:.2e}, {} input entries max \
             rel err {worst_x:.2e}",
            config.cell,
            g.loss,
            idx.len()
        );
    }

    #[test]
    fn finite_differences_bidirectional() {
        finite_differences(true, Drop::None, 100);
    }

    #[test]
    fn finite_differences_bidirectional_dropout_per_frame() {
        finite_differences(true, Drop::PerStep, 101);
    }

    #[test]
    fn finite_differences_bidirectional_dropout_shared() {
        finite_differences(true, Drop::Shared, 102);
    }

    #[test]
    fn finite_differences_causal() {
        finite_differences(false, Drop::None, 103);
    }

    #[test]
    fn finite_differences_causal_dropout_per_frame() {
        finite_differences(false, Drop::PerStep, 104);
    }

    /// A tiny configuration of each baseline kind (H = 4; flat-lstm: H = 5, one node of
    /// 180 → 135 features).
    fn tiny(kind: CellKind, bidirectional: bool) -> ModelConfig {
        let mut c = ModelConfig {
            bidirectional,
            cell: kind,
            ..ModelConfig::with_hidden("fd", 4)
        };
        if kind == CellKind::FlatLstm {
            c.nodes = 1;
            c.input_features = 180;
            c.output_features = 135;
            c.hidden = 5;
        }
        c
    }

    /// FD gradients of every baseline kind, with padding and both dropout forms.
    #[test]
    fn finite_differences_baselines() {
        let cases = [
            (CellKind::GcnLstm, true, Drop::PerStep, 110),
            (CellKind::GcnLstm, false, Drop::None, 111),
            (CellKind::FlatLstm, true, Drop::Shared, 112),
            (CellKind::FlatLstm, true, Drop::None, 113),
            (CellKind::Gru, true, Drop::None, 114),
            (CellKind::Gru, true, Drop::PerStep, 115),
            (CellKind::Gru, false, Drop::Shared, 116),
            (CellKind::GGru, true, Drop::None, 117),
            (CellKind::GGru, true, Drop::PerStep, 118),
            (CellKind::GGru, false, Drop::Shared, 119),
        ];
        for (kind, bi, drop, seed) in cases {
            finite_differences_of(tiny(kind, bi), drop, seed, false);
        }
    }

    /// The no-LLW loss (weight 1.0 on every node) and its gradient against finite differences
    /// of an independently written uniform loss.
    #[test]
    fn finite_differences_uniform_loss() {
        finite_differences_of(ModelConfig::with_hidden("fd", 4), Drop::PerStep, 120, true);
        finite_differences_of(tiny(CellKind::Gru, true), Drop::None, 121, true);
    }

    /// The uniform loss really differs from LLW (so the two tests above test different things),
    /// and equals LLW when every prediction error sits on a weight-1 node.
    #[test]
    fn uniform_and_llw_losses_differ_where_weights_do() {
        let shape = SeqShape::full(1, 1);
        let y = vec![0.0; 135];
        let mut pred = vec![0.0; 135];
        pred[2 * 9] = 1.0; // node 2 (torso, λ = 0.25)
        let llw = weighted_loss_grad(&pred, &y, &shape, &LLW_WEIGHTS)
            .unwrap()
            .0;
        let uni = weighted_loss_grad(&pred, &y, &shape, &UNIFORM_WEIGHTS)
            .unwrap()
            .0;
        assert_eq!((llw, uni), (0.25, 1.0));
        let mut leg = vec![0.0; 135];
        leg[0] = 1.0; // node 0 (leg, λ = 1)
        assert_eq!(
            weighted_loss_grad(&leg, &y, &shape, &LLW_WEIGHTS).unwrap(),
            weighted_loss_grad(&leg, &y, &shape, &UNIFORM_WEIGHTS).unwrap()
        );
    }

    /// Padding: the gradient of a padded batch equals the gradients of each sequence alone,
    /// combined with the frame weights `len_b / Σ len`.
    #[test]
    fn padded_gradient_is_the_frame_weighted_mean_of_truncated_ones() {
        let config = ModelConfig::with_hidden("pad", 3);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let params = Params::<f64>::init(&config, 4)
            .unwrap()
            .map(|v| v + rng.random_range(-0.2..0.2));
        let (fx, fy) = (15 * 12, 15 * 9);
        let x: Vec<f64> = (0..2 * 5 * fx)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let y: Vec<f64> = (0..2 * 5 * fy)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let shape = SeqShape::padded(5, vec![5, 2]).unwrap();
        let g = loss_and_grad(&params, &x, &y, &shape, None).unwrap();
        let g0 = loss_and_grad(
            &params,
            &x[..5 * fx],
            &y[..5 * fy],
            &SeqShape::full(1, 5),
            None,
        )
        .unwrap();
        let g1 = loss_and_grad(
            &params,
            &x[5 * fx..7 * fx],
            &y[5 * fy..7 * fy],
            &SeqShape::full(1, 2),
            None,
        )
        .unwrap();
        let (w0, w1) = (5.0 / 7.0, 2.0 / 7.0);
        assert!((g.loss - (w0 * g0.loss + w1 * g1.loss)).abs() < SUM_TOL * g.loss);
        for (((name, a), (_, b0)), (_, b1)) in g
            .params
            .tensors()
            .into_iter()
            .zip(g0.params.tensors())
            .zip(g1.params.tensors())
        {
            for i in 0..a.len() {
                let want = w0 * b0.data[i] + w1 * b1.data[i];
                let scale = b0.data[i].abs() + b1.data[i].abs() + 1.0;
                assert!((a.data[i] - want).abs() < SUM_TOL * scale, "{name}[{i}]");
            }
        }
        for i in 0..2 * fx {
            assert!((g.x[5 * fx + i] - w1 * g1.x[i]).abs() < SUM_TOL * (g1.x[i].abs() + 1.0));
        }
        assert!(g.x[7 * fx..].iter().all(|v| *v == 0.0));
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let config = ModelConfig::with_hidden("e", 2);
        let params = Params::<f64>::init(&config, 0).unwrap();
        let shape = SeqShape::full(1, 2);
        let x = vec![0.1; 2 * 15 * 12];
        let y = vec![0.0; 2 * 15 * 9];
        assert!(loss_and_grad(&params, &x, &y[1..], &shape, None).is_err());
        let trace = forward_trace(&params, &x, &shape, None).unwrap();
        let other = Params::<f64>::init(&ModelConfig::with_hidden("e", 3), 0).unwrap();
        let e = backward(&other, &x, &trace, &y, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("trace"), "{e}");
    }
}
