//! The exported graph against the f64 reference forward, on random input and on prepared real
//! clips, for the `small`, `paper` and `small-tp` (the TransPose-style pipeline) presets
//! (CONVENTIONS.md item 6):
//! - here: tract, native op and inlined function bodies, plain / decluttered / optimised;
//! - `bindings/python/tests/test_onnx_crosscheck.py`: onnxruntime and `onnx.checker`, on the
//!   files this test leaves in `$CARGO_TARGET_TMPDIR/onnx-cases/<preset>/`: `model.onnx`,
//!   `model-inline.onnx` (the same with the function calls inlined, `aagc export --inline`),
//!   `cases.npz` (per case `<c>_x [T, 15, 12]` float32 and `<c>_ref [T, 15, 9]` float64, the
//!   reference output) and `cases.json` (the case names). `tools/check` runs pytest after
//!   `cargo test`.
//!
//! Parameters are the init perturbed by U(±0.05), so that no adjacency or bias sits at its
//! symmetric init value. The f64 reference is slow at paper size (about a frame per second
//! here), so `paper` uses 8-frame random input and 8-frame windows of the clips; `small` runs
//! whole clips.

use std::fs::File;
use std::path::{Path, PathBuf};

use aagc_data::prepare::{self, PrepareOptions};
use aagc_model::{ModelConfig, Params, SeqShape, reference};
use aagc_onnx::ModelMetadata;
use aagc_runtime::{Kernel, LoadOptions, Model, Optimization};
use aagc_tests::shared_data;
use ndarray::Array3;
use ndarray_npy::NpzWriter;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// tract (f32) vs the f64 reference forward, max abs error (issue 4).
const TRACT_ABS_TOL: f64 = 1e-5;
/// Real clips used, by sequence name.
const CLIPS: [&str; 3] = ["cmu/01_01", "fair/dab", "aistpp_gBR_sBM_cAll_d04_mBR0_ch01"];
/// Frames of the random input and of each real-clip window for `paper`.
const PAPER_FRAMES: usize = 8;
/// Frames of the random input for `small`.
const SMALL_RANDOM_FRAMES: usize = 40;

fn real_clips(data: &Path) -> Vec<(String, Vec<f32>)> {
    let found = prepare::discover(&[data.join("mocap"), data.join("smpl_motion")]);
    let opts = PrepareOptions::default();
    CLIPS
        .iter()
        .map(|name| {
            let file = found
                .files
                .iter()
                .find(|f| f.name == *name)
                .unwrap_or_else(|| panic!("clip {name} not in ../shared/data"));
            let p = prepare::prepare_file(file, &opts).unwrap();
            (name.replace('/', "_"), p.data.x)
        })
        .collect()
}

fn cases_dir(preset: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("onnx-cases")
        .join(preset)
}

fn cross_check(preset: &str) {
    // The random-input case needs no shared data and always runs; the real clips are added
    // when `../shared/data` is there (and required when `CI` is set).
    let data = shared_data();
    let config = ModelConfig::preset(preset).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let params = Params::<f32>::init(&config, 2026)
        .unwrap()
        .map(|v| v + rng.random_range(-0.05..0.05));
    // `small` carries a root-motion head (outputs `contact`, `root_velocity`), `paper` none:
    // both graph forms are cross-checked.
    let head = (preset == "small").then(|| {
        let mut h = aagc_train::root_fit::init_head(15 * config.hidden, 16, 2026);
        for b in [&mut h.b1, &mut h.bc, &mut h.bv] {
            b.data
                .iter_mut()
                .for_each(|v| *v = rng.random_range(-0.5..0.5));
        }
        h
    });
    let meta = ModelMetadata::new(config.clone(), serde_json::json!({"cross_check": true}));
    let model = aagc_onnx::export::export_with_root(&params, head.as_ref(), &meta).unwrap();
    let dir = cases_dir(preset);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.onnx");
    aagc_onnx::export::write(&path, &model).unwrap();
    let inlined = aagc_onnx::inline::inline_functions(&model).unwrap();
    assert!(inlined.functions.is_empty());
    let graph = inlined.graph.as_ref().unwrap();
    assert!(graph.node.iter().all(|n| n.domain.is_empty()));
    let mut outputs: Vec<&str> = graph
        .node
        .iter()
        .flat_map(|n| n.output.iter().map(String::as_str))
        .collect();
    let count = outputs.len();
    outputs.sort_unstable();
    outputs.dedup();
    assert_eq!(outputs.len(), count, "every value is defined once");
    let inline_path = dir.join("model-inline.onnx");
    aagc_onnx::export::write(&inline_path, &inlined).unwrap();
    // libaagc's runtime reads the regular file and says what the inlined one is for.
    let e = Model::load(&inline_path, LoadOptions::default())
        .map(|_| ())
        .unwrap_err();
    assert!(e.to_string().contains("inlined copy"), "{e}");

    let paper = preset == "paper";
    let random_frames = if paper {
        PAPER_FRAMES
    } else {
        SMALL_RANDOM_FRAMES
    };
    let mut cases: Vec<(String, Vec<f32>)> = vec![(
        "random".into(),
        (0..random_frames * 180)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect(),
    )];
    for (name, x) in data.as_deref().map(real_clips).unwrap_or_default() {
        let x = if paper {
            let mid = (x.len() / 180 / 2) * 180;
            x[mid..mid + PAPER_FRAMES * 180].to_vec()
        } else {
            x
        };
        cases.push((name, x));
    }

    let models: Vec<(LoadOptions, Model)> = [Kernel::Native, Kernel::Function]
        .into_iter()
        .flat_map(|kernel| {
            [
                Optimization::Plain,
                Optimization::Decluttered,
                Optimization::Optimized,
            ]
            .map(|optimization| LoadOptions {
                kernel,
                optimization,
                ..LoadOptions::default()
            })
        })
        .map(|o| (o, Model::load(&path, o).unwrap()))
        .collect();

    let p64 = params.cast::<f64>();
    let mut npz = NpzWriter::new(File::create(dir.join("cases.npz")).unwrap());
    let mut names = Vec::new();
    for (name, x) in &cases {
        let frames = x.len() / 180;
        let x64: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
        let shape = SeqShape::padded(frames, vec![frames]).unwrap();
        // `forward` runs the whole chain of a pipeline (the trace is of one network, which the
        // root head reads).
        let want = reference::forward(&p64, &x64, &shape, None).unwrap();
        let root_want = head.as_ref().map(|h| {
            let trace = reference::forward_trace(&p64, &x64, &shape, None).unwrap();
            aagc_model::root::forward_reference(&h.cast::<f64>(), trace.seqs.last().unwrap())
                .unwrap()
        });
        let worst = |got: &[f32], want: &[f64]| {
            assert_eq!(got.len(), want.len());
            got.iter()
                .zip(want)
                .fold(0.0_f64, |e, (a, b)| e.max((f64::from(*a) - b).abs()))
        };
        for (opts, m) in &models {
            let out = m.run_all(x).unwrap();
            let mut err = worst(&out.pose, &want);
            if let Some(r) = &root_want {
                let (c, v) = out.root.as_ref().expect("the file has a root head");
                err = err.max(worst(c, &r.contact)).max(worst(v, &r.velocity));
            }
            println!(
                "{preset} {name} ({frames} frames) {:?} {:?}: max abs err {err:.2e}",
                opts.kernel, opts.optimization
            );
            assert!(err < TRACT_ABS_TOL, "{preset} {name} {opts:?}: {err:e}");
        }
        if let Some(r) = &root_want {
            npz.add_array(
                format!("{name}_contact_ref"),
                &ndarray::Array2::from_shape_vec((frames, 2), r.contact.clone()).unwrap(),
            )
            .unwrap();
            npz.add_array(
                format!("{name}_root_velocity_ref"),
                &ndarray::Array2::from_shape_vec((frames, 3), r.velocity.clone()).unwrap(),
            )
            .unwrap();
        }
        npz.add_array(
            format!("{name}_x"),
            &Array3::from_shape_vec((frames, 15, 12), x.clone()).unwrap(),
        )
        .unwrap();
        npz.add_array(
            format!("{name}_ref"),
            &Array3::from_shape_vec((frames, 15, 9), want).unwrap(),
        )
        .unwrap();
        names.push(serde_json::json!({"name": name, "frames": frames}));
    }
    npz.finish().unwrap();
    let manifest = serde_json::json!({"preset": preset, "cases": names, "root": head.is_some()});
    std::fs::write(
        dir.join("cases.json"),
        serde_json::to_string_pretty(&manifest).unwrap(),
    )
    .unwrap();
}

#[test]
fn small_matches_the_reference_in_tract() {
    cross_check("small");
}

#[test]
fn paper_matches_the_reference_in_tract() {
    cross_check("paper");
}

/// The TransPose-style pipeline: three networks, twelve `AagcLstm` nodes (3 stages × 2
/// layers × 2 directions), the scaling, mask and concatenations between them, in one file.
#[test]
fn the_transpose_pipeline_matches_the_reference_in_tract() {
    cross_check("small-tp");
}
