//! `cargo bench -p aagc-eval --bench kernels`: one core's f32 FMA peak (the ceiling), then the
//! packed GEMM (`aagc_model::packed`) beside faer's on the network's shapes, in GFLOP/s, with the
//! kernel's portable path and its 2-thread split; the rest of a recurrent step (the mixing,
//! AVX2 vs portable, and the LSTM update, AVX2 activations vs the scalar ones); then one
//! paper-size cell direction over 100 frames, packed vs the training forward, and its
//! recurrent steps on 1 thread and split over 2. Outputs are compared before anything is
//! timed (against the f64 reference on the first rows, and between the kernels on all rows); a
//! mismatch stops the bench. The same harness as `aagc bench` (`aagc_eval::bench::harness`).
//!
//! Run: `cargo bench -p aagc-eval --bench kernels` (without cargo's `--bench` flag, e.g. by
//! `cargo test --benches`, it runs each case once: a smoke run).

use aagc_eval::bench::harness::{cpu_name, fma_peak_gflops, load_average, repeat_timed};
use aagc_model::fast::cell_sequence;
use aagc_model::kernels::{Mixing, gemm, view, view_mut};
use aagc_model::packed::{
    Activations, Isa, PackedCell, PackedMatrix, Precision, gemm_packed, gemm_packed_par,
    gemm_reference, mix, update_nodes,
};
use aagc_model::{Cell, Tensor};

/// Relative difference allowed between two f32 kernels, or a kernel and the f64 reference.
const AGREE_REL: f64 = 1e-5;
/// Rows of a large product checked against the f64 reference (all rows between kernels).
const REFERENCE_ROWS: usize = 30;

fn values(len: usize, seed: u64) -> Vec<f32> {
    // A small LCG: deterministic inputs in ±1 without a dependency.
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..len)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn max_rel(a: &[f32], b: &[f64]) -> f64 {
    let scale = b
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let err = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((f64::from(*x) - y).abs()));
    if err.is_nan() {
        f64::INFINITY
    } else {
        err / scale
    }
}

fn check(what: &str, rel: f64) {
    if rel.is_nan() || rel > AGREE_REL {
        eprintln!(
            "error: {what}: relative difference {rel:.2e} > {AGREE_REL:.0e}; nothing was timed"
        );
        std::process::exit(1);
    }
}

fn main() {
    let timed = std::env::args().any(|a| a == "--bench");
    let (seconds, max_runs) = if timed { (1.5, 10_000) } else { (0.0, 1) };
    println!(
        "kernels bench ({}): {}{}; GFLOP/s = 2·m·k·n / mean time; {}",
        if cfg!(debug_assertions) {
            "debug build: figures not representative"
        } else {
            "release build"
        },
        cpu_name().unwrap_or_else(|| "unknown CPU".into()),
        load_average()
            .map(|l| format!(", load average {l:.2}"))
            .unwrap_or_default(),
        if timed {
            "timed"
        } else {
            "smoke run (one call each)"
        },
    );
    match fma_peak_gflops(!timed).expect("timing") {
        Some(peak) => println!(
            "one core's f32 FMA peak ({} independent 8-lane chains, registers only): {peak:.1} \
             GFLOP/s, the ceiling of every 1-thread rate below",
            aagc_model::packed::PEAK_CHAINS
        ),
        None => println!("one core's f32 FMA peak: not measured (no AVX2 + FMA)"),
    }
    println!(
        "{:<52} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "product [m×k]·[k×n]", "packed", "portable", "2 threads", "faer", "× faer", "bf16"
    );
    // "step backward" is the trainer's per-step `δz_t W_hᵀ` (`aagc_model::fast::StepWeight`,
    // packed from `PACKED_STEP_MIN_HIDDEN`).
    let shapes = [
        ("paper recurrent step", 15, 512, 2048),
        ("paper recurrent step backward", 15, 2048, 512),
        ("paper projection, 600 frames", 9000, 512, 2048),
        ("medium recurrent step", 15, 128, 512),
        ("medium recurrent step backward", 15, 512, 128),
        ("small recurrent step", 15, 64, 256),
        ("small recurrent step backward", 15, 256, 64),
        ("small projection, 600 frames", 9000, 64, 256),
    ];
    for (name, m, k, n) in shapes {
        let a = values(m * k, 1);
        let b = values(k * n, 2);
        let packed = PackedMatrix::pack(&b, k, n, n);
        let mut out = vec![0.0f32; m * n];
        let mut alt = vec![0.0f32; m * n];
        // Checks first: the reference on the first rows, then the kernels against each other.
        gemm_packed(Isa::Best, &mut out, n, false, &a, k, m, &packed);
        let rows = m.min(REFERENCE_ROWS);
        let want = gemm_reference(&a, k, rows, &b, k, n);
        check(
            &format!("{name}: packed vs reference"),
            max_rel(&out[..rows * n], &want),
        );
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let ours = wide(&out);
        gemm_packed(Isa::Portable, &mut alt, n, false, &a, k, m, &packed);
        check(&format!("{name}: portable vs packed"), max_rel(&alt, &ours));
        gemm_packed_par(Isa::Best, 2, &mut alt, n, false, &a, k, m, &packed);
        if alt
            .iter()
            .zip(&out)
            .any(|(x, y)| x.to_bits() != y.to_bits())
        {
            eprintln!("error: {name}: 2 threads differ from 1 bitwise; nothing was timed");
            std::process::exit(1);
        }
        gemm(
            view_mut(&mut alt, m, n, n),
            false,
            view(&a, m, k, k),
            view(&b, k, n, n),
        );
        check(&format!("{name}: faer vs packed"), max_rel(&alt, &ours));
        let half = PackedMatrix::pack_as(Precision::Bf16, &b, k, n, n);
        let rounded: Vec<f32> = b.iter().map(|&v| Precision::Bf16.round(v)).collect();
        gemm_packed(Isa::Best, &mut alt, n, false, &a, k, m, &half);
        check(
            &format!("{name}: bf16 vs reference on the rounded weights"),
            max_rel(
                &alt[..rows * n],
                &gemm_reference(&a, k, rows, &rounded, k, n),
            ),
        );
        let flops = 2.0 * (m * k * n) as f64;
        let mut gflops = |f: &mut dyn FnMut(&mut [f32])| -> f64 {
            let t = repeat_timed(true, seconds, max_runs, || {
                f(&mut out);
                Ok(())
            })
            .expect("timing");
            flops / t.mean_s() / 1e9
        };
        let p = gflops(&mut |o| gemm_packed(Isa::Best, o, n, false, &a, k, m, &packed));
        let q = gflops(&mut |o| gemm_packed(Isa::Portable, o, n, false, &a, k, m, &packed));
        let two = gflops(&mut |o| gemm_packed_par(Isa::Best, 2, o, n, false, &a, k, m, &packed));
        let f = gflops(&mut |o| {
            gemm(
                view_mut(o, m, n, n),
                false,
                view(&a, m, k, k),
                view(&b, k, n, n),
            )
        });
        let h16 = gflops(&mut |o| gemm_packed(Isa::Best, o, n, false, &a, k, m, &half));
        println!(
            "{:<52} {p:>9.1} {q:>9.1} {two:>9.1} {f:>9.1} {:>8.2}× {h16:>9.1}",
            format!("{name} [{m}×{k}]·[{k}×{n}]"),
            p / f
        );
    }

    // The recurrent step with the weights of a streaming push: 8 different paper matrices in
    // turn (2 layers × 2 directions × W_x and W_h: 32 MiB in f32, more than this L3 holds
    // beside everything else; 16 MiB in bf16).
    let (m, k, n) = (15, 512, 2048);
    let a = values(m * k, 6);
    let mats: Vec<Vec<f32>> = (0..8).map(|i| values(k * n, 10 + i)).collect();
    let mut out = vec![0.0f32; m * n];
    let mut rate = |precision: Precision| -> f64 {
        let packed: Vec<PackedMatrix> = mats
            .iter()
            .map(|b| PackedMatrix::pack_as(precision, b, k, n, n))
            .collect();
        let mut i = 0;
        let t = repeat_timed(true, seconds, max_runs, || {
            gemm_packed(Isa::Best, &mut out, n, false, &a, k, m, &packed[i % 8]);
            i += 1;
            Ok(())
        })
        .expect("timing");
        2.0 * (m * k * n) as f64 / t.mean_s() / 1e9
    };
    let (full, half) = (rate(Precision::F32), rate(Precision::Bf16));
    println!(
        "paper recurrent step, 8 weight matrices in turn: f32 {full:.1} GFLOP/s, bf16 {half:.1} \
         GFLOP/s: {:.2}× f32",
        half / full
    );

    // The rest of a recurrent step of 15 nodes: the mixing of the 4 gates and the LSTM update.
    for (name, h) in [("small", 64), ("paper", 512)] {
        let nodes = 15;
        let g4 = 4 * h;
        let a = values(4 * nodes * nodes, 20);
        let bias = values(g4, 21);
        let z: Vec<f32> = values(nodes * g4, 22).iter().map(|v| 3.0 * v).collect();
        let c_prev = values(nodes * h, 23);
        let mix_all = |isa: Isa, gates: &mut [f32]| {
            for k in 0..4 {
                let (ak, bk) = (&a[k * nodes * nodes..][..nodes * nodes], &bias[k * h..]);
                mix(
                    isa,
                    ak,
                    nodes,
                    h,
                    bk,
                    &z[k * h..],
                    g4,
                    &mut gates[k * h..],
                    g4,
                );
            }
        };
        let mut gates = vec![0.0f32; nodes * g4];
        let mut alt = gates.clone();
        mix_all(Isa::Best, &mut gates);
        mix_all(Isa::Portable, &mut alt);
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        check(
            &format!("{name} mixing: portable vs AVX2"),
            max_rel(&alt, &wide(&gates)),
        );
        let (mut c, mut hs, mut out) = (
            vec![0.0; nodes * h],
            vec![0.0; nodes * h],
            vec![0.0; nodes * h],
        );
        let mut update = |activations: Activations, pre: &mut [f32], hs: &mut [f32]| {
            update_nodes(
                Isa::Best,
                activations,
                h,
                pre,
                &c_prev,
                &mut c,
                hs,
                &mut out,
            );
        };
        let mut vector_h = hs.clone();
        update(Activations::Vector, &mut gates.clone(), &mut vector_h);
        update(Activations::Scalar, &mut gates.clone(), &mut hs);
        check(
            &format!("{name} update: scalar vs AVX2 activations"),
            max_rel(&hs, &wide(&vector_h)),
        );
        let us = |f: &mut dyn FnMut()| -> f64 {
            let t = repeat_timed(true, seconds, max_runs, || {
                f();
                Ok(())
            })
            .expect("timing");
            t.mean_s() * 1e6
        };
        let mix_best = us(&mut || mix_all(Isa::Best, &mut alt));
        let mix_portable = us(&mut || mix_all(Isa::Portable, &mut alt));
        // The scalar form overwrites its pre-activations with the activations: each run
        // after the first activates those again, at the same (branch-free) cost.
        let mut pre = gates.clone();
        let vector = us(&mut || update(Activations::Vector, &mut pre, &mut hs));
        let scalar = us(&mut || update(Activations::Scalar, &mut pre, &mut hs));
        println!(
            "{name} step body, 15 nodes, H = {h}: mixing AVX2 {mix_best:.2} µs, portable \
             {mix_portable:.2} µs ({:.2}×); update AVX2 activations {vector:.2} µs, scalar \
             {scalar:.2} µs ({:.2}×)",
            mix_portable / mix_best,
            scalar / vector
        );
    }

    // One paper-size cell direction over 100 frames: projection, 100 recurrent steps, mixing
    // and the LSTM update, the inference kernel vs the training forward (`fast::cell_sequence`:
    // faer projection, and at this size packed per-step products, `fast::StepWeight`).
    let (nodes, h, frames) = (15, 512, if timed { 100 } else { 4 });
    let tensor = |shape: Vec<usize>, seed: u64, scale: f32| {
        let len = shape.iter().product();
        Tensor {
            shape,
            data: values(len, seed).into_iter().map(|v| v * scale).collect(),
        }
    };
    let cell = Cell {
        w: tensor(vec![2 * h, 4 * h], 3, 0.05),
        a: tensor(vec![4, nodes, nodes], 4, 0.2),
        b: tensor(vec![4 * h], 5, 0.1),
        hconv: None,
    };
    let x = values(frames * nodes * h, 6);
    let pc = PackedCell::new(&cell, nodes, h).expect("cell shapes");
    let a = pc.run(Isa::Best, &x, false, None).expect("packed run");
    let b = cell_sequence(&cell, nodes, h, &x, false, None, Mixing::Gemm).expect("training run");
    let wide: Vec<f64> = b.out.iter().map(|&v| f64::from(v)).collect();
    check(
        "paper cell: packed vs training forward",
        max_rel(&a.out, &wide),
    );
    let flops = 2.0 * 2.0 * (frames * nodes * h * 4 * h) as f64;
    let packed = repeat_timed(true, seconds, max_runs, || {
        Ok(pc.run(Isa::Best, &x, false, None).map(|r| r.out.len()))
    })
    .expect("timing");
    let train = repeat_timed(true, seconds, max_runs, || {
        Ok(cell_sequence(&cell, nodes, h, &x, false, None, Mixing::Gemm).map(|r| r.out.len()))
    })
    .expect("timing");
    let (tp, tf) = (packed.mean_s(), train.mean_s());
    println!(
        "paper cell direction, {frames} frames: packed {:.3} ms/frame ({:.1} GFLOP/s), training \
         forward {:.3} ms/frame ({:.1} GFLOP/s): {:.2}× training forward",
        tp / frames as f64 * 1e3,
        flops / tp / 1e9,
        tf / frames as f64 * 1e3,
        flops / tf / 1e9,
        tf / tp
    );

    // The recurrent steps alone (projection done once) on 1 thread and split by features over
    // 2: a streaming window of 6 frames (L = 5) and the 100 frames above.
    for steps in [6, frames] {
        let z = pc
            .project(Isa::Best, &x[..steps * nodes * h])
            .expect("projection");
        let run = |threads: usize| {
            pc.run_projected_par(Isa::Best, threads, z.clone(), false, None)
                .expect("packed steps")
        };
        if run(1) != run(2) {
            eprintln!("error: paper cell steps: 2 threads differ from 1; nothing was timed");
            std::process::exit(1);
        }
        let ms = |threads: usize| {
            let t = repeat_timed(true, seconds, max_runs, || Ok(run(threads).out.len()))
                .expect("timing");
            t.mean_s() * 1e3
        };
        let (one, two) = (ms(1), ms(2));
        println!(
            "paper cell steps, {steps} frames: 1 thread {:.3} ms/step, 2 threads (split by \
             features) {:.3} ms/step: {:.2}×; bitwise equal (checked before timing)",
            one / steps as f64,
            two / steps as f64,
            one / two
        );
    }
}
