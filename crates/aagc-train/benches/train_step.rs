//! Training-step benchmark: forward + backward (loss and every gradient) of the reference
//! implementation (`aagc_train::grad`, f32) against the fast one (`aagc_train::fast_grad`),
//! for the `small` and `paper` presets, 1 and 2 threads, both adjacency-mixing kernels.
//!
//! Run: `cargo bench -p aagc-train --bench train_step` (release profile; about a minute).
//!
//! Batches: `small` 8 × 128 frames, `paper` 2 × 64 frames; the reference runs the same batch
//! for `small` but only its first 16 frames of one sequence for `paper` (≈ 1 frame/s: the full
//! batch would take two minutes), see the `ref B x T` column. Parameters at the preset's init, inputs and targets uniform in ±1, dropout masks
//! drawn once (shared over time, p = 0.2 / 0.3) and used by both implementations.
//!
//! Columns: frames/s = B·T / wall time of one step (best of the timed runs); the reference is
//! single-threaded, so its figure is the same in both thread rows; speed-up = fast / reference
//! frames/s; MB = the process's peak resident set (VmHWM) during that measurement, reset
//! before each measurement through `/proc/self/clear_refs` (value 5) where the kernel allows
//! it (else the process-wide peak so far, marked `*`), and in brackets that peak minus the
//! resident set at the reset (what the step itself added; the resident set also holds heap
//! that earlier measurements freed but the allocator kept).

use std::time::{Duration, Instant};

use aagc_model::fast::{FastOptions, Mixing};
use aagc_model::reference::{Dropout, SeqShape};
use aagc_model::{ModelConfig, Params};
use aagc_train::{fast_grad, grad};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Minimum wall time spent on the timed runs of one fast measurement.
const FAST_BUDGET: Duration = Duration::from_secs(2);
/// Timed runs of one fast measurement, at most.
const FAST_MAX_RUNS: usize = 20;

struct Setup {
    name: &'static str,
    params: Params<f32>,
    x: Vec<f32>,
    y: Vec<f32>,
    shape: SeqShape,
    dropout: Dropout<f32>,
}

fn setup(name: &'static str, batch: usize, frames: usize) -> Setup {
    let config = ModelConfig::preset(name).unwrap();
    let params = Params::<f32>::init(&config, 1).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let shape = SeqShape::full(batch, frames);
    let mut uniform =
        |count: usize| -> Vec<f32> { (0..count).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let x = uniform(batch * frames * 15 * config.input_features);
    let y = uniform(batch * frames * 15 * config.output_features);
    let dims = params.dims().unwrap();
    let dropout = Dropout::sample(
        &mut rng,
        &dims,
        &shape,
        config.dropout_input,
        config.dropout_hidden,
        false,
    );
    Setup {
        name,
        params,
        x,
        y,
        shape,
        dropout,
    }
}

/// Resets the peak-RSS counter; true if the kernel accepted it.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// A `/proc/self/status` memory field (`VmHWM`, `VmRSS`) in MB.
fn status_mb(field: &str) -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

struct Measure {
    frames_per_s: f64,
    peak_mb: f64,
    base_mb: f64,
    peak_reset: bool,
    loss: f32,
}

/// Best-of-`runs` wall time of `step` (after one untimed warm-up if `warm`).
fn measure(
    s: &Setup,
    warm: bool,
    budget: Duration,
    max_runs: usize,
    step: impl Fn() -> f32,
) -> Measure {
    if warm {
        std::hint::black_box(step());
    }
    let peak_reset = reset_peak();
    let base_mb = status_mb("VmRSS");
    let mut best = f64::INFINITY;
    let mut loss = 0.0;
    let start = Instant::now();
    let mut runs = 0;
    while runs < max_runs && (runs == 0 || start.elapsed() < budget) {
        let t = Instant::now();
        loss = std::hint::black_box(step());
        best = best.min(t.elapsed().as_secs_f64());
        runs += 1;
    }
    Measure {
        frames_per_s: (s.shape.batch * s.shape.frames) as f64 / best,
        peak_mb: status_mb("VmHWM"),
        base_mb,
        peak_reset,
        loss,
    }
}

fn mb(m: &Measure) -> String {
    format!(
        "{:.0} (+{:.0}){}",
        m.peak_mb,
        m.peak_mb - m.base_mb,
        if m.peak_reset { "" } else { "*" }
    )
}

/// Bytes of the f32 buffers of a fast trace.
fn fast_trace_mb(t: &aagc_model::fast::FastTrace) -> f64 {
    let mut n = t.pred.len();
    for it in &t.items {
        n += it.inp_xw.len() + it.out_xw.len();
        n += it.seqs.iter().map(Vec::len).sum::<usize>();
        for c in it.cells.iter().flatten() {
            n += c.z.len() + c.gates.len() + c.c.len() + c.h.len();
        }
    }
    n as f64 * 4.0 / 1048576.0
}

/// Bytes of the f32 buffers of a reference trace.
fn reference_trace_mb(t: &aagc_model::reference::Trace<f32>) -> f64 {
    let mut n = t.inp_xw.len() + t.out_xw.len() + t.pred.len();
    n += t.seqs.iter().map(Vec::len).sum::<usize>();
    for st in t.steps.iter().flatten().flatten() {
        n += st.xh.len() + st.z.len() + st.gates.len();
        n += st.c_prev.len() + st.c.len() + st.h.len() + st.out.len();
    }
    n as f64 * 4.0 / 1048576.0
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument selects presets by name.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    // (preset, fast batch, fast frames, reference batch, reference frames)
    let setups = [("small", 8, 128, 8, 128), ("paper", 2, 64, 1, 16)];
    let mut speed = Vec::new();
    let mut memory = Vec::new();
    for (name, batch, frames, ref_batch, ref_frames) in setups {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let s = setup(name, batch, frames);
        let r = setup(name, ref_batch, ref_frames);
        let reference = measure(&r, false, Duration::ZERO, 1, || {
            grad::loss_and_grad(&r.params, &r.x, &r.y, &r.shape, Some(&r.dropout))
                .unwrap()
                .loss
        });
        // The reference's batch through the fast path: both must compute one thing.
        let check = fast_grad::loss_and_grad(&r.params, &r.x, &r.y, &r.shape, Some(&r.dropout), 1)
            .unwrap()
            .loss;
        let rel = ((check - reference.loss) / reference.loss).abs();
        assert!(
            rel < 1e-4,
            "{name}: reference loss {}, fast {check}",
            reference.loss
        );
        let ref_trace = aagc_model::reference::forward_trace(&r.params, &r.x, &r.shape, None)
            .map(|t| reference_trace_mb(&t))
            .unwrap();
        let fast_trace = aagc_model::fast::forward_trace(&s.params, &s.x, &s.shape, None, 1)
            .map(|t| fast_trace_mb(&t))
            .unwrap();
        memory.push(format!(
            "{name:<6} reference {ref_batch}x{ref_frames}: trace {ref_trace:.0} MB, VmHWM {}",
            mb(&reference)
        ));
        for threads in [1, 2] {
            let fast = |mixing: Mixing| {
                measure(&s, true, FAST_BUDGET, FAST_MAX_RUNS, || {
                    fast_grad::loss_and_grad_with(
                        &s.params,
                        &s.x,
                        &s.y,
                        &s.shape,
                        Some(&s.dropout),
                        FastOptions { threads, mixing },
                    )
                    .unwrap()
                    .loss
                })
            };
            let lp = fast(Mixing::Loop);
            let gm = fast(Mixing::Gemm);
            let fwd = measure(&s, true, FAST_BUDGET, FAST_MAX_RUNS, || {
                aagc_model::fast::forward(&s.params, &s.x, &s.shape, None, threads).unwrap()[0]
            });
            let rel = ((lp.loss - gm.loss) / lp.loss).abs();
            assert!(
                rel < 1e-4,
                "{}: loop loss {}, gemm {}",
                s.name,
                lp.loss,
                gm.loss
            );
            speed.push(format!(
                "{:<6} {:>7} {:>7} {:>10.1} {:>9} {:>10.1} {:>8.1}x {:>10.1} {:>8.1}x {:>10.1}",
                s.name,
                format!("{batch}x{frames}"),
                threads,
                reference.frames_per_s,
                format!("{ref_batch}x{ref_frames}"),
                gm.frames_per_s,
                gm.frames_per_s / reference.frames_per_s,
                lp.frames_per_s,
                lp.frames_per_s / reference.frames_per_s,
                fwd.frames_per_s,
            ));
            memory.push(format!(
                "{name:<6} fast {batch}x{frames}, {threads} thread(s): trace {fast_trace:.0} MB, \
                 VmHWM gemm {}, loop {}, forward only {}",
                mb(&gm),
                mb(&lp),
                mb(&fwd)
            ));
        }
    }
    println!("forward + backward (loss and all gradients), frames/s; fwd-only = fast::forward");
    println!(
        "{:<6} {:>7} {:>7} {:>10} {:>9} {:>10} {:>9} {:>10} {:>9} {:>10}",
        "config",
        "B x T",
        "threads",
        "reference",
        "(ref BxT)",
        "fast gemm",
        "speed-up",
        "fast loop",
        "speed-up",
        "fwd-only"
    );
    for row in speed {
        println!("{row}");
    }
    println!();
    println!(
        "memory: trace = f32 buffers kept for the backward; VmHWM peak MB (+ added since reset)"
    );
    for row in memory {
        println!("{row}");
    }
}
