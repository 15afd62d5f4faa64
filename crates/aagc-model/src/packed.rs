//! Inference kernels on weights packed once: a GEMM whose right-hand side is stored in
//! column panels ([`PackedMatrix`], [`gemm_packed`]), and on it one direction of an AAGC-LSTM
//! cell ([`PackedCell`]) and an adaptive graph convolution ([`PackedAagc`]). The runtime's
//! `AagcLstm` op and its streaming sessions run these. Training ([`crate::fast`] and
//! `aagc_train::fast_grad`) runs its per-step recurrent products on [`gemm_packed`] from
//! `H =` [`crate::fast::PACKED_STEP_MIN_HIDDEN`] ([`crate::fast::StepWeight`]) and its other
//! products on faer.
//!
//! # Why a kernel of our own
//! - The recurrent product `h_{t−1} W_h` is a 15-row GEMM (`[15, H] × [H, 4H]`) per step.
//!   A general GEMM packs `W_h` again at every call; here it is packed once when a model loads.
//! - faer's GEMM keeps a thread-local scratch of twice the L3 size per calling thread (64 MiB
//!   measured on this project's machine, ~1 GiB on large servers). A host that pushes frames
//!   from many threads paid that per thread; these kernels allocate only their outputs and
//!   one step's buffers, so a session's memory does not depend on the calling thread.
//!
//! # Layout
//! A `[K, C]` matrix is stored as `⌈C / 16⌉` panels of `[K, 16]` (row-major inside a panel,
//! the last panel padded with zeros). The micro-kernel computes a block of up to 5 rows × 16
//! columns of the product over the whole `K` with 10 AVX accumulators (5 · 2 × 8 lanes, FMA);
//! rows are taken in chunks ([`ROW_CHUNK`], more for short rows) so that a chunk of the
//! left-hand side stays in cache while every panel passes over it.
//!
//! A matrix may be stored in bf16 instead ([`Precision`]): half the bytes, each value widened
//! exactly to f32 as the micro-kernel reads it, so the products are those of the f32 kernel on
//! the rounded values, bitwise. It pays where the weights do not stay in cache (a streaming
//! push cycles through every cell's matrices).
//!
//! # Instruction sets and rounding
//! On x86-64 CPUs with AVX2 and FMA (checked at run time, once; `pulp`'s V3 level) the
//! micro-kernel uses fused multiply-adds and every other loop of a step is compiled for the
//! same level; elsewhere the same loops run in portable code ([`Isa::Portable`]). Both sum
//! each dot product in `k` order, so they differ only by the FMA's single rounding. The plain
//! twin of [`gemm_packed`] is [`gemm_reference`] (f64 loops on the unpacked matrix); the cell
//! is tested against `crate::reference::cell_sequence` (f64), both at < 1e-5 relative.

use std::ops::Range;

use crate::error::{ModelError, Result};
use crate::kernels::{CellRun, lstm_update};
use crate::params::{Aagc, Cell, Params};
use crate::root::{CONTACTS, RootHead, VELOCITY};

mod split;

/// Columns of a panel (two 8-lane f32 vectors).
pub const PANEL: usize = 16;
/// Rows of a micro-kernel block.
const BLOCK_ROWS: usize = 5;
/// Rows of the left-hand side taken per pass over the panels at `K ≥ 273` (`30 × 512` f32 =
/// 60 KiB); for shorter rows, as many as fill [`ROW_CHUNK_BYTES`] (up to 240).
pub const ROW_CHUNK: usize = 30;
/// Bytes of left-hand side rows a pass aims at (L1-sized) when rows are short.
pub const ROW_CHUNK_BYTES: usize = 32 * 1024;

/// Rows per pass for rows of `k` values: [`ROW_CHUNK`], or more (up to 240, a multiple of the
/// micro-kernel's 5) while they fit [`ROW_CHUNK_BYTES`].
fn row_chunk(k: usize) -> usize {
    let fit = ROW_CHUNK_BYTES / (4 * k.max(1));
    (fit / BLOCK_ROWS * BLOCK_ROWS).clamp(ROW_CHUNK, 240)
}

/// Which code runs a kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The best this CPU has: AVX2 + FMA when present, else [`Isa::Portable`].
    Best,
    /// Portable code (baseline instruction set of the build target).
    Portable,
}

/// How a [`PackedMatrix`] stores its values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    /// f32, as trained (the default).
    #[default]
    F32,
    /// bfloat16 (each weight rounded to nearest, ties to even: 8 significant bits, relative
    /// rounding error ≤ 2⁻⁸), widened exactly to f32 in the micro-kernel; products and sums
    /// stay f32. Half the bytes: the paper network's 32 MiB of recurrent weights become 16.
    Bf16,
}

impl Precision {
    /// Every precision, in a fixed order.
    pub const ALL: [Precision; 2] = [Precision::F32, Precision::Bf16];

    /// The name used in options and reports (`f32`, `bf16`).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }

    /// The precision called `name` ([`Precision::name`]).
    ///
    /// # Errors
    /// Any other name, listing the known ones.
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| {
                ModelError::input(
                    "precision",
                    format!("`{name}` is not a weight precision (known: f32, bf16)"),
                )
            })
    }

    /// `v` as this precision stores it (the identity for f32; for bf16 rounded to nearest,
    /// ties to even): the weights a [`PackedMatrix`] of this precision multiplies by.
    pub fn round(self, v: f32) -> f32 {
        match self {
            Precision::F32 => v,
            Precision::Bf16 => half::bf16::from_f32(v).to_f32(),
        }
    }
}

/// Position inside a bf16 panel row of column `j` (`0..16`): `[0..4, 8..12, 4..8, 12..16]`,
/// so that interleaving the low and the high 128-bit half of one 256-bit load with zeros
/// (`vpunpcklwd` / `vpunpckhwd`, which work per 128-bit lane) yields columns `0..8` and
/// `8..16` as f32.
const fn bf16_slot(j: usize) -> usize {
    match j / 4 {
        0 => j,
        1 => j + 4,
        2 => j - 4,
        _ => j,
    }
}

/// Appends the f32 values of bf16 panel rows `bits` (each in [`bf16_slot`] order) to `out`,
/// in column order.
fn widen_bf16(bits: &[u16], out: &mut Vec<f32>) {
    for row in bits.chunks_exact(PANEL) {
        out.extend((0..PANEL).map(|j| half::bf16::from_bits(row[bf16_slot(j)]).to_f32()));
    }
}

/// The values of a [`PackedMatrix`], panel after panel.
#[derive(Clone, Debug, PartialEq)]
enum Values {
    F32(Vec<f32>),
    /// bf16 bits, each panel row in [`bf16_slot`] order.
    Bf16(Vec<u16>),
}

/// A `[K, C]` matrix in column panels of [`PANEL`] (see the module doc), stored in f32 or
/// bf16 ([`Precision`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PackedMatrix {
    k: usize,
    cols: usize,
    data: Values,
}

impl PackedMatrix {
    /// Packs the row-major `[k, cols]` matrix `b` whose rows start `stride` values apart.
    ///
    /// # Panics
    /// If `b` is too short for the view or `stride < cols` (an internal bug).
    pub fn pack(b: &[f32], k: usize, cols: usize, stride: usize) -> Self {
        Self::pack_as(Precision::F32, b, k, cols, stride)
    }

    /// [`PackedMatrix::pack`] stored in `precision`.
    ///
    /// # Panics
    /// As [`PackedMatrix::pack`].
    pub fn pack_as(precision: Precision, b: &[f32], k: usize, cols: usize, stride: usize) -> Self {
        assert!(stride >= cols, "stride {stride} < cols {cols}");
        assert!(
            k == 0 || cols == 0 || b.len() >= (k - 1) * stride + cols,
            "[{k}, {cols}] matrix (stride {stride}) from {} values",
            b.len()
        );
        let panels = cols.div_ceil(PANEL);
        let mut f32s = vec![0.0; panels * k * PANEL];
        for (p, panel) in f32s.chunks_exact_mut(k * PANEL).enumerate() {
            let c0 = p * PANEL;
            let width = PANEL.min(cols - c0);
            for (kk, dst) in panel.chunks_exact_mut(PANEL).enumerate() {
                let src = &b[kk * stride + c0..kk * stride + c0 + width];
                dst[..width].copy_from_slice(src);
            }
        }
        let f32 = Self {
            k,
            cols,
            data: Values::F32(f32s),
        };
        f32.to_precision(precision)
    }

    /// The same matrix stored in `precision`: f32 → bf16 rounds each value as
    /// [`PackedMatrix::pack_as`] does; bf16 → f32 widens exactly.
    pub fn to_precision(&self, precision: Precision) -> Self {
        let data = match (&self.data, precision) {
            (Values::F32(v), Precision::Bf16) => {
                let mut bits = vec![0u16; v.len()];
                for (dst, src) in bits.chunks_exact_mut(PANEL).zip(v.chunks_exact(PANEL)) {
                    for (j, &x) in src.iter().enumerate() {
                        dst[bf16_slot(j)] = half::bf16::from_f32(x).to_bits();
                    }
                }
                Values::Bf16(bits)
            }
            (Values::Bf16(v), Precision::F32) => {
                let mut f32s = Vec::with_capacity(v.len());
                widen_bf16(v, &mut f32s);
                Values::F32(f32s)
            }
            (same, _) => same.clone(),
        };
        Self {
            k: self.k,
            cols: self.cols,
            data,
        }
    }

    /// How the values are stored.
    pub fn precision(&self) -> Precision {
        match self.data {
            Values::F32(_) => Precision::F32,
            Values::Bf16(_) => Precision::Bf16,
        }
    }

    /// Rows (`K`).
    pub fn rows(&self) -> usize {
        self.k
    }

    /// Columns (`C`).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        match &self.data {
            Values::F32(v) => std::mem::size_of_val(&v[..]),
            Values::Bf16(v) => std::mem::size_of_val(&v[..]),
        }
    }

    /// Panel `p`.
    fn panel(&self, p: usize) -> Panel<'_> {
        let range = p * self.k * PANEL..(p + 1) * self.k * PANEL;
        match &self.data {
            Values::F32(v) => Panel::F32(&v[range]),
            Values::Bf16(v) => Panel::Bf16(&v[range]),
        }
    }
}

/// One panel's `[K, 16]` values.
#[derive(Clone, Copy)]
enum Panel<'a> {
    F32(&'a [f32]),
    Bf16(&'a [u16]),
}

/// `out = a · b` (`accumulate = false`) or `out += a · b`, with `a` the row-major `[m, K]`
/// matrix (rows `lda` apart) and `out` `[m, C]` (rows `ldc` apart).
///
/// # Panics
/// If a slice is too short for its view or a stride is below its row length (an internal
/// bug, never bad user input).
pub fn gemm_packed(
    isa: Isa,
    out: &mut [f32],
    ldc: usize,
    accumulate: bool,
    a: &[f32],
    lda: usize,
    m: usize,
    b: &PackedMatrix,
) {
    if !check_views(out.len(), ldc, a.len(), lda, m, b) {
        return;
    }
    let panels = 0..b.cols.div_ceil(PANEL);
    dispatch(
        isa,
        #[inline(always)]
        |v| gemm_body(v, out, ldc, accumulate, a, lda, m, b, panels, 0),
    );
}

/// The view checks of [`gemm_packed`] and [`gemm_packed_par`]: strides at least the row
/// lengths, then (unless the product is empty, when it returns `false`) slices long enough.
///
/// # Panics
/// On a failed check (an internal bug, never bad user input).
fn check_views(
    out_len: usize,
    ldc: usize,
    a_len: usize,
    lda: usize,
    m: usize,
    b: &PackedMatrix,
) -> bool {
    let (k, cols) = (b.k, b.cols);
    assert!(
        lda >= k && ldc >= cols,
        "strides {lda}, {ldc} for [{m}, {k}] · [{k}, {cols}]"
    );
    if m == 0 || cols == 0 {
        return false;
    }
    assert!(
        a_len >= (m - 1) * lda + k,
        "lhs [{m}, {k}] from {a_len} values"
    );
    assert!(
        out_len >= (m - 1) * ldc + cols,
        "out [{m}, {cols}] from {out_len} values"
    );
    true
}

/// Smallest GEMM (multiply-adds × 2) that [`gemm_packed_par`] splits over threads: a thread
/// costs tens of microseconds to start, which ~4 MFLOP (~50 µs) amortises.
pub const PAR_MIN_FLOPS: usize = 4_000_000;

/// Independent FMA chains of [`fma_chains`]: enough to keep two FMA units of 4-cycle latency
/// busy (8 in flight), and few enough that they and the two operands fit the 16 AVX registers.
pub const PEAK_CHAINS: usize = 12;
/// The multiplier of [`fma_chains`]' chains.
pub const PEAK_A: f32 = 0.999;
/// The addend of [`fma_chains`]' chains (with [`PEAK_A`] they settle at 1, no subnormals).
pub const PEAK_B: f32 = 0.001;

/// The ceiling that the GEMM rates of the benches are measured against: `iters` rounds of
/// [`PEAK_CHAINS`] independent 8-lane chains `x ← x · a + b` (`a` = [`PEAK_A`], `b` =
/// [`PEAK_B`], from `x = 0`), one fused multiply-add each, every operand in registers, so
/// `16 · PEAK_CHAINS · iters` FLOP with no memory traffic. Returns every chain's final lanes
/// (`8 · PEAK_CHAINS` values, each `iters` steps of `f32::mul_add`), or `None` on a CPU
/// without AVX2 + FMA.
pub fn fma_chains(iters: usize) -> Option<Vec<f32>> {
    dispatch(
        Isa::Best,
        #[inline(always)]
        |simd| {
            #[cfg(target_arch = "x86_64")]
            if let Some(v3) = simd {
                let (a, b) = (v3.splat_f32x8(PEAK_A), v3.splat_f32x8(PEAK_B));
                let mut x = [v3.splat_f32x8(0.0); PEAK_CHAINS];
                for _ in 0..iters {
                    for u in 0..PEAK_CHAINS {
                        x[u] = v3.mul_add_f32x8(x[u], a, b);
                    }
                }
                let mut out = Vec::with_capacity(8 * PEAK_CHAINS);
                for u in 0..PEAK_CHAINS {
                    let lanes: [f32; 8] = pulp::bytemuck::cast(x[u]);
                    out.extend_from_slice(&lanes);
                }
                return Some(out);
            }
            let _ = (simd, iters);
            None
        },
    )
}

/// The threads a cell run uses for `threads` asked: at most the cores this process may run on
/// (`std::thread::available_parallelism`, read once; 1 if unknown). A run split by features
/// meets at a barrier every step, so a part without a core of its own holds up all the others.
pub fn run_threads(threads: usize) -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    let cores = *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    threads.min(cores)
}

/// [`gemm_packed`] on up to `threads` threads: the panels (output columns) are split into
/// contiguous ranges, the first computed on the calling thread into `out`, the others on
/// scoped threads into their own buffers, then copied (or added) into `out`. Every value is
/// the same micro-kernel sum as on one thread, so the result is **bitwise** that of
/// [`gemm_packed`]. Runs on the calling thread alone when `threads ≤ 1` or the product is
/// below [`PAR_MIN_FLOPS`].
///
/// # Panics
/// As [`gemm_packed`].
pub fn gemm_packed_par(
    isa: Isa,
    threads: usize,
    out: &mut [f32],
    ldc: usize,
    accumulate: bool,
    a: &[f32],
    lda: usize,
    m: usize,
    b: &PackedMatrix,
) {
    let (k, cols) = (b.k, b.cols);
    let panels = cols.div_ceil(PANEL);
    let parts = threads.min(panels).max(1);
    if parts == 1 || 2 * m * k * cols < PAR_MIN_FLOPS {
        gemm_packed(isa, out, ldc, accumulate, a, lda, m, b);
        return;
    }
    // Not empty here (the product is at least PAR_MIN_FLOPS).
    check_views(out.len(), ldc, a.len(), lda, m, b);
    let ranges: Vec<Range<usize>> = (0..parts)
        .map(|i| i * panels / parts..(i + 1) * panels / parts)
        .collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = ranges[1..]
            .iter()
            .map(|r| {
                let r = r.clone();
                scope.spawn(move || {
                    let c0 = r.start * PANEL;
                    let w = (r.end * PANEL).min(cols) - c0;
                    let mut part = vec![0.0; m * w];
                    dispatch(
                        isa,
                        #[inline(always)]
                        |v| gemm_body(v, &mut part, w, false, a, lda, m, b, r, c0),
                    );
                    (c0, w, part)
                })
            })
            .collect();
        let first = ranges[0].clone();
        dispatch(
            isa,
            #[inline(always)]
            |v| gemm_body(v, out, ldc, accumulate, a, lda, m, b, first, 0),
        );
        for worker in workers {
            let (c0, w, part) = worker
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p));
            for (r, src) in part.chunks_exact(w).enumerate() {
                let dst = &mut out[r * ldc + c0..r * ldc + c0 + w];
                if accumulate {
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
                } else {
                    dst.copy_from_slice(src);
                }
            }
        }
    });
}

/// The plain twin of [`gemm_packed`]: f64 loops on the unpacked row-major `[K, C]` matrix
/// `b`, returning `a · b` (`[m, C]`).
pub fn gemm_reference(
    a: &[f32],
    lda: usize,
    m: usize,
    b: &[f32],
    k: usize,
    cols: usize,
) -> Vec<f64> {
    let mut out = vec![0.0; m * cols];
    for r in 0..m {
        for kk in 0..k {
            let av = f64::from(a[r * lda + kk]);
            for c in 0..cols {
                out[r * cols + c] += av * f64::from(b[kk * cols + c]);
            }
        }
    }
    out
}

/// Runs `f` with the instruction set chosen by `isa`: on x86-64 with AVX2 + FMA, inside
/// `pulp`'s V3 context (so its loops compile for that level) with the V3 token; else with
/// `None`.
#[inline(always)]
fn dispatch<R>(isa: Isa, f: impl FnOnce(Option<Simd>) -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if isa == Isa::Best
        && let Some(v3) = pulp::x86::V3::try_new()
    {
        return v3.vectorize(
            #[inline(always)]
            move || f(Some(v3)),
        );
    }
    let _ = isa;
    f(None)
}

#[cfg(target_arch = "x86_64")]
type Simd = pulp::x86::V3;
/// No SIMD token off x86-64 (the portable loops run).
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Copy)]
enum Simd {}

#[inline(always)]
fn gemm_body(
    simd: Option<Simd>,
    out: &mut [f32],
    ldc: usize,
    accumulate: bool,
    a: &[f32],
    lda: usize,
    m: usize,
    b: &PackedMatrix,
    panels: Range<usize>,
    col_base: usize,
) {
    let (k, cols) = (b.k, b.cols);
    let chunk = row_chunk(k);
    // Portable code multiplies a bf16 panel widened once per pass (into this buffer).
    let mut wide = Vec::new();
    for r0 in (0..m).step_by(chunk) {
        let r1 = (r0 + chunk).min(m);
        for p in panels.clone() {
            let panel = match b.panel(p) {
                Panel::Bf16(bits) if simd.is_none() => {
                    wide.clear();
                    widen_bf16(bits, &mut wide);
                    Panel::F32(&wide)
                }
                panel => panel,
            };
            let c0 = p * PANEL;
            let width = PANEL.min(cols - c0);
            let mut r = r0;
            while r < r1 {
                let rows = BLOCK_ROWS.min(r1 - r);
                let blk = Block {
                    a: &a[r * lda..],
                    lda,
                    k,
                    c0: c0 - col_base,
                    width,
                    ldc,
                    accumulate,
                };
                let o = &mut out[r * ldc..];
                match (panel, simd) {
                    (Panel::F32(p), _) => match rows {
                        5 => micro::<5>(simd, &blk, p, o),
                        4 => micro::<4>(simd, &blk, p, o),
                        3 => micro::<3>(simd, &blk, p, o),
                        2 => micro::<2>(simd, &blk, p, o),
                        _ => micro::<1>(simd, &blk, p, o),
                    },
                    #[cfg(target_arch = "x86_64")]
                    (Panel::Bf16(p), Some(v3)) => match rows {
                        5 => micro_bf16::<5>(v3, &blk, p, o),
                        4 => micro_bf16::<4>(v3, &blk, p, o),
                        3 => micro_bf16::<3>(v3, &blk, p, o),
                        2 => micro_bf16::<2>(v3, &blk, p, o),
                        _ => micro_bf16::<1>(v3, &blk, p, o),
                    },
                    (Panel::Bf16(_), _) => {
                        unreachable!("bf16 panels are widened above for portable code")
                    }
                }
                r += rows;
            }
        }
    }
}

/// One micro-kernel call: rows of `a` from its start, one panel (passed beside it), output
/// columns `c0..c0 + width` (of the panel's columns less the caller's `col_base`).
struct Block<'a> {
    a: &'a [f32],
    lda: usize,
    k: usize,
    c0: usize,
    width: usize,
    ldc: usize,
    accumulate: bool,
}

/// `R` rows × one f32 panel: the 16 products of each row summed over `k` in order, then
/// stored (or added) into `out` (rows `ldc` apart, from its start).
#[inline(always)]
fn micro<const R: usize>(simd: Option<Simd>, blk: &Block<'_>, panel: &[f32], out: &mut [f32]) {
    let k = blk.k;
    let rows: [&[f32]; R] = std::array::from_fn(|r| &blk.a[r * blk.lda..r * blk.lda + k]);
    let (lanes, _) = as_panel_rows(&panel[..k * PANEL]);
    let acc = match simd {
        #[cfg(target_arch = "x86_64")]
        Some(v3) => {
            use pulp::bytemuck::cast;
            micro_fma(
                v3,
                &rows,
                #[inline(always)]
                |kk| {
                    let (lo, hi) = pulp::as_arrays::<8, f32>(&lanes[kk]).0.split_at(1);
                    [cast(lo[0]), cast(hi[0])]
                },
            )
        }
        _ => {
            let mut acc = [[0.0f32; PANEL]; R];
            for (row, sum) in rows.iter().zip(acc.iter_mut()) {
                for (x, bp) in row.iter().zip(lanes) {
                    for j in 0..PANEL {
                        sum[j] += x * bp[j];
                    }
                }
            }
            acc
        }
    };
    store(blk, &acc, out);
}

/// [`micro`] on a bf16 panel ([`bf16_slot`] order) with AVX2: each panel row is one 256-bit
/// load, widened to f32 exactly by interleaving zeros below the bits, so the sums are bitwise
/// those of [`micro`] on an f32 panel holding the rounded values. (Portable code multiplies
/// the panel widened first, [`gemm_body`].)
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn micro_bf16<const R: usize>(v3: Simd, blk: &Block<'_>, panel: &[u16], out: &mut [f32]) {
    use pulp::bytemuck::cast;
    use std::arch::x86_64::__m256i;
    let k = blk.k;
    let rows: [&[f32]; R] = std::array::from_fn(|r| &blk.a[r * blk.lda..r * blk.lda + k]);
    let (lanes, _) = pulp::as_arrays::<PANEL, u16>(&panel[..k * PANEL]);
    let zero: __m256i = cast([0u16; PANEL]);
    let acc = micro_fma(
        v3,
        &rows,
        #[inline(always)]
        |kk| {
            let bits: __m256i = cast(lanes[kk]);
            [
                cast(v3.avx2._mm256_unpacklo_epi16(zero, bits)),
                cast(v3.avx2._mm256_unpackhi_epi16(zero, bits)),
            ]
        },
    );
    store(blk, &acc, out);
}

/// The FMA loop of the micro-kernels: `Σ_kk rows[r][kk] · panel row kk` for each of the `R`
/// rows over their length, the panel row given by `load` as two 8-lane f32 vectors.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn micro_fma<const R: usize>(
    v3: Simd,
    rows: &[&[f32]; R],
    load: impl Fn(usize) -> [pulp::f32x8; 2],
) -> [[f32; PANEL]; R] {
    use pulp::bytemuck::cast;
    let zero = v3.splat_f32x8(0.0);
    let mut va = [[zero; 2]; R];
    for kk in 0..rows.first().map_or(0, |r| r.len()) {
        let [b0, b1] = load(kk);
        for r in 0..R {
            let x = v3.splat_f32x8(rows[r][kk]);
            va[r][0] = v3.mul_add_f32x8(x, b0, va[r][0]);
            va[r][1] = v3.mul_add_f32x8(x, b1, va[r][1]);
        }
    }
    let mut acc = [[0.0f32; PANEL]; R];
    for r in 0..R {
        let lo: [f32; 8] = cast(va[r][0]);
        let hi: [f32; 8] = cast(va[r][1]);
        acc[r][..8].copy_from_slice(&lo);
        acc[r][8..].copy_from_slice(&hi);
    }
    acc
}

/// Stores (or adds) a micro-kernel's sums into `out`.
#[inline(always)]
fn store<const R: usize>(blk: &Block<'_>, acc: &[[f32; PANEL]; R], out: &mut [f32]) {
    for (r, row) in acc.iter().enumerate() {
        let o = &mut out[r * blk.ldc + blk.c0..r * blk.ldc + blk.c0 + blk.width];
        if blk.accumulate {
            for (ov, s) in o.iter_mut().zip(row) {
                *ov += s;
            }
        } else {
            o.copy_from_slice(&row[..blk.width]);
        }
    }
}

/// The rows of a panel as fixed-size arrays (so loops over them have a known length).
#[inline(always)]
fn as_panel_rows(panel: &[f32]) -> (&[[f32; PANEL]], &[f32]) {
    pulp::as_arrays::<PANEL, f32>(panel)
}

/// One direction of one AAGC-LSTM cell with its weights packed: `W_x = W[0..H]` and
/// `W_h = W[H..2H]` as [`PackedMatrix`]es, `A [4, N, N]` and `b [4H]` as given.
#[derive(Clone, Debug, PartialEq)]
pub struct PackedCell {
    n: usize,
    h: usize,
    w_x: PackedMatrix,
    w_h: PackedMatrix,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl PackedCell {
    /// Packs `cell` for `n` nodes of `h` features.
    ///
    /// # Errors
    /// Shapes of `W`, `A` or `b` that do not fit `N = n`, `H = h`.
    pub fn new(cell: &Cell<f32>, n: usize, h: usize) -> Result<Self> {
        if n == 0
            || h == 0
            || cell.w.shape != [2 * h, 4 * h]
            || cell.a.shape != [4, n, n]
            || cell.b.shape != [4 * h]
        {
            return Err(ModelError::input(
                "cell",
                format!(
                    "W {:?}, A {:?}, b {:?} do not fit N = {n}, H = {h}",
                    cell.w.shape, cell.a.shape, cell.b.shape
                ),
            ));
        }
        let g4 = 4 * h;
        Ok(Self {
            n,
            h,
            w_x: PackedMatrix::pack(&cell.w.data, h, g4, g4),
            w_h: PackedMatrix::pack(&cell.w.data[h * g4..], h, g4, g4),
            a: cell.a.data.clone(),
            b: cell.b.data.clone(),
        })
    }

    /// The same cell with `W_x` and `W_h` stored in `precision` (`A` and `b` stay f32).
    pub fn to_precision(&self, precision: Precision) -> Self {
        Self {
            w_x: self.w_x.to_precision(precision),
            w_h: self.w_h.to_precision(precision),
            ..self.clone()
        }
    }

    /// How `W_x` and `W_h` are stored.
    pub fn precision(&self) -> Precision {
        self.w_h.precision()
    }

    /// Nodes (`N`).
    pub fn nodes(&self) -> usize {
        self.n
    }

    /// Hidden size (`H`).
    pub fn hidden(&self) -> usize {
        self.h
    }

    /// Bytes of the packed weights.
    pub fn bytes(&self) -> usize {
        self.w_x.bytes() + self.w_h.bytes() + (self.a.len() + self.b.len()) * 4
    }

    /// The input projection `X W_x` of `[L, N, H]` frames (`[L, N, 4H]`), which
    /// [`PackedCell::run_projected`] takes. Linear per frame, so projections of frames
    /// computed separately can be concatenated.
    ///
    /// # Errors
    /// A length that is not a whole number of `[N, H]` frames.
    pub fn project(&self, isa: Isa, x: &[f32]) -> Result<Vec<f32>> {
        self.project_par(isa, 1, x)
    }

    /// [`PackedCell::project`] with its GEMM on up to `threads` threads
    /// ([`gemm_packed_par`]; bitwise the same result).
    ///
    /// # Errors
    /// As [`PackedCell::project`].
    pub fn project_par(&self, isa: Isa, threads: usize, x: &[f32]) -> Result<Vec<f32>> {
        let (nh, g4) = (self.n * self.h, 4 * self.h);
        let len = self.frames("input", x.len(), nh)?;
        let rows = len * self.n;
        let mut z = vec![0.0; rows * g4];
        gemm_packed_par(isa, threads, &mut z, g4, false, x, self.h, rows, &self.w_x);
        Ok(z)
    }

    /// The cell over the `[L, N, H]` frames `x` (visited `L−1 … 0` when `backward`) from
    /// `init = (h_0, c_0)` (zero when `None`): the semantics of `crate::fast::cell_sequence`.
    ///
    /// # Errors
    /// Lengths that do not fit `[·, N, H]`.
    pub fn run(
        &self,
        isa: Isa,
        x: &[f32],
        backward: bool,
        init: Option<(&[f32], &[f32])>,
    ) -> Result<CellRun> {
        let z = self.project(isa, x)?;
        self.run_projected(isa, z, backward, init)
    }

    /// As [`PackedCell::run`], from the input projection `z = X W_x` ([`PackedCell::project`],
    /// `[L, N, 4H]`; consumed as scratch).
    ///
    /// # Errors
    /// Lengths that do not fit `[·, N, 4H]` or `[N, H]`.
    pub fn run_projected(
        &self,
        isa: Isa,
        z: Vec<f32>,
        backward: bool,
        init: Option<(&[f32], &[f32])>,
    ) -> Result<CellRun> {
        self.run_projected_par(isa, 1, z, backward, init)
    }

    /// [`PackedCell::run_projected`] on up to `threads` threads (bitwise the same result), as
    /// [`PackedCell::run_projected_batch`] splits it.
    ///
    /// # Errors
    /// As [`PackedCell::run_projected`].
    pub fn run_projected_par(
        &self,
        isa: Isa,
        threads: usize,
        z: Vec<f32>,
        backward: bool,
        init: Option<(&[f32], &[f32])>,
    ) -> Result<CellRun> {
        self.run_projected_batch(isa, threads, z, 1, backward, &[init])
    }

    /// `streams` independent sequences of equal length through the cell at once, each from
    /// its own initial state (`init[b]`, zero when `None`): `z [L, B, N, 4H]` time-major (the
    /// projection of `[L, B, N, H]` inputs, consumed as scratch); the result's `out` is
    /// `[L, B, N, H]` and `h_last`, `c_last` are `[B, N, H]`. Each step runs one recurrent
    /// GEMM of `B · N` rows (one per run of consecutive streams that have a state) and mixes
    /// each stream's nodes on their own. A row's GEMM sum does not depend on the other rows,
    /// so every stream's values are **bitwise** those of [`PackedCell::run_projected_par`]
    /// on that stream alone.
    ///
    /// With `threads > 1`, when `H` is a multiple of [`PANEL`] and a step's recurrent product
    /// is at least [`PAR_MIN_FLOPS`], the steps are split by features: each thread owns whole
    /// panels of the features, computes their columns of every gate's product, their mixing
    /// and their update, and the threads exchange `h_t` once a step (threads started once for
    /// the run). Otherwise each step's product alone is split ([`gemm_packed_par`]). Either
    /// way the values are **bitwise** those of one thread. `threads` beyond the cores are
    /// capped at the cores ([`run_threads`]).
    ///
    /// # Errors
    /// `streams` of 0, `init` not of `streams` entries, lengths that do not fit
    /// `[·, B, N, 4H]` or `[N, H]`.
    pub fn run_projected_batch(
        &self,
        isa: Isa,
        threads: usize,
        z: Vec<f32>,
        streams: usize,
        backward: bool,
        init: &[Option<(&[f32], &[f32])>],
    ) -> Result<CellRun> {
        self.run_batch(
            isa,
            run_threads(threads),
            z,
            streams,
            backward,
            init,
            PAR_MIN_FLOPS,
        )
    }

    /// [`PackedCell::run_projected_batch`], splitting the steps by features from a step's
    /// product of `split_flops` (tests split small cells with 0).
    fn run_batch(
        &self,
        isa: Isa,
        threads: usize,
        mut z: Vec<f32>,
        streams: usize,
        backward: bool,
        init: &[Option<(&[f32], &[f32])>],
        split_flops: usize,
    ) -> Result<CellRun> {
        let (n, h) = (self.n, self.h);
        let (nh, g4) = (n * h, 4 * h);
        if streams == 0 || init.len() != streams {
            return Err(ModelError::input(
                "init",
                format!(
                    "{} initial states for {streams} streams (at least one stream, one state \
                     or None each)",
                    init.len()
                ),
            ));
        }
        let len = self.frames("input projection", z.len(), streams * n * g4)?;
        let bnh = streams * nh;
        let (mut h_st, mut c_st) = (vec![0.0; bnh], vec![0.0; bnh]);
        for (b, state) in init.iter().enumerate() {
            let Some((h0, c0)) = state else { continue };
            for (what, v, dst) in [("h_0", h0, &mut h_st), ("c_0", c0, &mut c_st)] {
                if v.len() != nh {
                    return Err(ModelError::input(
                        what,
                        format!("{} values, expected N·H = {nh}", v.len()),
                    ));
                }
                dst[b * nh..(b + 1) * nh].copy_from_slice(v);
            }
        }
        let mut have: Vec<bool> = init.iter().map(Option::is_some).collect();
        let ranges = split::feature_ranges(h, threads, streams * n, split_flops);
        if ranges.len() > 1 {
            let start = split::Start {
                streams,
                len,
                backward,
                h: h_st,
                c: c_st,
                have,
            };
            return Ok(split::run_split(self, isa, &ranges, &z, &start));
        }
        let mut out = vec![0.0; len * bnh];
        let mut gates = vec![0.0; n * g4];
        let mut h_next = vec![0.0; bnh];
        let mut c_next = vec![0.0; bnh];
        let bz = n * g4;
        for s in 0..len {
            let t = if backward { len - 1 - s } else { s };
            let zt = &mut z[t * streams * bz..(t + 1) * streams * bz];
            // The recurrent product of every run of consecutive streams with a state.
            for r in runs_with_state(&have) {
                gemm_packed_par(
                    isa,
                    threads,
                    &mut zt[r.start * bz..r.end * bz],
                    g4,
                    true,
                    &h_st[r.start * nh..r.end * nh],
                    h,
                    r.len() * n,
                    &self.w_h,
                );
            }
            let out_t = &mut out[t * bnh..(t + 1) * bnh];
            dispatch(
                isa,
                #[inline(always)]
                |v| {
                    let (a, b) = (&self.a[..], &self.b[..]);
                    let step = Step {
                        n,
                        h,
                        a,
                        b,
                        z: zt,
                        c_prev: &c_st,
                    };
                    step_streams(v, &step, &mut gates, &mut c_next, &mut h_next, out_t);
                },
            );
            std::mem::swap(&mut h_st, &mut h_next);
            std::mem::swap(&mut c_st, &mut c_next);
            have.iter_mut().for_each(|v| *v = true);
        }
        Ok(CellRun {
            out,
            h_last: h_st,
            c_last: c_st,
        })
    }

    fn frames(&self, what: &str, values: usize, per_frame: usize) -> Result<usize> {
        if per_frame == 0 || !values.is_multiple_of(per_frame) {
            return Err(ModelError::input(
                what,
                format!(
                    "{values} values is not a whole number of frames of {per_frame} \
                     (N = {}, H = {})",
                    self.n, self.h
                ),
            ));
        }
        Ok(values / per_frame)
    }
}

/// The inputs of one step after the recurrent product: `z = x W_x + h W_h` (`[N, 4H]`) and
/// the previous cell state.
#[derive(Clone, Copy)]
struct Step<'a> {
    n: usize,
    h: usize,
    a: &'a [f32],
    b: &'a [f32],
    z: &'a [f32],
    c_prev: &'a [f32],
}

/// The runs of consecutive streams that have a state (each runs one recurrent product; the
/// others have `h = 0` and skip it).
fn runs_with_state(have: &[bool]) -> impl Iterator<Item = Range<usize>> + '_ {
    let mut b0 = 0;
    std::iter::from_fn(move || {
        while b0 < have.len() && !have[b0] {
            b0 += 1;
        }
        if b0 == have.len() {
            return None;
        }
        let b1 = (b0..have.len()).find(|&b| !have[b]).unwrap_or(have.len());
        let run = b0..b1;
        b0 = b1;
        Some(run)
    })
}

/// [`step_body`] for every stream of a step: `s.z` `[B, N, 4H]` and `s.c_prev`, `c`, `hs`,
/// `out` `[B, N, H]` (`gates` is one stream's scratch).
#[inline(always)]
fn step_streams(
    simd: Option<Simd>,
    s: &Step<'_>,
    gates: &mut [f32],
    c: &mut [f32],
    hs: &mut [f32],
    out: &mut [f32],
) {
    let (nh, bz) = (s.n * s.h, 4 * s.n * s.h);
    for b in 0..c.len() / nh.max(1) {
        let q = b * nh..(b + 1) * nh;
        let step = Step {
            z: &s.z[b * bz..(b + 1) * bz],
            c_prev: &s.c_prev[q.clone()],
            ..*s
        };
        step_body(
            simd,
            &step,
            gates,
            &mut c[q.clone()],
            &mut hs[q.clone()],
            &mut out[q],
        );
    }
}

/// Per-gate mixing `pre_k = A[k] z_k + b_k` ([`mix_rows`]), then the LSTM update of every
/// node: `c = f ⊙ c_prev + i ⊙ g`, `h = tanh(c) ⊙ o`, `out += tanh(h)` ([`lstm_update`],
/// shared with `crate::fast`, or with AVX2 [`lstm_update_avx2`], its values up to the
/// activations' fused rounding).
#[inline(always)]
fn step_body(
    simd: Option<Simd>,
    s: &Step<'_>,
    gates: &mut [f32],
    c: &mut [f32],
    hs: &mut [f32],
    out: &mut [f32],
) {
    let (n, h) = (s.n, s.h);
    let g4 = 4 * h;
    for k in 0..4 {
        mix_rows(
            simd,
            &s.a[k * n * n..(k + 1) * n * n],
            n,
            h,
            &s.b[k * h..(k + 1) * h],
            &s.z[k * h..],
            g4,
            &mut gates[k * h..],
            g4,
        );
    }
    update_rows(simd, Activations::Vector, h, gates, s.c_prev, c, hs, out);
}

/// The activations of the LSTM update ([`update_nodes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activations {
    /// 8-lane AVX2 + FMA forms when the [`Isa`] runs AVX2 (what the recurrent step uses),
    /// else the scalar ones.
    Vector,
    /// The scalar `exp_sat` / `sigmoid_fast` / `tanh_fast` in separate passes (what the
    /// portable step and the trainer use, and the AVX2 step did before the vector forms),
    /// autovectorised for the [`Isa`]'s instruction set.
    Scalar,
}

/// The LSTM update of one recurrent step for all nodes: `gates` `[N, 4H]` pre-activations
/// (scratch: `Scalar` overwrites them with the activations), `c_prev`, `c`, `h`, `out` `[N, H]` with `H = hidden`, as the packed cell
/// runs it. Public for the kernels bench, which times both [`Activations`] side by side.
///
/// # Panics
/// If the lengths are not `[N, 4H]` and `[N, H]` for one `N`.
pub fn update_nodes(
    isa: Isa,
    activations: Activations,
    hidden: usize,
    gates: &mut [f32],
    c_prev: &[f32],
    c: &mut [f32],
    h: &mut [f32],
    out: &mut [f32],
) {
    let n = c.len() / hidden.max(1);
    assert!(
        gates.len() == 4 * n * hidden
            && [c_prev.len(), c.len(), h.len(), out.len()] == [n * hidden; 4],
        "update_nodes: gates [N, 4H] and c_prev, c, h, out [N, H] with H = {hidden}"
    );
    dispatch(
        isa,
        #[inline(always)]
        |simd| update_rows(simd, activations, hidden, gates, c_prev, c, h, out),
    );
}

/// [`update_nodes`] in the caller's instruction-set context.
#[inline(always)]
fn update_rows(
    simd: Option<Simd>,
    activations: Activations,
    h: usize,
    gates: &mut [f32],
    c_prev: &[f32],
    c: &mut [f32],
    hs: &mut [f32],
    out: &mut [f32],
) {
    let _ = activations;
    if h == 0 {
        return;
    }
    for r in 0..c.len() / h {
        let q = r * h..(r + 1) * h;
        let g = &mut gates[4 * r * h..4 * (r + 1) * h];
        match simd {
            #[cfg(target_arch = "x86_64")]
            Some(v3) if activations == Activations::Vector => lstm_update_avx2(
                v3,
                g,
                &c_prev[q.clone()],
                &mut c[q.clone()],
                &mut hs[q.clone()],
                &mut out[q],
            ),
            _ => lstm_update(
                g,
                &c_prev[q.clone()],
                &mut c[q.clone()],
                &mut hs[q.clone()],
                &mut out[q],
            ),
        }
    }
}

/// The mixing of one recurrent step, `dst[r, 0..w] = bias + Σ_m a[r, m] · src[m, 0..w]`
/// (`a [n, n]`, rows of `src` / `dst` `src_stride` / `dst_stride` apart). Public
/// for the kernels bench.
///
/// # Panics
/// If a slice is shorter than its shape.
pub fn mix(
    isa: Isa,
    a: &[f32],
    n: usize,
    w: usize,
    bias: &[f32],
    src: &[f32],
    src_stride: usize,
    dst: &mut [f32],
    dst_stride: usize,
) {
    let need = |rows: usize, stride: usize| {
        if rows == 0 {
            0
        } else {
            (rows - 1) * stride + w
        }
    };
    assert!(
        a.len() >= n * n
            && bias.len() >= w
            && src.len() >= need(n, src_stride)
            && dst.len() >= need(n, dst_stride),
        "mix: a [{n}, {n}], bias [{w}], src / dst {n} rows of {w} values"
    );
    dispatch(
        isa,
        #[inline(always)]
        |simd| mix_rows(simd, a, n, w, bias, src, src_stride, dst, dst_stride),
    );
}

/// [`lstm_update`] of one node with the AVX2 activations (`crate::kernels::avx2`), one
/// pass over blocks of [`UPDATE_LANES`] × 8 features (then single 8s, then the `H mod 8` last
/// features with the scalar activations). `gates` (`[4H]` pre-activations) is only read.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn lstm_update_avx2(
    v: Simd,
    gates: &[f32],
    c_prev: &[f32],
    c: &mut [f32],
    hs: &mut [f32],
    out: &mut [f32],
) {
    use crate::kernels::{sigmoid_fast, tanh_fast};
    let hn = c.len();
    let (gi, rest) = gates.split_at(hn);
    let (gf, rest) = rest.split_at(hn);
    let (gg, go) = rest.split_at(hn);
    let mut j = 0;
    while j + 8 * UPDATE_LANES <= hn {
        update_block::<UPDATE_LANES>(v, [gi, gf, gg, go, c_prev], j, c, hs, out);
        j += 8 * UPDATE_LANES;
    }
    while j + 8 <= hn {
        update_block::<1>(v, [gi, gf, gg, go, c_prev], j, c, hs, out);
        j += 8;
    }
    for j in j..hn {
        let (i, f) = (sigmoid_fast(gi[j]), sigmoid_fast(gf[j]));
        let (g, o) = (tanh_fast(gg[j]), sigmoid_fast(go[j]));
        c[j] = f * c_prev[j] + i * g;
        hs[j] = tanh_fast(c[j]) * o;
        out[j] += tanh_fast(hs[j]);
    }
}

/// Vectors of 8 features that [`lstm_update_avx2`] takes at once: each stage runs on all of
/// them before the next, so the independent chains of `σ`, `tanh(c)` and `tanh(h)` overlap
/// (one vector at a time, the update waited on each chain's latency: 1.26× slower in a probe
/// on this project's machine; 2, 4 and 8 vectors within 5 % of each other).
#[cfg(target_arch = "x86_64")]
const UPDATE_LANES: usize = 4;

/// Features `j..j + 8U` of [`lstm_update_avx2`]: `ins` = pre-activations `i, f, g, o` and
/// `c_prev`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn update_block<const U: usize>(
    v: Simd,
    ins: [&[f32]; 5],
    j: usize,
    c: &mut [f32],
    hs: &mut [f32],
    out: &mut [f32],
) {
    use crate::kernels::avx2::{sigmoid, tanh};
    use pulp::bytemuck::cast;
    use pulp::f32x8;
    // Plain loops over `u`: `array::from_fn` and closures were not inlined into the AVX2
    // context (every intrinsic became a call, 25× slower).
    let span = j..j + 8 * U;
    let zero = v.splat_f32x8(0.0);
    let mut x = [[zero; U]; 5];
    for (dst, src) in x.iter_mut().zip(ins) {
        let (l, _) = pulp::as_arrays::<8, f32>(&src[span.clone()]);
        for u in 0..U {
            dst[u] = cast(l[u]);
        }
    }
    let [gi, gf, gg, go, cp] = x;
    let (mut cn, mut hn) = ([zero; U], [zero; U]);
    let (cl, _) = pulp::as_arrays_mut::<8, f32>(&mut c[span.clone()]);
    let (hl, _) = pulp::as_arrays_mut::<8, f32>(&mut hs[span.clone()]);
    let (ol, _) = pulp::as_arrays_mut::<8, f32>(&mut out[span]);
    let (mut i, mut f, mut g, mut o) = ([zero; U], [zero; U], [zero; U], [zero; U]);
    for u in 0..U {
        i[u] = sigmoid(v, gi[u]);
    }
    for u in 0..U {
        f[u] = sigmoid(v, gf[u]);
    }
    for u in 0..U {
        g[u] = tanh(v, gg[u]);
    }
    for u in 0..U {
        o[u] = sigmoid(v, go[u]);
    }
    for u in 0..U {
        cn[u] = v.mul_add_f32x8(f[u], cp[u], v.mul_f32x8(i[u], g[u]));
        cl[u] = cast(cn[u]);
    }
    for u in 0..U {
        hn[u] = v.mul_f32x8(tanh(v, cn[u]), o[u]);
        hl[u] = cast(hn[u]);
    }
    for u in 0..U {
        let prev: f32x8 = cast(ol[u]);
        ol[u] = cast(v.add_f32x8(prev, tanh(v, hn[u])));
    }
}

/// `dst[r, 0..w] = bias + Σ_m a[r, m] · src[m, 0..w]` for the `n` rows (`a [n, n]` row-major;
/// rows of `src` and `dst` `src_stride` / `dst_stride` values apart, so a gate block of
/// `[N, 4H]` rows is addressed in place), summed in `m` order. With AVX2 + FMA, tiles of up
/// to [`MIX_ROWS`] rows × 16 columns stay in registers over all `m` (one load of `src` per
/// tile row, reused by its rows), column blocks outermost so that a block's `n` source rows
/// stay in L1 while every row of it is computed; the columns past the last 16 go as tiles of
/// 8 and then 1 at a time. Every value is the same sum in the same order in each of these paths, one
/// FMA per term in the vector paths, a product and an add in the scalar ones.
#[inline(always)]
fn mix_rows(
    simd: Option<Simd>,
    a: &[f32],
    n: usize,
    w: usize,
    bias: &[f32],
    src: &[f32],
    src_stride: usize,
    dst: &mut [f32],
    dst_stride: usize,
) {
    let bias = &bias[..w];
    let mut c0 = 0;
    #[cfg(target_arch = "x86_64")]
    if let Some(v3) = simd {
        let mix = Mix {
            a,
            n,
            src,
            src_stride,
            dst_stride,
        };
        while c0 + 8 * MIX_VECTORS <= w {
            mix_columns::<MIX_VECTORS>(v3, &mix, c0, bias, dst);
            c0 += 8 * MIX_VECTORS;
        }
        if c0 + 8 <= w {
            mix_columns::<1>(v3, &mix, c0, bias, dst);
            c0 += 8;
        }
    }
    let _ = simd;
    if c0 == w {
        return;
    }
    for r in 0..n {
        let arow = &a[r * n..(r + 1) * n];
        let d = &mut dst[r * dst_stride + c0..r * dst_stride + w];
        d.copy_from_slice(&bias[c0..]);
        for (m, &coef) in arow.iter().enumerate() {
            let row = &src[m * src_stride + c0..m * src_stride + w];
            for (dv, sv) in d.iter_mut().zip(row) {
                *dv += coef * sv;
            }
        }
    }
}

/// Rows of a [`mix_rows`] tile (5 × 16: 10 accumulators, two source vectors and a
/// broadcast of the 16 AVX registers; `N = 15` is three tiles).
#[cfg(target_arch = "x86_64")]
const MIX_ROWS: usize = 5;
/// Vectors of 8 columns in a [`mix_rows`] tile (the last 8 columns before the scalar ones
/// go as tiles of one vector).
#[cfg(target_arch = "x86_64")]
const MIX_VECTORS: usize = 2;

/// What every tile of one [`mix_rows`] call reads.
#[cfg(target_arch = "x86_64")]
struct Mix<'a> {
    a: &'a [f32],
    n: usize,
    src: &'a [f32],
    src_stride: usize,
    dst_stride: usize,
}

/// Columns `c0..c0 + 8V` of [`mix_rows`] for all rows, in tiles of up to [`MIX_ROWS`] rows.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn mix_columns<const V: usize>(v3: Simd, t: &Mix<'_>, c0: usize, bias: &[f32], dst: &mut [f32]) {
    let bias = &bias[c0..c0 + 8 * V];
    let mut r0 = 0;
    while r0 < t.n {
        let rows = (t.n - r0).min(MIX_ROWS);
        match rows {
            1 => mix_tile::<1, V>(v3, t, r0, c0, bias, dst),
            2 => mix_tile::<2, V>(v3, t, r0, c0, bias, dst),
            3 => mix_tile::<3, V>(v3, t, r0, c0, bias, dst),
            4 => mix_tile::<4, V>(v3, t, r0, c0, bias, dst),
            _ => mix_tile::<MIX_ROWS, V>(v3, t, r0, c0, bias, dst),
        }
        r0 += rows;
    }
}

/// Rows `r0..r0 + R`, columns `c0..c0 + 8V` of [`mix_rows`] (`bias` their `8V` values): each
/// value starts at its bias and adds `a[r, m] · src[m, c]` for `m = 0..n` in order, one FMA
/// each.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn mix_tile<const R: usize, const V: usize>(
    v3: Simd,
    t: &Mix<'_>,
    r0: usize,
    c0: usize,
    bias: &[f32],
    dst: &mut [f32],
) {
    use pulp::bytemuck::cast;
    let n = t.n;
    let width = 8 * V;
    let arows: [&[f32]; R] = std::array::from_fn(|q| &t.a[(r0 + q) * n..(r0 + q + 1) * n]);
    let (b8, _) = pulp::as_arrays::<8, f32>(bias);
    let mut b = [v3.splat_f32x8(0.0); V];
    for j in 0..V {
        b[j] = cast(b8[j]);
    }
    let mut acc = [b; R];
    for m in 0..n {
        let at = m * t.src_stride + c0;
        let (s8, _) = pulp::as_arrays::<8, f32>(&t.src[at..at + width]);
        for q in 0..R {
            let x = v3.splat_f32x8(arows[q][m]);
            for j in 0..V {
                acc[q][j] = v3.mul_add_f32x8(x, cast(s8[j]), acc[q][j]);
            }
        }
    }
    for (q, row) in acc.iter().enumerate() {
        let at = (r0 + q) * t.dst_stride + c0;
        let (d8, _) = pulp::as_arrays_mut::<8, f32>(&mut dst[at..at + width]);
        for j in 0..V {
            d8[j] = cast(row[j]);
        }
    }
}

/// An adaptive graph convolution `z_t = A (X_t W) + b` with `W` packed (the input and
/// output layers of the network).
#[derive(Clone, Debug, PartialEq)]
pub struct PackedAagc {
    n: usize,
    w: PackedMatrix,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl PackedAagc {
    /// Packs `layer` for `n` nodes.
    ///
    /// # Errors
    /// Shapes that do not fit `A [n, n]`, `W [F_in, F_out]`, `b [F_out]`.
    pub fn new(layer: &Aagc<f32>, n: usize) -> Result<Self> {
        let fits = matches!(layer.w.shape[..], [f_in, f_out]
            if f_in > 0 && f_out > 0 && layer.b.shape == [f_out])
            && layer.a.shape == [n, n]
            && n > 0;
        if !fits {
            return Err(ModelError::input(
                "aagc",
                format!(
                    "W {:?}, A {:?}, b {:?} do not fit N = {n}",
                    layer.w.shape, layer.a.shape, layer.b.shape
                ),
            ));
        }
        let (f_in, f_out) = (layer.w.shape[0], layer.w.shape[1]);
        Ok(Self {
            n,
            w: PackedMatrix::pack(&layer.w.data, f_in, f_out, f_out),
            a: layer.a.data.clone(),
            b: layer.b.data.clone(),
        })
    }

    /// Bytes of the packed weights.
    pub fn bytes(&self) -> usize {
        self.w.bytes() + (self.a.len() + self.b.len()) * 4
    }

    /// Input features per node.
    pub fn inputs(&self) -> usize {
        self.w.rows()
    }

    /// Output features per node.
    pub fn outputs(&self) -> usize {
        self.w.cols()
    }

    /// `z [L, N, F_out]` of the frames `x [L, N, F_in]`.
    ///
    /// # Errors
    /// A length that is not a whole number of `[N, F_in]` frames.
    pub fn run(&self, isa: Isa, x: &[f32]) -> Result<Vec<f32>> {
        let (n, f_in, f_out) = (self.n, self.w.rows(), self.w.cols());
        if !x.len().is_multiple_of(n * f_in) {
            return Err(ModelError::input(
                "aagc input",
                format!(
                    "{} values is not a whole number of [{n}, {f_in}] frames",
                    x.len()
                ),
            ));
        }
        let len = x.len() / (n * f_in);
        let mut xw = vec![0.0; len * n * f_out];
        gemm_packed(isa, &mut xw, f_out, false, x, f_in, len * n, &self.w);
        let mut z = vec![0.0; len * n * f_out];
        dispatch(
            isa,
            #[inline(always)]
            |v| {
                let nf = n * f_out;
                for (zt, xt) in z.chunks_exact_mut(nf).zip(xw.chunks_exact(nf)) {
                    mix_rows(v, &self.a, n, f_out, &self.b, xt, f_out, zt, f_out);
                }
            },
        );
        Ok(z)
    }
}

/// The head packed for inference: `W1` and the joined second layer `[Wc | Wv] [K, 5]` in
/// [`PackedMatrix`] panels.
#[derive(Clone, Debug, PartialEq)]
pub struct PackedRoot {
    w1: PackedMatrix,
    b1: Vec<f32>,
    w2: PackedMatrix,
    b2: Vec<f32>,
}

impl PackedRoot {
    /// Packs a checked head.
    ///
    /// # Errors
    /// A head that [`RootHead::check`] refuses.
    pub fn new(head: &RootHead<f32>) -> Result<Self> {
        head.check(None)?;
        let (d, k) = (head.inputs(), head.hidden());
        let outs = CONTACTS + VELOCITY;
        let mut w2 = Vec::with_capacity(k * outs);
        for j in 0..k {
            w2.extend_from_slice(&head.wc.data[j * CONTACTS..(j + 1) * CONTACTS]);
            w2.extend_from_slice(&head.wv.data[j * VELOCITY..(j + 1) * VELOCITY]);
        }
        let mut b2 = head.bc.data.clone();
        b2.extend_from_slice(&head.bv.data);
        Ok(PackedRoot {
            w1: PackedMatrix::pack(&head.w1.data, d, k, k),
            b1: head.b1.data.clone(),
            w2: PackedMatrix::pack(&w2, k, outs, outs),
            b2,
        })
    }

    /// Input features `D`.
    pub fn inputs(&self) -> usize {
        self.w1.rows()
    }

    /// Bytes of the packed weights.
    pub fn bytes(&self) -> usize {
        self.w1.bytes() + self.w2.bytes() + (self.b1.len() + self.b2.len()) * 4
    }

    /// `(contact [L, 2] probabilities, velocity [L, 3])` of `x [L, D]`.
    ///
    /// # Errors
    /// A length that is not a whole number of `D`-value frames.
    pub fn run(&self, isa: Isa, x: &[f32]) -> Result<(Vec<f32>, Vec<f32>)> {
        let (d, k) = (self.w1.rows(), self.w1.cols());
        let outs = CONTACTS + VELOCITY;
        let frames = crate::root::frames_of(x.len(), d)?;
        let mut a = vec![0.0; frames * k];
        gemm_packed(isa, &mut a, k, false, x, d, frames, &self.w1);
        for row in a.chunks_exact_mut(k) {
            for (v, b) in row.iter_mut().zip(&self.b1) {
                *v = (*v + b).max(0.0);
            }
        }
        let mut y = vec![0.0; frames * outs];
        gemm_packed(isa, &mut y, outs, false, &a, k, frames, &self.w2);
        let mut contact = Vec::with_capacity(frames * CONTACTS);
        let mut velocity = Vec::with_capacity(frames * VELOCITY);
        for row in y.chunks_exact(outs) {
            for (c, b) in row[..CONTACTS].iter().zip(&self.b2) {
                contact.push(crate::float::sigmoid(c + b));
            }
            for (v, b) in row[CONTACTS..].iter().zip(&self.b2[CONTACTS..]) {
                velocity.push(v + b);
            }
        }
        Ok((contact, velocity))
    }
}

/// A whole AAGC-LSTM network packed for inference: input AAGC, per layer the forward cell and
/// (bidirectional) the backward cell, output AAGC.
#[derive(Clone, Debug, PartialEq)]
pub struct PackedNet {
    /// The input AAGC (`F_in → H`).
    pub inp: PackedAagc,
    /// Per layer: the forward cell, then the backward cell of a bidirectional network.
    pub layers: Vec<(PackedCell, Option<PackedCell>)>,
    /// The output AAGC (`H → F_out`).
    pub out: PackedAagc,
    /// The root-motion head, when the model has one ([`PackedNet::with_root`]).
    pub root: Option<PackedRoot>,
    /// The later stages of a TransPose-style pipeline (`crate::tp`; this network is stage 1),
    /// each packed alike; empty for a standalone network.
    pub next: Vec<PackedNet>,
}

impl PackedNet {
    /// Packs `params` (an AAGC-LSTM network: `aagc-lstm`, `gcn-lstm` or `flat-lstm` cells; or
    /// a TransPose-style pipeline of them, stage 1 here and the others in
    /// [`PackedNet::next`]) for `n` nodes.
    ///
    /// # Errors
    /// Parameters whose shapes do not form such a network.
    pub fn new(params: &Params<f32>, n: usize) -> Result<Self> {
        if params.is_tp() {
            let nets = crate::tp::stages(params)?;
            let mut first = Self::one(nets[0], n)?;
            first.next = nets[1..]
                .iter()
                .map(|p| Self::one(p, n))
                .collect::<Result<_>>()?;
            return Ok(first);
        }
        Self::one(params, n)
    }

    /// Packs one network (not its `stages`).
    fn one(params: &Params<f32>, n: usize) -> Result<Self> {
        let h = params.inp.w.shape.get(1).copied().unwrap_or(0);
        let layers = params
            .layers
            .iter()
            .map(|l| {
                let bwd = l
                    .bwd
                    .as_ref()
                    .map(|c| PackedCell::new(c, n, h))
                    .transpose()?;
                Ok((PackedCell::new(&l.fwd, n, h)?, bwd))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            inp: PackedAagc::new(&params.inp, n)?,
            layers,
            out: PackedAagc::new(&params.out, n)?,
            root: None,
            next: Vec::new(),
        })
    }

    /// The same network with the root-motion head `head` packed beside it.
    ///
    /// # Errors
    /// A head that does not read the last layer's `N·H` features.
    pub fn with_root(mut self, head: &crate::root::RootHead<f32>) -> Result<Self> {
        if !self.next.is_empty() {
            return Err(ModelError::input(
                "root head",
                "a transpose pipeline takes no root-motion head",
            ));
        }
        let (n, h) = (self.inp.n, self.inp.outputs());
        head.check(Some(n * h))?;
        self.root = Some(PackedRoot::new(head)?);
        Ok(self)
    }

    /// Bytes of the packed weights.
    pub fn bytes(&self) -> usize {
        let cells: usize = self
            .layers
            .iter()
            .map(|(f, b)| f.bytes() + b.as_ref().map_or(0, PackedCell::bytes))
            .sum();
        cells
            + self.inp.bytes()
            + self.out.bytes()
            + self.root.as_ref().map_or(0, PackedRoot::bytes)
            + self.next.iter().map(PackedNet::bytes).sum::<usize>()
    }

    /// The same network with every recurrent cell's weights in `precision`
    /// ([`PackedCell::to_precision`], every stage); the input and output AAGCs and the root
    /// head stay f32 (a few KiB, and the offline graph runs them as plain ONNX ops).
    pub fn with_precision(mut self, precision: Precision) -> Self {
        for (fwd, bwd) in &mut self.layers {
            *fwd = fwd.to_precision(precision);
            if let Some(b) = bwd {
                *b = b.to_precision(precision);
            }
        }
        self.next = self
            .next
            .into_iter()
            .map(|s| s.with_precision(precision))
            .collect();
        self
    }

    /// How the recurrent weights are stored (those of the first cell; [`PackedNet::with_precision`]
    /// sets all alike).
    pub fn precision(&self) -> Precision {
        self.layers
            .first()
            .map_or(Precision::F32, |(fwd, _)| fwd.precision())
    }

    /// The networks in order: this one, then [`PackedNet::next`].
    pub fn stages(&self) -> impl Iterator<Item = &PackedNet> {
        std::iter::once(self).chain(&self.next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelConfig;
    use aagc_testkit::max_rel;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Packed kernels vs their f64 twins, max abs difference relative to the largest
    /// reference value.
    const REL_TOL: f64 = 1e-5;

    fn random(rng: &mut ChaCha8Rng, len: usize) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-1.5..1.5)).collect()
    }

    fn wide(v: &[f32]) -> Vec<f64> {
        v.iter().map(|&a| f64::from(a)).collect()
    }

    /// The bit patterns of `v` (what "bitwise equal" compares).
    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }

    /// A random `(h_0, c_0)` of `nh` values for each stream.
    fn random_states(rng: &mut ChaCha8Rng, streams: usize, nh: usize) -> Vec<(Vec<f32>, Vec<f32>)> {
        (0..streams)
            .map(|_| (random(rng, nh), random(rng, nh)))
            .collect()
    }

    /// The initial states of a batched run: stream `b`'s state where `states[b]`, else none.
    fn inits<'a>(
        states: &[bool],
        hc: &'a [(Vec<f32>, Vec<f32>)],
    ) -> Vec<Option<(&'a [f32], &'a [f32])>> {
        states
            .iter()
            .zip(hc)
            .map(|(&s, (a, b))| s.then_some((&a[..], &b[..])))
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        #[test]
        fn gemm_matches_reference(
            m in 0usize..140,
            k in 1usize..70,
            cols in 1usize..70,
            pad_a in 0usize..3,
            pad_c in 0usize..3,
            accumulate in any::<bool>(),
            portable in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (lda, ldc) = (k + pad_a, cols + pad_c);
            let a = random(&mut rng, m * lda);
            let b = random(&mut rng, k * cols);
            let before = random(&mut rng, m * ldc);
            let mut out = before.clone();
            let isa = if portable { Isa::Portable } else { Isa::Best };
            gemm_packed(isa, &mut out, ldc, accumulate, &a, lda, m, &PackedMatrix::pack(&b, k, cols, cols));
            let want = gemm_reference(&a, lda, m, &b, k, cols);
            let mut got = Vec::new();
            let mut exp = Vec::new();
            for r in 0..m {
                for c in 0..ldc {
                    let v = out[r * ldc + c];
                    if c >= cols {
                        // padding columns of the output are never written
                        prop_assert_eq!(v.to_bits(), before[r * ldc + c].to_bits());
                        continue;
                    }
                    let base = if accumulate { f64::from(before[r * ldc + c]) } else { 0.0 };
                    got.push(v);
                    exp.push(base + want[r * cols + c]);
                }
            }
            prop_assert!(max_rel(&got, &exp) <= REL_TOL, "{}", max_rel(&got, &exp));
        }

        /// A bf16 matrix multiplies as the f32 matrix of its rounded values, bitwise, on
        /// both instruction sets, and so within the bound of the f64 twin on those values.
        #[test]
        fn bf16_gemm_is_the_f32_gemm_of_the_rounded_matrix(
            m in 0usize..40,
            k in 1usize..70,
            cols in 1usize..70,
            accumulate in any::<bool>(),
            portable in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let a = random(&mut rng, m * k);
            let b = random(&mut rng, k * cols);
            let before = random(&mut rng, m * cols);
            let rounded: Vec<f32> = b.iter().map(|&v| Precision::Bf16.round(v)).collect();
            let isa = if portable { Isa::Portable } else { Isa::Best };
            let half = PackedMatrix::pack_as(Precision::Bf16, &b, k, cols, cols);
            prop_assert_eq!(half.precision(), Precision::Bf16);
            let (mut got, mut want) = (before.clone(), before.clone());
            gemm_packed(isa, &mut got, cols, accumulate, &a, k, m, &half);
            gemm_packed(isa, &mut want, cols, accumulate, &a, k, m, &PackedMatrix::pack(&rounded, k, cols, cols));
            prop_assert_eq!(bits(&got), bits(&want));
            let exact = gemm_reference(&a, k, m, &rounded, k, cols);
            let exp: Vec<f64> = exact
                .iter()
                .zip(&before)
                .map(|(e, b0)| e + if accumulate { f64::from(*b0) } else { 0.0 })
                .collect();
            prop_assert!(max_rel(&got, &exp) <= REL_TOL, "{}", max_rel(&got, &exp));
        }

        #[test]
        fn cell_matches_reference(
            h in 1usize..40,
            t in 0usize..7,
            backward in any::<bool>(),
            with_init in any::<bool>(),
            portable in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let config = ModelConfig::with_hidden("k", h);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let params = Params::<f32>::init(&config, seed)
                .unwrap()
                .map(|v| v + rng.random_range(-0.3..0.3));
            let cell = &params.layers[0].fwd;
            let (x, h0, c0) = (random(&mut rng, t * 15 * h), random(&mut rng, 15 * h), random(&mut rng, 15 * h));
            let init = with_init.then_some((&h0[..], &c0[..]));
            let isa = if portable { Isa::Portable } else { Isa::Best };
            let got = PackedCell::new(cell, 15, h).unwrap().run(isa, &x, backward, init).unwrap();
            let init64 = init.map(|(a, b)| (wide(a), wide(b)));
            let (out, h_last, c_last) = crate::reference::cell_sequence(
                &cell.cast::<f64>(),
                15,
                h,
                &wide(&x),
                backward,
                init64.as_ref().map(|(a, b)| (&a[..], &b[..])),
            );
            prop_assert!(max_rel(&got.out, &out) <= REL_TOL);
            prop_assert!(max_rel(&got.h_last, &h_last) <= REL_TOL);
            prop_assert!(max_rel(&got.c_last, &c_last) <= REL_TOL);
        }

        /// The step's mixing in all its paths (AVX2 tiles of up to 5 rows × 16 columns,
        /// 8-column vectors, scalar columns; portable) is bitwise the plain loop: the bias,
        /// then `a[r, m] · src[m, c]` added for `m` in order, fused where a vector path
        /// computes the column.
        #[test]
        fn mixing_is_bitwise_the_plain_sum(
            n in 1usize..17,
            w in 1usize..70,
            pad_src in 0usize..3,
            pad_dst in 0usize..3,
            portable in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (src_stride, dst_stride) = (w + pad_src, w + pad_dst);
            let a = random(&mut rng, n * n);
            let bias = random(&mut rng, w);
            let src = random(&mut rng, n * src_stride);
            let mut dst = vec![f32::NAN; n * dst_stride];
            let isa = if portable { Isa::Portable } else { Isa::Best };
            mix(isa, &a, n, w, &bias, &src, src_stride, &mut dst, dst_stride);
            let fused = dispatch(isa, |v| v.is_some());
            let fused_cols = if fused { w / 8 * 8 } else { 0 };
            for r in 0..n {
                for col in 0..w {
                    let mut want = bias[col];
                    for m in 0..n {
                        let (coef, x) = (a[r * n + m], src[m * src_stride + col]);
                        want = if col < fused_cols { coef.mul_add(x, want) } else { want + coef * x };
                    }
                    let got = dst[r * dst_stride + col];
                    prop_assert_eq!(got.to_bits(), want.to_bits(), "row {} col {}", r, col);
                }
            }
        }

        /// The LSTM update of `N` nodes with the AVX2 activations (blocks of 32 and 8
        /// features, scalar last ones) and with the scalar ones, both against f64 on
        /// pre-activations reaching the saturated ranges.
        #[test]
        fn lstm_update_matches_reference(n in 1usize..4, hn in 1usize..90, seed in 0u64..1000) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let gates: Vec<f32> = (0..4 * n * hn).map(|_| rng.random_range(-9.0..9.0)).collect();
            let c_prev: Vec<f32> = (0..n * hn).map(|_| rng.random_range(-3.0..3.0)).collect();
            let out0 = random(&mut rng, n * hn);
            let sig = |x: f64| 1.0 / (1.0 + (-x).exp());
            let mut c64 = vec![0.0; n * hn];
            let (mut h64, mut out64) = (c64.clone(), c64.clone());
            for r in 0..n {
                for j in 0..hn {
                    let g = |k: usize| f64::from(gates[(4 * r + k) * hn + j]);
                    let q = r * hn + j;
                    c64[q] = sig(g(1)) * f64::from(c_prev[q]) + sig(g(0)) * g(2).tanh();
                    h64[q] = c64[q].tanh() * sig(g(3));
                    out64[q] = f64::from(out0[q]) + h64[q].tanh();
                }
            }
            let check = |(c, h, out): &(Vec<f32>, Vec<f32>, Vec<f32>)| {
                max_rel(c, &c64).max(max_rel(h, &h64)).max(max_rel(out, &out64))
            };
            let run = |activations: Activations| {
                let mut c = vec![0.0; n * hn];
                let (mut h, mut out, mut g) = (c.clone(), out0.clone(), gates.clone());
                update_nodes(Isa::Best, activations, hn, &mut g, &c_prev, &mut c, &mut h, &mut out);
                (c, h, out)
            };
            let scalar = check(&run(Activations::Scalar));
            prop_assert!(scalar <= 1e-6, "scalar {}", scalar);
            let simd = check(&run(Activations::Vector));
            prop_assert!(simd <= 1e-6, "avx2 {}", simd);
        }
    }

    /// bf16 rounding keeps 8 significant bits (relative error ≤ 2⁻⁸, the low 16 bits of the
    /// f32 zero); converting a packed matrix to bf16 and back gives the f32 packing of the
    /// rounded values and half the bytes.
    #[test]
    fn bf16_rounds_to_eight_bits_and_converts_both_ways() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let b: Vec<f32> = (0..37 * 45)
            .map(|_| rng.random_range(-3.0f32..3.0) * 10f32.powi(rng.random_range(-6..3)))
            .collect();
        for &v in &b {
            let r = Precision::Bf16.round(v);
            assert_eq!(r.to_bits() & 0xffff, 0, "{v} → {r}");
            assert!((r - v).abs() <= v.abs() / 256.0, "{v} → {r}");
            assert_eq!(Precision::F32.round(v).to_bits(), v.to_bits());
        }
        let rounded: Vec<f32> = b.iter().map(|&v| Precision::Bf16.round(v)).collect();
        let full = PackedMatrix::pack(&b, 37, 45, 45);
        let half = full.to_precision(Precision::Bf16);
        assert_eq!(half, PackedMatrix::pack_as(Precision::Bf16, &b, 37, 45, 45));
        assert_eq!(half.bytes() * 2, full.bytes());
        assert_eq!(
            half.to_precision(Precision::F32),
            PackedMatrix::pack(&rounded, 37, 45, 45)
        );
        assert_eq!(full.to_precision(Precision::F32), full);
        for p in Precision::ALL {
            assert_eq!(Precision::parse(p.name()).unwrap(), p);
        }
        let err = Precision::parse("f16").unwrap_err().to_string();
        assert!(err.contains("`f16`") && err.contains("bf16"), "{err}");
    }

    /// A bf16 cell runs as the f32 cell of its rounded weights, bitwise.
    #[test]
    fn a_bf16_cell_is_the_f32_cell_of_its_rounded_weights() {
        let (n, h, t) = (15, 9, 4);
        let config = ModelConfig::with_hidden("k", h);
        let params = Params::<f32>::init(&config, 4).unwrap();
        let cell = &params.layers[0].fwd;
        let mut rounded = cell.clone();
        rounded
            .w
            .data
            .iter_mut()
            .for_each(|v| *v = Precision::Bf16.round(*v));
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let x = random(&mut rng, t * n * h);
        let half = PackedCell::new(cell, n, h)
            .unwrap()
            .to_precision(Precision::Bf16);
        assert_eq!(half.precision(), Precision::Bf16);
        for isa in [Isa::Best, Isa::Portable] {
            let got = half.run(isa, &x, true, None).unwrap();
            let want = PackedCell::new(&rounded, n, h)
                .unwrap()
                .run(isa, &x, true, None)
                .unwrap();
            assert_eq!(got, want, "{isa:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]
        /// Streams run together are bitwise each stream run alone, whichever streams start
        /// from a state.
        #[test]
        fn batched_streams_are_bitwise_each_alone(
            h in 1usize..24,
            t in 0usize..5,
            states in proptest::collection::vec(any::<bool>(), 1..6),
            backward in any::<bool>(),
            portable in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let (n, streams) = (15, states.len());
            let config = ModelConfig::with_hidden("k", h);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let params = Params::<f32>::init(&config, seed).unwrap();
            let cell = PackedCell::new(&params.layers[0].fwd, n, h).unwrap();
            let isa = if portable { Isa::Portable } else { Isa::Best };
            let x: Vec<Vec<f32>> = (0..streams).map(|_| random(&mut rng, t * n * h)).collect();
            let hc = random_states(&mut rng, streams, n * h);
            let init = inits(&states, &hc);
            // Time-major [T, B, N, H].
            let mut xb = Vec::new();
            for f in 0..t {
                for xs in &x {
                    xb.extend_from_slice(&xs[f * n * h..(f + 1) * n * h]);
                }
            }
            let z = cell.project(isa, &xb).unwrap();
            let all = cell.run_projected_batch(isa, 1, z, streams, backward, &init).unwrap();
            let nh = n * h;
            for b in 0..streams {
                let one = cell.run(isa, &x[b], backward, init[b]).unwrap();
                let out_b: Vec<f32> = (0..t)
                    .flat_map(|f| all.out[(f * streams + b) * nh..(f * streams + b + 1) * nh].to_vec())
                    .collect();
                prop_assert_eq!(bits(&one.out), bits(&out_b), "stream {}", b);
                prop_assert_eq!(bits(&one.h_last), bits(&all.h_last[b * nh..(b + 1) * nh]));
                prop_assert_eq!(bits(&one.c_last), bits(&all.c_last[b * nh..(b + 1) * nh]));
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        /// A run split by features over threads (forced at small sizes) is bitwise the run on
        /// one thread, batched, from any mix of states, both directions, instruction sets and
        /// weight precisions.
        #[test]
        fn split_runs_are_bitwise_one_thread(
            panels in 1usize..6,
            threads in 2usize..6,
            t in 0usize..5,
            states in proptest::collection::vec(any::<bool>(), 1..4),
            backward in any::<bool>(),
            portable in any::<bool>(),
            bf16 in any::<bool>(),
            seed in 0u64..1000,
        ) {
            let (n, h, streams) = (15, panels * PANEL, states.len());
            let ranges = split::feature_ranges(h, threads, streams * n, 0);
            prop_assert_eq!(ranges.len(), threads.min(panels));
            let config = ModelConfig::with_hidden("k", h);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let params = Params::<f32>::init(&config, seed).unwrap();
            let cell = PackedCell::new(params.layers[1].bwd.as_ref().unwrap(), n, h).unwrap();
            let precision = if bf16 { Precision::Bf16 } else { Precision::F32 };
            let cell = cell.to_precision(precision);
            let isa = if portable { Isa::Portable } else { Isa::Best };
            let hc = random_states(&mut rng, streams, n * h);
            let init = inits(&states, &hc);
            let z = cell.project(isa, &random(&mut rng, t * streams * n * h)).unwrap();
            let one = cell.run_projected_batch(isa, 1, z.clone(), streams, backward, &init).unwrap();
            let split = cell.run_batch(isa, threads, z, streams, backward, &init, 0).unwrap();
            prop_assert_eq!(bits(&one.out), bits(&split.out));
            prop_assert_eq!(bits(&one.h_last), bits(&split.h_last));
            prop_assert_eq!(bits(&one.c_last), bits(&split.c_last));
        }
    }

    #[test]
    fn streams_with_a_state_go_in_runs() {
        let runs = |have: &[bool]| runs_with_state(have).collect::<Vec<_>>();
        assert_eq!(runs(&[]), []);
        assert_eq!(runs(&[false, false]), []);
        let all = runs(&[true; 3]);
        assert_eq!((all.len(), &all[0]), (1, &(0..3)));
        assert_eq!(runs(&[false, true, true, false, true]), vec![1..3, 4..5]);
    }

    #[test]
    fn features_split_in_whole_panels_or_not_at_all() {
        let even = split::feature_ranges(512, 2, 15, PAR_MIN_FLOPS);
        assert_eq!(even, vec![0..256, 256..512]);
        let three = split::feature_ranges(80, 3, 15, 0);
        assert_eq!(three, vec![0..16, 16..48, 48..80]);
        // More threads than panels: one panel each.
        assert_eq!(split::feature_ranges(32, 16, 15, 0), vec![0..16, 16..32]);
        // Not a multiple of a panel, one panel, one thread, or a step below the threshold.
        for (h, threads, flops) in [(100, 2, 0), (16, 2, 0), (512, 1, 0), (64, 2, PAR_MIN_FLOPS)] {
            assert_eq!(
                split::feature_ranges(h, threads, 15, flops),
                vec![0..h],
                "H {h}"
            );
        }
    }

    /// A head with weights of the scale an initialised or fitted head has (fan-in
    /// 1/√fan_in), so that the sums stay of order one as in use.
    fn root_head(d: usize, k: usize, seed: u64) -> RootHead<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut head = RootHead::<f32>::zeros(d, k);
        for (name, t) in head.tensors_mut() {
            let fan_in = if name == "root.W1" { d } else { k };
            let s = 1.0 / (fan_in as f32).sqrt();
            t.data.iter_mut().for_each(|v| *v = rng.random_range(-s..s));
        }
        head
    }

    /// The packed head against the plain f64 loops, < 1e-5 relative, at sizes around the
    /// panel width (and the shipped model's D = 15 · 128).
    #[test]
    fn packed_matches_reference() {
        for (d, k, frames) in [(1, 1, 1), (7, 17, 5), (33, 16, 9), (1920, 64, 11)] {
            let head = root_head(d, k, d as u64);
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let x: Vec<f32> = (0..frames * d)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let wide: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
            let want = crate::root::forward_reference(&head.cast::<f64>(), &wide).unwrap();
            let packed = PackedRoot::new(&head).unwrap();
            for isa in [Isa::Best, Isa::Portable] {
                let (c, v) = packed.run(isa, &x).unwrap();
                for (got, want) in [(&c, &want.contact), (&v, &want.velocity)] {
                    assert_eq!(got.len(), want.len());
                    for (g, w) in got.iter().zip(want.iter()) {
                        let err = (f64::from(*g) - w).abs() / w.abs().max(1.0);
                        assert!(err < 1e-5, "d {d} k {k}: {g} vs {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn threads_are_bitwise_one_thread() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // Above PAR_MIN_FLOPS (2 · 40 · 300 · 500 = 12 M), odd panel counts, both modes.
        let (m, k, cols) = (40, 300, 500);
        let a = random(&mut rng, m * k);
        let b = PackedMatrix::pack(&random(&mut rng, k * cols), k, cols, cols);
        let start = random(&mut rng, m * (cols + 3));
        for accumulate in [false, true] {
            let mut one = start.clone();
            gemm_packed(Isa::Best, &mut one, cols + 3, accumulate, &a, k, m, &b);
            for threads in [2, 3, 64] {
                let mut par = start.clone();
                gemm_packed_par(
                    Isa::Best,
                    threads,
                    &mut par,
                    cols + 3,
                    accumulate,
                    &a,
                    k,
                    m,
                    &b,
                );
                assert_eq!(
                    bits(&one),
                    bits(&par),
                    "{threads} threads, accumulate {accumulate}"
                );
            }
        }
        // A paper-size cell step by step.
        let config = ModelConfig::with_hidden("paper", 512);
        let params = Params::<f32>::init(&config, 5).unwrap();
        let cell = PackedCell::new(&params.layers[0].fwd, 15, 512).unwrap();
        let x = random(&mut rng, 3 * 15 * 512);
        let z1 = cell.project(Isa::Best, &x).unwrap();
        let z2 = cell.project_par(Isa::Best, 2, &x).unwrap();
        assert_eq!(z1, z2);
        let r1 = cell.run_projected(Isa::Best, z1, false, None).unwrap();
        let r2 = cell
            .run_projected_par(Isa::Best, 2, z2.clone(), false, None)
            .unwrap();
        assert_eq!(r1, r2);
        // More threads than cores: capped, still bitwise.
        let r64 = cell
            .run_projected_par(Isa::Best, 64, z2, false, None)
            .unwrap();
        assert_eq!(r1, r64);
    }

    /// Every lane of every chain is `iters` scalar fused multiply-adds (both round once per
    /// step, so bitwise), and the chains are not cut short.
    #[test]
    fn fma_chains_are_scalar_fused_multiply_adds() {
        for iters in [0, 1, 7, 1000] {
            let Some(got) = fma_chains(iters) else {
                #[cfg(target_arch = "x86_64")]
                assert!(
                    pulp::x86::V3::try_new().is_none(),
                    "AVX2 + FMA but no chains"
                );
                return;
            };
            let mut want = 0.0_f32;
            for _ in 0..iters {
                want = want.mul_add(PEAK_A, PEAK_B);
            }
            assert_eq!(got.len(), 8 * PEAK_CHAINS);
            assert!(
                got.iter().all(|v| v.to_bits() == want.to_bits()),
                "{iters}: {got:?} vs {want}"
            );
        }
    }

    #[test]
    fn cell_runs_use_at_most_the_cores() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(run_threads(1), 1);
        assert_eq!(run_threads(cores), cores);
        assert_eq!(run_threads(cores + 1), cores);
        assert_eq!(run_threads(usize::MAX), cores);
    }

    #[test]
    fn paper_size_cell_matches_reference() {
        let (n, h, t) = (15, 512, 3);
        let config = ModelConfig::with_hidden("paper", h);
        let params = Params::<f32>::init(&config, 7).unwrap();
        let cell = &params.layers[1].bwd.as_ref().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let x = random(&mut rng, t * n * h);
        let got = PackedCell::new(cell, n, h)
            .unwrap()
            .run(Isa::Best, &x, true, None)
            .unwrap();
        let (out, h_last, _) =
            crate::reference::cell_sequence(&cell.cast::<f64>(), n, h, &wide(&x), true, None);
        assert!(
            max_rel(&got.out, &out) <= REL_TOL,
            "{}",
            max_rel(&got.out, &out)
        );
        assert!(max_rel(&got.h_last, &h_last) <= REL_TOL);
    }

    #[test]
    fn projections_concatenate() {
        let config = ModelConfig::with_hidden("k", 8);
        let params = Params::<f32>::init(&config, 2).unwrap();
        let cell = PackedCell::new(&params.layers[0].fwd, 15, 8).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let x = random(&mut rng, 4 * 15 * 8);
        let whole = cell.project(Isa::Best, &x).unwrap();
        let mut parts = Vec::new();
        for f in x.chunks_exact(15 * 8) {
            parts.extend(cell.project(Isa::Best, f).unwrap());
        }
        assert_eq!(whole, parts);
        let a = cell.run(Isa::Best, &x, true, None).unwrap();
        let b = cell.run_projected(Isa::Best, parts, true, None).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn aagc_matches_reference() {
        let config = ModelConfig::with_hidden("k", 20);
        let params = Params::<f32>::init(&config, 4).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (layer, f_in) in [(&params.inp, 12), (&params.out, 20)] {
            let f_out = layer.w.shape[1];
            let x = random(&mut rng, 3 * 15 * f_in);
            for isa in [Isa::Best, Isa::Portable] {
                let got = PackedAagc::new(layer, 15).unwrap().run(isa, &x).unwrap();
                let mut want = Vec::new();
                for xt in x.chunks_exact(15 * f_in) {
                    let xw = gemm_reference(xt, f_in, 15, &layer.w.data, f_in, f_out);
                    for r in 0..15 {
                        for c in 0..f_out {
                            let mut s = f64::from(layer.b.data[c]);
                            for m in 0..15 {
                                s += f64::from(layer.a.data[r * 15 + m]) * xw[m * f_out + c];
                            }
                            want.push(s);
                        }
                    }
                }
                assert!(max_rel(&got, &want) <= REL_TOL, "{isa:?}");
            }
        }
    }

    #[test]
    fn bad_shapes_are_errors() {
        let config = ModelConfig::with_hidden("k", 4);
        let params = Params::<f32>::init(&config, 1).unwrap();
        let cell = &params.layers[0].fwd;
        assert!(
            PackedCell::new(cell, 15, 5)
                .unwrap_err()
                .to_string()
                .contains("do not fit")
        );
        let packed = PackedCell::new(cell, 15, 4).unwrap();
        let e = packed
            .run(Isa::Best, &[0.0; 61], false, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("input") && e.contains("61"), "{e}");
        let e = packed
            .run(Isa::Best, &[0.0; 60], false, Some((&[0.0; 60], &[0.0; 3])))
            .unwrap_err()
            .to_string();
        assert!(e.contains("c_0"), "{e}");
        let e = packed
            .run_projected_batch(Isa::Best, 1, vec![0.0; 2 * 15 * 16], 2, false, &[None])
            .unwrap_err()
            .to_string();
        assert!(e.contains("1 initial states for 2 streams"), "{e}");
        assert!(PackedAagc::new(&params.inp, 14).is_err());
    }
}
