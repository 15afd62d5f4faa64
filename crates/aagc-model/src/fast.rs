//! The fast CPU forward pass (f32, faer GEMM and the packed kernel, threads over the batch),
//! with the semantics of the reference forward ([`crate::reference`]): same parameters, same
//! padding rule (padding frames are never visited, the prediction there is zero), same dropout
//! masks applied at the same places. It also records the [`FastTrace`] that the fast backward
//! of `aagc_train::fast_grad` consumes.
//!
//! # Shapes
//! - input `x [B, T, N, F_in]` (row-major flat; pelvis-normalised IMU features, DESIGN.md),
//! - output `[B, T, N, F_out]`, zero on padding frames `t ≥ lengths[b]`,
//! - every cell has `In = H` input features (the input AAGC maps `F_in → H`), so a cell's
//!   `W [2H, 4H]` splits into `W_x = W[0..H, :]` and `W_h = W[H..2H, :]`.
//!
//! # How it is computed (one sequence `b` of `L = lengths[b]` valid frames)
//! 1. Input AAGC: one GEMM `X W` over all valid frames (`[L·N, F_in] × [F_in, H]`), then
//!    `A (X_t W) + b` per frame (the adjacency acts after the projection, so this is exact).
//! 2. Per cell, the input projection of **all** steps is hoisted out of the recurrence:
//!    `Z = (X ⊙ M_x) W_x` as one GEMM `[L·N, H] × [H, 4H]`. Per step only the recurrent part
//!    is added, `z_t += (h_{t−1} ⊙ m_h) W_h` (`[N, H] × [H, 4H]`, skipped at the direction's
//!    first frame where `h_{t−1} = 0`; from `H =` [`PACKED_STEP_MIN_HIDDEN`] on the packed
//!    kernel with `W_h` packed once per pass, [`StepWeight`]); then the per-gate adjacency mixing
//!    `pre_k = A[k] z_t[:, kH..(k+1)H] + b_k` ([`Mixing`]: a tight axpy loop or one small faer
//!    GEMM per gate) and the elementwise LSTM update. Since `A[k] ([x, h] W)_k =
//!    A[k] (x W_x)_k + A[k] (h W_h)_k`, this equals the reference's `A[k] (xh W)_k` up to
//!    rounding.
//! 3. Output AAGC: one GEMM over all valid frames, then the per-frame mixing.
//!
//! The hoisted GEMMs are per sequence (`[L·N, In]`), not one `[B·T·N, In]` GEMM for the whole
//! batch: the same flops (M = L·N is already 1,920 rows at T = 128), but sequences stay
//! independent through the whole network, so one worker can run a sequence end to end, the
//! result cannot depend on how the batch is split, and padding rows never enter a GEMM.
//!
//! Only valid frames are computed and stored (padding rows never enter a GEMM), so values on
//! padding frames of `x` cannot leak into the result, not even NaN.
//!
//! # Threads and determinism
//! Sequences are independent through the whole forward pass, so `threads` workers take whole
//! sequences from a shared counter ([`par_map`]); every sequence is computed by the same
//! sequential code (faer with `Par::Seq`, the packed kernel on one thread) whichever worker
//! runs it, so the result is **bitwise identical for every thread count** on a given machine
//! and build. `threads = 1` spawns no thread; `threads > B` is clamped to `B`; `threads = 0`
//! is an error.
//!
//! # Rounding
//! All arithmetic is f32; GEMMs accumulate in f32 (faer's blocked order, or the packed
//! kernel's `k` order for the per-step products from [`PACKED_STEP_MIN_HIDDEN`]), and σ /
//! tanh are the branch-free [`sigmoid_fast`] / [`tanh_fast`] of [`crate::kernels`] (≤ 3 ulp,
//! tested; glibc's `tanhf` was half the forward's time), so results differ from the reference
//! in the last bits (tests: < 1e-5 relative to the f64 reference, paper size included). One
//! documented difference beyond rounding: `sigmoid_fast(x)` for `x < −80` is `≈ 1.8e−35` where the
//! reference gives a value in `[0, 1.8e−35)`, which keeps subnormals out of the recurrence.
//!
//! # Cell kinds
//! `aagc-lstm`, `gcn-lstm` and `flat-lstm` run the code above (their fixed `A` are ordinary
//! values; `flat-lstm` has `N = 1`). `g-gru` runs it too, with two changes per step: the
//! recurrent input is the hidden state's convolution `h̃ = A_g ((h_{t−1} ⊙ m_h) W_g) + b_g`
//! (a `[N, H] × [H, H]` GEMM and one mixing; at the first frame `h̃ = b_g`, so the recurrent
//! GEMM is never skipped), `z_t += h̃ W_h`, and the gates are linear (`pre = z_t + b`, no
//! mixing). `gru` runs its own recurrence (`gru_forward`, same
//! hoisting: `X W_x` for all steps in one GEMM, per step two small GEMMs for the hidden
//! part), dispatched on [`Params::cell`]. [`cell_sequence`] (one cell on its own) is
//! AAGC-LSTM only.
//!
//! # Performance note (x86-64)
//! faer's AVX-512 kernels leave the upper vector-register state dirty; every GEMM here is
//! followed by `vzeroupper` ([`crate::kernels::clear_upper_simd_state`]), without which this crate's SSE code
//! ran up to 12× slower.

use crate::config::CellKind;
use crate::error::{ModelError, Result};
use faer::MatRef;

use crate::kernels::{
    Mixing, gemm, lstm_update, mix, par_map, sigmoid_fast, tanh_fast, view, view_mut,
};
use crate::packed::{Isa, PackedMatrix, gemm_packed};
use crate::params::{Cell, Dims, Params};
use crate::reference::{CellMasks, Dropout, SeqShape};

/// Options of the fast kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastOptions {
    /// Worker threads over the batch (1 = run on the calling thread). Results do not depend on
    /// it.
    pub threads: usize,
    /// How the adjacency mixing is computed.
    pub mixing: Mixing,
}

impl Default for FastOptions {
    /// One thread, [`Mixing::Gemm`].
    fn default() -> Self {
        FastOptions {
            threads: 1,
            mixing: Mixing::default(),
        }
    }
}

/// What one cell (layer, direction) computed on one sequence, for the backward pass. Indexed by
/// **frame** `t < L` (not by visiting order), row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellTrace {
    /// `[L, N, 4H]`: `z_t = (x_t ⊙ m_x) W_x + (h_{t−1} ⊙ m_h) W_h` (the reference's `xh W`).
    pub z: Vec<f32>,
    /// `[L, N, 4H]`: activated gates `i, f, g, o` (σ, σ, tanh, σ).
    pub gates: Vec<f32>,
    /// `[L, N, H]`: cell state `c_t`.
    pub c: Vec<f32>,
    /// `[L, N, H]`: hidden state `h_t = tanh(c_t) ⊙ o` (unmasked).
    pub h: Vec<f32>,
    /// `g-gru` only (empty otherwise), `[L, N, H]`: `q_t = (h_{t−1} ⊙ m_h) W_g`.
    pub hq: Vec<f32>,
    /// `g-gru` only, `[L, N, H]`: `h̃_t = A_g q_t + b_g`, the gates' recurrent input.
    pub hg: Vec<f32>,
}

/// Everything the fast forward computed on one sequence (its `L` valid frames only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ItemTrace {
    /// Valid frames `L`.
    pub len: usize,
    /// `[L, N, H]`: `X W` of the input AAGC.
    pub inp_xw: Vec<f32>,
    /// `layers + 1` sequences `[L, N, H]`: `seqs[0]` = input-AAGC output, `seqs[l + 1]` = output
    /// of LSTM layer `l` (sum of directions).
    pub seqs: Vec<Vec<f32>>,
    /// `cells[layer][direction]` (0 = forward, 1 = backward).
    pub cells: Vec<Vec<CellTrace>>,
    /// `[L, N, F_out]`: `L W` of the output AAGC.
    pub out_xw: Vec<f32>,
}

/// The fast forward's record of a batch, consumed by the fast backward pass.
#[derive(Clone, Debug, PartialEq)]
pub struct FastTrace {
    /// The batch shape.
    pub shape: SeqShape,
    /// The sizes.
    pub dims: Dims,
    /// The mixing the forward used (the backward uses the same).
    pub mixing: Mixing,
    /// One per sequence, in batch order.
    pub items: Vec<ItemTrace>,
    /// `[B, T, N, F_out]`: the prediction (zero on padding).
    pub pred: Vec<f32>,
}

/// Checks the arguments shared by the fast forward and backward; returns the sizes.
pub fn check_inputs(
    params: &Params<f32>,
    x: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    threads: usize,
) -> Result<Dims> {
    let dims = params.dims()?;
    shape.check()?;
    if threads == 0 {
        return Err(ModelError::input("threads", "must be at least 1"));
    }
    crate::reference::check_input(&dims, shape, x, dropout)?;
    Ok(dims)
}

/// The fast forward: prediction `[B, T, N, F_out]` for `x [B, T, N, F_in]`, zero on padding
/// frames, same semantics and dropout as [`crate::reference::forward`]. Keeps no trace (the
/// memory of one cell's hoisted projection per sequence and worker). `threads ≥ 1` workers
/// over the batch; the result does not depend on `threads`.
pub fn forward(
    params: &Params<f32>,
    x: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    threads: usize,
) -> Result<Vec<f32>> {
    let opts = FastOptions {
        threads,
        ..FastOptions::default()
    };
    if params.is_tp() {
        let mut outs = crate::tp::forward_with(params, x, dropout, |p, x, d| {
            Ok(run(p, x, shape, d, opts, Keep::Nothing)?.pred)
        })?;
        return Ok(outs.pop().expect("three stages"));
    }
    Ok(run(params, x, shape, dropout, opts, Keep::Nothing)?.pred)
}

/// The fast forward keeping the [`FastTrace`] for the backward pass, default [`Mixing`].
pub fn forward_trace(
    params: &Params<f32>,
    x: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    threads: usize,
) -> Result<FastTrace> {
    let opts = FastOptions {
        threads,
        ..FastOptions::default()
    };
    run(params, x, shape, dropout, opts, Keep::All)
}

/// [`forward_trace`] with explicit [`FastOptions`] (the mixing kernel, for tests and benches).
pub fn forward_trace_with(
    params: &Params<f32>,
    x: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    opts: FastOptions,
) -> Result<FastTrace> {
    run(params, x, shape, dropout, opts, Keep::All)
}

/// What the fast forward keeps of each sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Keep {
    /// The prediction only.
    Nothing,
    /// The prediction and the last layer's output (`seqs = [u_L]`).
    Last,
    /// Everything the backward pass reads.
    All,
}

/// The fast forward (no dropout) returning, besides the prediction `[B, T, N, F_out]`, each
/// sequence's last recurrent layer output `u_L [L_b, N, H]` (sum of the directions): the
/// features the root-motion head reads ([`crate::root`]). Keeps no other trace.
pub fn forward_features(
    params: &Params<f32>,
    x: &[f32],
    shape: &SeqShape,
    threads: usize,
) -> Result<(Vec<f32>, Vec<Vec<f32>>)> {
    let opts = FastOptions {
        threads,
        ..FastOptions::default()
    };
    if params.is_tp() {
        return Err(ModelError::input(
            "params",
            "a transpose pipeline has no root-motion features",
        ));
    }
    let trace = run(params, x, shape, None, opts, Keep::Last)?;
    let features = trace
        .items
        .into_iter()
        .map(|mut item| item.seqs.pop().unwrap_or_default())
        .collect();
    Ok((trace.pred, features))
}

fn run(
    params: &Params<f32>,
    x: &[f32],
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    opts: FastOptions,
    keep: Keep,
) -> Result<FastTrace> {
    let dims = check_inputs(params, x, shape, dropout, opts.threads)?;
    let (n, fin, fout) = (dims.nodes, dims.input, dims.output);
    let frames = shape.frames;
    let per_in = frames * n * fin;
    let recurrent = step_weights(params, false);
    let outs = par_map((0..shape.batch).collect(), opts.threads, |_, b| {
        let len = shape.lengths[b];
        let xb = &x[b * per_in..b * per_in + len * n * fin];
        forward_item(
            params,
            &dims,
            &recurrent,
            xb,
            b,
            shape,
            dropout,
            opts.mixing,
            keep,
        )
    });
    let per_out = frames * n * fout;
    let mut pred = vec![0.0; shape.batch * per_out];
    let mut items = Vec::with_capacity(shape.batch);
    for (b, (item, p)) in outs.into_iter().enumerate() {
        pred[b * per_out..b * per_out + p.len()].copy_from_slice(&p);
        items.push(item);
    }
    Ok(FastTrace {
        shape: shape.clone(),
        dims,
        mixing: opts.mixing,
        items,
        pred,
    })
}

/// An AAGC on the `L` frames of one sequence: `xw = X W` (one GEMM), `z_t = A xw_t + b`.
///
/// # Shapes
/// `x [L·N, F_in]`, `a [N, N]`, `w [F_in, F_out]`, `b [F_out]`; returns (`xw`, `z`), both
/// `[L, N, F_out]`.
pub fn aagc_seq(
    mixing: Mixing,
    a: &[f32],
    w: &[f32],
    b: &[f32],
    x: &[f32],
    len: usize,
    n: usize,
    f_in: usize,
    f_out: usize,
) -> (Vec<f32>, Vec<f32>) {
    let rows = len * n;
    let mut xw = vec![0.0; rows * f_out];
    let mut z = vec![0.0; rows * f_out];
    if rows == 0 {
        return (xw, z);
    }
    gemm(
        view_mut(&mut xw, rows, f_out, f_out),
        false,
        view(x, rows, f_in, f_in),
        view(w, f_in, f_out, f_out),
    );
    let nf = n * f_out;
    for t in 0..len {
        let zt = &mut z[t * nf..(t + 1) * nf];
        for row in zt.chunks_exact_mut(f_out) {
            row.copy_from_slice(b);
        }
        mix(
            mixing,
            false,
            a,
            n,
            f_out,
            &xw[t * nf..(t + 1) * nf],
            f_out,
            zt,
            f_out,
        );
    }
    (xw, z)
}

/// The frames of a sequence of `len` frames in the order a direction visits them.
pub fn visit_order(len: usize, backward: bool) -> Vec<usize> {
    if backward {
        (0..len).rev().collect()
    } else {
        (0..len).collect()
    }
}

/// The masked cell input `x_t ⊙ m_x` of one sequence (`[L, N, H]`), or `None` without dropout.
pub fn masked_input(
    input: &[f32],
    masks: Option<&CellMasks<f32>>,
    b: usize,
    len: usize,
    frames: usize,
    nh: usize,
) -> Option<Vec<f32>> {
    let m = masks?;
    let mut out = vec![0.0; len * nh];
    for t in 0..len {
        let mx = m.x.slice(b, t, frames, nh);
        for ((o, v), k) in out[t * nh..(t + 1) * nh]
            .iter_mut()
            .zip(&input[t * nh..(t + 1) * nh])
            .zip(mx)
        {
            *o = v * k;
        }
    }
    Some(out)
}

/// The hidden size from which the per-step recurrent products of training (`h_{t−1} W_h`
/// forward, `δz_t W_hᵀ` backward, `N` rows each) run on the packed kernel
/// ([`crate::packed::gemm_packed`], the weight packed once per forward or backward pass)
/// instead of faer, which packs the weight again at every step. Measured on the project's
/// machine (AVX2; `cargo bench -p aagc-eval --bench kernels`, rows "recurrent step" and
/// "recurrent step backward"): the packed kernel is 1.25–2.18× faer at `H = 128` and `512`;
/// at `H = 64` the two are within the machine's noise (0.87–1.19× in three runs, one of them
/// a throwaway loop), so `small` keeps faer.
pub const PACKED_STEP_MIN_HIDDEN: usize = 128;

/// A cell's recurrent weight as a training step multiplies by it each step: `W_h [H, 4H]`
/// (rows `H..2H` of the cell's `W`) or its transpose `[4H, H]`, packed once or a faer view
/// ([`PACKED_STEP_MIN_HIDDEN`]).
pub enum StepWeight<'a> {
    /// Packed once, multiplied by [`gemm_packed`].
    Packed(PackedMatrix),
    /// A view of the parameters, multiplied by faer.
    Plain(MatRef<'a, f32>),
}

impl StepWeight<'_> {
    /// `out [rows, C] (+)= a [rows, K] · self [K, C]`, both row-major and dense.
    pub fn product(&self, out: &mut [f32], accumulate: bool, a: &[f32], rows: usize) {
        match self {
            StepWeight::Packed(p) => {
                gemm_packed(Isa::Best, out, p.cols(), accumulate, a, p.rows(), rows, p)
            }
            StepWeight::Plain(w) => {
                let (k, c) = (w.nrows(), w.ncols());
                gemm(
                    view_mut(out, rows, c, c),
                    accumulate,
                    view(a, rows, k, k),
                    *w,
                );
            }
        }
    }
}

/// The step weight of `cell` (an LSTM kind: `W [2H, 4H]`): `W_h`, or `W_hᵀ` when `transposed`.
pub fn step_weight(cell: &Cell<f32>, transposed: bool) -> StepWeight<'_> {
    let (h, g4) = (cell.w.shape[0] / 2, cell.w.shape[1]);
    let w_h = &cell.w.data[h * g4..];
    if h < PACKED_STEP_MIN_HIDDEN {
        let v = view(w_h, h, g4, g4);
        return StepWeight::Plain(if transposed { v.transpose() } else { v });
    }
    if !transposed {
        return StepWeight::Packed(PackedMatrix::pack(w_h, h, g4, g4));
    }
    let mut t = vec![0.0_f32; g4 * h];
    for (i, row) in w_h.chunks_exact(g4).enumerate() {
        for (j, v) in row.iter().enumerate() {
            t[j * h + i] = *v;
        }
    }
    StepWeight::Packed(PackedMatrix::pack(&t, g4, h, h))
}

/// [`step_weight`] of every cell of `params`, `[layer][direction]`; empty for `gru`, whose
/// recurrence has its own products.
pub fn step_weights(params: &Params<f32>, transposed: bool) -> Vec<Vec<StepWeight<'_>>> {
    if params.cell == CellKind::Gru {
        return Vec::new();
    }
    params
        .layers
        .iter()
        .map(|layer| layer.cells().map(|c| step_weight(c, transposed)).collect())
        .collect()
}

fn forward_item(
    params: &Params<f32>,
    dims: &Dims,
    recurrent: &[Vec<StepWeight<'_>>],
    xb: &[f32],
    b: usize,
    shape: &SeqShape,
    dropout: Option<&Dropout<f32>>,
    mixing: Mixing,
    what: Keep,
) -> (ItemTrace, Vec<f32>) {
    let keep = what == Keep::All;
    let (n, fin, h, fout) = (dims.nodes, dims.input, dims.hidden, dims.output);
    let len = shape.lengths[b];
    let nh = n * h;
    let (inp_xw, u) = aagc_seq(
        mixing,
        &params.inp.a.data,
        &params.inp.w.data,
        &params.inp.b.data,
        xb,
        len,
        n,
        fin,
        h,
    );
    let mut seqs = vec![u];
    let mut cells = Vec::with_capacity(dims.layers);
    for (l, layer) in params.layers.iter().enumerate() {
        let mut output = vec![0.0; len * nh];
        let mut layer_cells = Vec::new();
        for (d, cell) in layer.cells().enumerate() {
            let masks = dropout.map(|dr| &dr.cells[l][d]);
            let input = seqs.last().expect("seqs starts non-empty");
            let ct = if params.cell == CellKind::Gru {
                gru_forward(
                    cell,
                    n,
                    h,
                    len,
                    input,
                    masks,
                    b,
                    shape.frames,
                    d == 1,
                    &mut output,
                    mixing,
                    keep,
                )
            } else {
                cell_forward(
                    cell,
                    &recurrent[l][d],
                    n,
                    h,
                    len,
                    input,
                    masks,
                    b,
                    shape.frames,
                    d == 1,
                    None,
                    &mut output,
                    mixing,
                    keep,
                )
                .trace
            };
            if keep {
                layer_cells.push(ct);
            }
        }
        if keep {
            cells.push(layer_cells);
            seqs.push(output);
        } else {
            seqs = vec![output];
        }
    }
    let last = seqs.last().expect("seqs starts non-empty");
    let (out_xw, pred) = aagc_seq(
        mixing,
        &params.out.a.data,
        &params.out.w.data,
        &params.out.b.data,
        last,
        len,
        n,
        h,
        fout,
    );
    let item = match what {
        Keep::All => ItemTrace {
            len,
            inp_xw,
            seqs,
            cells,
            out_xw,
        },
        Keep::Last => ItemTrace {
            len,
            seqs,
            ..ItemTrace::default()
        },
        Keep::Nothing => ItemTrace {
            len,
            ..ItemTrace::default()
        },
    };
    (item, pred)
}

/// The initial state of a cell direction: `(h_0, c_0)`, each `[N, H]` row-major (the state
/// "before" the direction's first visited frame; zero when absent).
pub type CellInit<'a> = (&'a [f32], &'a [f32]);

/// What [`cell_forward`] returns: the trace (empty unless `keep`) and the state after the
/// direction's last visited frame.
struct CellOut {
    trace: CellTrace,
    h_last: Vec<f32>,
    c_last: Vec<f32>,
}

pub use crate::kernels::CellRun;

/// One direction of one AAGC-LSTM cell over a whole sequence without dropout, from an optional
/// initial state, by the code of the forward pass above (the inference runtime runs
/// [`crate::packed::PackedCell`] instead, with the same semantics).
///
/// # Shapes
/// `input [L, N, H]` (the cell's input sequence, `In = H`), `init` `(h_0, c_0)` each `[N, H]`;
/// the cell's `W [2H, 4H]`, `A [4, N, N]`, `b [4H]`. `backward` visits `t = L−1 … 0`.
///
/// # Errors
/// A length mismatch of `input` or of the initial state, named.
pub fn cell_sequence(
    cell: &Cell<f32>,
    n: usize,
    h: usize,
    input: &[f32],
    backward: bool,
    init: Option<CellInit<'_>>,
    mixing: Mixing,
) -> Result<CellRun> {
    let nh = n * h;
    if cell.w.shape != [2 * h, 4 * h] || cell.a.shape != [4, n, n] || cell.b.shape != [4 * h] {
        return Err(ModelError::input(
            "cell",
            format!(
                "W {:?}, A {:?}, b {:?} do not fit N = {n}, H = {h}",
                cell.w.shape, cell.a.shape, cell.b.shape
            ),
        ));
    }
    if nh == 0 || !input.len().is_multiple_of(nh) {
        return Err(ModelError::input(
            "input",
            format!(
                "{} values is not a whole number of [{n}, {h}] frames",
                input.len()
            ),
        ));
    }
    if let Some((h0, c0)) = init {
        for (what, v) in [("h_0", h0), ("c_0", c0)] {
            if v.len() != nh {
                return Err(ModelError::input(
                    what,
                    format!("{} values, expected N·H = {nh}", v.len()),
                ));
            }
        }
    }
    let len = input.len() / nh;
    let mut out = vec![0.0; len * nh];
    let r = cell_forward(
        cell,
        &step_weight(cell, false),
        n,
        h,
        len,
        input,
        None,
        0,
        len,
        backward,
        init,
        &mut out,
        mixing,
        false,
    );
    Ok(CellRun {
        out,
        h_last: r.h_last,
        c_last: r.c_last,
    })
}

/// One direction of one AAGC-LSTM cell over the `len` valid frames of sequence `b`; adds the
/// cell output `tanh(h_t)` into `output [L, N, H]`, starting from `init` (zero when `None`).
/// With `keep = false` only two frames of state are kept and the returned trace holds scratch
/// values.
fn cell_forward(
    cell: &Cell<f32>,
    w_h: &StepWeight<'_>,
    n: usize,
    h: usize,
    len: usize,
    input: &[f32],
    masks: Option<&CellMasks<f32>>,
    b: usize,
    frames: usize,
    backward: bool,
    init: Option<CellInit<'_>>,
    output: &mut [f32],
    mixing: Mixing,
    keep: bool,
) -> CellOut {
    let (nh, g4) = (n * h, 4 * h);
    let ng = n * g4;
    let rows = len * n;
    if len == 0 {
        let (h_last, c_last) = match init {
            Some((h0, c0)) => (h0.to_vec(), c0.to_vec()),
            None => (vec![0.0; nh], vec![0.0; nh]),
        };
        return CellOut {
            trace: CellTrace::default(),
            h_last,
            c_last,
        };
    }
    // Hoisted input projection of all steps: Z = (X ⊙ M_x) W_x.
    let xin = masked_input(input, masks, b, len, frames, nh);
    let xin = xin.as_deref().unwrap_or(input);
    let w = &cell.w.data;
    let mut z = vec![0.0; rows * g4];
    gemm(
        view_mut(&mut z, rows, g4, g4),
        false,
        view(xin, rows, h, h),
        view(w, h, g4, g4),
    );
    let state_frames = if keep { len } else { 2 };
    let mut gates = vec![0.0; if keep { len } else { 1 } * ng];
    let mut c = vec![0.0; state_frames * nh];
    let mut hs = vec![0.0; state_frames * nh];
    let mut hm = vec![0.0; nh];
    let zeros = vec![0.0; nh];
    // g-gru: the hidden state's convolution, q = hm W_g and h̃ = A_g q + b_g per step.
    let hconv = cell.hconv.as_ref();
    let conv_frames = match (hconv, keep) {
        (None, _) => 0,
        (Some(_), true) => len,
        (Some(_), false) => 1,
    };
    let mut hq = vec![0.0; conv_frames * nh];
    let mut hg = vec![0.0; conv_frames * nh];
    let order = visit_order(len, backward);
    // Storage slot of the state of frame `t` visited at step `s`.
    let slot = |s: usize, t: usize| if keep { t } else { s % 2 };
    for (s, &t) in order.iter().enumerate() {
        let prev = (s > 0).then(|| slot(s - 1, order[s - 1]));
        let zt = &mut z[t * ng..(t + 1) * ng];
        let h_prev = match prev {
            Some(p) => Some(&hs[p * nh..(p + 1) * nh]),
            None => init.map(|(h0, _)| h0),
        };
        if let Some(hp) = h_prev {
            match masks {
                Some(m) => {
                    let mh = m.h.slice(b, t, frames, nh);
                    for ((o, v), k) in hm.iter_mut().zip(hp).zip(mh) {
                        *o = v * k;
                    }
                }
                None => hm.copy_from_slice(hp),
            }
        }
        if let Some(g) = hconv {
            let cs = if keep { t } else { 0 };
            let (qt, ht) = (
                &mut hq[cs * nh..(cs + 1) * nh],
                &mut hg[cs * nh..(cs + 1) * nh],
            );
            if h_prev.is_some() {
                gemm(
                    view_mut(qt, n, h, h),
                    false,
                    view(&hm, n, h, h),
                    view(&g.w.data, h, h, h),
                );
            } else {
                qt.fill(0.0);
            }
            for row in ht.chunks_exact_mut(h) {
                row.copy_from_slice(&g.b.data);
            }
            mix(mixing, false, &cell.a.data[..n * n], n, h, qt, h, ht, h);
            w_h.product(zt, true, ht, n);
        } else if h_prev.is_some() {
            w_h.product(zt, true, &hm, n);
        }
        let gs = if keep { t } else { 0 };
        let gt = &mut gates[gs * ng..(gs + 1) * ng];
        if hconv.is_some() {
            for (row, zrow) in gt.chunks_exact_mut(g4).zip(zt.chunks_exact(g4)) {
                for ((gv, zv), bv) in row.iter_mut().zip(zrow).zip(&cell.b.data) {
                    *gv = zv + bv;
                }
            }
        } else {
            for row in gt.chunks_exact_mut(g4) {
                row.copy_from_slice(&cell.b.data);
            }
            for k in 0..4 {
                mix(
                    mixing,
                    false,
                    &cell.a.data[k * n * n..(k + 1) * n * n],
                    n,
                    h,
                    &zt[k * h..],
                    g4,
                    &mut gt[k * h..],
                    g4,
                );
            }
        }
        let cur = slot(s, t);
        let (c_prev, c_cur) = split_prev_cur(&mut c, prev, cur, nh);
        let c_prev = c_prev.or(init.map(|(_, c0)| c0)).unwrap_or(&zeros);
        let (_, h_cur) = split_prev_cur(&mut hs, None, cur, nh);
        let out_t = &mut output[t * nh..(t + 1) * nh];
        for r in 0..n {
            let q = r * h..(r + 1) * h;
            lstm_update(
                &mut gt[r * g4..(r + 1) * g4],
                &c_prev[q.clone()],
                &mut c_cur[q.clone()],
                &mut h_cur[q.clone()],
                &mut out_t[q],
            );
        }
    }
    let last = slot(len - 1, order[len - 1]);
    let h_last = hs[last * nh..(last + 1) * nh].to_vec();
    let c_last = c[last * nh..(last + 1) * nh].to_vec();
    let trace = if keep {
        CellTrace {
            z,
            gates,
            c,
            h: hs,
            hq,
            hg,
        }
    } else {
        CellTrace::default()
    };
    CellOut {
        trace,
        h_last,
        c_last,
    }
}

/// One direction of one `g-gru` cell over the `len` valid frames of sequence `b` (semantics of
/// `reference::gru_step`); adds the cell output `h_t` into `output [L, N, H]`, from a zero
/// state.
///
/// Computed as: `Z = (X ⊙ M_x) W_x` hoisted (one GEMM `[L·N, H] × [H, 3H]`); per step
/// `Z_t[:, r,z] += hm W_h[:, r,z]` (`[N, H] × [H, 2H]`), `r, z = σ(Z_t + b)`,
/// `q = (r ⊙ hm) W_hn` (`[N, H] × [H, H]`), `n = tanh(Z_t[:, n] + b_n + A q)`,
/// `h = (1 − z) n + z h_{t−1}`. At the first visited frame `h_{t−1} = 0` and these products are
/// zero (computed anyway).
///
/// The trace (`keep`): `z [L, N, 3H]` as above (without bias), `gates [L, N, 3H]` the activated
/// r, z, n, `c [L, N, H]` holds `q`, `h [L, N, H]` the states `h_t`.
fn gru_forward(
    cell: &Cell<f32>,
    n: usize,
    h: usize,
    len: usize,
    input: &[f32],
    masks: Option<&CellMasks<f32>>,
    b: usize,
    frames: usize,
    backward: bool,
    output: &mut [f32],
    mixing: Mixing,
    keep: bool,
) -> CellTrace {
    let (nh, g3) = (n * h, 3 * h);
    let ng = n * g3;
    let rows = len * n;
    if len == 0 {
        return CellTrace::default();
    }
    let xin = masked_input(input, masks, b, len, frames, nh);
    let xin = xin.as_deref().unwrap_or(input);
    let w = &cell.w.data;
    let mut z = vec![0.0; rows * g3];
    gemm(
        view_mut(&mut z, rows, g3, g3),
        false,
        view(xin, rows, h, h),
        view(w, h, g3, g3),
    );
    let w_h_rz = view(&w[h * g3..], h, 2 * h, g3);
    let w_hn = view(&w[h * g3 + 2 * h..], h, h, g3);
    let a = &cell.a.data[..n * n];
    let frames_kept = if keep { len } else { 1 };
    let mut gates = vec![0.0; frames_kept * ng];
    let mut qs = vec![0.0; frames_kept * nh];
    let mut hs = vec![0.0; if keep { len } else { 2 } * nh];
    let mut hm = vec![0.0; nh];
    let mut rh = vec![0.0; nh];
    let zeros = vec![0.0; nh];
    let order = visit_order(len, backward);
    let slot = |s: usize, t: usize| if keep { t } else { s % 2 };
    for (s, &t) in order.iter().enumerate() {
        let prev = (s > 0).then(|| slot(s - 1, order[s - 1]));
        let cur = slot(s, t);
        let (h_prev, h_cur) = split_prev_cur(&mut hs, prev, cur, nh);
        let h_prev = h_prev.unwrap_or(&zeros);
        match masks {
            Some(m) => {
                let mh = m.h.slice(b, t, frames, nh);
                for ((o, v), k) in hm.iter_mut().zip(h_prev).zip(mh) {
                    *o = v * k;
                }
            }
            None => hm.copy_from_slice(h_prev),
        }
        let zt = &mut z[t * ng..(t + 1) * ng];
        gemm(view_mut(zt, n, 2 * h, g3), true, view(&hm, n, h, h), w_h_rz);
        let gs = if keep { t } else { 0 };
        let gt = &mut gates[gs * ng..(gs + 1) * ng];
        for (grow, zrow) in gt.chunks_exact_mut(g3).zip(zt.chunks_exact(g3)) {
            for ((gv, zv), bv) in grow.iter_mut().zip(zrow).zip(&cell.b.data) {
                *gv = zv + bv;
            }
            for v in &mut grow[..2 * h] {
                *v = sigmoid_fast(*v);
            }
        }
        for r in 0..n {
            for j in 0..h {
                rh[r * h + j] = gt[r * g3 + j] * hm[r * h + j];
            }
        }
        let qt = &mut qs[gs * nh..(gs + 1) * nh];
        gemm(view_mut(qt, n, h, h), false, view(&rh, n, h, h), w_hn);
        mix(mixing, false, a, n, h, qt, h, &mut gt[2 * h..], g3);
        let out_t = &mut output[t * nh..(t + 1) * nh];
        for r in 0..n {
            let grow = &mut gt[r * g3..(r + 1) * g3];
            let (rz, nn) = grow.split_at_mut(2 * h);
            for v in nn.iter_mut() {
                *v = tanh_fast(*v);
            }
            let zg = &rz[h..];
            let q = r * h..(r + 1) * h;
            for ((((hv, o), nv), zv), hp) in h_cur[q.clone()]
                .iter_mut()
                .zip(&mut out_t[q.clone()])
                .zip(&*nn)
                .zip(zg)
                .zip(&h_prev[q])
            {
                *hv = (1.0 - zv) * nv + zv * hp;
                *o += *hv;
            }
        }
    }
    if keep {
        CellTrace {
            z,
            gates,
            c: qs,
            h: hs,
            ..CellTrace::default()
        }
    } else {
        CellTrace::default()
    }
}

/// Splits `buf` (frames of `nh` values) into the read-only frame `prev` (if any) and the
/// writable frame `cur` (`prev ≠ cur`).
fn split_prev_cur(
    buf: &mut [f32],
    prev: Option<usize>,
    cur: usize,
    nh: usize,
) -> (Option<&[f32]>, &mut [f32]) {
    match prev {
        None => (None, &mut buf[cur * nh..(cur + 1) * nh]),
        Some(p) if p < cur => {
            let (lo, hi) = buf.split_at_mut(cur * nh);
            (Some(&lo[p * nh..(p + 1) * nh]), &mut hi[..nh])
        }
        Some(p) => {
            let (lo, hi) = buf.split_at_mut(p * nh);
            (Some(&hi[..nh]), &mut lo[cur * nh..(cur + 1) * nh])
        }
    }
}

#[cfg(test)]
mod tests {
    //! The shared fast-vs-reference suite (CONVENTIONS.md item 2): every case runs the f32 fast
    //! forward and the f64 reference forward on the same parameters (the f32 values widened
    //! exactly), the same input and the same dropout masks.
    use super::*;
    use crate::config::ModelConfig;
    use crate::reference;
    use aagc_testkit::max_rel;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Fast f32 forward vs f64 reference: max abs error / max abs reference value (the brief's
    /// bound).
    const FORWARD_REL_TOL: f64 = 1e-5;
    /// Loop vs GEMM mixing inside the fast forward (both f32, different summation order).
    const MIXING_REL_TOL: f64 = 1e-5;

    use crate::testing::{Case, DropDraw as Drop, ParamDraw};

    /// Parameters: the initialisation (`perturb = 0`) or the initialisation plus U(±perturb)
    /// noise, so that adjacencies and biases are not the symmetric initial values.
    fn case(
        config: &ModelConfig,
        frames: usize,
        lengths: Vec<usize>,
        drop: Drop,
        perturb: f32,
        seed: u64,
    ) -> Case {
        let draw = if perturb > 0.0 {
            ParamDraw::InitPlus(perturb)
        } else {
            ParamDraw::Init
        };
        crate::testing::case(config, frames, lengths, draw, drop, seed)
    }

    fn reference64(c: &Case) -> Vec<f64> {
        let d = c.dropout64();
        reference::forward(&c.params.cast::<f64>(), &c.x64(), &c.shape, d.as_ref()).unwrap()
    }

    fn fast(c: &Case, mixing: Mixing, threads: usize) -> FastTrace {
        forward_trace_with(
            &c.params,
            &c.x,
            &c.shape,
            c.dropout.as_ref(),
            FastOptions { threads, mixing },
        )
        .unwrap()
    }

    /// Runs one case both ways with both mixings; returns the worst relative error.
    fn check(name: &str, c: &Case) -> f64 {
        let want = reference64(c);
        let mut worst: f64 = 0.0;
        let loop1 = fast(c, Mixing::Loop, 1);
        for mixing in [Mixing::Loop, Mixing::Gemm] {
            let tr = fast(c, mixing, 1);
            let e = max_rel(&tr.pred, &want);
            println!("{name} {mixing:?}: fast vs reference max rel err {e:.2e}");
            assert!(e < FORWARD_REL_TOL, "{name} {mixing:?}: {e:e}");
            worst = worst.max(e);
            let em = max_rel(
                &tr.pred,
                &loop1.pred.iter().map(|v| *v as f64).collect::<Vec<_>>(),
            );
            assert!(em < MIXING_REL_TOL, "{name}: loop vs gemm {em:e}");
        }
        // Padding frames are exactly zero.
        let per = c.params.inp.a.shape[0] * c.params.out.b.len();
        for (b, &len) in c.shape.lengths.iter().enumerate() {
            let o = b * c.shape.frames * per;
            assert!(
                loop1.pred[o + len * per..o + c.shape.frames * per]
                    .iter()
                    .all(|v| *v == 0.0)
            );
        }
        worst
    }

    /// The paper network (H = 512) at its own init, with padding and per-frame dropout (the
    /// no-dropout path is the same code with unit masks; `small` covers it at every size).
    #[test]
    fn paper_matches_reference() {
        let config = ModelConfig::preset("paper").unwrap();
        let c = case(&config, 3, vec![3, 1], Drop::PerStep, 0.0, 1);
        check("paper B=2 T=3 lengths [3,1] dropout PerStep", &c);
    }

    /// `small` and `causal` presets, table of paddings and dropout forms, init and perturbed
    /// parameters.
    #[test]
    fn presets_match_reference() {
        let cases = [
            ("small", 12, vec![12, 7, 1], Drop::None, 0.0),
            ("small", 12, vec![12, 7, 1], Drop::Shared, 0.0),
            ("small", 9, vec![5, 9], Drop::PerStep, 0.1),
            ("causal", 8, vec![8, 0, 3], Drop::PerStep, 0.1),
            ("causal", 8, vec![8], Drop::None, 0.0),
        ];
        for (i, (preset, frames, lengths, drop, perturb)) in cases.into_iter().enumerate() {
            let config = ModelConfig::preset(preset).unwrap();
            let name = format!("{preset} T={frames} lengths {lengths:?} dropout {drop:?}");
            let c = case(&config, frames, lengths, drop, perturb, 10 + i as u64);
            check(&name, &c);
        }
    }

    /// The baseline kinds through the fast kernels (table of paddings and dropout forms, init
    /// and perturbed parameters); for gru and g-gru also thread counts and the trace-free
    /// forward.
    #[test]
    fn baselines_match_reference() {
        let cases = [
            ("gcn-lstm", 9, vec![9, 4], Drop::PerStep, 0.0),
            ("gcn-lstm", 7, vec![7, 1, 5], Drop::Shared, 0.1),
            ("flat-lstm", 9, vec![9, 4], Drop::PerStep, 0.0),
            ("flat-lstm", 6, vec![6, 6], Drop::None, 0.1),
        ];
        for (i, (preset, frames, lengths, drop, perturb)) in cases.into_iter().enumerate() {
            let config = ModelConfig::preset(preset).unwrap();
            let name = format!("{preset} T={frames} lengths {lengths:?} dropout {drop:?}");
            let c = case(&config, frames, lengths, drop, perturb, 40 + i as u64);
            check(&name, &c);
        }
        let gru_cases = [
            (64, 9, vec![9, 4, 1], Drop::PerStep, 0.0),
            (64, 7, vec![7, 5], Drop::Shared, 0.1),
            (5, 6, vec![6, 0, 3], Drop::None, 0.3),
        ];
        let kinds = ["gru", "g-gru"];
        let gru_cases = kinds
            .iter()
            .flat_map(|k| gru_cases.iter().map(move |c| (*k, c.clone())));
        for (i, (preset, (hidden, frames, lengths, drop, perturb))) in gru_cases.enumerate() {
            let config = ModelConfig {
                hidden,
                ..ModelConfig::preset(preset).unwrap()
            };
            let name =
                format!("{preset} H={hidden} T={frames} lengths {lengths:?} dropout {drop:?}");
            let c = case(&config, frames, lengths, drop, perturb, 50 + i as u64);
            check(&name, &c);
            let one = fast(&c, Mixing::Gemm, 1);
            assert_eq!(fast(&c, Mixing::Gemm, 3), one, "{name}: threads");
            let p = forward(&c.params, &c.x, &c.shape, c.dropout.as_ref(), 2).unwrap();
            assert_eq!(p, one.pred, "{name}: trace-free forward");
        }
    }

    /// Thread counts give bitwise identical traces, and the trace-free forward the same
    /// prediction.
    #[test]
    fn threads_are_bitwise_identical() {
        let config = ModelConfig::preset("small").unwrap();
        let c = case(&config, 10, vec![10, 4, 7, 9, 1], Drop::PerStep, 0.1, 3);
        for mixing in [Mixing::Loop, Mixing::Gemm] {
            let one = fast(&c, mixing, 1);
            for threads in [2, 3, 8] {
                assert_eq!(fast(&c, mixing, threads), one, "{mixing:?} {threads}");
            }
        }
        let one = fast(&c, Mixing::default(), 1);
        for threads in [1, 2] {
            let p = forward(&c.params, &c.x, &c.shape, c.dropout.as_ref(), threads).unwrap();
            assert_eq!(p, one.pred);
        }
    }

    /// Padding values never enter a GEMM: NaN on padding frames changes nothing.
    /// The features of [`forward_features`] are the traced last layer outputs, bitwise, and
    /// its prediction the plain forward's.
    #[test]
    fn features_are_the_last_layer_outputs() {
        let config = ModelConfig::preset("small").unwrap();
        let c = case(&config, 9, vec![9, 4], Drop::None, 0.1, 5);
        let trace = forward_trace(&c.params, &c.x, &c.shape, None, 1).unwrap();
        let (pred, features) = forward_features(&c.params, &c.x, &c.shape, 2).unwrap();
        assert_eq!(pred, trace.pred);
        assert_eq!(features.len(), 2);
        for (f, item) in features.iter().zip(&trace.items) {
            assert_eq!(f.len(), item.len * 15 * config.hidden);
            assert_eq!(Some(f), item.seqs.last());
        }
    }

    #[test]
    fn nan_padding_does_not_leak() {
        let config = ModelConfig::with_hidden("t", 8);
        let mut c = case(&config, 6, vec![6, 3], Drop::None, 0.1, 4);
        let before = fast(&c, Mixing::Loop, 1).pred;
        let per = 15 * 12;
        for v in &mut c.x[6 * per + 3 * per..] {
            *v = f32::NAN;
        }
        assert_eq!(fast(&c, Mixing::Loop, 2).pred, before);
        assert_eq!(
            fast(&c, Mixing::Gemm, 1)
                .pred
                .iter()
                .filter(|v| v.is_nan())
                .count(),
            0
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let config = ModelConfig::with_hidden("t", 2);
        let c = case(&config, 3, vec![3, 2], Drop::Shared, 0.0, 5);
        let e = forward(&c.params, &c.x, &c.shape, None, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("threads"), "{e}");
        let e = forward(&c.params, &c.x[1..], &c.shape, None, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`x`"), "{e}");
        let mut bad = c.dropout.clone().unwrap();
        bad.cells[1][1].x.data.pop();
        let e = forward(&c.params, &c.x, &c.shape, Some(&bad), 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("dropout.l2b.x"), "{e}");
    }

    fn arb_drop() -> impl Strategy<Value = Drop> {
        prop_oneof![Just(Drop::None), Just(Drop::Shared), Just(Drop::PerStep)]
    }

    /// A random cell (`In = H`) and a random `[L, N, H]` input.
    fn cell_case(h: usize, len: usize, seed: u64) -> (Cell<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let c = case(
            &ModelConfig::with_hidden("cell", h),
            1,
            vec![1],
            Drop::None,
            0.3,
            seed,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        let mut rand =
            |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (input, h0, c0) = (rand(len * 15 * h), rand(15 * h), rand(15 * h));
        (c.params.layers[0].fwd.clone(), input, h0, c0)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]
        /// `cell_sequence` (fast, f32) vs `reference::cell_sequence` (f64) with and without an
        /// initial state, both directions, both mixings: outputs and final states.
        #[test]
        fn cell_sequence_matches_reference(
            h in 1usize..10,
            len in 0usize..6,
            backward in any::<bool>(),
            with_init in any::<bool>(),
            gemm_mixing in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let (cell, input, h0, c0) = cell_case(h, len, seed);
            let init = with_init.then_some((&h0[..], &c0[..]));
            let mixing = if gemm_mixing { Mixing::Gemm } else { Mixing::Loop };
            let run = cell_sequence(&cell, 15, h, &input, backward, init, mixing).unwrap();
            let w = |v: &[f32]| v.iter().map(|x| f64::from(*x)).collect::<Vec<f64>>();
            let (h064, c064) = (w(&h0), w(&c0));
            let init64 = with_init.then_some((&h064[..], &c064[..]));
            let (out, hl, cl) =
                reference::cell_sequence(&cell.cast::<f64>(), 15, h, &w(&input), backward, init64);
            prop_assert!(max_rel(&run.out, &out) < FORWARD_REL_TOL);
            prop_assert!(max_rel(&run.h_last, &hl) < FORWARD_REL_TOL);
            prop_assert!(max_rel(&run.c_last, &cl) < FORWARD_REL_TOL);
        }

        /// Carrying the state: running frames `[0, k)` then `[k, L)` from the first part's final
        /// state equals one run over `[0, L)` (the backward direction: `[k, L)` first).
        #[test]
        fn cell_sequence_carries_state(
            h in 1usize..8,
            len in 1usize..8,
            split in 0usize..8,
            backward in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let k = split % (len + 1);
            let (cell, input, _, _) = cell_case(h, len, seed);
            let nh = 15 * h;
            let whole = cell_sequence(&cell, 15, h, &input, backward, None, Mixing::Gemm).unwrap();
            let (first, second) = input.split_at(k * nh);
            let (a, b) = if backward { (second, first) } else { (first, second) };
            let ra = cell_sequence(&cell, 15, h, a, backward, None, Mixing::Gemm).unwrap();
            let init = (&ra.h_last[..], &ra.c_last[..]);
            let rb = cell_sequence(&cell, 15, h, b, backward, Some(init), Mixing::Gemm).unwrap();
            let joined: Vec<f32> = if backward {
                [rb.out, ra.out].concat()
            } else {
                [ra.out, rb.out].concat()
            };
            let w = |v: &[f32]| v.iter().map(|x| f64::from(*x)).collect::<Vec<f64>>();
            prop_assert!(max_rel(&joined, &w(&whole.out)) < FORWARD_REL_TOL);
            prop_assert!(max_rel(&rb.h_last, &w(&whole.h_last)) < FORWARD_REL_TOL);
        }
    }

    /// The trainer's per-step recurrent products: `W_h` and `W_hᵀ`, on each side of
    /// [`PACKED_STEP_MIN_HIDDEN`] (faer below, the packed kernel from it), overwriting and
    /// accumulating, against f64 loops on the cell's own `W` (so the transposed copy that the
    /// packed `W_hᵀ` is made from is checked too).
    #[test]
    fn step_weights_multiply_like_the_cell_weight() {
        for (h, packed) in [
            (PACKED_STEP_MIN_HIDDEN / 2, false),
            (PACKED_STEP_MIN_HIDDEN, true),
        ] {
            let (cell, _, _, _) = cell_case(h, 1, h as u64);
            let g4 = 4 * h;
            let w_h = &cell.w.data[h * g4..];
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            for transposed in [false, true] {
                let (k, cols) = if transposed { (g4, h) } else { (h, g4) };
                let a: Vec<f32> = (0..15 * k).map(|_| rng.random_range(-1.0..1.0)).collect();
                let start: Vec<f32> = (0..15 * cols)
                    .map(|_| rng.random_range(-1.0..1.0))
                    .collect();
                let mut want = vec![0.0_f64; 15 * cols];
                for r in 0..15 {
                    for kk in 0..k {
                        for c in 0..cols {
                            let w = if transposed {
                                w_h[c * g4 + kk]
                            } else {
                                w_h[kk * g4 + c]
                            };
                            want[r * cols + c] += f64::from(a[r * k + kk]) * f64::from(w);
                        }
                    }
                }
                let sw = step_weight(&cell, transposed);
                assert_eq!(matches!(sw, StepWeight::Packed(_)), packed, "H = {h}");
                let mut out = start.clone();
                sw.product(&mut out, false, &a, 15);
                let e = max_rel(&out, &want);
                assert!(e < 1e-5, "H = {h}, transposed {transposed}: {e:e}");
                let mut out = start.clone();
                sw.product(&mut out, true, &a, 15);
                let plus: Vec<f64> = want
                    .iter()
                    .zip(&start)
                    .map(|(w, s)| w + f64::from(*s))
                    .collect();
                let e = max_rel(&out, &plus);
                assert!(
                    e < 1e-5,
                    "H = {h}, transposed {transposed}, accumulating: {e:e}"
                );
            }
        }
    }

    #[test]
    fn cell_sequence_rejects_bad_lengths() {
        let (cell, input, h0, _) = cell_case(3, 2, 1);
        let e = cell_sequence(&cell, 15, 3, &input[1..], false, None, Mixing::Gemm).unwrap_err();
        assert!(e.to_string().contains("input"), "{e}");
        let short = &h0[1..];
        let e = cell_sequence(
            &cell,
            15,
            3,
            &input,
            false,
            Some((short, &h0)),
            Mixing::Gemm,
        )
        .unwrap_err();
        assert!(e.to_string().contains("h_0"), "{e}");
        let e = cell_sequence(&cell, 15, 4, &input, false, None, Mixing::Gemm).unwrap_err();
        assert!(e.to_string().contains("do not fit"), "{e}");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// Random small networks, batches, paddings, masks, mixings and thread counts.
        #[test]
        fn random_networks_match_reference(
            hidden in 1usize..12,
            layers in 1usize..4,
            bidirectional in any::<bool>(),
            frames in 1usize..7,
            raw_lengths in proptest::collection::vec(0usize..7, 1..4),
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
            let lengths = raw_lengths.iter().map(|l| l % (frames + 1)).collect();
            let c = case(&config, frames, lengths, drop, 0.3, seed);
            let mixing = if gemm_mixing { Mixing::Gemm } else { Mixing::Loop };
            let tr = fast(&c, mixing, threads);
            let e = max_rel(&tr.pred, &reference64(&c));
            prop_assert!(e < FORWARD_REL_TOL, "rel err {e:e}");
            prop_assert_eq!(&tr, &fast(&c, mixing, 1));
        }
    }
}
