//! Training-step benchmark: forward + backward (loss and every gradient) of the reference
//! implementation (`aagc_train::grad`, f32) against the fast one (`aagc_train::fast_grad`),
//! for the `small` and `paper` presets, 1 and 2 threads, both adjacency-mixing kernels.
//!
//! Run: `cargo bench -p aagc-train --bench train_step` (release profile; about a minute).
//!
//! Batches: `small` 8 × 128 frames, `paper` 2 × 64 frames (the reference is too slow for
//! more); parameters at the preset's init, inputs and targets uniform in ±1, dropout masks
//! drawn once (shared over time, p = 0.2 / 0.3) and used by both implementations.
//!
//! Columns: frames/s = B·T / wall time of one step (best of the timed runs); the reference is
//! single-threaded, so its figure is the same in both thread rows; speed-up = fast / reference
//! frames/s; peak MB = the process's peak resident set (VmHWM) during that measurement, reset
//! before each measurement through `/proc/self/clear_refs` (value 5) where the kernel allows
//! it (else the process-wide peak so far, marked `*`).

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

/// VmHWM in MB.
fn peak_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

struct Measure {
    frames_per_s: f64,
    peak_mb: f64,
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
        peak_mb: peak_mb(),
        peak_reset,
        loss,
    }
}

fn mb(m: &Measure) -> String {
    format!("{:.0}{}", m.peak_mb, if m.peak_reset { "" } else { "*" })
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument selects presets by name.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let setups = [("small", 8, 128), ("paper", 2, 64)];
    println!(
        "{:<6} {:>7} {:>7} {:>12} {:>12} {:>12} {:>9} {:>9} {:>8} {:>8} {:>8}",
        "config",
        "B x T",
        "threads",
        "ref f/s",
        "fast-loop",
        "fast-gemm",
        "loop/ref",
        "gemm/ref",
        "ref MB",
        "loop MB",
        "gemm MB"
    );
    for (name, batch, frames) in setups {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let s = setup(name, batch, frames);
        let reference = measure(&s, false, Duration::ZERO, 1, || {
            grad::loss_and_grad(&s.params, &s.x, &s.y, &s.shape, Some(&s.dropout))
                .unwrap()
                .loss
        });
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
            let rel = |m: &Measure| ((m.loss - reference.loss) / reference.loss).abs();
            assert!(
                rel(&lp) < 1e-4 && rel(&gm) < 1e-4,
                "{}: losses differ: reference {}, loop {}, gemm {}",
                s.name,
                reference.loss,
                lp.loss,
                gm.loss
            );
            println!(
                "{:<6} {:>7} {:>7} {:>12.1} {:>12.1} {:>12.1} {:>8.1}x {:>8.1}x {:>8} {:>8} {:>8}",
                s.name,
                format!("{batch}x{frames}"),
                threads,
                reference.frames_per_s,
                lp.frames_per_s,
                gm.frames_per_s,
                lp.frames_per_s / reference.frames_per_s,
                gm.frames_per_s / reference.frames_per_s,
                mb(&reference),
                mb(&lp),
                mb(&gm),
            );
        }
    }
}
