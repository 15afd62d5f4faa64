//! One cell run with its recurrent steps split by features over threads
//! ([`PackedCell::run_projected_batch`] with `threads > 1` at a large enough `H`).
//!
//! Thread `j` owns a contiguous range of the `H` features, a whole number of panels: its
//! columns of all four gate blocks of `W_h`, their adjacency mixing (which mixes nodes, never
//! columns) and their LSTM update. What a step needs from the others is `h_{t−1}` in full,
//! so the threads meet once a step to exchange their parts of it. The threads are started
//! once per run (one start instead of one per step) and end with it.
//!
//! Every value is computed by the same code on the same operands as on one thread: the
//! recurrent product's panels are the packed matrix's own (each summed over `k` in order), and
//! with ranges of whole panels at `H` a multiple of 16 each column of the mixing and each
//! feature of the update take the same vector path. So a split run is **bitwise** a run on
//! one thread (`packed::tests::split_runs_are_bitwise_one_thread`).

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard};

use super::{Isa, PANEL, PackedCell, Step, dispatch, gemm_body, runs_with_state, step_streams};
use crate::kernels::CellRun;

/// The feature ranges of a run of `rows` rows a step (streams × nodes) over up to `threads`
/// threads: whole panels, as even as they go; a single range (no split) when `H` is not a
/// multiple of [`PANEL`], has fewer than two panels, or a step's recurrent product is below
/// `min_flops` (where meeting once a step costs more than half a product saves).
pub(super) fn feature_ranges(
    h: usize,
    threads: usize,
    rows: usize,
    min_flops: usize,
) -> Vec<Range<usize>> {
    let panels = h / PANEL;
    let parts = threads.min(panels);
    if parts < 2 || !h.is_multiple_of(PANEL) || 2 * rows * h * 4 * h < min_flops {
        return std::iter::once(0..h).collect();
    }
    (0..parts)
        .map(|i| i * panels / parts * PANEL..(i + 1) * panels / parts * PANEL)
        .collect()
}

/// What a run starts from (checked by the caller).
pub(super) struct Start {
    pub streams: usize,
    pub len: usize,
    pub backward: bool,
    /// `[B, N, H]` initial `h` and `c` (zero for a stream without a state).
    pub h: Vec<f32>,
    pub c: Vec<f32>,
    /// Which streams start from a state (the others skip the first recurrent product).
    pub have: Vec<bool>,
}

/// The run of `cell` over the projections `z` (`[L, B, N, 4H]`) with one thread per range
/// of `ranges` (the first on the calling thread), assembled into one [`CellRun`].
pub(super) fn run_split(
    cell: &PackedCell,
    isa: Isa,
    ranges: &[Range<usize>],
    z: &[f32],
    start: &Start,
) -> CellRun {
    let (n, h) = (cell.n, cell.h);
    let rows = start.streams * n;
    let shared = Shared {
        slots: [
            Mutex::new(vec![0.0; rows * h]),
            Mutex::new(vec![0.0; rows * h]),
        ],
        barrier: StepBarrier::new(ranges.len()),
    };
    let parts: Vec<Part> = std::thread::scope(|scope| {
        let shared = &shared;
        let workers: Vec<_> = ranges[1..]
            .iter()
            .map(|f| {
                let f = f.clone();
                scope.spawn(move || {
                    let _guard = FailOnUnwind(&shared.barrier);
                    run_part(cell, isa, f, z, start, shared)
                })
            })
            .collect();
        let first = {
            let _guard = FailOnUnwind(&shared.barrier);
            run_part(cell, isa, ranges[0].clone(), z, start, shared)
        };
        std::iter::once(first)
            .chain(
                workers
                    .into_iter()
                    .map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p))),
            )
            .collect()
    });
    let mut run = CellRun {
        out: vec![0.0; start.len * rows * h],
        h_last: vec![0.0; rows * h],
        c_last: vec![0.0; rows * h],
    };
    for p in &parts {
        scatter(&p.out, &p.f, &mut run.out, h);
        scatter(&p.h, &p.f, &mut run.h_last, h);
        scatter(&p.c, &p.f, &mut run.c_last, h);
    }
    run
}

/// Copies rows of one range's columns (`part`, rows of `f.len()`) into rows of `h` values.
fn scatter(part: &[f32], f: &Range<usize>, full: &mut [f32], h: usize) {
    for (dst, src) in full.chunks_exact_mut(h).zip(part.chunks_exact(f.len())) {
        dst[f.clone()].copy_from_slice(src);
    }
}

/// The columns `f` of rows of `h` values (the inverse of [`scatter`]).
fn gather(full: &[f32], f: &Range<usize>, h: usize) -> Vec<f32> {
    let mut part = Vec::with_capacity(full.len() / h * f.len());
    for row in full.chunks_exact(h) {
        part.extend_from_slice(&row[f.clone()]);
    }
    part
}

/// One thread's result: its features' `h` and `c` after the run (`[B · N, w]`) and its
/// outputs (`[L, B · N, w]`), `w = f.len()`.
struct Part {
    f: Range<usize>,
    h: Vec<f32>,
    c: Vec<f32>,
    out: Vec<f32>,
}

/// The steps for the features `f`: per step its columns of the projection, the recurrent
/// product on the full `h_{t−1}` with its panels of each gate block, the mixing and update
/// of its features (as a cell of hidden size `w` would, with its part of the bias), then
/// the exchange of `h_t`.
fn run_part(
    cell: &PackedCell,
    isa: Isa,
    f: Range<usize>,
    z: &[f32],
    start: &Start,
    shared: &Shared,
) -> Part {
    let (n, h, w) = (cell.n, cell.h, f.len());
    let (g4, wg) = (4 * h, 4 * w);
    let (streams, len) = (start.streams, start.len);
    let rows = streams * n;
    let bias: Vec<f32> = (0..4)
        .flat_map(|k| cell.b[k * h + f.start..k * h + f.end].iter().copied())
        .collect();
    let mut h_full = start.h.clone();
    let mut hs = gather(&start.h, &f, h);
    let mut c = gather(&start.c, &f, h);
    let mut h_next = vec![0.0; rows * w];
    let mut c_next = vec![0.0; rows * w];
    let mut zp = vec![0.0; rows * wg];
    let mut gates = vec![0.0; n * wg];
    let mut out = vec![0.0; len * rows * w];
    let mut have = start.have.clone();
    for s in 0..len {
        let t = if start.backward { len - 1 - s } else { s };
        let zt = &z[t * rows * g4..(t + 1) * rows * g4];
        for (dst, src) in zp.chunks_exact_mut(wg).zip(zt.chunks_exact(g4)) {
            for k in 0..4 {
                dst[k * w..(k + 1) * w].copy_from_slice(&src[k * h + f.start..k * h + f.end]);
            }
        }
        let out_t = &mut out[t * rows * w..(t + 1) * rows * w];
        dispatch(
            isa,
            #[inline(always)]
            |v| {
                // The recurrent product of every run of consecutive streams with a state,
                // gate block by gate block (the columns `k·H + f` land at `k·w` of `zp`).
                for r in runs_with_state(&have) {
                    for k in 0..4 {
                        let c0 = k * h + f.start;
                        gemm_body(
                            v,
                            &mut zp[r.start * n * wg..r.end * n * wg],
                            wg,
                            true,
                            &h_full[r.start * n * h..r.end * n * h],
                            h,
                            r.len() * n,
                            &cell.w_h,
                            c0 / PANEL..(c0 + w) / PANEL,
                            c0 - k * w,
                        );
                    }
                }
                // The step as a cell of hidden size `w` (with its part of the bias) runs it.
                let step = Step {
                    n,
                    h: w,
                    a: &cell.a,
                    b: &bias,
                    z: &zp,
                    c_prev: &c,
                };
                step_streams(v, &step, &mut gates, &mut c_next, &mut h_next, out_t);
            },
        );
        std::mem::swap(&mut hs, &mut h_next);
        std::mem::swap(&mut c, &mut c_next);
        have.iter_mut().for_each(|v| *v = true);
        if s + 1 < len {
            shared.exchange(s, &f, &hs, &mut h_full);
        }
    }
    Part { f, h: hs, c, out }
}

/// Where the threads of a run meet: two `[B · N, H]` buffers of `h_t` (step `s` uses
/// `slots[s % 2]`, so a thread writing step `s + 2` cannot overwrite what another still
/// reads of step `s`: it has passed the barrier of step `s + 1`, which the reader reaches
/// only after reading) and the barrier.
struct Shared {
    slots: [Mutex<Vec<f32>>; 2],
    barrier: StepBarrier,
}

impl Shared {
    /// Publishes this thread's columns `f` of `h_t` (`mine`, rows of `f.len()`), waits for
    /// every thread, and copies the full `h_t` into `full`.
    fn exchange(&self, s: usize, f: &Range<usize>, mine: &[f32], full: &mut [f32]) {
        let h = full.len() / (mine.len() / f.len()).max(1);
        scatter(mine, f, &mut lock(&self.slots[s % 2]), h);
        self.barrier.wait();
        full.copy_from_slice(&lock(&self.slots[s % 2]));
    }
}

/// A slot's lock; a poisoned one (another thread panicked while holding it) is taken as it is,
/// since that thread's panic stops the run at the barrier anyway.
fn lock(slot: &Mutex<Vec<f32>>) -> MutexGuard<'_, Vec<f32>> {
    slot.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Busy-waits of a barrier before it yields the core between checks: ~4k pauses, tens of
/// microseconds, about what the other thread's half of a large step may lag.
const SPINS: u32 = 1 << 12;

/// A barrier for the threads of one run that spins briefly (a step is a few hundred
/// microseconds; waking a sleeping thread costs tens), then yields; and that stops with a
/// panic when another thread of the run has panicked, instead of waiting for it forever.
struct StepBarrier {
    parts: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
    failed: AtomicBool,
}

impl StepBarrier {
    fn new(parts: usize) -> Self {
        Self {
            parts,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            failed: AtomicBool::new(false),
        }
    }

    fn wait(&self) {
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.parts {
            // Reset before the release below: a thread that sees the new generation counts
            // its next arrival from zero.
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0;
        while self.generation.load(Ordering::Acquire) == generation {
            assert!(
                !self.failed.load(Ordering::Relaxed),
                "another thread of a split cell run panicked"
            );
            if spins < SPINS {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// Marks the run failed when its thread unwinds, so that the others leave the barrier.
struct FailOnUnwind<'a>(&'a StepBarrier);

impl Drop for FailOnUnwind<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.failed.store(true, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_that_panics_releases_the_others_from_the_barrier() {
        let barrier = StepBarrier::new(2);
        let released = std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                let _guard = FailOnUnwind(&barrier);
                panic!("a worker's step fails");
            });
            let waited = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| barrier.wait()));
            assert!(worker.join().is_err());
            waited.is_err()
        });
        assert!(
            released,
            "the barrier returned although a thread never arrived"
        );
    }

    #[test]
    fn the_barrier_holds_every_thread_until_all_arrive_each_round() {
        let (parts, rounds) = (3, 200);
        let barrier = StepBarrier::new(parts);
        let counter = AtomicUsize::new(0);
        std::thread::scope(|scope| {
            for _ in 0..parts {
                scope.spawn(|| {
                    for r in 0..rounds {
                        counter.fetch_add(1, Ordering::SeqCst);
                        barrier.wait();
                        // Everyone has counted round r, nobody round r + 1 yet.
                        assert!(counter.load(Ordering::SeqCst) >= (r + 1) * parts);
                        barrier.wait();
                        assert!(counter.load(Ordering::SeqCst) <= (r + 2) * parts);
                    }
                });
            }
        });
        assert_eq!(counter.into_inner(), parts * rounds);
    }
}
