//! A session pushed from a new thread costs that thread no lasting memory (issue 14: faer's
//! GEMM kept a thread-local scratch of twice the L3 size per pushing thread, 64 MiB of address
//! space on this project's machine and ~1 GiB on large servers). One test in its own binary,
//! so no other test's threads move the process's figures while it measures.

use std::path::Path;

use aagc_body::rotation::axis_angle_to_matrix;
use aagc_body::sensors::NUM_SENSORS;
use aagc_body::{Mat3, Vec3};
use aagc_model::{ModelConfig, Params};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{LoadOptions, Model, Session};

/// Address space a pushing thread may add beyond its stack and malloc arena (session buffers
/// the allocator keeps): far below the 64 MiB scratch it replaced.
const MAX_GROWTH_KIB: u64 = 8 * 1024;

/// `VmSize` of this process, KiB.
fn vm_size_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmSize:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
#[cfg_attr(not(target_os = "linux"), ignore = "reads /proc/self/status")]
fn pushing_from_new_threads_reserves_no_scratch() {
    // Paper size: the scratch faer reserved grows with the cache, not the model, but the
    // packed kernel's buffers grow with the model; this is the largest case.
    let config = ModelConfig::with_hidden("paper", 512);
    let params = Params::<f32>::init(&config, 1).unwrap();
    let meta = ModelMetadata::new(config, serde_json::json!({}));
    let proto = aagc_onnx::export::export(&params, &meta).unwrap();
    drop(params);
    let model = Model::from_proto(&proto, Path::new("paper.onnx"), LoadOptions::default()).unwrap();
    drop(proto);
    let frame = |t: usize| -> ([Mat3; NUM_SENSORS], [Vec3; NUM_SENSORS]) {
        let s = t as f64 / 60.0;
        let ori = std::array::from_fn(|k| {
            axis_angle_to_matrix(Vec3::new(0.3, 0.1 * k as f64, 0.2) * (s + k as f64).sin())
        });
        let acc = std::array::from_fn(|k| Vec3::new(1.0, -2.0, 0.5) * (2.0 * s + k as f64).cos());
        (ori, acc)
    };
    // Packs the model once (shared by its sessions), outside the measured threads.
    model.packed().unwrap();
    for round in 0..3 {
        let growth = std::thread::scope(|scope| {
            scope
                .spawn(|| {
                    // The thread's malloc arena, made by its first allocation.
                    drop(std::hint::black_box(vec![0u8; 4096]));
                    let before = vm_size_kib();
                    let mut session = Session::new(&model, 2).unwrap();
                    let mut emitted = 0;
                    for t in 0..6 {
                        let (ori, acc) = frame(t);
                        emitted += usize::from(session.push(&ori, &acc).unwrap().is_some());
                    }
                    assert_eq!(emitted, 4);
                    vm_size_kib().saturating_sub(before)
                })
                .join()
                .unwrap()
        });
        eprintln!("round {round}: a new thread's pushes added {growth} KiB of address space");
        assert!(
            growth <= MAX_GROWTH_KIB,
            "round {round}: a new thread's pushes added {growth} KiB of address space \
             (limit {MAX_GROWTH_KIB} KiB)"
        );
    }
}
