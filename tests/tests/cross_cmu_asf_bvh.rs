//! CMU take 01_01 read twice, from the original ASF/AMC and from the cgspeed MotionBuilder BVH
//! (`mocap/cmu/01_01.bvh`, whose frame 0 is a T-pose reference, so BVH frame `k + 1` = AMC frame
//! `k`). The two readers share no code: ASF/AMC composes `C · M · C⁻¹` from fixed-axis Euler
//! angles, BVH composes intrinsic channel-order Euler angles.
//!
//! 1. Without retargeting: world joint positions and global rotations of corresponding joints.
//! 2. Through the retargeter: the 15 graph-node rotations of SMPL (pelvis-relative) agree.
//!
//! Then every cross-convention pair of the corpus (`corpus/SOURCES.md`): CMU 02_01–02_04 and
//! 03_01–03_02 as cgspeed DAZ/Poser BVH and as ASF/AMC, both read from `.gz`, retargeted with
//! their built-in maps; the per-node angle between the two SMPL ground truths is bounded and
//! printed (`cargo test -p aagc-tests --test cross_cmu_asf_bvh -- --nocapture`), and the DAZ
//! alignment offsets are checked to be the fit they are documented as.

use aagc_body::Vec3;
use aagc_body::graph::{NODE_JOINTS, NUM_NODES};
use aagc_body::normalize::node_rotations;
use aagc_body::rotation::geodesic_angle;
use aagc_body::skeleton::JOINT_NAMES;
use aagc_data::SourceMotion;
use aagc_data::formats::{asf, bvh};
use aagc_data::pipeline::jointmap::{self, JointMap};
use aagc_data::pipeline::retarget::{RetargetOptions, retarget};

/// Metres per CMU length unit ((1/0.45) inch, mocap.cs.cmu.edu FAQ).
const CMU_UNIT_M: f64 = 0.056444;
/// Position agreement of the two readers. The BVH stores offsets with 5 decimals and angles
/// with 4, so the two files differ by about 1e-5 units (6e-7 m) per offset; 0.1 mm is far above
/// that and far below any convention error (a wrong Euler order moves a hand by decimetres).
const POS_TOL_M: f64 = 1e-4;
/// Rotation agreement of the two readers (same rounding argument: 1e-4° per stored angle).
const ROT_TOL_DEG: f64 = 0.01;
/// Acceptance bound on the SMPL graph-node rotations of the two sources, geodesic degrees.
const NODE_TOL_DEG: f64 = 2.0;
/// Frames in the AMC (SOURCES.md); the BVH has one more (its T-pose frame 0).
const AMC_FRAMES: usize = 2751;

/// ASF bone (joint at the bone's start) and the BVH joint at the same point of the body.
const PAIRS: [(&str, &str); 25] = [
    ("root", "Hips"),
    ("lhipjoint", "LHipJoint"),
    ("lfemur", "LeftUpLeg"),
    ("ltibia", "LeftLeg"),
    ("lfoot", "LeftFoot"),
    ("ltoes", "LeftToeBase"),
    ("rhipjoint", "RHipJoint"),
    ("rfemur", "RightUpLeg"),
    ("rtibia", "RightLeg"),
    ("rfoot", "RightFoot"),
    ("rtoes", "RightToeBase"),
    ("lowerback", "LowerBack"),
    ("upperback", "Spine"),
    ("thorax", "Spine1"),
    ("lowerneck", "Neck"),
    ("upperneck", "Neck1"),
    ("head", "Head"),
    ("lclavicle", "LeftShoulder"),
    ("lhumerus", "LeftArm"),
    ("lradius", "LeftForeArm"),
    ("lwrist", "LeftHand"),
    ("rclavicle", "RightShoulder"),
    ("rhumerus", "RightArm"),
    ("rradius", "RightForeArm"),
    ("rwrist", "RightHand"),
];

fn read_both() -> Option<(SourceMotion, SourceMotion)> {
    let cmu = aagc_tests::shared_data()?.join("mocap/cmu");
    let amc = cmu.join("asf_amc/01_01.amc");
    let asf_path = asf::find_asf_for_amc(&amc).expect("01.asf beside 01_01.amc");
    let a = asf::read_asf_amc(&asf_path, &amc).expect("read 01.asf + 01_01.amc");
    let b = bvh::read_bvh(&cmu.join("01_01.bvh")).expect("read 01_01.bvh");
    Some((a, b))
}

fn joint(m: &SourceMotion, name: &str) -> usize {
    m.skeleton
        .index(name)
        .unwrap_or_else(|| panic!("{}: no joint `{name}`", m.path.display()))
}

/// `true` when `j` is `anc` or below it.
fn descends(m: &SourceMotion, mut j: usize, anc: usize) -> bool {
    loop {
        if j == anc {
            return true;
        }
        match m.skeleton.parents[j] {
            Some(p) => j = p,
            None => return false,
        }
    }
}

/// World positions and global rotations of corresponding joints agree at every frame.
///
/// One constant is removed, and only where the skeletons differ: the cgspeed BVH gives the ASF
/// `thorax` bone no length (its `Neck`, `LeftShoulder` and `RightShoulder` have offset 0 from
/// `Spine1`, the thorax start), so every ASF joint beyond the thorax sits
/// `G_thorax · direction · length` further on (2.06488 units = 0.1166 m, constant in the thorax
/// frame). That vector is taken from the ASF file, not fitted. (The ASF `lwrist` bone is likewise
/// dropped, which moves only the BVH finger joints, not compared here.)
#[test]
fn asf_amc_and_bvh_give_the_same_joints() {
    let Some((a, b)) = read_both() else { return };
    assert_eq!(a.frames(), AMC_FRAMES);
    assert_eq!(b.frames(), AMC_FRAMES + 1, "BVH = T-pose frame + the take");
    let pairs: Vec<(usize, usize)> = PAIRS
        .iter()
        .map(|(x, y)| (joint(&a, x), joint(&b, y)))
        .collect();
    let thorax = joint(&a, "thorax");
    let thorax_vec = a.skeleton.offsets[joint(&a, "lowerneck")];
    assert!((thorax_vec.norm() - 2.06488).abs() < 1e-5, "{thorax_vec}");
    let beyond: Vec<bool> = pairs
        .iter()
        .map(|&(i, _)| i != thorax && descends(&a, i, thorax))
        .collect();

    let n = pairs.len();
    let (mut pos_max, mut pos_sum) = (vec![0f64; n], vec![0f64; n]);
    let (mut raw_max, mut rot_max, mut rot_sum) = (vec![0f64; n], vec![0f64; n], vec![0f64; n]);
    for k in 0..a.frames() {
        let (pa, ga) = (a.positions(k), a.global(k));
        let (pb, gb) = (b.positions(k + 1), b.global(k + 1));
        for (q, &(i, j)) in pairs.iter().enumerate() {
            let raw = (pa[i] - pb[j]).norm() * CMU_UNIT_M;
            let shift: Vec3 = if beyond[q] {
                ga[thorax] * thorax_vec
            } else {
                Vec3::zeros()
            };
            let d = (pa[i] - shift - pb[j]).norm() * CMU_UNIT_M;
            let r = geodesic_angle(&ga[i], &gb[j]).to_degrees();
            raw_max[q] = raw_max[q].max(raw);
            pos_max[q] = pos_max[q].max(d);
            pos_sum[q] += d;
            rot_max[q] = rot_max[q].max(r);
            rot_sum[q] += r;
        }
    }
    let t = a.frames() as f64;
    println!("ASF bone   BVH joint      raw max m  pos max m  pos mean m  rot max °  rot mean °");
    for (q, (x, y)) in PAIRS.iter().enumerate() {
        println!(
            "{x:10} {y:14} {:9.6} {:10.2e} {:11.2e} {:10.2e} {:11.2e}",
            raw_max[q],
            pos_max[q],
            pos_sum[q] / t,
            rot_max[q],
            rot_sum[q] / t
        );
    }
    let worst_pos = pos_max.iter().copied().fold(0.0, f64::max);
    let worst_rot = rot_max.iter().copied().fold(0.0, f64::max);
    println!(
        "over {} frames x {n} joints: max {worst_pos:.2e} m, mean {:.2e} m; max {worst_rot:.2e}°",
        a.frames(),
        pos_sum.iter().sum::<f64>() / (t * n as f64)
    );
    assert!(worst_pos < POS_TOL_M, "position differs by {worst_pos} m");
    assert!(worst_rot < ROT_TOL_DEG, "rotation differs by {worst_rot}°");
    // The T-pose frame is not part of the take: it must not match AMC frame 0.
    let first = geodesic_angle(&a.global(0)[pairs[18].0], &b.global(0)[pairs[18].1]);
    assert!(
        first.to_degrees() > 10.0,
        "BVH frame 0 should be the T-pose"
    );
}

/// Per-node agreement of the two sources on SMPL: max (with its frame) and mean geodesic degrees.
struct NodeDiff {
    max: [f64; NUM_NODES],
    at: [usize; NUM_NODES],
    mean: [f64; NUM_NODES],
}

/// Retargets both sources with the given maps and compares the 15 pelvis-relative node
/// rotations (`aagc_body::normalize::node_rotations`) frame by frame; prints a table.
fn compare_on_smpl(
    a: &SourceMotion,
    map_a: &JointMap,
    b: &SourceMotion,
    map_b: &JointMap,
) -> NodeDiff {
    let opts = RetargetOptions::default();
    let (ma, ra) = retarget(a, map_a, &opts).expect("retarget ASF/AMC");
    let (mb, rb) = retarget(b, map_b, &opts).expect("retarget BVH");
    println!("ASF/AMC: {ra:?}\nBVH:     {rb:?}");
    assert_eq!(ma.frames(), AMC_FRAMES);
    assert_eq!(mb.frames(), AMC_FRAMES, "the BVH T-pose frame is dropped");
    let (na, nb) = (node_rotations(&ma), node_rotations(&mb));
    let mut d = NodeDiff {
        max: [0.0; NUM_NODES],
        at: [0; NUM_NODES],
        mean: [0.0; NUM_NODES],
    };
    for (t, (ra, rb)) in na.iter().zip(&nb).enumerate() {
        for n in 0..NUM_NODES {
            let e = geodesic_angle(&ra[n], &rb[n]).to_degrees();
            if e > d.max[n] {
                (d.max[n], d.at[n]) = (e, t);
            }
            d.mean[n] += e / na.len() as f64;
        }
    }
    println!("node joint        ASF source  BVH source        max °  (frame)  mean °");
    for n in 0..NUM_NODES {
        let j = NODE_JOINTS[n];
        println!(
            "{n:4} {:12} {:11} {:14} {:8.4} {:8} {:7.4}",
            JOINT_NAMES[j],
            map_a.map[j].as_deref().unwrap_or("-"),
            map_b.map[j].as_deref().unwrap_or("-"),
            d.max[n],
            d.at[n],
            d.mean[n]
        );
    }
    d
}

fn beyond(d: &NodeDiff, nodes: impl Iterator<Item = usize>) -> Vec<String> {
    nodes
        .filter(|&n| d.max[n] >= NODE_TOL_DEG)
        .map(|n| format!("{} {:.2}°", JOINT_NAMES[NODE_JOINTS[n]], d.max[n]))
        .collect()
}

/// Acceptance: both files retargeted to SMPL with their built-in maps (`cmu_bvh_motionbuilder`,
/// `cmu_asf_amc`, found by `jointmap::detect`) give the same 15 pelvis-relative node rotations
/// within [`NODE_TOL_DEG`] at every frame.
///
/// The readers agree to 3e-4° (test above), so a failure here comes from the maps or the rest
/// alignment. Found when this test was written (and fixed there): `joint_maps.json`'s primary
/// BVH map drove SMPL Spine1/Spine2/Spine3 with `Spine`/`Spine`/`Spine1` (= ASF
/// upperback/upperback/thorax) while the ASF map uses upperback/thorax/lowerneck (up to 38°
/// apart), and direction-aligning the spine failed on the cgspeed BVH's zero-length thorax
/// (22.7°). See the `jointmap` and `retarget` module docs.
#[test]
fn retargeted_node_rotations_agree() {
    let Some((a, b)) = read_both() else { return };
    let maps = jointmap::builtin();
    let map_a = jointmap::detect(&a.skeleton, &maps).expect("a map for the ASF skeleton");
    let map_b = jointmap::detect(&b.skeleton, &maps).expect("a map for the BVH skeleton");
    assert_eq!(map_a.name, "cmu_asf_amc");
    assert_eq!(map_b.name, "cmu_bvh_motionbuilder");
    let d = compare_on_smpl(&a, map_a, &b, map_b);
    let bad = beyond(&d, 0..NUM_NODES);
    assert!(
        bad.is_empty(),
        "nodes beyond {NODE_TOL_DEG}°: {}",
        bad.join(", ")
    );
}

// ---------------------------------------------------------------------------------------------
// Every cross-convention pair of the corpus: the cgspeed DAZ/Poser BVH and the original ASF/AMC
// of CMU 02_01–02_04 and 03_01–03_02 (`corpus/SOURCES.md`, "Cross-convention pairs").

/// The takes held in both conventions.
const DAZ_PAIRS: [&str; 6] = ["02_01", "02_02", "02_03", "02_04", "03_01", "03_02"];
/// DAZ BVH frame `k + DAZ_LAG` is AMC frame `k` (the DAZ file starts with its reference pose).
const DAZ_LAG: usize = 1;
/// First AMC frame compared: DAZ frames 1–8 blend from the reference pose into the take.
const FIRST_COMPARED_AMC_FRAME: usize = 9;
/// Bound on the per-node mean angle over a pair's compared frames, for the pelvis and every
/// node but the hips and knees, degrees. Measured with the issue-13 retargeting: at most 3.2°
/// (02_03; 2.9° on subject 03, whose pairs the DAZ alignment offsets were not fitted on). The
/// retargeting before it gave 45–46° at the pelvis and Spine1–2, 56–69° at Spine3 and Neck,
/// 29–35° at the collars and head, 20° at the elbows.
const NODE_MEAN_TOL_DEG: f64 = 6.0;
/// The same bound for the hips and knees, degrees: their DAZ-vs-ASF constant differs by subject
/// (the DAZ figure is one body, the ASF skeleton the subject's: the constant fitted on subject
/// 02's thighs is 7.5–8.3°, subject 03's is 8–10° away from it; knees 1.3° vs 8–11° away), so
/// no per-convention offset removes it, and the 03_xx AMC files carry knee glitches (max 45°).
/// Measured up to 13.8° (03_01 right knee), the same before and after issue 13.
const LEG_NODE_MEAN_TOL_DEG: f64 = 16.0;
/// Bound on the mean over the 15 nodes of the per-node means, per pair, degrees (measured
/// 1.9–4.8°; 24.5–25.9° before issue 13).
const PAIR_MEAN_TOL_DEG: f64 = 6.0;
/// Bound on the mean over the six sensor orientations (world), per pair, degrees (measured
/// 1.2–5.4°; 19.9–23.3° before issue 13).
const SENSOR_MEAN_TOL_DEG: f64 = 7.0;
/// SMPL hips and knees (see [`LEG_NODE_MEAN_TOL_DEG`]).
const LEG_JOINTS: [usize; 4] = [1, 2, 4, 5];

/// Per-joint (SMPL) mean and max geodesic angle, degrees, between the world global rotations
/// of two retargeted takes over the frame pairs `(t_a, t_b)`.
fn joint_angles(
    a: &aagc_body::Motion,
    b: &aagc_body::Motion,
    frames: &[(usize, usize)],
) -> Vec<(f64, f64)> {
    let mut out = vec![(0.0, 0.0f64); aagc_body::skeleton::NUM_JOINTS];
    for &(ta, tb) in frames {
        for (j, o) in out.iter_mut().enumerate() {
            let e = geodesic_angle(&a.global[ta][j], &b.global[tb][j]).to_degrees();
            o.0 += e / frames.len() as f64;
            o.1 = o.1.max(e);
        }
    }
    out
}

/// One pair retargeted with its detected maps (DAZ: `cgspeed_daz_poser`; AMC: `cmu_asf_amc`),
/// compared at the source rate (120 Hz) on AMC frames ≥ [`FIRST_COMPARED_AMC_FRAME`].
fn daz_pair(take: &str) -> Option<Vec<(f64, f64)>> {
    let cmu = aagc_testkit::shared_path("corpus/cmu")?;
    let subject = &take[..2];
    let daz_path = cmu.join(format!("przestr_daz/data/{subject}/{take}.bvh.gz"));
    let amc_path = cmu.join(format!(
        "cyun9601_asfamc/data/CMU/asfamc/subjects/{subject}/{take}.amc.gz"
    ));
    let asf_path = asf::find_asf_for_amc(&amc_path).expect("the subject's .asf.gz");
    let daz = bvh::read_bvh(&daz_path).unwrap_or_else(|e| panic!("{e}"));
    let amc = asf::read_asf_amc(&asf_path, &amc_path).unwrap_or_else(|e| panic!("{e}"));
    let maps = jointmap::builtin();
    let daz_map = jointmap::detect(&daz.skeleton, &maps).expect("a map for the DAZ skeleton");
    assert_eq!(daz_map.name, "cgspeed_daz_poser");
    let amc_map = maps.iter().find(|m| m.name == "cmu_asf_amc").unwrap();
    let opts = RetargetOptions::default();
    let (ma, _) = retarget(&amc, amc_map, &opts).unwrap_or_else(|e| panic!("{e}"));
    let (md, rd) = retarget(&daz, daz_map, &opts).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rd.reference_frames_dropped, 0);
    assert_eq!(
        md.frames(),
        ma.frames() + DAZ_LAG,
        "{take}: one DAZ frame per AMC frame"
    );
    let frames: Vec<(usize, usize)> = (FIRST_COMPARED_AMC_FRAME..ma.frames())
        .map(|k| (k, k + DAZ_LAG))
        .collect();
    Some(joint_angles(&ma, &md, &frames))
}

/// Acceptance (issue 13, item 2): the two imports of each take give the same SMPL ground truth
/// within a few degrees per node. Prints the per-pair, per-node table (mean/max °).
#[test]
fn daz_bvh_and_asf_amc_of_every_pair_agree() {
    let mut all = Vec::new();
    for take in DAZ_PAIRS {
        let Some(d) = daz_pair(take) else { return };
        all.push(d);
    }
    let rows: Vec<usize> = std::iter::once(0).chain(NODE_JOINTS).collect();
    print!("{:12}", "mean/max °");
    for take in DAZ_PAIRS {
        print!(" {take:>11}");
    }
    println!();
    for &j in &rows {
        print!("{:12}", JOINT_NAMES[j]);
        for d in &all {
            print!(" {:>11}", format!("{:.1}/{:.0}", d[j].0, d[j].1));
        }
        println!();
    }
    let node_mean = |d: &[(f64, f64)]| NODE_JOINTS.iter().map(|&j| d[j].0).sum::<f64>() / 15.0;
    let node_max = |d: &[(f64, f64)]| NODE_JOINTS.iter().map(|&j| d[j].1).fold(0.0, f64::max);
    let sensor_mean = |d: &[(f64, f64)]| {
        aagc_body::sensors::SENSOR_JOINTS
            .iter()
            .map(|&j| d[j].0)
            .sum::<f64>()
            / 6.0
    };
    for (label, f) in [
        ("15 nodes", &node_mean as &dyn Fn(&[(f64, f64)]) -> f64),
        ("node max", &node_max),
        ("6 sensors", &sensor_mean),
    ] {
        print!("{label:12}");
        for d in &all {
            print!(" {:>11.1}", f(d));
        }
        println!();
    }
    let mut bad = Vec::new();
    for (take, d) in DAZ_PAIRS.iter().zip(&all) {
        for &j in &rows {
            let tol = if LEG_JOINTS.contains(&j) {
                LEG_NODE_MEAN_TOL_DEG
            } else {
                NODE_MEAN_TOL_DEG
            };
            if d[j].0 > tol {
                bad.push(format!("{take} {} {:.1}° > {tol}°", JOINT_NAMES[j], d[j].0));
            }
        }
        if node_mean(d) > PAIR_MEAN_TOL_DEG {
            bad.push(format!("{take}: 15-node mean {:.1}°", node_mean(d)));
        }
        if sensor_mean(d) > SENSOR_MEAN_TOL_DEG {
            bad.push(format!("{take}: sensor mean {:.1}°", sensor_mean(d)));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("; "));
}

/// The stored `cgspeed_daz_poser` alignment offsets are rounded to 0.01° per component.
const OFFSET_ROUNDING_TOL_DEG: f64 = 0.03;

/// The generator of `jointmap::DAZ_OFFSETS_DEG`: per SMPL joint, the constant `Q` with
/// `G_daz · Q ≈ G_asf` (chordal mean of `G_dazᵀ G_asf`, the DAZ import retargeted without
/// offsets) over subject 02's pairs and the compared frames; the stored offsets must equal it.
/// Prints the fit on subject 03 beside it (held out) and the joints left without an offset,
/// whose fitted constant differs between the subjects.
#[test]
fn daz_alignment_offsets_are_the_subject_02_fit() {
    use aagc_body::rotation::{axis_angle_to_matrix, matrix_to_axis_angle, project_so3};
    use aagc_body::skeleton::NUM_JOINTS;
    let Some(cmu) = aagc_testkit::shared_path("corpus/cmu") else {
        return;
    };
    let maps = jointmap::builtin();
    let stored = maps.iter().find(|m| m.name == "cgspeed_daz_poser").unwrap();
    let mut plain = stored.clone();
    plain.alignment_offsets_deg = [None; NUM_JOINTS];
    let amc_map = maps.iter().find(|m| m.name == "cmu_asf_amc").unwrap();
    let opts = RetargetOptions::default();
    let mut sums = [[aagc_body::Mat3::zeros(); NUM_JOINTS]; 2];
    for take in DAZ_PAIRS {
        let subject = &take[..2];
        let amc_path = cmu.join(format!(
            "cyun9601_asfamc/data/CMU/asfamc/subjects/{subject}/{take}.amc.gz"
        ));
        let asf_path = asf::find_asf_for_amc(&amc_path).unwrap();
        let amc = asf::read_asf_amc(&asf_path, &amc_path).unwrap();
        let daz =
            bvh::read_bvh(&cmu.join(format!("przestr_daz/data/{subject}/{take}.bvh.gz"))).unwrap();
        let (ma, _) = retarget(&amc, amc_map, &opts).unwrap();
        let (md, _) = retarget(&daz, &plain, &opts).unwrap();
        let s = usize::from(subject == "03");
        for k in FIRST_COMPARED_AMC_FRAME..ma.frames() {
            for j in 0..NUM_JOINTS {
                sums[s][j] += md.global[k + DAZ_LAG][j].transpose() * ma.global[k][j];
            }
        }
    }
    let deg = |v: aagc_body::Vec3| v.map(f64::to_degrees);
    println!(
        "joint        fit on subject 02 (°)          stored             fit on 03, angle to 02"
    );
    let mut bad = Vec::new();
    for j in 0..NUM_JOINTS {
        let q2 = project_so3(&sums[0][j]);
        let q3 = project_so3(&sums[1][j]);
        let v = deg(matrix_to_axis_angle(&q2));
        let between = geodesic_angle(&q2, &q3).to_degrees();
        let st = stored.alignment_offsets_deg[j];
        println!(
            "{:11} [{:7.2} {:7.2} {:7.2}] |{:5.2}|  {:20} {between:5.2}",
            JOINT_NAMES[j],
            v.x,
            v.y,
            v.z,
            v.norm(),
            st.map_or("-".to_string(), |s| format!(
                "[{:.2} {:.2} {:.2}]",
                s.x, s.y, s.z
            )),
        );
        if let Some(s) = st {
            let q = axis_angle_to_matrix(s.map(f64::to_radians));
            let e = geodesic_angle(&q, &q2).to_degrees();
            if e > OFFSET_ROUNDING_TOL_DEG {
                bad.push(format!(
                    "{}: stored offset {e:.3}° from the fit",
                    JOINT_NAMES[j]
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("; "));
}
