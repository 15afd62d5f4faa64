//! The fast backward pass through time (f32, faer GEMM and the packed kernel, threads over the
//! batch) of the fast forward ([`aagc_model::fast`]): the same loss and the same [`Gradients`]
//! as [`crate::grad::loss_and_grad`] (LLW loss, every parameter gradient, the input gradient),
//! same padding rule, same dropout masks.
//!
//! # How it is computed
//! The derivation is the one in [`crate::grad`]; what changes is the grouping of the work.
//! Phase 1, per sequence (one worker per sequence at a time, like the forward):
//! 1. output AAGC backward: `∂b`, `∂A = Σ_t δZ_t (XW)_tᵀ`, `δ(XW)_t = Aᵀ δZ_t`, then one GEMM
//!    each for `∂W = Lᵀ δ(XW)` and `δL = δ(XW) Wᵀ` over all frames;
//! 2. per LSTM layer (last to first), per direction, the recursion in reverse visiting order:
//!    elementwise gate gradients (written over the trace's `gates`), `∂b_k`, `∂A_k += δ_k z_kᵀ`,
//!    `δz_k = A_kᵀ δ_k` (written over the trace's `z`, which thus becomes `δZ` of all steps),
//!    and the only per-step GEMM `δh_{t−1} = (δz_t W_hᵀ) ⊙ m_h` (`[N, 4H] × [4H, H]`; from
//!    `H =` [`aagc_model::fast::PACKED_STEP_MIN_HIDDEN`] on the packed kernel, `W_hᵀ` packed
//!    once per backward pass, [`aagc_model::fast::StepWeight`]). After
//!    the recursion the input gradient of all steps is one GEMM, `δX = (δZ W_xᵀ) ⊙ m_x`;
//! 3. input AAGC backward, like the output AAGC, giving `∂L/∂x`.
//!
//! Phase 2: the cell weight gradients, accumulated over all steps **and** sequences by GEMMs:
//! `∂W_x = Σ_b (X_b ⊙ M_x)ᵀ δZ_b`, `∂W_h = Σ_b (H_prev,b ⊙ M_h)ᵀ δZ_b` (`[H, L·N] × [L·N, 4H]`
//! per sequence), split into tasks of [`W_COL_BLOCK`] columns of one half (x or h rows) of one
//! cell's `W`; workers take whole tasks.
//!
//! The trace is consumed: its buffers are overwritten with gradients (no second copy of the
//! `[L, N, 4H]` tensors).
//!
//! # Cell kinds and loss weights
//! `gcn-lstm` and `flat-lstm` run this code unchanged, and their `*.A` gradients are then set
//! to zero ([`crate::grad::zero_frozen`]). `g-gru` cells run it with linear gates and the
//! hidden state's convolution (see `cell_backward`; `∂W_g` per sequence in phase 1, `∂W` in
//! phase 2 with `h̃` as the recurrent operand). `gru` cells run their own recursion
//! (`gru_backward`, derivation in [`crate::grad`]) and compute their `∂W` per sequence in
//! phase 1 (three GEMMs after the recursion; summed in batch order like `∂A`, so the thread
//! count still changes nothing). [`loss_and_grad_weighted`] takes node weights in place of the
//! LLW weights (the no-LLW ablation).
//!
//! # Threads and determinism (what is guaranteed)
//! For a given machine and build, the loss, every gradient tensor and `∂L/∂x` are **bitwise
//! identical for every `threads ≥ 1`**, because no floating-point sum is ever split or ordered
//! by thread:
//! - phase 1 work for sequence `b` is done by one worker with sequential code (faer
//!   `Par::Seq`, the packed kernel on one thread), whichever worker it is; its per-sequence
//!   gradients (`A`, `b` of every layer, `W` of the AAGCs) are kept separately and summed on
//!   the calling thread in batch order `b = 0, 1, …, B−1`;
//! - a phase 2 task (fixed shape: [`W_COL_BLOCK`] columns, independent of `threads`) is done
//!   by one worker, accumulating sequences in batch order;
//! - the loss and `∂L/∂pred` are computed on the calling thread.
//!
//! Not guaranteed: identity with [`crate::grad`] (different summation order; tests bound the
//! difference), identity across machines (faer and the packed kernel pick SIMD kernels at run
//! time), identity across batch compositions (a sequence's contribution is the same, but the
//! sum over sequences rounds differently when sequences are added or reordered).

use aagc_body::graph::{LLW_WEIGHTS, NUM_NODES};
use aagc_model::config::CellKind;
use aagc_model::fast::{
    self, CellTrace, FastOptions, FastTrace, ItemTrace, StepWeight, check_inputs, masked_input,
    step_weights, visit_order,
};
use aagc_model::kernels::{Mixing, gemm, mix, outer_acc, par_map, tanh_fast, view, view_mut};
use aagc_model::params::{Cell, Params};
use aagc_model::reference::{CellMasks, Dropout, SeqShape};
use aagc_model::{ModelError, Result};

use crate::grad::{Gradients, weighted_loss_grad, zero_frozen};

/// Columns of `W` per weight-gradient task (phase 2). A constant, so that the tasks, and hence
/// the results, do not depend on the thread count.
pub const W_COL_BLOCK: usize = 256;

/// Runs the fast forward (with a trace) and the fast backward pass: the LLW loss of the
/// prediction against `y [B, T, 15, F_out]` and its gradients, `threads ≥ 1` workers (results
/// do not depend on it; see the module doc).
pub fn loss_and_grad(
    params: &Params<f32>,
    x: &[f32],
    y: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    threads: usize,
) -> Result<Gradients<f32>> {
    loss_and_grad_weighted(params, x, y, shape, dropout, threads, &LLW_WEIGHTS)
}

/// [`loss_and_grad`] with node weights `weights` in place of the LLW weights (e.g.
/// [`crate::loss::UNIFORM_WEIGHTS`], the no-LLW ablation). The one dispatch point of
/// the trainer's gradient over the cell kinds (see the module doc).
pub fn loss_and_grad_weighted(
    params: &Params<f32>,
    x: &[f32],
    y: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    threads: usize,
    weights: &[f64; NUM_NODES],
) -> Result<Gradients<f32>> {
    crate::grad::refuse_pipeline(params)?;
    let trace = fast::forward_trace(params, x, shape, dropout, threads)?;
    backward_weighted(params, x, trace, y, dropout, threads, weights)
}

/// [`loss_and_grad`] with explicit [`FastOptions`] (the mixing kernel, for tests and benches).
pub fn loss_and_grad_with(
    params: &Params<f32>,
    x: &[f32],
    y: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    opts: FastOptions,
) -> Result<Gradients<f32>> {
    let trace = fast::forward_trace_with(params, x, shape, dropout, opts)?;
    backward(params, x, trace, y, dropout, opts.threads)
}

/// Gradients of one AAGC layer.
struct AagcGrad {
    a: Vec<f32>,
    w: Vec<f32>,
    b: Vec<f32>,
}

/// Phase-1 gradients of one cell on one sequence, see [`ItemGrad::cells`]. An empty vector is
/// a gradient computed in phase 2 (`w` of the LSTM kinds) or a tensor the kind does not have.
#[derive(Clone, Default)]
struct CellGrad {
    /// `∂A`.
    a: Vec<f32>,
    /// `∂b`.
    b: Vec<f32>,
    /// `∂W [2H, 3H]` of a `gru` cell.
    w: Vec<f32>,
    /// `∂W_g [H, H]` of a `g-gru` cell.
    wg: Vec<f32>,
    /// `∂b_g [H]` of a `g-gru` cell.
    bg: Vec<f32>,
}

/// Per-sequence gradients of phase 1 (everything but the LSTM cells' `W`).
struct ItemGrad {
    inp: AagcGrad,
    out: AagcGrad,
    /// `cells[layer][direction]`: `∂A`, `∂b`, and `∂W` of a `gru` cell (per sequence; the
    /// LSTM kinds' `∂W` is phase 2), `∂W_g`, `∂b_g` of a `g-gru` cell.
    cells: Vec<Vec<CellGrad>>,
    /// `[L, N, F_in]`.
    dx: Vec<f32>,
}

/// The fast backward pass from a [`FastTrace`] of `params` on `x` (consumed: its buffers are
/// reused for gradients): the LLW loss against `y` and all gradients. `dropout` must be the
/// masks the trace was made with.
pub fn backward(
    params: &Params<f32>,
    x: &[f32],
    trace: FastTrace,
    y: &[f32],
    dropout: Option<&Dropout<f32>>,
    threads: usize,
) -> Result<Gradients<f32>> {
    backward_weighted(params, x, trace, y, dropout, threads, &LLW_WEIGHTS)
}

/// [`backward`] with node weights `weights` in place of the LLW weights.
pub fn backward_weighted(
    params: &Params<f32>,
    x: &[f32],
    trace: FastTrace,
    y: &[f32],
    dropout: Option<&Dropout<f32>>,
    threads: usize,
    weights: &[f64; NUM_NODES],
) -> Result<Gradients<f32>> {
    let (loss, dpred) = weighted_loss_grad(&trace.pred, y, &trace.shape, weights)?;
    let mut g = backward_from(params, x, trace, &dpred, dropout, threads)?;
    g.loss = loss;
    Ok(g)
}

/// The fast backward pass from `∂L/∂pred` (`[B, T, N, F_out]`, like the trace's prediction):
/// every parameter gradient and `∂L/∂x`, the returned `loss` zero. What the TransPose-style
/// chain runs per stage ([`crate::tp`]).
pub fn backward_from(
    params: &Params<f32>,
    x: &[f32],
    trace: FastTrace,
    dpred: &[f32],
    dropout: Option<&Dropout<f32>>,
    threads: usize,
) -> Result<Gradients<f32>> {
    crate::grad::check_dpred(dpred.len(), trace.pred.len())?;
    let FastTrace {
        shape,
        dims: tdims,
        mixing,
        items,
        pred: _,
    } = trace;
    let dims = check_inputs(params, x, &shape, dropout, threads)?;
    if dims != tdims
        || items.len() != shape.batch
        || items.iter().zip(&shape.lengths).any(|(it, l)| it.len != *l)
    {
        return Err(ModelError::input(
            "trace",
            format!(
                "made for {tdims:?} and {} sequences, the parameters are {dims:?} and the \
                 batch has {}",
                items.len(),
                shape.batch
            ),
        ));
    }
    let (n, fin, h, fout) = (dims.nodes, dims.input, dims.hidden, dims.output);
    let frames = shape.frames;

    // Phase 1: per sequence.
    let recurrent_t = step_weights(params, true);
    let done = par_map(items, threads, |b, mut item| {
        let len = item.len;
        let xb = &x[b * frames * n * fin..][..len * n * fin];
        let db = &dpred[b * frames * n * fout..][..len * n * fout];
        let g = backward_item(
            params,
            &recurrent_t,
            &mut item,
            xb,
            db,
            b,
            &shape,
            dropout,
            mixing,
        );
        (item, g)
    });
    let (items, item_grads): (Vec<ItemTrace>, Vec<Option<ItemGrad>>) = done.into_iter().unzip();

    // Sum the per-sequence gradients in batch order.
    let mut grad = params.zeros_like();
    let add = |dst: &mut [f32], src: &[f32]| {
        for (d, s) in dst.iter_mut().zip(src) {
            *d += *s;
        }
    };
    let mut dx = vec![0.0; x.len()];
    for (b, g) in item_grads.iter().enumerate() {
        let Some(g) = g else { continue };
        for (dst, src) in [(&mut grad.inp, &g.inp), (&mut grad.out, &g.out)] {
            add(&mut dst.a.data, &src.a);
            add(&mut dst.w.data, &src.w);
            add(&mut dst.b.data, &src.b);
        }
        for (gl, il) in grad.layers.iter_mut().zip(&g.cells) {
            let gcells = std::iter::once(&mut gl.fwd).chain(gl.bwd.as_mut());
            for (gc, cg) in gcells.zip(il) {
                add(&mut gc.a.data, &cg.a);
                add(&mut gc.b.data, &cg.b);
                if !cg.w.is_empty() {
                    add(&mut gc.w.data, &cg.w);
                }
                if let Some(hc) = gc.hconv.as_mut() {
                    add(&mut hc.w.data, &cg.wg);
                    add(&mut hc.b.data, &cg.bg);
                }
            }
        }
        dx[b * frames * n * fin..][..g.dx.len()].copy_from_slice(&g.dx);
    }

    // Phase 2: cell weight gradients, tasks of W_COL_BLOCK columns of one half of one W.
    let g4 = 4 * h;
    let dirs = if dims.bidirectional { 2 } else { 1 };
    let blocks = g4.div_ceil(W_COL_BLOCK);
    // g-gru cells got their W gradient in phase 1.
    let lstm_layers = if params.cell == CellKind::Gru {
        0
    } else {
        dims.layers
    };
    let tasks: Vec<(usize, usize, usize, usize)> = (0..lstm_layers)
        .flat_map(|l| {
            (0..dirs).flat_map(move |d| {
                (0..2).flat_map(move |part| (0..blocks).map(move |blk| (l, d, part, blk)))
            })
        })
        .collect();
    let masked = dropout.is_some();
    let results = par_map(tasks.clone(), threads, |_, (l, d, part, blk)| {
        let c0 = blk * W_COL_BLOCK;
        let bw = W_COL_BLOCK.min(g4 - c0);
        let mut acc = vec![0.0_f32; h * bw];
        for item in &items {
            if item.len == 0 {
                continue;
            }
            let rows = item.len * n;
            let ct = &item.cells[l][d];
            let lhs = match (part, masked) {
                (0, true) => &ct.c,
                (0, false) => &item.seqs[l],
                _ => &ct.h,
            };
            gemm(
                view_mut(&mut acc, h, bw, bw),
                true,
                view(lhs, rows, h, h).transpose(),
                view(&ct.z[c0..], rows, bw, g4),
            );
        }
        acc
    });
    for ((l, d, part, blk), acc) in tasks.into_iter().zip(results) {
        let gl = &mut grad.layers[l];
        let gc = if d == 0 {
            &mut gl.fwd
        } else {
            gl.bwd.as_mut().expect("bidirectional")
        };
        let c0 = blk * W_COL_BLOCK;
        let bw = W_COL_BLOCK.min(g4 - c0);
        for i in 0..h {
            let row = (part * h + i) * g4 + c0;
            gc.w.data[row..row + bw].copy_from_slice(&acc[i * bw..(i + 1) * bw]);
        }
    }
    zero_frozen(&mut grad);
    Ok(Gradients {
        loss: 0.0,
        params: grad,
        x: dx,
    })
}

/// Backward of an AAGC over the `L` frames of one sequence (see [`fast::aagc_seq`]); returns
/// the gradients and, if `want_dx`, `∂L/∂x [L·N, F_in]`.
fn aagc_seq_backward(
    mixing: Mixing,
    a: &[f32],
    w: &[f32],
    x: &[f32],
    xw: &[f32],
    dz: &[f32],
    len: usize,
    n: usize,
    f_in: usize,
    f_out: usize,
    want_dx: bool,
) -> (AagcGrad, Vec<f32>) {
    let rows = len * n;
    let nf = n * f_out;
    let mut g = AagcGrad {
        a: vec![0.0; n * n],
        w: vec![0.0; f_in * f_out],
        b: vec![0.0; f_out],
    };
    let mut dxw = vec![0.0; rows * f_out];
    for t in 0..len {
        let dzt = &dz[t * nf..(t + 1) * nf];
        for row in dzt.chunks_exact(f_out) {
            for (gb, v) in g.b.iter_mut().zip(row) {
                *gb += *v;
            }
        }
        outer_acc(
            mixing,
            &mut g.a,
            n,
            f_out,
            dzt,
            f_out,
            &xw[t * nf..(t + 1) * nf],
            f_out,
        );
        mix(
            mixing,
            true,
            a,
            n,
            f_out,
            dzt,
            f_out,
            &mut dxw[t * nf..(t + 1) * nf],
            f_out,
        );
    }
    gemm(
        view_mut(&mut g.w, f_in, f_out, f_out),
        false,
        view(x, rows, f_in, f_in).transpose(),
        view(&dxw, rows, f_out, f_out),
    );
    let mut dx = Vec::new();
    if want_dx {
        dx = vec![0.0; rows * f_in];
        gemm(
            view_mut(&mut dx, rows, f_in, f_in),
            false,
            view(&dxw, rows, f_out, f_out),
            view(w, f_in, f_out, f_out).transpose(),
        );
    }
    (g, dx)
}

/// Phase 1 for sequence `b`; `None` for an empty sequence.
fn backward_item(
    params: &Params<f32>,
    recurrent_t: &[Vec<StepWeight<'_>>],
    item: &mut ItemTrace,
    xb: &[f32],
    dpred: &[f32],
    b: usize,
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    mixing: Mixing,
) -> Option<ItemGrad> {
    let len = item.len;
    if len == 0 {
        return None;
    }
    let (n, h) = (params.inp.a.shape[0], params.inp.w.shape[1]);
    let (fin, fout) = (params.inp.w.shape[0], params.out.b.len());
    let nh = n * h;
    let last = item.seqs.last().expect("trace has the input sequence");
    let (out, mut dseq) = aagc_seq_backward(
        mixing,
        &params.out.a.data,
        &params.out.w.data,
        last,
        &item.out_xw,
        dpred,
        len,
        n,
        h,
        fout,
        true,
    );
    let mut cells = vec![Vec::new(); params.layers.len()];
    for (l, layer) in params.layers.iter().enumerate().rev() {
        let mut dinput = vec![0.0; len * nh];
        for (d, cell) in layer.cells().enumerate() {
            let masks = dropout.map(|dr| &dr.cells[l][d]);
            if params.cell == CellKind::Gru {
                cells[l].push(gru_backward(
                    cell,
                    &item.cells[l][d],
                    &item.seqs[l],
                    &dseq,
                    &mut dinput,
                    masks,
                    b,
                    len,
                    shape.frames,
                    d == 1,
                    n,
                    h,
                    mixing,
                ));
                continue;
            }
            let g = cell_backward(
                cell,
                &recurrent_t[l][d],
                &mut item.cells[l][d],
                &item.seqs[l],
                &dseq,
                &mut dinput,
                masks,
                b,
                len,
                shape.frames,
                d == 1,
                n,
                h,
                mixing,
            );
            cells[l].push(g);
        }
        dseq = dinput;
    }
    let (inp, dx) = aagc_seq_backward(
        mixing,
        &params.inp.a.data,
        &params.inp.w.data,
        xb,
        &item.inp_xw,
        &dseq,
        len,
        n,
        fin,
        h,
        true,
    );
    Some(ItemGrad {
        inp,
        out,
        cells,
        dx,
    })
}

/// The backward recursion of one direction of one cell on one sequence. Adds the gradient of
/// the cell input into `dinput [L, N, H]`; returns `∂A`, `∂b` (and for `g-gru` `∂W_g`, `∂b_g`).
/// Leaves in `ct` what phase 2 needs: `z` = `δZ [L, N, 4H]`, `h` = the recurrent inputs of
/// every step (the masked `h_{t−1} ⊙ m_h`, zero at the first visited frame; `g-gru`: `h̃`),
/// `c` = the masked inputs `x_t ⊙ m_x` (with dropout; otherwise emptied, phase 2 reads the
/// layer input); `gates` emptied.
///
/// `g-gru` (linear gates): `δz_t = δpre_t`, `δh̃ = δz_t W_hᵀ`, `∂b_g += Σ_n δh̃`,
/// `∂A_g += δh̃ q_tᵀ`, `δq_t = A_gᵀ δh̃`, `δh_{t−1} = (δq_t W_gᵀ) ⊙ m_h`, and after the
/// recursion `∂W_g = HMᵀ δQ` in one GEMM.
fn cell_backward(
    cell: &Cell<f32>,
    w_h_t: &StepWeight<'_>,
    ct: &mut CellTrace,
    input: &[f32],
    dseq: &[f32],
    dinput: &mut [f32],
    masks: Option<&CellMasks<f32>>,
    b: usize,
    len: usize,
    frames: usize,
    backward: bool,
    n: usize,
    h: usize,
    mixing: Mixing,
) -> CellGrad {
    let (nh, g4) = (n * h, 4 * h);
    let ng = n * g4;
    let rows = len * n;
    let w = &cell.w.data;
    let mut ga = vec![0.0_f32; cell.a.data.len()];
    // g-gru: the hidden state's convolution (δh̃ of a step, δq of every step, ∂W_g, ∂b_g).
    let hconv = cell.hconv.as_ref();
    let w_g_t = hconv.map(|g| StepWeight::Plain(view(&g.w.data, h, h, h).transpose()));
    let mut dht = vec![0.0_f32; if hconv.is_some() { nh } else { 0 }];
    let mut dqs = vec![0.0_f32; if hconv.is_some() { rows * h } else { 0 }];
    let mut gbg = vec![0.0_f32; if hconv.is_some() { h } else { 0 }];
    let mut gb = vec![0.0_f32; g4];
    let mut dh_next = vec![0.0_f32; nh];
    let mut dc_next = vec![0.0_f32; nh];
    let mut dh = vec![0.0_f32; nh];
    let mut dz = vec![0.0_f32; ng];
    let zeros = vec![0.0_f32; nh];
    let mut tau = vec![0.0_f32; h];
    let order = visit_order(len, backward);
    for s in (0..len).rev() {
        let t = order[s];
        let prev = (s > 0).then(|| order[s - 1]);
        let ht = &ct.h[t * nh..(t + 1) * nh];
        let dst = &dseq[t * nh..(t + 1) * nh];
        for ((d, (hv, sv)), dn) in dh.iter_mut().zip(ht.iter().zip(dst)).zip(&dh_next) {
            let o = tanh_fast(*hv);
            *d = dn + sv * (1.0 - o * o);
        }
        let ct_c = &ct.c;
        let c_t = &ct_c[t * nh..(t + 1) * nh];
        let c_prev = prev.map_or(&zeros[..], |p| &ct_c[p * nh..(p + 1) * nh]);
        let gt = &mut ct.gates[t * ng..(t + 1) * ng];
        for r in 0..n {
            let q = r * h..(r + 1) * h;
            lstm_update_backward(
                &mut gt[r * g4..(r + 1) * g4],
                &c_t[q.clone()],
                &c_prev[q.clone()],
                &dh[q.clone()],
                &mut dc_next[q],
                &mut tau,
            );
        }
        let gt = &ct.gates[t * ng..(t + 1) * ng];
        for row in gt.chunks_exact(g4) {
            for (acc, v) in gb.iter_mut().zip(row) {
                *acc += *v;
            }
        }
        let zt = &mut ct.z[t * ng..(t + 1) * ng];
        if w_g_t.is_some() {
            // Linear gates: δz = δpre; then back through h̃ = A_g q + b_g, q = hm W_g.
            zt.copy_from_slice(gt);
            w_h_t.product(&mut dht, false, zt, n);
            for row in dht.chunks_exact(h) {
                for (acc, v) in gbg.iter_mut().zip(row) {
                    *acc += *v;
                }
            }
            let qt = &ct.hq[t * nh..(t + 1) * nh];
            outer_acc(mixing, &mut ga, n, h, &dht, h, qt, h);
            let dq = &mut dqs[t * nh..(t + 1) * nh];
            mix(mixing, true, &cell.a.data[..n * n], n, h, &dht, h, dq, h);
        } else {
            dz.fill(0.0);
            for k in 0..4 {
                let a = &cell.a.data[k * n * n..(k + 1) * n * n];
                outer_acc(
                    mixing,
                    &mut ga[k * n * n..(k + 1) * n * n],
                    n,
                    h,
                    &gt[k * h..],
                    g4,
                    &zt[k * h..],
                    g4,
                );
                mix(
                    mixing,
                    true,
                    a,
                    n,
                    h,
                    &gt[k * h..],
                    g4,
                    &mut dz[k * h..],
                    g4,
                );
            }
            zt.copy_from_slice(&dz);
        }
        if prev.is_some() {
            // δh_{t−1} = (δz_t W_hᵀ) ⊙ m_h, or for g-gru (δq_t W_gᵀ) ⊙ m_h.
            let (delta, w_t) = match &w_g_t {
                Some(w_g_t) => (&dqs[t * nh..(t + 1) * nh], w_g_t),
                None => (&ct.z[t * ng..(t + 1) * ng], w_h_t),
            };
            w_t.product(&mut dh_next, false, delta, n);
            if let Some(m) = masks {
                let mh = m.h.slice(b, t, frames, nh);
                for (v, k) in dh_next.iter_mut().zip(mh) {
                    *v *= *k;
                }
            }
        }
    }
    ct.gates = Vec::new();

    // Input gradient of all steps: (δZ W_xᵀ) ⊙ m_x.
    let w_x_t = view(&w[..h * g4], h, g4, g4).transpose();
    let dz_all = view(&ct.z, rows, g4, g4);
    match masks {
        None => gemm(view_mut(dinput, rows, h, h), true, dz_all, w_x_t),
        Some(m) => {
            let mut tmp = vec![0.0; rows * h];
            gemm(view_mut(&mut tmp, rows, h, h), false, dz_all, w_x_t);
            for t in 0..len {
                let mx = m.x.slice(b, t, frames, nh);
                let seg = t * nh..(t + 1) * nh;
                for ((d, v), k) in dinput[seg.clone()].iter_mut().zip(&tmp[seg]).zip(mx) {
                    *d += v * k;
                }
            }
        }
    }

    // Phase 2 operands: masked h_{t−1} in place of h, masked x_t in place of c.
    let hs = &mut ct.h;
    let shift = |hs: &mut Vec<f32>, t: usize, from: Option<usize>| match from {
        Some(p) => hs.copy_within(p * nh..(p + 1) * nh, t * nh),
        None => hs[t * nh..(t + 1) * nh].fill(0.0),
    };
    if backward {
        for t in 0..len {
            shift(hs, t, (t + 1 < len).then_some(t + 1));
        }
    } else {
        for t in (0..len).rev() {
            shift(hs, t, t.checked_sub(1));
        }
    }
    if let Some(m) = masks {
        for t in 0..len {
            let mh = m.h.slice(b, t, frames, nh);
            for (v, k) in hs[t * nh..(t + 1) * nh].iter_mut().zip(mh) {
                *v *= *k;
            }
        }
    }
    ct.c = masked_input(input, masks, b, len, frames, nh).unwrap_or_default();
    let mut gwg = Vec::new();
    if hconv.is_some() {
        // ∂W_g = HMᵀ δQ over all steps; phase 2's recurrent operand is h̃, not hm.
        gwg = vec![0.0_f32; h * h];
        gemm(
            view_mut(&mut gwg, h, h, h),
            false,
            view(&ct.h, rows, h, h).transpose(),
            view(&dqs, rows, h, h),
        );
        ct.h = std::mem::take(&mut ct.hg);
        ct.hq = Vec::new();
    }
    CellGrad {
        a: ga,
        b: gb,
        wg: gwg,
        bg: gbg,
        ..CellGrad::default()
    }
}

/// The backward recursion of one direction of one `g-gru` cell on one sequence (trace of
/// `aagc_model::fast`'s `gru_forward`: `z`, `gates` = r, z, n, `c` = q, `h`). Adds the gradient
/// of the cell input into `dinput [L, N, H]`; returns (`∂A [1, N, N]`, `∂b [3H]`,
/// `∂W [2H, 3H]`) of this sequence (derivation in [`crate::grad`]). `∂W` by per-sequence
/// GEMMs after the recursion: `∂W_x = (X ⊙ M_x)ᵀ δZ`, `∂W_h[:, r,z] = HMᵀ δZ[:, r,z]`,
/// `∂W_hn = RHᵀ δQ`, with HM the masked `h_{t−1}` and RH = r ⊙ HM of every step.
fn gru_backward(
    cell: &Cell<f32>,
    ct: &CellTrace,
    input: &[f32],
    dseq: &[f32],
    dinput: &mut [f32],
    masks: Option<&CellMasks<f32>>,
    b: usize,
    len: usize,
    frames: usize,
    backward: bool,
    n: usize,
    h: usize,
    mixing: Mixing,
) -> CellGrad {
    let (nh, g3) = (n * h, 3 * h);
    let ng = n * g3;
    let rows = len * n;
    let w = &cell.w.data;
    let a = &cell.a.data[..n * n];
    let w_h_rz_t = view(&w[h * g3..], h, 2 * h, g3).transpose();
    let w_hn_t = view(&w[h * g3 + 2 * h..], h, h, g3).transpose();
    let mut ga = vec![0.0_f32; n * n];
    let mut gb = vec![0.0_f32; g3];
    let mut dzs = vec![0.0_f32; rows * g3];
    let mut dqs = vec![0.0_f32; rows * h];
    let mut hms = vec![0.0_f32; rows * h];
    let mut rhs = vec![0.0_f32; rows * h];
    let mut dh_next = vec![0.0_f32; nh];
    let mut dh = vec![0.0_f32; nh];
    let mut drh = vec![0.0_f32; nh];
    let mut dhm = vec![0.0_f32; nh];
    let zeros = vec![0.0_f32; nh];
    let order = visit_order(len, backward);
    for s in (0..len).rev() {
        let t = order[s];
        let prev = (s > 0).then(|| order[s - 1]);
        let h_prev = prev.map_or(&zeros[..], |p| &ct.h[p * nh..(p + 1) * nh]);
        let gt = &ct.gates[t * ng..(t + 1) * ng];
        let qt = &ct.c[t * nh..(t + 1) * nh];
        let hm = &mut hms[t * nh..(t + 1) * nh];
        match masks {
            Some(m) => {
                let mh = m.h.slice(b, t, frames, nh);
                for ((o, v), k) in hm.iter_mut().zip(h_prev).zip(mh) {
                    *o = v * k;
                }
            }
            None => hm.copy_from_slice(h_prev),
        }
        let rh = &mut rhs[t * nh..(t + 1) * nh];
        for r in 0..n {
            for j in 0..h {
                rh[r * h + j] = gt[r * g3 + j] * hm[r * h + j];
            }
        }
        let dst = &dseq[t * nh..(t + 1) * nh];
        for ((d, dn), sv) in dh.iter_mut().zip(&dh_next).zip(dst) {
            *d = dn + sv;
        }
        let dz = &mut dzs[t * ng..(t + 1) * ng];
        for r in 0..n {
            for j in 0..h {
                let q = r * h + j;
                let zg = gt[r * g3 + h + j];
                let nv = gt[r * g3 + 2 * h + j];
                let d = dh[q];
                dz[r * g3 + 2 * h + j] = d * (1.0 - zg) * (1.0 - nv * nv);
                dz[r * g3 + h + j] = d * (h_prev[q] - nv) * zg * (1.0 - zg);
                dh_next[q] = d * zg;
            }
        }
        outer_acc(mixing, &mut ga, n, h, &dz[2 * h..], g3, qt, h);
        let dq = &mut dqs[t * nh..(t + 1) * nh];
        mix(mixing, true, a, n, h, &dz[2 * h..], g3, dq, h);
        gemm(
            view_mut(&mut drh, n, h, h),
            false,
            view(dq, n, h, h),
            w_hn_t,
        );
        for r in 0..n {
            for j in 0..h {
                let q = r * h + j;
                let rg = gt[r * g3 + j];
                dz[r * g3 + j] = drh[q] * hm[q] * rg * (1.0 - rg);
                dhm[q] = drh[q] * rg;
            }
        }
        for row in dz.chunks_exact(g3) {
            for (acc, v) in gb.iter_mut().zip(row) {
                *acc += *v;
            }
        }
        if prev.is_some() {
            gemm(
                view_mut(&mut dhm, n, h, h),
                true,
                view(dz, n, 2 * h, g3),
                w_h_rz_t,
            );
            match masks {
                Some(m) => {
                    let mh = m.h.slice(b, t, frames, nh);
                    for ((d, v), k) in dh_next.iter_mut().zip(&dhm).zip(mh) {
                        *d += v * k;
                    }
                }
                None => {
                    for (d, v) in dh_next.iter_mut().zip(&dhm) {
                        *d += v;
                    }
                }
            }
        }
    }
    // Input gradient of all steps: (δZ W_xᵀ) ⊙ m_x.
    let w_x_t = view(&w[..h * g3], h, g3, g3).transpose();
    let dz_all = view(&dzs, rows, g3, g3);
    match masks {
        None => gemm(view_mut(dinput, rows, h, h), true, dz_all, w_x_t),
        Some(m) => {
            let mut tmp = vec![0.0; rows * h];
            gemm(view_mut(&mut tmp, rows, h, h), false, dz_all, w_x_t);
            for t in 0..len {
                let mx = m.x.slice(b, t, frames, nh);
                let seg = t * nh..(t + 1) * nh;
                for ((d, v), k) in dinput[seg.clone()].iter_mut().zip(&tmp[seg]).zip(mx) {
                    *d += v * k;
                }
            }
        }
    }
    // Weight gradient of this sequence.
    let mut gw = vec![0.0_f32; 2 * h * g3];
    let xin = masked_input(input, masks, b, len, frames, nh);
    let xin = xin.as_deref().unwrap_or(input);
    gemm(
        view_mut(&mut gw, h, g3, g3),
        false,
        view(xin, rows, h, h).transpose(),
        dz_all,
    );
    let (_, gw_h) = gw.split_at_mut(h * g3);
    gemm(
        view_mut(gw_h, h, 2 * h, g3),
        false,
        view(&hms, rows, h, h).transpose(),
        view(&dzs, rows, 2 * h, g3),
    );
    gemm(
        view_mut(&mut gw_h[2 * h..], h, h, g3),
        false,
        view(&rhs, rows, h, h).transpose(),
        view(&dqs, rows, h, h),
    );
    CellGrad {
        a: ga,
        b: gb,
        w: gw,
        ..CellGrad::default()
    }
}

/// Backward of the elementwise LSTM update of one node: `gates [4H]` holds the activated
/// i, f, g, o and is overwritten with the pre-activation gradients; `c`, `c_prev` the cell
/// states, `dh = ∂L/∂h_t`; `dc` holds `∂L/∂c_t` from the next visited step on entry and
/// `∂L/∂c_{t−1}` on return (all `[H]`).
#[inline]
fn lstm_update_backward(
    gates: &mut [f32],
    c: &[f32],
    c_prev: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    tau: &mut [f32],
) {
    let hn = c.len();
    for (t, cv) in tau.iter_mut().zip(c) {
        *t = tanh_fast(*cv);
    }
    let (ig, rest) = gates.split_at_mut(hn);
    let (fg, rest) = rest.split_at_mut(hn);
    let (gg, og) = rest.split_at_mut(hn);
    let (og, c_prev, dh, dc, tau) = (
        &mut og[..hn],
        &c_prev[..hn],
        &dh[..hn],
        &mut dc[..hn],
        &tau[..hn],
    );
    for j in 0..hn {
        let (i_v, f_v, g_v, o_v) = (ig[j], fg[j], gg[j], og[j]);
        let t = tau[j];
        let dct = dc[j] + dh[j] * o_v * (1.0 - t * t);
        ig[j] = dct * g_v * i_v * (1.0 - i_v);
        fg[j] = dct * c_prev[j] * f_v * (1.0 - f_v);
        gg[j] = dct * i_v * (1.0 - g_v * g_v);
        og[j] = dh[j] * t * o_v * (1.0 - o_v);
        dc[j] = dct * f_v;
    }
}

#[cfg(test)]
mod tests {
    //! Fast backward vs the reference backward ([`crate::grad`], run in f64 on the same
    //! parameters widened exactly), the shared suite of CONVENTIONS.md item 2 for gradients.
    use super::*;
    use crate::grad;
    use aagc_model::ModelConfig;
    use aagc_testkit::{max_abs, max_rel};
    use proptest::prelude::*;

    /// Fast f32 gradient vs f64 reference gradient, per tensor: max abs error / max abs
    /// reference value (the brief's bound).
    const GRAD_REL_TOL: f64 = 1e-4;
    /// Fast f32 loss vs f64 reference loss, relative.
    const LOSS_REL_TOL: f64 = 1e-5;
    /// Loop vs GEMM mixing, per tensor, same measure (both f32).
    const MIXING_REL_TOL: f64 = 1e-4;

    use aagc_model::testing::{Case, DropDraw as Drop, ParamDraw};

    /// Parameters uniform in ±`range` (`range = 0`: the initialisation), inputs and targets
    /// uniform in ±1.
    fn case(
        config: &ModelConfig,
        frames: usize,
        lengths: Vec<usize>,
        drop: Drop,
        range: f32,
        seed: u64,
    ) -> Case {
        let draw = if range > 0.0 {
            ParamDraw::Uniform(range)
        } else {
            ParamDraw::Init
        };
        aagc_model::testing::case(config, frames, lengths, draw, drop, seed)
    }

    fn reference64(c: &Case) -> Gradients<f64> {
        let d = c.dropout64();
        grad::loss_and_grad(
            &c.params.cast::<f64>(),
            &c.x64(),
            &c.y64(),
            &c.shape,
            d.as_ref(),
        )
        .unwrap()
    }

    fn fast(c: &Case, mixing: Mixing, threads: usize) -> Gradients<f32> {
        loss_and_grad_with(
            &c.params,
            &c.x,
            &c.y,
            &c.shape,
            c.dropout.as_ref(),
            FastOptions { threads, mixing },
        )
        .unwrap()
    }

    /// Worst per-tensor relative error of `g` against `want` (parameters and `x`), with the
    /// name of the worst tensor; asserts the loss.
    ///
    /// A tensor's error is its max abs error over the max abs reference value, except for a
    /// bias (`….b`), whose scale is the max over its whole layer (`A`, `W` and `b`). A bias
    /// gradient is the plain sum of the layer's pre-activation gradients over every frame and
    /// node, so it alone can cancel to far below its terms. At hidden size 1 it is one entry:
    /// a sum of ~0.01-sized terms that came to 2e-5 missed 1e-4 of itself by f32 rounding
    /// (proptest, seed 234). Measured over 2,700 drawn cases, its error against the layer
    /// stays below 4e-6.
    fn compare(g: &Gradients<f32>, want: &Gradients<f64>) -> Result<(f64, String), String> {
        let el = (g.loss as f64 - want.loss).abs() / want.loss.abs();
        if el >= LOSS_REL_TOL {
            return Err(format!("loss {} vs {}: rel {el:e}", g.loss, want.loss));
        }
        let reference = want.params.tensors();
        let layer_scale = |bias: &str| {
            let layer = &bias[..bias.len() - 1];
            reference
                .iter()
                .filter(|(name, _)| name.starts_with(layer))
                .flat_map(|(_, t)| t.data.iter())
                .fold(0.0_f64, |m, v| m.max(v.abs()))
        };
        let mut worst = (max_rel(&g.x, &want.x), "x".to_string());
        for ((name, a), (_, b)) in g.params.tensors().into_iter().zip(&reference) {
            let e = if name.ends_with(".b") && layer_scale(&name) > 0.0 {
                max_abs(&a.data, &b.data) / layer_scale(&name)
            } else {
                max_rel(&a.data, &b.data)
            };
            if e > worst.0 {
                worst = (e, name);
            }
        }
        if worst.0 >= GRAD_REL_TOL {
            return Err(format!("grad.{}: rel err {:e}", worst.1, worst.0));
        }
        Ok(worst)
    }

    fn check(name: &str, c: &Case) {
        let want = reference64(c);
        let loop1 = fast(c, Mixing::Loop, 1);
        for mixing in [Mixing::Loop, Mixing::Gemm] {
            let g = fast(c, mixing, 1);
            match compare(&g, &want) {
                Ok((e, worst)) => println!(
                    "{name} {mixing:?}: loss {:.5}, worst tensor grad.{worst} rel err {e:.2e}",
                    g.loss
                ),
                Err(msg) => panic!("{name} {mixing:?}: {msg}"),
            }
            for ((tn, a), (_, b)) in g.params.tensors().into_iter().zip(loop1.params.tensors()) {
                let b64: Vec<f64> = b.data.iter().map(|v| *v as f64).collect();
                let e = max_rel(&a.data, &b64);
                assert!(e < MIXING_REL_TOL, "{name} loop vs gemm grad.{tn}: {e:e}");
            }
        }
        // Padding frames get exactly zero input gradient.
        let per = 15 * 12;
        for (b, &len) in c.shape.lengths.iter().enumerate() {
            let o = b * c.shape.frames * per;
            assert!(
                loop1.x[o + len * per..o + c.shape.frames * per]
                    .iter()
                    .all(|v| *v == 0.0)
            );
        }
    }

    /// Table: hidden sizes, directions, layers, paddings, both dropout forms; random
    /// parameters (gates away from saturation) and the `small` preset at its own init.
    #[test]
    fn gradients_match_reference() {
        let bi = |h: usize| ModelConfig::with_hidden("t", h);
        let causal = |h: usize| ModelConfig {
            bidirectional: false,
            ..ModelConfig::with_hidden("t", h)
        };
        let three = ModelConfig {
            layers: 3,
            ..ModelConfig::with_hidden("t", 5)
        };
        let small = ModelConfig::preset("small").unwrap();
        let cases = [
            ("H=4 bi", bi(4), 6, vec![6, 4], Drop::None, 0.4),
            ("H=4 bi", bi(4), 6, vec![6, 4], Drop::PerStep, 0.4),
            ("H=8 bi", bi(8), 7, vec![3, 7, 0], Drop::Shared, 0.3),
            ("H=6 causal", causal(6), 5, vec![5, 2], Drop::PerStep, 0.4),
            ("H=5 bi 3 layers", three, 4, vec![4, 3], Drop::Shared, 0.4),
            ("small init", small.clone(), 6, vec![6, 3], Drop::None, 0.0),
            (
                "small init",
                small.clone(),
                6,
                vec![6, 3],
                Drop::PerStep,
                0.0,
            ),
            ("small random", small, 5, vec![5, 5], Drop::Shared, 0.1),
            // From here the per-step products run on the packed kernel.
            (
                "H=128 bi",
                bi(fast::PACKED_STEP_MIN_HIDDEN),
                3,
                vec![3, 2],
                Drop::PerStep,
                0.3,
            ),
        ];
        for (i, (name, config, frames, lengths, drop, range)) in cases.into_iter().enumerate() {
            let label = format!("{name} T={frames} lengths {lengths:?} dropout {drop:?}");
            let c = case(&config, frames, lengths, drop, range, 20 + i as u64);
            check(&label, &c);
        }
    }

    /// The baseline kinds against the reference backward, through the fast kernels: gcn-lstm
    /// and flat-lstm (their frozen `A` gradients exactly zero), gru and g-gru (also bitwise the
    /// same for 1 and 3 threads); and the uniform (no-LLW) loss, fast vs reference.
    #[test]
    fn baselines_and_uniform_loss_match_reference() {
        let tiny_flat = ModelConfig {
            hidden: 6,
            ..ModelConfig::preset("flat-lstm").unwrap()
        };
        let cases = [
            (
                "gcn-lstm init",
                ModelConfig::preset("gcn-lstm").unwrap(),
                Drop::PerStep,
                0.0,
            ),
            (
                "gcn-lstm H=5 random",
                ModelConfig {
                    hidden: 5,
                    ..ModelConfig::preset("gcn-lstm").unwrap()
                },
                Drop::Shared,
                0.4,
            ),
            (
                "flat-lstm init",
                ModelConfig::preset("flat-lstm").unwrap(),
                Drop::PerStep,
                0.0,
            ),
            ("flat-lstm H=6 random", tiny_flat, Drop::None, 0.4),
        ];
        for (i, (name, config, drop, range)) in cases.into_iter().enumerate() {
            let c = case(&config, 6, vec![6, 3], drop, range, 60 + i as u64);
            check(name, &c);
            let g = fast(&c, Mixing::Gemm, 2);
            for (tn, t) in g.params.tensors() {
                if tn.ends_with(".A") {
                    assert!(t.data.iter().all(|v| *v == 0.0), "{name}: {tn} not frozen");
                }
            }
        }
        // gru, then g-gru (the paper's G-GRU: linear gates, the hidden state's convolution).
        for (k, preset) in ["gru", "g-gru"].into_iter().enumerate() {
            let tiny = ModelConfig {
                hidden: 6,
                ..ModelConfig::preset(preset).unwrap()
            };
            let init = ModelConfig::preset(preset).unwrap();
            let cases = [
                ("H=6 random", tiny.clone(), vec![5, 2], Drop::PerStep, 0.4),
                ("H=6 random", tiny.clone(), vec![5, 0, 4], Drop::Shared, 0.4),
                ("H=6 random", tiny, vec![5, 5], Drop::None, 0.4),
                ("init", init, vec![5, 3], Drop::PerStep, 0.0),
                // The packed `W_hᵀ` of g-gru's δh̃ (a gru keeps its own products).
                (
                    "H=128 random",
                    ModelConfig {
                        hidden: fast::PACKED_STEP_MIN_HIDDEN,
                        ..ModelConfig::preset(preset).unwrap()
                    },
                    vec![3, 2],
                    Drop::Shared,
                    0.3,
                ),
            ];
            for (i, (what, config, lengths, drop, range)) in cases.into_iter().enumerate() {
                let name = format!("{preset} {what}");
                let c = case(
                    &config,
                    5,
                    lengths,
                    drop,
                    range,
                    70 + 10 * k as u64 + i as u64,
                );
                check(&name, &c);
                let one = fast(&c, Mixing::Gemm, 1);
                assert_eq!(fast(&c, Mixing::Gemm, 3), one, "{name}: threads");
            }
        }
        // Uniform loss: fast vs reference, both weighted by 1.0.
        use crate::loss::UNIFORM_WEIGHTS;
        let c = case(
            &ModelConfig::with_hidden("u", 5),
            6,
            vec![6, 4],
            Drop::Shared,
            0.4,
            71,
        );
        let w = |v: &[f32]| v.iter().map(|v| *v as f64).collect::<Vec<_>>();
        let d64 = c.dropout.as_ref().map(Dropout::cast::<f64>);
        let want = grad::loss_and_grad_weighted(
            &c.params.cast::<f64>(),
            &w(&c.x),
            &w(&c.y),
            &c.shape,
            d64.as_ref(),
            &UNIFORM_WEIGHTS,
        )
        .unwrap();
        let g = loss_and_grad_weighted(
            &c.params,
            &c.x,
            &c.y,
            &c.shape,
            c.dropout.as_ref(),
            2,
            &UNIFORM_WEIGHTS,
        )
        .unwrap();
        let (e, worst) = compare(&g, &want).unwrap();
        println!(
            "uniform loss {:.4}: worst tensor grad.{worst} rel err {e:.2e}",
            g.loss
        );
        let llw = loss_and_grad(&c.params, &c.x, &c.y, &c.shape, c.dropout.as_ref(), 2).unwrap();
        assert!(
            g.loss > llw.loss,
            "uniform weights are ≥ the LLW weights, most > 1 ⇒ larger loss"
        );
    }

    /// Every thread count gives bitwise identical loss and gradients, for both mixings, with
    /// W_COL_BLOCK splitting `W` into several tasks (4H = 512 > 256 columns).
    #[test]
    fn threads_are_bitwise_identical() {
        let config = ModelConfig::with_hidden("t", 128);
        let c = case(&config, 5, vec![5, 2, 4, 0, 3], Drop::PerStep, 0.1, 7);
        for mixing in [Mixing::Loop, Mixing::Gemm] {
            let one = fast(&c, mixing, 1);
            for threads in [2, 3, 7] {
                assert_eq!(
                    fast(&c, mixing, threads),
                    one,
                    "{mixing:?} threads {threads}"
                );
            }
        }
    }

    /// The golden file (independent float64 JAX gradients of a tiny network) against the fast
    /// f32 backward.
    #[test]
    fn golden_gradients() {
        let grad::golden::Golden {
            params,
            x,
            y,
            shape,
            want,
        } = grad::golden::load();
        let narrow = |v: &[f64]| v.iter().map(|v| *v as f32).collect::<Vec<_>>();
        let g = loss_and_grad(
            &params.cast::<f32>(),
            &narrow(&x),
            &narrow(&y),
            &shape,
            None,
            2,
        )
        .unwrap();
        let (e, worst) = compare(&g, &want).unwrap();
        println!("golden vs fast f32: worst tensor grad.{worst} rel err {e:.2e}");
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let c = case(
            &ModelConfig::with_hidden("e", 2),
            3,
            vec![3, 1],
            Drop::None,
            0.3,
            8,
        );
        let trace = fast::forward_trace(&c.params, &c.x, &c.shape, None, 1).unwrap();
        let other = Params::<f32>::init(&ModelConfig::with_hidden("e", 3), 0).unwrap();
        let e = backward(&other, &c.x, trace.clone(), &c.y, None, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("trace"), "{e}");
        let e = backward(&c.params, &c.x, trace.clone(), &c.y[1..], None, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`y`"), "{e}");
        let e = backward(&c.params, &c.x, trace, &c.y, None, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("threads"), "{e}");
    }

    fn arb_drop() -> impl Strategy<Value = Drop> {
        prop_oneof![Just(Drop::None), Just(Drop::Shared), Just(Drop::PerStep)]
    }

    /// The case proptest once shrank to: a one-entry bias gradient that cancels. It meets
    /// the bound against its layer, and misses it against itself (so the layer scale is what
    /// lets this case pass, and the fast kernel is otherwise right on it).
    #[test]
    fn a_cancelling_one_entry_bias_is_measured_against_its_layer() {
        let config = ModelConfig {
            layers: 1,
            bidirectional: false,
            ..ModelConfig::with_hidden("prop", 1)
        };
        let c = case(&config, 2, vec![1, 0], Drop::None, 0.4, 234);
        let g = fast(&c, Mixing::Loop, 1);
        let want = reference64(&c);
        compare(&g, &want).unwrap();
        let (a, b) = (&g.params.inp.b.data, &want.params.inp.b.data);
        assert!(b[0].abs() < 1e-4, "the bias gradient cancels: {}", b[0]);
        assert!(max_rel(a, b) > GRAD_REL_TOL, "{} vs {}", a[0], b[0]);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]
        /// Random small networks, batches (at least one valid frame), masks, mixings, threads.
        #[test]
        fn random_networks_match_reference(
            hidden in 1usize..9,
            layers in 1usize..4,
            bidirectional in any::<bool>(),
            frames in 1usize..6,
            raw_lengths in proptest::collection::vec(0usize..6, 1..4),
            drop in arb_drop(),
            gemm_mixing in any::<bool>(),
            threads in 1usize..4,
            seed in 0u64..1000,
        ) {
            let config = ModelConfig {
                layers,
                bidirectional,
                ..ModelConfig::with_hidden("prop", hidden)
            };
            let mut lengths: Vec<usize> = raw_lengths.iter().map(|l| l % (frames + 1)).collect();
            lengths[0] = lengths[0].max(1);
            let c = case(&config, frames, lengths, drop, 0.4, seed);
            let mixing = if gemm_mixing { Mixing::Gemm } else { Mixing::Loop };
            let g = fast(&c, mixing, threads);
            if let Err(msg) = compare(&g, &reference64(&c)) {
                return Err(TestCaseError::fail(msg));
            }
            prop_assert_eq!(&g, &fast(&c, mixing, 1));
        }
    }
}
