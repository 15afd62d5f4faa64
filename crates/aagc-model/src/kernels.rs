//! The low-level kernels both fast passes use (this crate's forward in [`crate::fast`] and
//! the trainer's backward, `aagc_train::fast_grad`): row-major faer views and a sequential
//! GEMM, the per-gate adjacency mixing and its gradient, a fixed-order dot product, the
//! branch-free f32 activations, and a deterministic parallel map over independent items.
//!
//! # Performance note (x86-64)
//! faer's AVX-512 kernels leave the upper vector-register state dirty; every GEMM here is
//! followed by `vzeroupper` ([`clear_upper_simd_state`]), without which this crate's SSE code
//! ran up to 12× slower.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// How the per-gate adjacency products `A[k] Z_k` (`[N, N] × [N, H]`, and their transposes in
/// the backward pass) are computed. Both give the same values up to rounding.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mixing {
    /// A tight loop: for every output row `r` and source row `m`, `out[r] += A[r, m] · z[m]`
    /// over the `H` contiguous features (auto-vectorised axpy, baseline SSE2).
    Loop,
    /// One faer GEMM (`Par::Seq`) per gate and step. The default: faster than the loop in the
    /// training rows of `cargo bench -p aagc-eval` (small 1 thread: 3,818 vs 2,993 frames/s;
    /// paper: 105 vs 99), since faer uses AVX-512 / AVX2 where this crate is compiled for
    /// baseline x86-64.
    #[default]
    Gemm,
}

/// A row-major `[rows, cols]` view of `data` whose rows start `stride` values apart.
///
/// # Panics
/// If `data` is too short for the view (an internal bug, never bad user input).
pub fn view(data: &[f32], rows: usize, cols: usize, stride: usize) -> MatRef<'_, f32> {
    MatRef::from_row_major_slice_with_stride(data, rows, cols, stride)
}

/// The mutable form of [`view`].
///
/// Built as the transpose of a column-major view: faer 0.24.4's
/// `MatMut::from_row_major_slice_with_stride_mut` passes its strides in the wrong order (it
/// returns a *column*-major view, and GEMMs into it write out of bounds), so it is not used.
pub fn view_mut(data: &mut [f32], rows: usize, cols: usize, stride: usize) -> MatMut<'_, f32> {
    MatMut::from_column_major_slice_with_stride_mut(data, cols, rows, stride).transpose_mut()
}

/// `dst = lhs · rhs` (`accumulate = false`) or `dst += lhs · rhs`, sequential faer GEMM,
/// followed by [`clear_upper_simd_state`].
pub fn gemm(dst: MatMut<'_, f32>, accumulate: bool, lhs: MatRef<'_, f32>, rhs: MatRef<'_, f32>) {
    let beta = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(dst, beta, lhs, rhs, 1.0, Par::Seq);
    clear_upper_simd_state();
}

/// Executes `vzeroupper` on x86-64 CPUs with AVX (a no-op elsewhere).
///
/// faer 0.24's AVX-512 GEMM kernels (crate `private-gemm-x86`, hand-written assembly) return
/// without `vzeroupper`, leaving the upper halves of the vector registers "dirty". Until the
/// next `vzeroupper`, every legacy-SSE instruction (all of this crate's code, compiled for
/// baseline x86-64, and glibc's `tanhf`) pays a state-transition penalty: measured here, a
/// sigmoid + tanh went from 12 ns to 150 ns per element, and the whole fast forward of `small`
/// ran 5× slower. Every GEMM of this module is followed by this call (through [`gemm`]).
pub fn clear_upper_simd_state() {
    #[cfg(target_arch = "x86_64")]
    if let Some(v3) = faer::traits::pulp::x86::V3::try_new() {
        v3.avx._mm256_zeroupper();
    }
}

/// `dst[r, 0..w] += Σ_m a[r, m] · src[m, 0..w]` (`transpose = false`) or
/// `dst[m, 0..w] += Σ_r a[r, m] · src[r, 0..w]` (`transpose = true`, i.e. `Aᵀ src`).
///
/// # Shapes
/// `a [N, N]` row-major; `src`, `dst`: `N` rows of `w` features, rows `src_stride` /
/// `dst_stride` values apart (so a gate block of a `[N, 4H]` row can be addressed in place).
pub fn mix(
    mixing: Mixing,
    transpose: bool,
    a: &[f32],
    n: usize,
    w: usize,
    src: &[f32],
    src_stride: usize,
    dst: &mut [f32],
    dst_stride: usize,
) {
    match mixing {
        Mixing::Loop => {
            for r in 0..n {
                for m in 0..n {
                    let (coef, from, to) = if transpose {
                        (a[r * n + m], r, m)
                    } else {
                        (a[r * n + m], m, r)
                    };
                    let s = &src[from * src_stride..from * src_stride + w];
                    let d = &mut dst[to * dst_stride..to * dst_stride + w];
                    for (dv, sv) in d.iter_mut().zip(s) {
                        *dv += coef * *sv;
                    }
                }
            }
        }
        Mixing::Gemm => {
            let am = view(a, n, n, n);
            let am = if transpose { am.transpose() } else { am };
            gemm(
                view_mut(dst, n, w, dst_stride),
                true,
                am,
                view(src, n, w, src_stride),
            );
        }
    }
}

/// `ga[r, m] += Σ_j d[r, j] · z[m, j]` over `w` features: the adjacency gradient `δ zᵀ`.
///
/// # Shapes
/// `ga [N, N]`; `d`, `z`: `N` rows of `w` features, rows `d_stride` / `z_stride` apart.
pub fn outer_acc(
    mixing: Mixing,
    ga: &mut [f32],
    n: usize,
    w: usize,
    d: &[f32],
    d_stride: usize,
    z: &[f32],
    z_stride: usize,
) {
    match mixing {
        Mixing::Loop => {
            for r in 0..n {
                let dr = &d[r * d_stride..r * d_stride + w];
                for m in 0..n {
                    let zm = &z[m * z_stride..m * z_stride + w];
                    ga[r * n + m] += dot(dr, zm);
                }
            }
        }
        Mixing::Gemm => gemm(
            view_mut(ga, n, n, n),
            true,
            view(d, n, w, d_stride),
            view(z, n, w, z_stride).transpose(),
        ),
    }
}

/// Dot product with 8 independent partial sums (vectorisable, fixed summation order).
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0_f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// A deterministic parallel map: `f(i, inputs[i])` for every `i`, results in input order.
/// `threads` workers (clamped to `1..=inputs.len()`; 1 = on the calling thread) take indices
/// from a shared counter. The result does not depend on `threads` as long as `f` itself is
/// deterministic. A panic in `f` is re-raised on the calling thread.
pub fn par_map<I: Send, R: Send>(
    inputs: Vec<I>,
    threads: usize,
    f: impl Fn(usize, I) -> R + Sync,
) -> Vec<R> {
    let count = inputs.len();
    let threads = threads.clamp(1, count.max(1));
    if threads == 1 {
        return inputs
            .into_iter()
            .enumerate()
            .map(|(i, v)| f(i, v))
            .collect();
    }
    let slots: Vec<Mutex<Option<I>>> = inputs.into_iter().map(|v| Mutex::new(Some(v))).collect();
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<R>> = (0..count).map(|_| None).collect();
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= count {
                            break;
                        }
                        let v = slots[i]
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .take()
                            .expect("each index is taken once");
                        done.push((i, f(i, v)));
                    }
                    done
                })
            })
            .collect();
        for w in workers {
            match w.join() {
                Ok(done) => {
                    for (i, r) in done {
                        out[i] = Some(r);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    out.into_iter()
        .map(|r| r.expect("every index ran"))
        .collect()
}

// The constants of `exp_sat` and `tanh_fast`, shared by their scalar and AVX2 forms.
const LOG2E: f32 = std::f32::consts::LOG2_E;
/// 1.5 · 2^23: adding and subtracting it rounds to the nearest integer.
const ROUND: f32 = 12_582_912.0;
/// `ln 2` split Cody–Waite style: `LN2_HI = 355 / 512` exactly, `LN2_LO` the rest.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// The Cephes `expf` polynomial in `r`, highest degree first (its last term is `0.5`).
const EXP_POLY: [f32; 6] = [
    1.987_569_1e-4,
    1.398_199_9e-3,
    8.333_452e-3,
    4.166_579_6e-2,
    1.666_666_5e-1,
    0.5,
];
/// `exp_sat`'s clamp.
const EXP_MIN: f32 = -87.0;
const EXP_MAX: f32 = 80.0;
/// The Cephes `tanhf` odd polynomial in `s = x²` for `|x| < TANH_SMALL`, highest first.
const TANH_POLY: [f32; 5] = [
    -5.704_988_7e-3,
    2.063_909e-2,
    -5.373_971_6e-2,
    1.333_144_2e-1,
    -3.333_328e-1,
];
const TANH_SMALL: f32 = 0.625;

/// `e^x` for `x ≤ 80` in f32, branch-free (vectorisable): Cody–Waite reduction
/// `x = n ln 2 + r`, `|r| ≤ ln 2 / 2`, and the Cephes `expf` polynomial (≈ 1 ulp). The
/// argument is clamped to `[−87, 80]`, so the result is never infinite nor subnormal
/// (`e^−87 ≈ 1.6e−38`, `e^80 ≈ 5.5e34`); NaN stays NaN.
#[inline(always)]
pub fn exp_sat(x: f32) -> f32 {
    let x = x.clamp(EXP_MIN, EXP_MAX);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = EXP_POLY[1..].iter().fold(EXP_POLY[0], |p, &c| p * r + c);
    let y = p * r * r + r + 1.0;
    // n (in −126..=115) sits in the low mantissa bits of t: read it as an integer without a
    // float-to-int conversion (which would not vectorise), then build 2^n.
    let n_int = t.to_bits().wrapping_sub(ROUND.to_bits());
    y * f32::from_bits(n_int.wrapping_add(127) << 23)
}

/// The logistic sigmoid `1 / (1 + e^{−x})` with [`exp_sat`]: for `x < −80` it returns
/// `1 / (1 + e^80) ≈ 1.8e−35` instead of a value in `[0, 1.8e−35)` (never subnormal).
#[inline(always)]
pub fn sigmoid_fast(x: f32) -> f32 {
    1.0 / (1.0 + exp_sat(-x))
}

/// `tanh x` in f32, branch-free (vectorisable; glibc's `tanhf` costs ≈ 14 ns): the Cephes
/// `tanhf` scheme, an odd polynomial for `|x| < 0.625`, else `1 − 2 / (e^{2|x|} + 1)` with
/// [`exp_sat`] and the sign of x (which saturates it to exactly ±1 from `|x| ≈ 9`); NaN stays
/// NaN.
#[inline(always)]
pub fn tanh_fast(x: f32) -> f32 {
    let a = x.abs();
    let s = x * x;
    let p = TANH_POLY[1..].iter().fold(TANH_POLY[0], |p, &c| p * s + c);
    let small = p * s * x + x;
    let large = (1.0 - 2.0 / (exp_sat(2.0 * a) + 1.0)).copysign(x);
    if a < TANH_SMALL { small } else { large }
}

/// [`exp_sat`], [`sigmoid_fast`] and [`tanh_fast`] on 8 lanes with AVX2 + FMA (`pulp`'s
/// [`V3`](pulp::x86::V3) token), for the packed kernels' step: the same schemes and
/// constants, with every `a · b + c` of the reduction and the polynomials one fused
/// multiply-add, so their values differ from the scalar forms by that rounding (both are
/// held to the same 3-ulp bounds against f64 in the tests). The clamp keeps NaN (`max` /
/// `min` return their second operand when one is NaN).
#[cfg(target_arch = "x86_64")]
pub mod avx2 {
    use super::{EXP_MAX, EXP_MIN, EXP_POLY, LN2_HI, LN2_LO, LOG2E, ROUND, TANH_POLY, TANH_SMALL};
    use pulp::bytemuck::cast;
    use pulp::f32x8;
    use pulp::x86::V3;

    const SIGN: u32 = 1 << 31;

    /// [`super::exp_sat`] of each lane.
    #[inline(always)]
    pub fn exp_sat(v: V3, x: f32x8) -> f32x8 {
        let x = v.min_f32x8(
            v.splat_f32x8(EXP_MAX),
            v.max_f32x8(v.splat_f32x8(EXP_MIN), x),
        );
        let round = v.splat_f32x8(ROUND);
        let t = v.mul_add_f32x8(x, v.splat_f32x8(LOG2E), round);
        let n = v.sub_f32x8(t, round);
        let r = v.negate_mul_add_f32x8(n, v.splat_f32x8(LN2_HI), x);
        let r = v.negate_mul_add_f32x8(n, v.splat_f32x8(LN2_LO), r);
        let mut p = v.splat_f32x8(EXP_POLY[0]);
        for &c in &EXP_POLY[1..] {
            p = v.mul_add_f32x8(p, r, v.splat_f32x8(c));
        }
        let y = v.add_f32x8(v.mul_add_f32x8(v.mul_f32x8(p, r), r, r), v.splat_f32x8(1.0));
        let n_int = v.wrapping_sub_u32x8(cast(t), v.splat_u32x8(ROUND.to_bits()));
        let scale = v.shl_const_u32x8::<23>(v.wrapping_add_u32x8(n_int, v.splat_u32x8(127)));
        v.mul_f32x8(y, cast(scale))
    }

    /// [`super::sigmoid_fast`] of each lane.
    #[inline(always)]
    pub fn sigmoid(v: V3, x: f32x8) -> f32x8 {
        let minus_x = v.xor_f32x8(x, cast(v.splat_u32x8(SIGN)));
        let one = v.splat_f32x8(1.0);
        v.div_f32x8(one, v.add_f32x8(one, exp_sat(v, minus_x)))
    }

    /// [`super::tanh_fast`] of each lane.
    #[inline(always)]
    pub fn tanh(v: V3, x: f32x8) -> f32x8 {
        let sign = v.and_f32x8(x, cast(v.splat_u32x8(SIGN)));
        let a = v.xor_f32x8(x, sign);
        let s = v.mul_f32x8(x, x);
        let mut p = v.splat_f32x8(TANH_POLY[0]);
        for &c in &TANH_POLY[1..] {
            p = v.mul_add_f32x8(p, s, v.splat_f32x8(c));
        }
        let small = v.mul_add_f32x8(v.mul_f32x8(p, s), x, x);
        let one = v.splat_f32x8(1.0);
        let e = exp_sat(v, v.add_f32x8(a, a));
        let large = v.sub_f32x8(one, v.div_f32x8(v.splat_f32x8(2.0), v.add_f32x8(e, one)));
        let large = v.or_f32x8(large, sign);
        v.select_f32x8(v.cmp_lt_f32x8(a, v.splat_f32x8(TANH_SMALL)), small, large)
    }
}

/// The result of one cell direction over a sequence: `crate::fast::cell_sequence` (and the
/// packed cells; with `B` streams,
/// `crate::packed::PackedCell::run_projected_batch`, `out` is `[L, B, N, H]` and the states
/// `[B, N, H]`).
#[derive(Clone, Debug, PartialEq)]
pub struct CellRun {
    /// `[L, N, H]`: the cell output `tanh(h_t)` at each frame (stored at its own frame index
    /// whatever the direction).
    pub out: Vec<f32>,
    /// `[N, H]`: `h` after the last visited frame (frame `L − 1` forward, frame 0 backward); the
    /// initial `h_0` when `L = 0`.
    pub h_last: Vec<f32>,
    /// `[N, H]`: `c` after the last visited frame, likewise.
    pub c_last: Vec<f32>,
}

/// The elementwise LSTM update of one node: activates the gate pre-activations in `gates`
/// (`[4H]` = i, f, g, o, overwritten with σ, σ, tanh, σ), then `c = f ⊙ c_prev + i ⊙ g`,
/// `h = tanh(c) ⊙ o`, `out += tanh(h)` (all `[H]`). Inlined always, so that the packed
/// kernels' copy compiles for their instruction set (`crate::packed`); `crate::fast` runs it too.
#[inline(always)]
pub(crate) fn lstm_update(
    gates: &mut [f32],
    c_prev: &[f32],
    c: &mut [f32],
    h: &mut [f32],
    out: &mut [f32],
) {
    // Separate simple passes: each vectorises (one fused loop with six transcendental calls
    // did not).
    let hn = c.len();
    let (ifg, rest) = gates.split_at_mut(2 * hn);
    let (gg, og) = rest.split_at_mut(hn);
    for v in ifg.iter_mut() {
        *v = sigmoid_fast(*v);
    }
    for v in og.iter_mut() {
        *v = sigmoid_fast(*v);
    }
    for v in gg.iter_mut() {
        *v = tanh_fast(*v);
    }
    let (ig, fg) = ifg.split_at(hn);
    for (((cv, f), cp), (i, g)) in c.iter_mut().zip(fg).zip(c_prev).zip(ig.iter().zip(&*gg)) {
        *cv = f * cp + i * g;
    }
    for ((hv, cv), o) in h.iter_mut().zip(&*c).zip(&*og) {
        *hv = tanh_fast(*cv) * o;
    }
    for (ov, hv) in out.iter_mut().zip(&*h) {
        *ov += tanh_fast(*hv);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `exp_sat` vs f64 `exp`, relative: 3 f32 ulps (2⁻²³ ≈ 1.19e−7 each).
    const EXP_REL_TOL: f64 = 3.6e-7;
    /// `sigmoid_fast` vs f64, relative, for x ≥ −80: 3 ulps.
    const SIGMOID_REL_TOL: f64 = 3.6e-7;
    /// `sigmoid_fast` below −80: positive and at most `1 / (1 + e^80)` (documented floor).
    const SIGMOID_FLOOR: f64 = 1.9e-35;
    /// `tanh_fast` vs f64 `tanh`, relative: 3 ulps.
    const TANH_REL_TOL: f64 = 3.6e-7;

    #[test]
    fn kernels_match_plain_loops() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (n, w, stride) = (5, 3, 7);
        let a: Vec<f32> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let src: Vec<f32> = (0..n * stride)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let d0: Vec<f32> = (0..n * stride)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        for transpose in [false, true] {
            let mut want = d0.clone();
            for r in 0..n {
                for j in 0..w {
                    let mut s = 0.0;
                    for m in 0..n {
                        let coef = if transpose {
                            a[m * n + r]
                        } else {
                            a[r * n + m]
                        };
                        s += coef * src[m * stride + j];
                    }
                    want[r * stride + j] += s;
                }
            }
            for mixing in [Mixing::Loop, Mixing::Gemm] {
                let mut got = d0.clone();
                mix(mixing, transpose, &a, n, w, &src, stride, &mut got, stride);
                for (g, v) in got.iter().zip(&want) {
                    assert!((g - v).abs() < 1e-6, "{mixing:?} {transpose}");
                }
                let mut ga = a.clone();
                outer_acc(mixing, &mut ga, n, w, &src, stride, &d0, stride);
                for r in 0..n {
                    for m in 0..n {
                        let s: f32 = (0..w)
                            .map(|j| src[r * stride + j] * d0[m * stride + j])
                            .sum();
                        assert!((ga[r * n + m] - a[r * n + m] - s).abs() < 1e-6);
                    }
                }
            }
        }
        let v: Vec<f32> = (0..19).map(|i| i as f32).collect();
        assert_eq!(dot(&v, &v), (0..19).map(|i| (i * i) as f32).sum::<f32>());
        assert_eq!(
            par_map(vec![3, 1, 2], 2, |i, v| i * 10 + v),
            vec![3, 11, 22]
        );
        assert!(par_map(Vec::<u8>::new(), 4, |_, v| v).is_empty());
    }

    /// `exp`, `sigmoid` and `tanh` of many values at once (one form of the elementwise
    /// functions: the scalar ones mapped, or the AVX2 ones 8 lanes at a time).
    type Batch<'a> = &'a dyn Fn(&[f32]) -> Vec<f32>;

    /// One form of the elementwise functions against f64 `std` on a dense grid of
    /// [−100, 100], tiny and special values: relative error, except where documented
    /// (sigmoid below −80); saturation, infinities and NaN.
    fn check_elementwise(form: &str, exp: Batch<'_>, sigmoid: Batch<'_>, tanh: Batch<'_>) {
        let mut xs: Vec<f32> = (-1_000_000..=1_000_000).map(|i| i as f32 * 1e-4).collect();
        xs.extend((-400..=400).map(|i| i as f32 * 0.25));
        xs.extend([
            1e-30,
            -1e-30,
            1e-10,
            1e-40,
            0.0,
            -0.0,
            0.625,
            -0.625,
            0.624_999_9,
        ]);
        let (ye, ys, yt) = (exp(&xs), sigmoid(&xs), tanh(&xs));
        let (mut e_exp, mut e_sig, mut e_tanh) = (0.0_f64, 0.0_f64, 0.0_f64);
        for (q, &x) in xs.iter().enumerate() {
            let xd = x as f64;
            if (-87.0..=80.0).contains(&x) {
                let want = xd.exp();
                e_exp = e_exp.max((ye[q] as f64 - want).abs() / want);
            }
            let want = 1.0 / (1.0 + (-xd).exp());
            let got = ys[q] as f64;
            if x >= -80.0 {
                e_sig = e_sig.max((got - want).abs() / want);
            } else {
                assert!(
                    got > 0.0 && got <= SIGMOID_FLOOR,
                    "{form} sigmoid({x}) = {got}"
                );
            }
            let want = xd.tanh();
            let got = yt[q] as f64;
            let e = if want == 0.0 {
                got.abs()
            } else {
                (got - want).abs() / want.abs()
            };
            e_tanh = e_tanh.max(e);
        }
        println!("{form}: max rel err exp {e_exp:.2e}, sigmoid {e_sig:.2e}, tanh {e_tanh:.2e}");
        assert!(e_exp < EXP_REL_TOL, "{form} exp {e_exp:e}");
        assert!(e_sig < SIGMOID_REL_TOL, "{form} sigmoid {e_sig:e}");
        assert!(e_tanh < TANH_REL_TOL, "{form} tanh {e_tanh:e}");
        let big = [f32::INFINITY, 1e30, 100.0];
        let minus: Vec<f32> = big.iter().map(|x| -x).collect();
        assert_eq!(tanh(&big), [1.0; 3], "{form}");
        assert_eq!(tanh(&minus), [-1.0; 3], "{form}");
        assert_eq!(sigmoid(&big), [1.0; 3], "{form}");
        let nan = [f32::NAN];
        assert!(
            tanh(&nan)[0].is_nan() && sigmoid(&nan)[0].is_nan(),
            "{form}"
        );
        assert!(exp(&nan)[0].is_nan(), "{form}");
        let e = exp(&[1000.0, 80.0, -1000.0]);
        assert_eq!(e[0], e[1], "{form}");
        assert!(e[2] > 0.0 && e[2].is_normal(), "{form}");
    }

    #[test]
    fn elementwise_functions_are_accurate() {
        let map = |f: fn(f32) -> f32| move |xs: &[f32]| xs.iter().map(|&x| f(x)).collect();
        check_elementwise("scalar", &map(exp_sat), &map(sigmoid_fast), &map(tanh_fast));
    }

    /// The AVX2 forms to the same bounds (their fused roundings make them differ from the
    /// scalar forms in the last bits). Off AVX2 + FMA there is nothing to test: said, not
    /// passed silently.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_elementwise_functions_are_accurate() {
        use pulp::bytemuck::cast;
        use pulp::f32x8;
        use pulp::x86::V3;
        let Some(v) = V3::try_new() else {
            println!("this CPU has no AVX2 + FMA: the AVX2 functions are not used here");
            return;
        };
        let lanes = |f: fn(V3, f32x8) -> f32x8| {
            move |xs: &[f32]| -> Vec<f32> {
                xs.chunks(8)
                    .flat_map(|chunk| {
                        let mut x = [0.0_f32; 8];
                        x[..chunk.len()].copy_from_slice(chunk);
                        let y: [f32; 8] = cast(f(v, cast(x)));
                        y[..chunk.len()].to_vec()
                    })
                    .collect()
            }
        };
        check_elementwise(
            "avx2",
            &lanes(avx2::exp_sat),
            &lanes(avx2::sigmoid),
            &lanes(avx2::tanh),
        );
    }
}
