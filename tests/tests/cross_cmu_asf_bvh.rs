//! CMU take 01_01 read twice, from the original ASF/AMC and from the cgspeed MotionBuilder BVH
//! (`mocap/cmu/01_01.bvh`, whose frame 0 is a T-pose reference, so BVH frame `k + 1` = AMC frame
//! `k`). The two readers share no code: ASF/AMC composes `C · M · C⁻¹` from fixed-axis Euler
//! angles, BVH composes intrinsic channel-order Euler angles.
//!
//! 1. Without retargeting: world joint positions and global rotations of corresponding joints.
//! 2. Through the retargeter: the 15 graph-node rotations of SMPL (pelvis-relative) agree.

use aagc_body::Vec3;
use aagc_body::graph::{NODE_JOINTS, NUM_NODES};
use aagc_body::normalize::node_rotations;
use aagc_body::rotation::geodesic_angle;
use aagc_body::skeleton::JOINT_NAMES;
use aagc_data::jointmap::JointMap;
use aagc_data::retarget::{RetargetOptions, retarget};
use aagc_data::{SourceMotion, asf, bvh, jointmap};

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
