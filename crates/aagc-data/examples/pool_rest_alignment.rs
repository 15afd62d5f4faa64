//! Generator of the stored rest alignments of the built-in `"rest": "auto"` maps
//! (`reallusion_cc_base`, `bandai_namco`; `aagc_data::pipeline::jointmap::CC_REST_DEG`,
//! `BANDAI_REST_DEG`): estimates the alignment of every clip from its motion
//! (`aagc_data::pipeline::auto_rest`), pools each joint over the clips
//! (`auto_rest::pool`: medoid, then the mean of the clips within 15°) and prints the Rust table,
//! with the inlier fraction and the clip-to-pooled spread per joint.
//!
//! ```sh
//! cargo run --release -p aagc-data --example pool_rest_alignment -- reallusion_cc_base \
//!     ../shared/data/corpus/cmu/dragonforged_ccrig/All_BVH/subjects/005
//! cargo run --release -p aagc-data --example pool_rest_alignment -- bandai_namco \
//!     ../shared/data/corpus/bandai_namco_nc/dataset/Bandai-Namco-Research-Motiondataset-1/data
//! ```
//!
//! Files and folders (searched recursively for `.bvh` / `.bvh.gz`) after the map name; a file the
//! map does not fit, or that fails, is reported and left out.

use aagc_body::Mat3;
use aagc_body::rotation::{geodesic_angle, matrix_to_axis_angle};
use aagc_body::skeleton::{JOINT_NAMES, NUM_JOINTS};
use aagc_data::formats::bvh;
use aagc_data::pipeline::auto_rest::{POOL_INLIER_DEG, pool};
use aagc_data::pipeline::jointmap::{self, RestRule};
use aagc_data::pipeline::retarget::{RetargetOptions, retarget};
use std::path::{Path, PathBuf};

fn walk(p: &Path, out: &mut Vec<PathBuf>) {
    if p.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(p)
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        entries.sort();
        for e in entries {
            walk(&e, out);
        }
    } else if aagc_data::source::motion_extension(p) == "bvh" {
        out.push(p.to_path_buf());
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some((name, inputs)) = args.split_first() else {
        eprintln!("usage: pool_rest_alignment MAP FILE_OR_FOLDER...");
        std::process::exit(2);
    };
    let Some(mut map) = jointmap::builtin().into_iter().find(|m| &m.name == name) else {
        eprintln!("no built-in map `{name}`");
        std::process::exit(2);
    };
    // Estimate every joint per clip: no stored values.
    map.rest = RestRule::Auto;
    map.rest_alignment_deg = [None; NUM_JOINTS];
    map.alignment_offsets_deg = [None; NUM_JOINTS];
    let mut files = Vec::new();
    for i in inputs {
        walk(Path::new(i), &mut files);
    }
    let mut clips: Vec<[Mat3; NUM_JOINTS]> = Vec::new();
    for f in &files {
        let src = match bvh::read_bvh(f) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("skipped: {e}");
                continue;
            }
        };
        if !map.fits(&src.skeleton) {
            eprintln!("skipped: {}: the map does not fit", f.display());
            continue;
        }
        let (m, rep) = match retarget(&src, &map, &RetargetOptions::default()) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("skipped: {e}");
                continue;
            }
        };
        // A[j] = (C G_src[s(j)] Cᵀ)ᵀ R_smpl[j] at the first kept frame (retarget, step 7).
        let c = rep.up.to_smpl();
        let g = src.global(rep.reference_frames_dropped);
        let mut a = [Mat3::identity(); NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            if let Some(k) = map.map[j].as_deref().and_then(|n| src.skeleton.index(n)) {
                a[j] = (c * g[k] * c.transpose()).transpose() * m.global[0][j];
            }
        }
        eprintln!("{}: {}", f.display(), rep.alignment);
        clips.push(a);
    }
    println!(
        "// {} clips pooled ({} files given), map `{name}`",
        clips.len(),
        files.len()
    );
    for j in 0..NUM_JOINTS {
        if map.map[j].is_none() {
            continue;
        }
        let rs: Vec<Mat3> = clips.iter().map(|a| a[j]).collect();
        let (m, inliers) = pool(&rs, POOL_INLIER_DEG);
        let mut spread: Vec<f64> = rs
            .iter()
            .map(|r| geodesic_angle(r, &m).to_degrees())
            .collect();
        spread.sort_by(f64::total_cmp);
        let q = |f: f64| {
            spread
                .get(((spread.len() as f64 - 1.0) * f).round() as usize)
                .copied()
        };
        let v = matrix_to_axis_angle(&m).map(f64::to_degrees);
        println!(
            "    (\"{}\", [{:.2}, {:.2}, {:.2}]), // inliers {:.0}%, clip-to-pooled median {:.1}°, p90 {:.1}°",
            JOINT_NAMES[j],
            v.x,
            v.y,
            v.z,
            inliers * 100.0,
            q(0.5).unwrap_or(f64::NAN),
            q(0.9).unwrap_or(f64::NAN)
        );
    }
}
