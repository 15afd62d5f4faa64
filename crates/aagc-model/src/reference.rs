//! The reference forward pass: plain loops, no tricks, generic over `f32` / `f64`. It defines
//! the network's semantics for every other implementation (the fast forward, the ONNX export,
//! the streaming runtime) and records a [`Trace`] that the backward pass of `aagc-train`
//! differentiates.
//!
//! # Shapes
//! - input `x [B, T, N, F_in]` (row-major flat; pelvis-normalised IMU features, DESIGN.md),
//! - output `[B, T, N, F_out]` (row-major 3×3 per node for the paper model),
//! - per-sequence `lengths` (`SeqShape`): frames `t ≥ lengths[b]` are padding.
//!
//! # Semantics
//! 1. Input AAGC per valid frame: `U_t = A (X_t W) + b`, no activation.
//! 2. Each AAGC-LSTM layer, per direction, from a zero state (`h = c = 0`):
//!    `z = [x_t ⊙ m_x, h_{t−1} ⊙ m_h] W` per node (`[N, 4H]`), gate k pre-activation
//!    `A[k] z[:, kH..(k+1)H] + b[kH..(k+1)H]`, `i = σ(·)`, `f = σ(·)`, `g = tanh(·)`,
//!    `o = σ(·)`, `c_t = f ⊙ c_{t−1} + i ⊙ g`, `h_t = tanh(c_t) ⊙ o`, output `tanh(h_t)`.
//!    The forward direction runs `t = 0 … len−1`; the backward direction `t = len−1 … 0` and
//!    stores its outputs at their own frame index. The layer output is the sum of both
//!    directions (causal: the forward output only).
//! 3. Output AAGC per valid frame: `P_t = A (L_t W) + b`, no activation.
//! 4. Padding frames: no direction visits them, layer outputs there are zero and the
//!    prediction there is **zero** (not the output AAGC's bias).
//!
//! `gcn-lstm` and `flat-lstm` run exactly this computation (their fixed `A` are ordinary values
//! here). `g-gru` ([`ggru_step`]) keeps step 2's LSTM update but moves the graph: with
//! `hm = h_{t−1} ⊙ m_h`, the hidden state is convolved first, `h̃ = A_g (hm W_g) + b_g`
//! (`A_g` = the cell's `A [1, N, N]`, `W_g`, `b_g` = [`crate::params::HiddenConv`]), and the
//! gates are linear, gate k pre-activation `([x_t ⊙ m_x, h̃] W)_k + b_k` (no adjacency; at a
//! direction's first frame `h_{t−1} = 0` and `h̃ = b_g`). `gru` ([`gru_step`]) replaces
//! step 2's cell: with `xm = x_t ⊙ m_x`,
//! `hm = h_{t−1} ⊙ m_h`, `r = σ([xm, hm] W_r + b_r)`, `z = σ([xm, hm] W_z + b_z)`,
//! `n = tanh(xm W_xn + A ((r ⊙ hm) W_hn) + b_n)`, `h_t = (1 − z) ⊙ n + z ⊙ h_{t−1}` (the
//! state term uses the **unmasked** `h_{t−1}`, as the LSTM's `c_{t−1}` is never masked), and
//! the cell output is `h_t` itself (no squash).
//!
//! # Dropout (training only)
//! Given as explicit multiplier masks ([`Dropout`]) so that a test can fix them; a mask value
//! is 0 (dropped) or `1/(1−p)` (inverted dropout), or anything a test chooses. Each cell
//! (layer, direction) has its own two masks: `m_x` multiplies the cell's input `x_t` (the
//! input-AAGC output for layer 1, the previous layer's summed output otherwise) and `m_h`
//! multiplies the recurrent input `h_{t−1}`, both only inside `z` above: the state `h_t`,
//! `c_t` and the layer output are never masked. No dropout on the input and output AAGCs.
//! A mask is either shared over time (`[B, N, F]`, the variational / Keras
//! `recurrent_dropout` form, [`Mask::per_step`] = false) or drawn per frame (`[B, T, N, F]`).

pub use crate::batch::{CellMasks, Dropout, Mask, SeqShape};
use crate::config::CellKind;
use crate::error::{ModelError, Result};
use crate::float::{Float, sigmoid};
use crate::params::{Cell, Dims, Params};

/// What one cell step computed, kept for the backward pass. All per node, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepTrace<T> {
    /// `[N, In + H]`: the masked cell input `x_t ⊙ m_x`, then the masked `h_{t−1} ⊙ m_h`
    /// (`g-gru`: then `h̃`, the gates' input).
    pub xh: Vec<T>,
    /// `[N, 4H]`: `z = xh W`.
    pub z: Vec<T>,
    /// `[N, 4H]`: activated gates `i, f, g, o` (σ, σ, tanh, σ).
    pub gates: Vec<T>,
    /// `[N, H]`: the previous cell state `c_{t−1}` (zero at the direction's first frame).
    pub c_prev: Vec<T>,
    /// `[N, H]`: cell state `c_t`.
    pub c: Vec<T>,
    /// `[N, H]`: hidden state `h_t = tanh(c_t) ⊙ o`.
    pub h: Vec<T>,
    /// `[N, H]`: the cell output `tanh(h_t)` (`gru`: `h_t`).
    pub out: Vec<T>,
    /// `gru` only (empty otherwise), `[N, H]`: the unmasked `h_{t−1}`.
    pub h_prev: Vec<T>,
    /// `gru`, `[N, H]`: `r ⊙ (h_{t−1} ⊙ m_h)`; `g-gru`: `hm = h_{t−1} ⊙ m_h`.
    pub rh: Vec<T>,
    /// `gru`, `[N, H]`: `q = (r ⊙ h_{t−1} ⊙ m_h) W_hn`, before the adjacency; `g-gru`:
    /// `q = hm W_g`, before the adjacency.
    pub q: Vec<T>,
}

/// Everything the reference forward computed, for the backward pass.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace<T> {
    /// The batch shape.
    pub shape: SeqShape,
    /// The sizes.
    pub dims: Dims,
    /// `[B, T, N, H]`: `X W` of the input AAGC (zero on padding).
    pub inp_xw: Vec<T>,
    /// `layers + 1` sequences `[B, T, N, H]`: `seqs[0]` = input-AAGC output, `seqs[l + 1]` =
    /// output of LSTM layer `l` (sum of directions). Zero on padding.
    pub seqs: Vec<Vec<T>>,
    /// `steps[layer][direction][b·T + t]`: the step that produced frame t (empty on padding).
    pub steps: Vec<Vec<Vec<StepTrace<T>>>>,
    /// `[B, T, N, F_out]`: `L W` of the output AAGC (zero on padding).
    pub out_xw: Vec<T>,
    /// `[B, T, N, F_out]`: the prediction (zero on padding).
    pub pred: Vec<T>,
}

/// AAGC kernel `Z = A (X W) + b` on one frame.
///
/// # Shapes
/// `a [N, N]`, `x [N, F_in]`, `w [F_in, F_out]`, `b [F_out]`; writes `xw [N, F_out]` (= `X W`,
/// kept for the backward pass) and `z [N, F_out]`.
pub fn aagc<T: Float>(
    a: &[T],
    x: &[T],
    w: &[T],
    b: &[T],
    n: usize,
    f_in: usize,
    f_out: usize,
    xw: &mut [T],
    z: &mut [T],
) {
    for m in 0..n {
        for o in 0..f_out {
            let mut s = T::ZERO;
            for i in 0..f_in {
                s += x[m * f_in + i] * w[i * f_out + o];
            }
            xw[m * f_out + o] = s;
        }
    }
    for r in 0..n {
        for o in 0..f_out {
            let mut s = b[o];
            for m in 0..n {
                s += a[r * n + m] * xw[m * f_out + o];
            }
            z[r * f_out + o] = s;
        }
    }
}

/// One AAGC-LSTM cell step on one frame.
///
/// # Shapes
/// `xh [N, In + H]` the already masked `[x_t, h_{t−1}]`, `c_prev [N, H]`; `cell.a [4, N, N]`,
/// `cell.w [In + H, 4H]`, `cell.b [4H]`. Returns the [`StepTrace`] (gates, `c_t`, `h_t`,
/// output `tanh(h_t)`).
pub fn cell_step<T: Float>(
    cell: &Cell<T>,
    n: usize,
    h: usize,
    xh: &[T],
    c_prev: &[T],
) -> StepTrace<T> {
    lstm_step(cell, Some(&cell.a.data), n, h, xh, c_prev)
}

/// One `g-gru` cell step on one frame (see the module doc).
///
/// # Shapes
/// `xh [N, In + H]` the already masked `[x_t ⊙ m_x, h_{t−1} ⊙ m_h]`, `c_prev [N, H]`;
/// `cell.a [1, N, N]`, `cell.w [In + H, 4H]`, `cell.b [4H]`, `cell.hconv` `Wg [H, H]`,
/// `bg [H]`. Returns the [`StepTrace`] of the LSTM step on `[x_t ⊙ m_x, h̃]` (in `xh`), with
/// `rh` = `h_{t−1} ⊙ m_h` and `q` = `rh W_g`.
///
/// # Panics
/// If the cell has no `hconv` (not a `g-gru` cell).
pub fn ggru_step<T: Float>(
    cell: &Cell<T>,
    n: usize,
    h: usize,
    xh: &[T],
    c_prev: &[T],
) -> StepTrace<T> {
    let g = cell.hconv.as_ref().expect("a g-gru cell has Wg and bg");
    let k_in = xh.len() / n;
    let fin = k_in - h;
    let mut hm = vec![T::ZERO; n * h];
    for m in 0..n {
        hm[m * h..(m + 1) * h].copy_from_slice(&xh[m * k_in + fin..(m + 1) * k_in]);
    }
    let (mut q, mut ht) = (vec![T::ZERO; n * h], vec![T::ZERO; n * h]);
    let a = &cell.a.data[..n * n];
    aagc(a, &hm, &g.w.data, &g.b.data, n, h, h, &mut q, &mut ht);
    let mut xg = xh.to_vec();
    for m in 0..n {
        xg[m * k_in + fin..(m + 1) * k_in].copy_from_slice(&ht[m * h..(m + 1) * h]);
    }
    let mut st = lstm_step(cell, None, n, h, &xg, c_prev);
    st.rh = hm;
    st.q = q;
    st
}

/// The LSTM step of [`cell_step`], gate k mixed by `adjacency[k]` (`None`: linear gates, as
/// `g-gru`).
fn lstm_step<T: Float>(
    cell: &Cell<T>,
    adjacency: Option<&[T]>,
    n: usize,
    h: usize,
    xh: &[T],
    c_prev: &[T],
) -> StepTrace<T> {
    let k_in = xh.len() / n;
    let g4 = 4 * h;
    let w = &cell.w.data;
    let mut z = vec![T::ZERO; n * g4];
    for m in 0..n {
        for col in 0..g4 {
            let mut s = T::ZERO;
            for r in 0..k_in {
                s += xh[m * k_in + r] * w[r * g4 + col];
            }
            z[m * g4 + col] = s;
        }
    }
    let mut gates = vec![T::ZERO; n * g4];
    for k in 0..4 {
        let a = adjacency.map(|a| &a[k * n * n..(k + 1) * n * n]);
        for r in 0..n {
            for j in 0..h {
                let col = k * h + j;
                let mut s = cell.b.data[col];
                match a {
                    Some(a) => {
                        for m in 0..n {
                            s += a[r * n + m] * z[m * g4 + col];
                        }
                    }
                    None => s += z[r * g4 + col],
                }
                gates[r * g4 + col] = if k == 2 { s.tanh() } else { sigmoid(s) };
            }
        }
    }
    let mut c = vec![T::ZERO; n * h];
    let mut hh = vec![T::ZERO; n * h];
    let mut out = vec![T::ZERO; n * h];
    for r in 0..n {
        for j in 0..h {
            let i_g = gates[r * g4 + j];
            let f_g = gates[r * g4 + h + j];
            let g_g = gates[r * g4 + 2 * h + j];
            let o_g = gates[r * g4 + 3 * h + j];
            let cv = f_g * c_prev[r * h + j] + i_g * g_g;
            c[r * h + j] = cv;
            let hv = cv.tanh() * o_g;
            hh[r * h + j] = hv;
            out[r * h + j] = hv.tanh();
        }
    }
    StepTrace {
        xh: xh.to_vec(),
        z,
        gates,
        c_prev: c_prev.to_vec(),
        c,
        h: hh,
        out,
        ..StepTrace::default()
    }
}

/// One `gru` cell step on one frame (see the module doc).
///
/// # Shapes
/// `xh [N, In + H]` the already masked `[x_t ⊙ m_x, h_{t−1} ⊙ m_h]`, `h_prev [N, H]` the
/// unmasked `h_{t−1}`; `cell.a [1, N, N]`, `cell.w [In + H, 3H]` (blocks r, z, n),
/// `cell.b [3H]`. Returns the [`StepTrace`]: `z [N, 3H]` holds `xh W` for the r and z blocks
/// and `xm W_xn` (input rows only) for the n block; `gates [N, 3H]` the activated r, z, n;
/// `h = out = h_t`; `h_prev`, `rh`, `q` as documented there; `c`, `c_prev` empty.
pub fn gru_step<T: Float>(
    cell: &Cell<T>,
    n: usize,
    h: usize,
    xh: &[T],
    h_prev: &[T],
) -> StepTrace<T> {
    let k_in = xh.len() / n;
    let fin = k_in - h;
    let g3 = 3 * h;
    let w = &cell.w.data;
    let bias = &cell.b.data;
    let mut z = vec![T::ZERO; n * g3];
    for m in 0..n {
        for col in 0..g3 {
            let rows = if col < 2 * h { k_in } else { fin };
            let mut s = T::ZERO;
            for r in 0..rows {
                s += xh[m * k_in + r] * w[r * g3 + col];
            }
            z[m * g3 + col] = s;
        }
    }
    let mut gates = vec![T::ZERO; n * g3];
    let mut rh = vec![T::ZERO; n * h];
    for m in 0..n {
        for col in 0..2 * h {
            gates[m * g3 + col] = sigmoid(z[m * g3 + col] + bias[col]);
        }
        for j in 0..h {
            rh[m * h + j] = gates[m * g3 + j] * xh[m * k_in + fin + j];
        }
    }
    let mut q = vec![T::ZERO; n * h];
    for m in 0..n {
        for j in 0..h {
            let mut s = T::ZERO;
            for i in 0..h {
                s += rh[m * h + i] * w[(fin + i) * g3 + 2 * h + j];
            }
            q[m * h + j] = s;
        }
    }
    let a = &cell.a.data[..n * n];
    let mut hh = vec![T::ZERO; n * h];
    for r in 0..n {
        for j in 0..h {
            let mut s = z[r * g3 + 2 * h + j] + bias[2 * h + j];
            for m in 0..n {
                s += a[r * n + m] * q[m * h + j];
            }
            let nv = s.tanh();
            gates[r * g3 + 2 * h + j] = nv;
            let zg = gates[r * g3 + h + j];
            hh[r * h + j] = (T::ONE - zg) * nv + zg * h_prev[r * h + j];
        }
    }
    StepTrace {
        xh: xh.to_vec(),
        z,
        gates,
        c_prev: Vec::new(),
        c: Vec::new(),
        out: hh.clone(),
        h: hh,
        h_prev: h_prev.to_vec(),
        rh,
        q,
    }
}

/// One direction of one AAGC-LSTM cell over a whole sequence from an optional initial state,
/// by plain [`cell_step`] calls: the reference of `fast::cell_sequence` and of the runtime's
/// recurrent op.
///
/// # Shapes
/// `input [L, N, In]`, `init` `(h_0, c_0)` each `[N, H]` (zero when `None`). Returns
/// (`out [L, N, H]` = `tanh(h_t)` at each frame's own index, `h_last [N, H]`, `c_last [N, H]`),
/// the state after the last visited frame (frame `L − 1` forward, frame 0 when `backward`).
///
/// # Panics
/// If `input` or `init` do not have those lengths (a reference for tests, not an API).
pub fn cell_sequence<T: Float>(
    cell: &Cell<T>,
    n: usize,
    h: usize,
    input: &[T],
    backward: bool,
    init: Option<(&[T], &[T])>,
) -> (Vec<T>, Vec<T>, Vec<T>) {
    let k_in = cell.w.shape[0] - h;
    assert_eq!(input.len() % (n * k_in), 0, "input is not [L, N, In]");
    let len = input.len() / (n * k_in);
    let (mut hh, mut cc) = match init {
        Some((h0, c0)) => (h0.to_vec(), c0.to_vec()),
        None => (vec![T::ZERO; n * h], vec![T::ZERO; n * h]),
    };
    assert_eq!((hh.len(), cc.len()), (n * h, n * h), "init is not [N, H]");
    let mut out = vec![T::ZERO; len * n * h];
    let order: Vec<usize> = if backward {
        (0..len).rev().collect()
    } else {
        (0..len).collect()
    };
    for t in order {
        let mut xh = Vec::with_capacity(n * (k_in + h));
        for m in 0..n {
            xh.extend_from_slice(&input[(t * n + m) * k_in..(t * n + m + 1) * k_in]);
            xh.extend_from_slice(&hh[m * h..(m + 1) * h]);
        }
        let st = cell_step(cell, n, h, &xh, &cc);
        out[t * n * h..(t + 1) * n * h].copy_from_slice(&st.out);
        hh = st.h;
        cc = st.c;
    }
    (out, hh, cc)
}

/// Checks that `x` is `[B, T, N, F_in]` for `shape` and `dims`, and that the dropout masks fit
/// (shared by every forward and backward implementation).
pub fn check_input<T: Float>(
    dims: &Dims,
    shape: &SeqShape,
    x: &[T],
    dropout: Option<&Dropout<T>>,
) -> Result<()> {
    let (n, fin) = (dims.nodes, dims.input);
    let (bsz, frames) = (shape.batch, shape.frames);
    if x.len() != bsz * frames * n * fin {
        return Err(ModelError::input(
            "x",
            format!(
                "{} values, expected [B={bsz}, T={frames}, N={n}, F={fin}] = {}",
                x.len(),
                bsz * frames * n * fin
            ),
        ));
    }
    if let Some(d) = dropout {
        d.check(dims, shape)?;
    }
    Ok(())
}

/// The reference forward: prediction `[B, T, N, F_out]` for `x [B, T, N, F_in]`, zero on
/// padding frames. See the module doc for the semantics and where `dropout` applies.
pub fn forward<T: Float>(
    params: &Params<T>,
    x: &[T],
    shape: &SeqShape,
    dropout: Option<&Dropout<T>>,
) -> Result<Vec<T>> {
    if params.is_tp() {
        let mut outs = crate::tp::forward_with(params, x, dropout, |p, x, d| {
            Ok(forward_trace(p, x, shape, d)?.pred)
        })?;
        return Ok(outs.pop().expect("three stages"));
    }
    Ok(forward_trace(params, x, shape, dropout)?.pred)
}

/// The reference forward, keeping every intermediate value ([`Trace`]).
pub fn forward_trace<T: Float>(
    params: &Params<T>,
    x: &[T],
    shape: &SeqShape,
    dropout: Option<&Dropout<T>>,
) -> Result<Trace<T>> {
    let dims = params.dims()?;
    shape.check()?;
    check_input(&dims, shape, x, dropout)?;
    let (n, fin, h, fout) = (dims.nodes, dims.input, dims.hidden, dims.output);
    let (bsz, frames) = (shape.batch, shape.frames);
    let frame = |b: usize, t: usize| b * frames + t;

    // Input AAGC.
    let mut inp_xw = vec![T::ZERO; bsz * frames * n * h];
    let mut u = vec![T::ZERO; bsz * frames * n * h];
    for b in 0..bsz {
        for t in 0..shape.lengths[b] {
            let f = frame(b, t);
            aagc(
                &params.inp.a.data,
                &x[f * n * fin..(f + 1) * n * fin],
                &params.inp.w.data,
                &params.inp.b.data,
                n,
                fin,
                h,
                &mut inp_xw[f * n * h..(f + 1) * n * h],
                &mut u[f * n * h..(f + 1) * n * h],
            );
        }
    }

    // LSTM layers.
    let mut seqs = vec![u];
    let mut steps = Vec::with_capacity(dims.layers);
    for (l, layer) in params.layers.iter().enumerate() {
        let input = seqs.last().expect("seqs starts non-empty");
        let mut output = vec![T::ZERO; bsz * frames * n * h];
        let mut layer_steps = Vec::new();
        for (d, cell) in layer.cells().enumerate() {
            let masks = dropout.map(|dr| &dr.cells[l][d]);
            let mut dir_steps = vec![StepTrace::default(); bsz * frames];
            for b in 0..bsz {
                let mut h_prev = vec![T::ZERO; n * h];
                let mut c_prev = vec![T::ZERO; n * h];
                for t in shape.order(b, d == 1) {
                    let f = frame(b, t);
                    let x_t = &input[f * n * h..(f + 1) * n * h];
                    let mut xh = vec![T::ZERO; n * 2 * h];
                    for m in 0..n {
                        for j in 0..h {
                            let (mx, mh) = match masks {
                                Some(cm) => (
                                    cm.x.slice(b, t, frames, n * h)[m * h + j],
                                    cm.h.slice(b, t, frames, n * h)[m * h + j],
                                ),
                                None => (T::ONE, T::ONE),
                            };
                            xh[m * 2 * h + j] = x_t[m * h + j] * mx;
                            xh[m * 2 * h + h + j] = h_prev[m * h + j] * mh;
                        }
                    }
                    let st = match params.cell {
                        CellKind::Gru => gru_step(cell, n, h, &xh, &h_prev),
                        CellKind::GGru => ggru_step(cell, n, h, &xh, &c_prev),
                        _ => cell_step(cell, n, h, &xh, &c_prev),
                    };
                    for (o, v) in output[f * n * h..(f + 1) * n * h].iter_mut().zip(&st.out) {
                        *o += *v;
                    }
                    h_prev.clone_from(&st.h);
                    c_prev.clone_from(&st.c);
                    dir_steps[f] = st;
                }
            }
            layer_steps.push(dir_steps);
        }
        steps.push(layer_steps);
        seqs.push(output);
    }

    // Output AAGC.
    let last = seqs.last().expect("seqs starts non-empty");
    let mut out_xw = vec![T::ZERO; bsz * frames * n * fout];
    let mut pred = vec![T::ZERO; bsz * frames * n * fout];
    for b in 0..bsz {
        for t in 0..shape.lengths[b] {
            let f = frame(b, t);
            aagc(
                &params.out.a.data,
                &last[f * n * h..(f + 1) * n * h],
                &params.out.w.data,
                &params.out.b.data,
                n,
                h,
                fout,
                &mut out_xw[f * n * fout..(f + 1) * n * fout],
                &mut pred[f * n * fout..(f + 1) * n * fout],
            );
        }
    }
    Ok(Trace {
        shape: shape.clone(),
        dims,
        inp_xw,
        seqs,
        steps,
        out_xw,
        pred,
    })
}

/// What a streaming session with lookahead `lookahead` emits for each frame of
/// `x [T, N, F_in]`: the network outputs `[T, N, F_out]` in frame order, by the scheme of
/// DESIGN.md ("Streaming a bidirectional network"), with the cells above and plain loops. The
/// window of frame `t` is `W = [t, min(t + L, T − 1)]` (the frames still pending at the end
/// of a stream come from the shorter windows a flush uses):
/// - layer 1's forward direction runs over the whole stream from zero;
/// - every backward direction runs over `W` from zero;
/// - each later layer's forward direction runs over `W` from its carried state; the state it
///   carries to frame `t + 1` is the one after `W`'s first frame;
/// - the output AAGC gives frame `t` from the last layer's output at `t`.
///
/// A TransPose-style pipeline ([`crate::tp`]) streams as one deeper network: each later
/// stage's input on `W` is the scaled input with the previous stage's output on `W`, and
/// every layer of a later stage (its first too) runs as a later layer above.
///
/// With `L ≥ T − 1` every window reaches the end and this is [`forward`]. f64 only (compiled
/// optimised where the tests call it). The independent reference for `aagc_runtime::Session`.
///
/// # Errors
/// Parameters that are not an AAGC-LSTM network, or `x` not `[T, N, F_in]`.
pub fn windowed_stream(params: &Params<f64>, x: &[f64], lookahead: usize) -> Result<Vec<f64>> {
    // A TransPose-style pipeline streams as one deeper network: each later stage's input on
    // the window is the previous stage's output on that window (with the scaled input), and
    // every layer of a later stage runs like a later layer.
    let nets: Vec<&Params<f64>> = if params.is_tp() {
        crate::tp::stages(params)?
    } else {
        vec![params]
    };
    if let Some(p) = nets
        .iter()
        .find(|p| matches!(p.cell, CellKind::Gru | CellKind::GGru))
    {
        return Err(ModelError::input(
            "params",
            format!(
                "windowed_stream takes the AAGC-LSTM cells (aagc-lstm, gcn-lstm, flat-lstm), \
                 not {}",
                p.cell
            ),
        ));
    }
    let first = nets[0];
    let dims = first.dims()?;
    let (n, fin, h) = (dims.nodes, dims.input, dims.hidden);
    if !x.len().is_multiple_of(n * fin) {
        return Err(ModelError::input(
            "x",
            format!("{} values is not [T, {n}, {fin}]", x.len()),
        ));
    }
    let x = if params.is_tp() {
        crate::tp::scaled_input(x)
    } else {
        x.to_vec()
    };
    let frames = x.len() / (n * fin);
    let nh = n * h;
    let per_frame = |layer: &crate::params::Aagc<f64>, x: &[f64]| -> Vec<f64> {
        let (f_in, f_out) = (layer.w.shape[0], layer.w.shape[1]);
        let mut out = Vec::with_capacity(x.len() / f_in * f_out);
        let (mut xw, mut z) = (vec![0.0; n * f_out], vec![0.0; n * f_out]);
        for frame in x.chunks_exact(n * f_in) {
            let (a, w, b) = (&layer.a.data, &layer.w.data, &layer.b.data);
            aagc(a, frame, w, b, n, f_in, f_out, &mut xw, &mut z);
            out.extend_from_slice(&z);
        }
        out
    };
    let add = |a: &mut Vec<f64>, b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
    let u0 = per_frame(&first.inp, &x);
    let (f1, _, _) = cell_sequence(&first.layers[0].fwd, n, h, &u0, false, None);
    // carried[stage][layer]: the forward state `(h, c)` after the last emitted frame.
    type State = Option<(Vec<f64>, Vec<f64>)>;
    let mut carried: Vec<Vec<State>> = nets.iter().map(|p| vec![None; p.layers.len()]).collect();
    let last = nets.last().expect("one network at least");
    let mut out = Vec::with_capacity(frames * n * last.out.b.data.len());
    for t in 0..frames {
        let end = (t + lookahead + 1).min(frames);
        let mut y = f1[t * nh..end * nh].to_vec();
        if let Some(b) = &first.layers[0].bwd {
            add(
                &mut y,
                &cell_sequence(b, n, h, &u0[t * nh..end * nh], true, None).0,
            );
        }
        for (k, net) in nets.iter().enumerate() {
            let skip = if k == 0 {
                1
            } else {
                let prev = per_frame(&nets[k - 1].out, &y);
                let input = crate::tp::stage_input(&x[t * n * fin..end * n * fin], &prev, k);
                y = per_frame(&net.inp, &input);
                0
            };
            for (l, layer) in net.layers.iter().enumerate().skip(skip) {
                let init = carried[k][l].as_ref().map(|(a, b)| (&a[..], &b[..]));
                let (mut next, _, _) = cell_sequence(&layer.fwd, n, h, &y, false, init);
                let (_, h1, c1) = cell_sequence(&layer.fwd, n, h, &y[..nh], false, init);
                carried[k][l] = Some((h1, c1));
                if let Some(b) = &layer.bwd {
                    add(&mut next, &cell_sequence(b, n, h, &y, true, None).0);
                }
                y = next;
            }
        }
        out.extend(per_frame(&last.out, &y[..nh]));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelConfig;
    use aagc_testkit::max_rel;
    use rand::{Rng, SeedableRng};

    fn random_setup(
        config: &ModelConfig,
        frames: usize,
        lengths: Vec<usize>,
        seed: u64,
    ) -> (Params<f64>, Vec<f64>, SeqShape) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let p = Params::<f64>::init(config, seed)
            .unwrap()
            .map(|v| v + rng.random_range(-0.3..0.3));
        let shape = SeqShape::padded(frames, lengths).unwrap();
        let x = (0..shape.batch * frames * 15 * config.input_features)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        (p, x, shape)
    }

    /// A window that reaches the end of the stream is the offline forward, for 2 and 3 layers
    /// and a causal network; a short window is not.
    #[test]
    fn a_window_to_the_end_is_the_offline_forward() {
        for (layers, bidirectional) in [(2, true), (3, true), (2, false)] {
            let config = ModelConfig {
                layers,
                bidirectional,
                ..ModelConfig::with_hidden("k", 4)
            };
            let (p, x, shape) = random_setup(&config, 7, vec![7], 11);
            let offline = forward(&p, &x, &shape, None).unwrap();
            let full = windowed_stream(&p, &x, 6).unwrap();
            assert!(max_rel(&full, &offline) <= 1e-12, "{layers} layers");
            let short = windowed_stream(&p, &x, 1).unwrap();
            let apart = max_rel(&short, &offline);
            if bidirectional {
                assert!(
                    apart > 1e-3,
                    "{layers} layers: L = 1 equals offline ({apart:.1e})"
                );
            } else {
                assert!(apart <= 1e-12, "causal: {apart:.1e}");
            }
        }
        // The TransPose-style pipeline: three networks streamed as one.
        let config = ModelConfig {
            pipeline: crate::config::Pipeline::TransPose,
            ..ModelConfig::with_hidden("k", 4)
        };
        let (p, x, shape) = random_setup(&config, 7, vec![7], 12);
        let offline = forward(&p, &x, &shape, None).unwrap();
        assert_eq!(offline.len(), 7 * 15 * 9);
        let full = windowed_stream(&p, &x, 6).unwrap();
        assert!(max_rel(&full, &offline) <= 1e-12, "pipeline");
        let apart = max_rel(&windowed_stream(&p, &x, 1).unwrap(), &offline);
        assert!(apart > 1e-3, "pipeline: L = 1 equals offline ({apart:.1e})");
        assert!(
            windowed_stream(
                &random_setup(&ModelConfig::with_hidden("k", 4), 1, vec![1], 1).0,
                &[0.0; 7],
                0
            )
            .is_err()
        );
    }

    /// Padding is the same as running the sequence alone, truncated: the forward direction
    /// stops, the backward direction starts at the last valid frame.
    #[test]
    fn padding_equals_truncation() {
        for config in [
            ModelConfig::with_hidden("t", 3),
            ModelConfig {
                bidirectional: false,
                ..ModelConfig::with_hidden("t", 3)
            },
        ] {
            let (p, x, shape) = random_setup(&config, 5, vec![5, 3], 11);
            let full = forward(&p, &x, &shape, None).unwrap();
            let per = 15 * 12;
            let x1: Vec<f64> = x[5 * per..5 * per + 3 * per].to_vec();
            let alone = forward(&p, &x1, &SeqShape::full(1, 3), None).unwrap();
            let o = 5 * 15 * 9;
            assert_eq!(&full[o..o + 3 * 15 * 9], &alone[..]);
            assert!(full[o + 3 * 15 * 9..].iter().all(|v| *v == 0.0));
            // Changing padding input changes nothing.
            let mut x2 = x.clone();
            for v in &mut x2[5 * per + 3 * per..] {
                *v = 100.0;
            }
            assert_eq!(forward(&p, &x2, &shape, None).unwrap(), full);
        }
    }

    /// Bidirectional = forward direction + backward direction on the time-reversed sequence:
    /// the backward cell of a 1-layer network, run alone by swapping it into the forward slot
    /// of a causal network on reversed input, reproduces its contribution.
    #[test]
    fn backward_direction_is_forward_on_reversed_time() {
        let config = ModelConfig {
            layers: 1,
            ..ModelConfig::with_hidden("t", 3)
        };
        let (p, x, shape) = random_setup(&config, 4, vec![4], 5);
        let mut only_f = p.clone();
        only_f.layers[0].bwd = None;
        let mut only_b = only_f.clone();
        only_b.layers[0].fwd = p.layers[0].bwd.clone().unwrap();
        let per = 15 * 12;
        let rev: Vec<f64> = (0..4)
            .rev()
            .flat_map(|t| x[t * per..(t + 1) * per].to_vec())
            .collect();
        let tr_bi = forward_trace(&p, &x, &shape, None).unwrap();
        let tr_f = forward_trace(&only_f, &x, &shape, None).unwrap();
        let tr_b = forward_trace(&only_b, &rev, &shape, None).unwrap();
        let nh = 15 * 3;
        for t in 0..4 {
            for i in 0..nh {
                let want = tr_f.seqs[1][t * nh + i] + tr_b.seqs[1][(3 - t) * nh + i];
                assert!((tr_bi.seqs[1][t * nh + i] - want).abs() < 1e-14);
            }
        }
    }

    /// One cell step against hand-expanded scalar formulas on a 15-node, H = 1 cell with
    /// identity adjacency: each node is then a scalar LSTM.
    #[test]
    fn cell_step_matches_a_scalar_lstm() {
        let config = ModelConfig::with_hidden("t", 1);
        let mut p = Params::<f64>::init(&config, 1).unwrap();
        let cell = &mut p.layers[0].fwd;
        for k in 0..4 {
            for i in 0..15 {
                for j in 0..15 {
                    cell.a.data[(k * 15 + i) * 15 + j] = if i == j { 1.0 } else { 0.0 };
                }
            }
        }
        cell.w.data = vec![0.5, -0.3, 0.8, 0.2, -0.7, 0.4, 0.1, 0.9];
        cell.b.data = vec![0.1, 1.0, -0.2, 0.05];
        let xh: Vec<f64> = (0..15)
            .flat_map(|m| [0.1 * m as f64, -0.05 * m as f64])
            .collect();
        let c_prev: Vec<f64> = (0..15).map(|m| 0.3 - 0.02 * m as f64).collect();
        let st = cell_step(cell, 15, 1, &xh, &c_prev);
        let s = |v: f64| 1.0 / (1.0 + (-v).exp());
        for m in 0..15 {
            let (xv, hv) = (xh[2 * m], xh[2 * m + 1]);
            let pre = |k: usize| xv * cell.w.data[k] + hv * cell.w.data[4 + k] + cell.b.data[k];
            let c = s(pre(1)) * c_prev[m] + s(pre(0)) * pre(2).tanh();
            let h = c.tanh() * s(pre(3));
            assert!((st.c[m] - c).abs() < 1e-15);
            assert!((st.h[m] - h).abs() < 1e-15);
            assert!((st.out[m] - h.tanh()).abs() < 1e-15);
        }
    }

    /// `flat-lstm` on one frame against a plain LSTM written out here (no graph, no A): input
    /// dense layer, two bidirectional layers (each direction one step from a zero state, so the
    /// layer output is `tanh(h_f) + tanh(h_b)`), output dense layer.
    #[test]
    fn flat_lstm_matches_a_plain_lstm_on_one_frame() {
        const PLAIN_TOL: f64 = 1e-12;
        let mut config = ModelConfig::preset("flat-lstm").unwrap();
        config.hidden = 7;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut p = Params::<f64>::init(&config, 3).unwrap();
        for (name, t) in p.tensors_mut() {
            if !name.ends_with(".A") {
                t.data
                    .iter_mut()
                    .for_each(|v| *v += rng.random_range(-0.3..0.3));
            }
        }
        let x: Vec<f64> = (0..180).map(|_| rng.random_range(-1.0..1.0)).collect();
        let got = forward(&p, &x, &SeqShape::full(1, 1), None).unwrap();
        let h = 7;
        let dense = |x: &[f64], w: &[f64], b: &[f64], fo: usize| -> Vec<f64> {
            (0..fo)
                .map(|o| {
                    b[o] + x
                        .iter()
                        .enumerate()
                        .map(|(i, v)| v * w[i * fo + o])
                        .sum::<f64>()
                })
                .collect()
        };
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        let lstm_one_step = |c: &Cell<f64>, u: &[f64]| -> Vec<f64> {
            let mut xh = u.to_vec();
            xh.extend(std::iter::repeat_n(0.0, h));
            let z = dense(&xh, &c.w.data, &c.b.data, 4 * h);
            (0..h)
                .map(|j| {
                    let cell = sig(z[j]) * z[2 * h + j].tanh(); // f · c_prev = 0
                    (cell.tanh() * sig(z[3 * h + j])).tanh()
                })
                .collect()
        };
        let mut u = dense(&x, &p.inp.w.data, &p.inp.b.data, h);
        for layer in &p.layers {
            let f = lstm_one_step(&layer.fwd, &u);
            let b = lstm_one_step(layer.bwd.as_ref().unwrap(), &u);
            u = f.iter().zip(&b).map(|(a, b)| a + b).collect();
        }
        let want = dense(&u, &p.out.w.data, &p.out.b.data, 135);
        assert_eq!(got.len(), 135);
        let e = max_rel(&got, &want);
        println!("flat-lstm vs plain LSTM, one frame: max rel err {e:.2e}");
        assert!(e < PLAIN_TOL, "{e}");
    }

    /// One g-gru step (the paper's G-GRU) against hand-expanded scalar formulas (H = 1,
    /// N = 15): `h̃_m = Σ_k A_mk (hm_k w_g) + b_g`, then four linear gates on `[x_m, h̃_m]` and
    /// the LSTM update, output `tanh(h)`.
    #[test]
    fn ggru_step_matches_scalar_formulas() {
        const TOL: f64 = 1e-15;
        let config = ModelConfig {
            hidden: 1,
            ..ModelConfig::preset("g-gru").unwrap()
        };
        let mut p = Params::<f64>::init(&config, 1).unwrap();
        let cell = &mut p.layers[0].fwd;
        assert_eq!(
            (cell.w.shape.clone(), cell.a.shape.clone()),
            (vec![2, 4], vec![1, 15, 15])
        );
        cell.w.data = vec![0.5, -0.3, 0.8, 0.2, -0.7, 0.4, 0.6, -0.1];
        cell.b.data = vec![0.1, -0.2, 0.05, 0.3];
        let g = cell.hconv.as_mut().unwrap();
        g.w.data = vec![0.9];
        g.b.data = vec![-0.25];
        for i in 0..15 {
            for j in 0..15 {
                cell.a.data[i * 15 + j] = 0.1 * ((i + 2 * j) % 5) as f64 - 0.15;
            }
        }
        let s = |v: f64| 1.0 / (1.0 + (-v).exp());
        let xh: Vec<f64> = (0..15)
            .flat_map(|m| [0.1 * m as f64 - 0.5, 0.3 - 0.05 * m as f64])
            .collect();
        let c_prev: Vec<f64> = (0..15).map(|m| 0.2 - 0.03 * m as f64).collect();
        let st = ggru_step(cell, 15, 1, &xh, &c_prev);
        let w = &cell.w.data;
        for m in 0..15 {
            let ht: f64 = (0..15)
                .map(|k| cell.a.data[m * 15 + k] * xh[2 * k + 1] * 0.9)
                .sum::<f64>()
                - 0.25;
            let pre = |k: usize| xh[2 * m] * w[k] + ht * w[4 + k] + cell.b.data[k];
            let (i, f, gg, o) = (s(pre(0)), s(pre(1)), pre(2).tanh(), s(pre(3)));
            let c = f * c_prev[m] + i * gg;
            let hv = c.tanh() * o;
            assert!((st.c[m] - c).abs() < TOL, "node {m}: c {} vs {c}", st.c[m]);
            assert!(
                (st.h[m] - hv).abs() < TOL,
                "node {m}: h {} vs {hv}",
                st.h[m]
            );
            assert!((st.out[m] - hv.tanh()).abs() < TOL, "node {m}: out");
            assert!((st.xh[2 * m + 1] - ht).abs() < TOL, "node {m}: h̃");
            assert_eq!(st.rh[m], xh[2 * m + 1]);
        }
    }

    /// One gru step against hand-expanded scalar formulas (H = 1, N = 15, identity A so each
    /// node is a scalar GRU, then a non-identity A on the candidate only).
    #[test]
    fn gru_step_matches_scalar_formulas() {
        const GRU_TOL: f64 = 1e-15;
        let config = ModelConfig::preset("gru").unwrap();
        let config = ModelConfig {
            hidden: 1,
            ..config
        };
        let mut p = Params::<f64>::init(&config, 1).unwrap();
        let cell = &mut p.layers[0].fwd;
        assert_eq!(cell.w.shape, vec![2, 3]);
        cell.w.data = vec![0.5, -0.3, 0.8, 0.2, -0.7, 0.4];
        cell.b.data = vec![0.1, -0.2, 0.05];
        let s = |v: f64| 1.0 / (1.0 + (-v).exp());
        let xh: Vec<f64> = (0..15)
            .flat_map(|m| [0.1 * m as f64 - 0.5, 0.3 - 0.05 * m as f64])
            .collect();
        let h_prev: Vec<f64> = (0..15).map(|m| 0.2 - 0.03 * m as f64).collect();
        for identity in [true, false] {
            for i in 0..15 {
                for j in 0..15 {
                    cell.a.data[i * 15 + j] = if identity {
                        f64::from(u8::from(i == j))
                    } else {
                        0.1 * ((i + 2 * j) % 5) as f64 - 0.15
                    };
                }
            }
            let st = gru_step(cell, 15, 1, &xh, &h_prev);
            let w = &cell.w.data;
            let r: Vec<f64> = (0..15)
                .map(|m| s(xh[2 * m] * w[0] + xh[2 * m + 1] * w[3] + 0.1))
                .collect();
            let q: Vec<f64> = (0..15).map(|m| r[m] * xh[2 * m + 1] * w[5]).collect();
            for m in 0..15 {
                let zg = s(xh[2 * m] * w[1] + xh[2 * m + 1] * w[4] - 0.2);
                let mix: f64 = (0..15).map(|k| cell.a.data[m * 15 + k] * q[k]).sum();
                let n = (xh[2 * m] * w[2] + mix + 0.05).tanh();
                let want = (1.0 - zg) * n + zg * h_prev[m];
                assert!(
                    (st.h[m] - want).abs() < GRU_TOL,
                    "node {m}: {} vs {want}",
                    st.h[m]
                );
                assert_eq!(st.out[m], st.h[m]);
            }
        }
    }

    #[test]
    fn dropout_masks_apply_where_documented() {
        let config = ModelConfig::with_hidden("t", 2);
        let (p, x, shape) = random_setup(&config, 3, vec![3, 2], 2);
        let dims = p.dims().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        // All-ones masks = no dropout.
        let mut ones = Dropout::<f64>::sample(&mut rng, &dims, &shape, 0.0, 0.0, false);
        let plain = forward(&p, &x, &shape, None).unwrap();
        assert_eq!(forward(&p, &x, &shape, Some(&ones)).unwrap(), plain);
        // Zeroing the layer-2 input mask of both directions makes layer 2 blind to layer 1:
        // the prediction equals that of a network whose layer 1 outputs zeros.
        for d in 0..2 {
            ones.cells[1][d].x.data.iter_mut().for_each(|v| *v = 0.0);
        }
        let blind = forward_trace(&p, &x, &shape, Some(&ones)).unwrap();
        let mut p0 = p.clone();
        let l0 = &mut p0.layers[0];
        for c in [&mut l0.fwd, l0.bwd.as_mut().unwrap()] {
            // o gate bias → −∞ makes h = 0, output tanh(0) = 0.
            for v in &mut c.b.data[6..8] {
                *v = -1e6;
            }
        }
        let zero_l1 = forward(&p0, &x, &shape, None).unwrap();
        assert_eq!(blind.pred, zero_l1);
        // Masks do not touch the state: h_t is stored unmasked.
        let sampled = Dropout::<f64>::sample(&mut rng, &dims, &shape, 0.5, 0.5, true);
        let tr = forward_trace(&p, &x, &shape, Some(&sampled)).unwrap();
        let st1 = &tr.steps[0][0][1];
        let st0 = &tr.steps[0][0][0];
        let mh = sampled.cells[0][0].h.slice(0, 1, 3, 30);
        for m in 0..15 {
            for j in 0..2 {
                assert_eq!(st1.xh[m * 4 + 2 + j], st0.h[m * 2 + j] * mh[m * 2 + j]);
            }
        }
        // Values are 0 or 1/(1-p).
        assert!(
            sampled.cells[1][1]
                .x
                .data
                .iter()
                .all(|v| *v == 0.0 || *v == 2.0)
        );
        // Wrong sizes are errors naming the mask.
        let mut bad = sampled.clone();
        bad.cells[1][0].h.data.pop();
        let e = forward(&p, &x, &shape, Some(&bad)).unwrap_err().to_string();
        assert!(e.contains("dropout.l2f.h"), "{e}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let config = ModelConfig::with_hidden("t", 2);
        let (p, x, shape) = random_setup(&config, 3, vec![3, 2], 2);
        let e = forward(&p, &x[1..], &shape, None).unwrap_err().to_string();
        assert!(e.contains("`x`"), "{e}");
        assert!(SeqShape::padded(3, vec![4]).is_err());
    }
}
