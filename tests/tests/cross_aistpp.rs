//! Acceptance: the AIST++ take `gBR_sBM_cAll_d04_mBR0_ch01` read two independent ways gives
//! the same SMPL joint positions.
//!
//! 1. `smpl_motion/aistpp_gBR_sBM_cAll_d04_mBR0_ch01.npz` through
//!    [`aagc_data::formats::smpl_npz::read_smpl_npz`] on the SMPL neutral skeleton (axis-angle
//!    poses, pelvis = `smpl_trans / smpl_scaling + J0`).
//! 2. `smpl_motion/momask_template_aistpp_gBR_smpl_skeleton.bvh` (MoMask's conversion of the
//!    same take to BVH on the 22-joint SMPL-neutral skeleton) through
//!    [`aagc_data::formats::bvh::read_bvh`] and [`aagc_data::pipeline::retarget::retarget`] with
//!    the built-in map `momask_smpl_bvh`.
//!
//! The two paths share no reader code: one composes Rodrigues rotations of axis-angle vectors,
//! the other intrinsic ZYX Euler angles in degrees and a per-segment rest alignment.
//!
//! **Root translation.** The BVH root `OFFSET` is the SMPL pelvis rest joint `J0 = (−0.0018,
//! −0.2233, 0.0282)` and its position channels are the pelvis *world* position `trans_m + J0`
//! (frame 0: `(−0.159536, 1.582612, 0.030130)`, equal to the npz's `trans_m + J0` to 1e-6 m).
//! So the channels replace the root offset (they are not added to it), and SMPL's `trans` is
//! the pelvis position minus `J0`, not the pelvis position itself. Either other mapping puts
//! every joint 0.22 m off, far outside the tolerance.
//!
//! Joints 22 and 23 (`L_Hand`, `R_Hand`) are not in the BVH and are not compared.

use aagc_body::Skeleton;
use aagc_body::skeleton::{Body, JOINT_NAMES};
use aagc_data::formats::bvh;
use aagc_data::formats::smpl_npz::{NpzKind, read_smpl_npz};
use aagc_data::pipeline::jointmap;
use aagc_data::pipeline::retarget::{RetargetOptions, retarget};

/// Joint-position agreement. The BVH stores offsets with 6 decimals (the SMPL-neutral offsets
/// agree with `smpl_skeleton.json` to 6.4e-7 m, SOURCES.md) and angles with 6 decimals of a
/// degree (2e-8 rad), so the paths can differ by a few 1e-6 m; SOURCES.md reports 2e-6 m for an
/// independent check. 0.1 mm is far below any convention error.
const POS_TOL_M: f64 = 1e-4;
/// Frames of the take (SOURCES.md: 720 frames, 12 s).
const FRAMES: usize = 720;
/// The BVH's `Frame Time: 0.016667` as a rate.
const BVH_FPS: f64 = 1.0 / 0.016667;
/// Joints present in both: SMPL 0..22 (the BVH has no SMPL hand joints 22, 23).
const COMPARED_JOINTS: usize = 22;

#[test]
fn aistpp_npz_and_momask_bvh_give_the_same_joint_positions() {
    let Some(data) = aagc_tests::shared_data() else {
        return;
    };
    let dir = data.join("smpl_motion");
    let skeleton = Skeleton::smpl(Body::Neutral);

    let (from_npz, info) = read_smpl_npz(
        &dir.join("aistpp_gBR_sBM_cAll_d04_mBR0_ch01.npz"),
        &skeleton,
    )
    .expect("read the AIST++ npz");
    assert_eq!(info.kind, NpzKind::AistPlusPlus);
    assert_eq!((info.frames, info.fps), (FRAMES, 60.0));

    let src = bvh::read_bvh(&dir.join("momask_template_aistpp_gBR_smpl_skeleton.bvh"))
        .expect("read the MoMask BVH");
    assert_eq!(src.frames(), FRAMES);
    assert!((src.fps - BVH_FPS).abs() < 1e-9, "BVH fps {}", src.fps);
    let map = jointmap::builtin()
        .into_iter()
        .find(|m| m.name == "momask_smpl_bvh")
        .expect("built-in map momask_smpl_bvh");
    let opts = RetargetOptions {
        body: Body::Neutral,
        ..RetargetOptions::default()
    };
    let (from_bvh, report) = retarget(&src, &map, &opts).expect("retarget the MoMask BVH");
    println!(
        "retarget: up {:?}, unit {} m ({:?}), {} reference frames dropped",
        report.up, report.unit_m, report.unit_source, report.reference_frames_dropped
    );
    assert_eq!(from_bvh.frames(), FRAMES);
    assert_eq!(from_bvh.skeleton, skeleton);

    let a = from_npz.joint_positions();
    let b = from_bvh.joint_positions();
    let mut max_err = 0.0f64;
    let mut worst = (0, 0);
    let mut per_joint = [0.0f64; COMPARED_JOINTS];
    for t in 0..FRAMES {
        for j in 0..COMPARED_JOINTS {
            let e = (a[t][j] - b[t][j]).norm();
            per_joint[j] = per_joint[j].max(e);
            if e > max_err {
                max_err = e;
                worst = (t, j);
            }
        }
    }
    for (j, e) in per_joint.iter().enumerate() {
        println!("  {:<11} max {:.3e} m", JOINT_NAMES[j], e);
    }
    println!(
        "AIST++ npz vs MoMask BVH: max joint-position error {max_err:.3e} m \
         (frame {}, {}) over {FRAMES} frames x {COMPARED_JOINTS} joints",
        worst.0, JOINT_NAMES[worst.1]
    );
    assert!(
        max_err < POS_TOL_M,
        "max error {max_err} m at frame {} joint {}",
        worst.0,
        JOINT_NAMES[worst.1]
    );

    // The pelvis alone, frame 0, against the BVH file's own root position channels as printed
    // (first three values of the first MOTION line): `trans_m + J0`, not `trans_m`.
    let bvh_root_frame0 = aagc_body::Vec3::new(-0.159536, 1.582612, 0.030130);
    let e0 = (from_npz.pelvis[0] - bvh_root_frame0).amax();
    println!("pelvis frame 0 vs BVH root channels: {e0:.3e} m");
    assert!(e0 < POS_TOL_M);
}
