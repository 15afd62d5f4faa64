//! The corpus read as it is (`../shared/data/corpus`, issue 13 item 1): gzip-compressed motion
//! files, and a built-in joint map per corpus naming, detected from the joint names, giving a
//! plausible standing, walking body.
//!
//! `cargo test -p aagc-tests --test corpus_reading -- --nocapture` prints, per corpus naming,
//! the map found and what the retargeted motion measures.

use aagc_body::Motion;
use aagc_body::rotation::matrix_to_axis_angle;
use aagc_data::formats::bvh;
use aagc_data::pipeline::jointmap::{self, RestRule};
use aagc_data::pipeline::retarget::{RetargetOptions, retarget};
use aagc_data::prepare::{self, Outcome, PrepareOptions};
use aagc_data::{DataError, source};

/// Fraction of frames in which the head must be above the pelvis and the pelvis above both
/// ankles (the corpus is standing motion: walks, dances, martial arts, basketball).
const MIN_UPRIGHT_FRACTION: f64 = 0.9;
/// Mean flexion of the SMPL knees about their +X axis over a clip must exceed this, degrees
/// (a mirrored or twisted knee alignment bends them backwards or sideways: negative or ~0).
const MIN_KNEE_FLEXION_DEG: f64 = 5.0;
/// Walking clips: mean angle between the pelvis facing (+Z) and the horizontal pelvis velocity,
/// over frames faster than [`WALK_MIN_SPEED`], degrees (a wrong pelvis heading gives ~90° or
/// ~180°).
const WALK_HEADING_TOL_DEG: f64 = 20.0;
/// Frames slower than this (m/s, horizontal pelvis speed) are not used for the heading check.
const WALK_MIN_SPEED: f64 = 0.5;
/// Plausible person heights (head joint to lowest foot point) of the corpus rigs, metres.
const HEIGHT_RANGE_M: (f64, f64) = (1.2, 2.0);

/// What a retargeted clip measures.
struct Plausibility {
    upright: f64,
    knee_flexion_deg: [f64; 2],
    /// `None` when no frame is fast enough.
    heading_vs_velocity_deg: Option<f64>,
}

fn measure(m: &Motion) -> Plausibility {
    let pos = m.joint_positions();
    let upright = pos
        .iter()
        .filter(|p| p[15].y > p[0].y && p[0].y > p[7].y.max(p[8].y))
        .count() as f64
        / pos.len() as f64;
    let local = m.local();
    let knee = |j: usize| {
        local
            .iter()
            .map(|l| matrix_to_axis_angle(&l[j]).x.to_degrees())
            .sum::<f64>()
            / local.len() as f64
    };
    // Heading vs velocity over ±5 frames (at the source rate).
    let (mut sum, mut n) = (0.0, 0usize);
    let k = 5;
    for t in k..m.frames().saturating_sub(k) {
        let v = (m.pelvis[t + k] - m.pelvis[t - k]) * (m.fps / (2 * k) as f64);
        let vh = aagc_body::Vec3::new(v.x, 0.0, v.z);
        if vh.norm() < WALK_MIN_SPEED {
            continue;
        }
        let f = m.global[t][0] * aagc_body::Vec3::z();
        let fh = aagc_body::Vec3::new(f.x, 0.0, f.z);
        sum += fh.angle(&vh).to_degrees();
        n += 1;
    }
    Plausibility {
        upright,
        knee_flexion_deg: [knee(4), knee(5)],
        heading_vs_velocity_deg: (n > 0).then(|| sum / n as f64),
    }
}

/// One corpus file per new built-in naming: (path under `corpus/`, expected map, frames in the
/// file, a walk forwards).
const NAMINGS: [(&str, &str, usize, bool); 6] = [
    (
        "cmu/przestr_daz/data/02/02_01.bvh.gz",
        "cgspeed_daz_poser",
        344,
        true,
    ),
    (
        "cmu/papagina_daz/train_data_bvh/martial/03.bvh.gz",
        "cgspeed_daz_poser",
        0,
        false,
    ),
    (
        "cmu/przestr_daz/data/16/16_01.bvh.gz",
        "cmu_asf_names_bvh",
        322,
        false,
    ),
    (
        "cmu/dragonforged_ccrig/All_BVH/subjects/005/005_02.bvh.gz",
        "reallusion_cc_base",
        562,
        false,
    ),
    (
        "bandai_namco_nc/dataset/Bandai-Namco-Research-Motiondataset-1/data/dataset-1_walk_active_001.bvh.gz",
        "bandai_namco",
        0,
        true,
    ),
    (
        "bandai_namco_nc/dataset/Bandai-Namco-Research-Motiondataset-2/data/dataset-2_walk_active_001.bvh.gz",
        "bandai_namco",
        0,
        true,
    ),
];

/// Each new built-in map is detected on a corpus file of its naming, with no flag, and gives an
/// upright body whose knees bend forwards and which walks where it faces.
#[test]
fn each_corpus_naming_is_detected_and_retargets_plausibly() {
    let Some(corpus) = aagc_testkit::shared_path("corpus") else {
        return;
    };
    let maps = jointmap::builtin();
    let mut bad = Vec::new();
    println!(
        "{:60} {:20} {:>6} {:>7} {:>8} {:>13} {:>9}",
        "file", "map", "frames", "height", "upright", "knee flex L/R", "heading"
    );
    for (rel, want, frames, walk) in NAMINGS {
        let path = corpus.join(rel);
        let src = bvh::read_bvh(&path).unwrap_or_else(|e| panic!("{e}"));
        if frames > 0 {
            assert_eq!(src.frames(), frames, "{rel}");
        }
        let map = jointmap::detect(&src.skeleton, &maps)
            .unwrap_or_else(|| panic!("{rel}: no built-in map detected"));
        assert_eq!(map.name, want, "{rel}");
        let (m, rep) =
            retarget(&src, map, &RetargetOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let p = measure(&m);
        let file = rel.rsplit('/').next().unwrap();
        println!(
            "{file:60} {:20} {:>6} {:>6.2}m {:>7.0}% {:>6.1}/{:<6.1} {:>9}",
            map.name,
            m.frames(),
            rep.source_height_m,
            p.upright * 100.0,
            p.knee_flexion_deg[0],
            p.knee_flexion_deg[1],
            p.heading_vs_velocity_deg
                .map_or("-".into(), |h| format!("{h:.1}°"))
        );
        println!("    {}", rep.alignment);
        if !(HEIGHT_RANGE_M.0..=HEIGHT_RANGE_M.1).contains(&rep.source_height_m) {
            bad.push(format!("{file}: height {:.2} m", rep.source_height_m));
        }
        if p.upright < MIN_UPRIGHT_FRACTION {
            bad.push(format!(
                "{file}: upright in {:.0}% of frames",
                p.upright * 100.0
            ));
        }
        for (side, f) in ["left", "right"].iter().zip(p.knee_flexion_deg) {
            if f < MIN_KNEE_FLEXION_DEG {
                bad.push(format!("{file}: {side} knee flexion {f:.1}°"));
            }
        }
        if walk {
            match p.heading_vs_velocity_deg {
                Some(h) if h <= WALK_HEADING_TOL_DEG => {}
                other => bad.push(format!("{file}: heading vs velocity {other:?}°")),
            }
        }
        if map.rest == RestRule::Auto {
            assert!(rep.alignment.contains("stored"), "{}", rep.alignment);
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("; "));
}

/// The Bandai-Namco rig's zero-rotation pose lies down (spine along +X): read with the default
/// pose rule, its rest height is 0.06 m, an error naming the file, not a wrong motion.
#[test]
fn a_lying_zero_pose_is_refused_naming_the_file() {
    let Some(corpus) = aagc_testkit::shared_path("corpus") else {
        return;
    };
    let path = corpus.join(NAMINGS[4].0);
    let src = bvh::read_bvh(&path).unwrap();
    let mut map = jointmap::builtin()
        .into_iter()
        .find(|m| m.name == "bandai_namco")
        .unwrap();
    map.rest = RestRule::Pose;
    map.rest_alignment_deg = [None; aagc_body::skeleton::NUM_JOINTS];
    match retarget(&src, &map, &RetargetOptions::default()) {
        Err(e @ DataError::Invalid { .. }) => {
            let msg = e.to_string();
            println!("{msg}");
            assert!(msg.contains(&path.display().to_string()), "{msg}");
            assert!(msg.contains("0.06 m"), "{msg}");
            assert!(msg.contains("\"rest\": \"auto\""), "{msg}");
        }
        other => panic!("expected an error, got {other:?}"),
    }
}

/// Prepared sequences of a file equal field for field, but for the source path.
fn same_sequences(a: &[Outcome], b: &[Outcome]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        match (x, y) {
            (Outcome::Prepared(x), Outcome::Prepared(y)) => {
                assert_eq!(x.meta.name, y.meta.name);
                assert_eq!(x.meta.frames, y.meta.frames);
                assert_eq!(x.meta.notes, y.meta.notes);
                assert!(x.data == y.data, "{}: tensors differ", x.meta.name);
            }
            other => panic!("expected two prepared sequences, got {other:?}"),
        }
    }
}

/// A `.bvh.gz` gives exactly the same tensors as the `.bvh` it decompresses to, and its
/// sequence name drops `.gz`; likewise an `.amc.gz` + `.asf.gz` pair and its plain copy.
#[test]
fn gzip_files_give_the_same_tensors_as_their_plain_copies() {
    let Some(cmu) = aagc_testkit::shared_path("corpus/cmu") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let gz_dir = tmp.path().join("gz");
    let plain_dir = tmp.path().join("plain");
    std::fs::create_dir_all(&gz_dir).unwrap();
    std::fs::create_dir_all(&plain_dir).unwrap();
    let amc_dir = cmu.join("cyun9601_asfamc/data/CMU/asfamc/subjects/02");
    let files = [
        cmu.join("przestr_daz/data/02/02_02.bvh.gz"),
        amc_dir.join("02_02.amc.gz"),
        amc_dir.join("02.asf.gz"),
    ];
    for f in &files {
        let name = f.file_name().unwrap().to_str().unwrap();
        std::fs::copy(f, gz_dir.join(name)).unwrap();
        let text = source::read_text(f).unwrap();
        std::fs::write(plain_dir.join(name.strip_suffix(".gz").unwrap()), text).unwrap();
    }
    // The decompressed BVH is the file the manifest describes (299 frames).
    let plain_bvh = std::fs::read_to_string(plain_dir.join("02_02.bvh")).unwrap();
    assert!(plain_bvh.contains("Frames:\t299\n"), "decompressed text");
    let gz = prepare::discover(std::slice::from_ref(&gz_dir));
    let plain = prepare::discover(std::slice::from_ref(&plain_dir));
    assert!(gz.errors.is_empty() && plain.errors.is_empty());
    let names = |d: &prepare::Discovery| -> Vec<String> {
        d.files.iter().map(|f| f.name.clone()).collect()
    };
    assert_eq!(names(&gz), ["02_02", "02_02#2"]);
    assert_eq!(names(&gz), names(&plain));
    let opts = PrepareOptions::default();
    for (g, p) in gz.files.iter().zip(&plain.files) {
        assert_eq!(
            source::motion_extension(&g.path),
            source::motion_extension(&p.path)
        );
        let (a, b) = (
            prepare::prepare_input(g, &opts),
            prepare::prepare_input(p, &opts),
        );
        println!("{} ({:?}): {} sequence(s)", g.name, g.kind, a.len());
        same_sequences(&a, &b);
    }
    // Compressed npz / pickle files are skipped with the reason; other `.gz` too.
    for n in ["x.npz.gz", "y.pkl.gz", "z.gz"] {
        std::fs::write(gz_dir.join(n), b"").unwrap();
    }
    let d = prepare::discover(std::slice::from_ref(&gz_dir));
    let skipped: Vec<(&str, &str)> = d
        .skipped
        .iter()
        .map(|(p, why)| (p.file_name().unwrap().to_str().unwrap(), why.as_str()))
        .collect();
    for n in ["x.npz.gz", "y.pkl.gz", "z.gz"] {
        let why = skipped
            .iter()
            .find(|(f, _)| *f == n)
            .unwrap_or_else(|| panic!("{n} not skipped: {skipped:?}"))
            .1;
        assert!(why.contains("decompress it first"), "{n}: {why}");
    }
    let kinds: Vec<&str> = d
        .files
        .iter()
        .map(|f| match f.kind {
            prepare::InputKind::Bvh => "bvh",
            prepare::InputKind::AsfAmc { .. } => "amc",
            _ => "other",
        })
        .collect();
    assert_eq!(kinds, ["amc", "bvh"]);
    assert!(
        matches!(&d.files[0].kind, prepare::InputKind::AsfAmc { asf } if asf.ends_with("02.asf.gz"))
    );
}
