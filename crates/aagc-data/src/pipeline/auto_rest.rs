//! Rest alignments estimated from the motion (`"rest": "auto"` in a joint map), for rigs whose
//! zero-rotation pose is not a standing T-pose, so that the pose rule of
//! [`crate::pipeline::retarget`] (step 6) cannot be used: the Reallusion Character Creator rig
//! (every bone along its parent's local +Y in the zero pose) and the Bandai-Namco rig (the spine
//! along +X, the legs along ±X).
//!
//! # What is estimated
//! Inputs are the source's global rotations `G[t][k]` and world positions `p[t][k]` in SMPL axes
//! (rotations `C G Cᵀ`, positions `C p`, metres) over the frames kept. `A[j]` is the rotation
//! taking SMPL joint `j`'s rest frame into source joint `s(j)`'s frame, so that
//! `R_smpl[j](t) = G[t][s(j)] · A[j]` (as in the pose rule).
//! 1. **Torso, head, collars** (SMPL Pelvis, Spine1–3, Neck, Head, L/R_Collar): the chordal mean
//!    over *upright* frames of `G[t][s(j)]ᵀ H(t)`, where `H(t)` is the heading frame (columns
//!    left, up, front; left = the horizontal part of the R_Hip → L_Hip line of the mapped thigh
//!    joints, up = +Y). On average these segments then stand upright and face where the hips
//!    face. Upright frames: the head (or neck) joint within [`UPRIGHT_MAX_DEG`] of vertically
//!    above the pelvis joint; all frames when fewer than [`MIN_UPRIGHT_FRACTION`] are upright.
//! 2. **Hips, knees, shoulders, elbows**: Kabsch of two directions per segment, the bone (from
//!    the joint to the next mapped joint along the limb, mean over frames in the joint's frame)
//!    and the flexion axis of the knee or elbow observed in the motion ([`hinge_axis`]: the
//!    principal axis of the knee's / elbow's relative rotations, signed so that the median
//!    flexion is positive), matched to SMPL's bone direction and flexion axis (knees +X, left
//!    elbow −Y, right elbow +Y).
//! 3. **Ankles, wrists**: the bone to the mapped foot / hand joint (or the End Site) plus the
//!    knee's / elbow's flexion axis carried through the mean relative rotation; without a bone,
//!    the parent's alignment through the mean relative rotation.
//! 4. **The rest** (feet, hands): the parent's alignment through the mean relative rotation.
//!
//! Estimates of one clip vary with its motion (a clip without knee flexion has no knee axis), so
//! the built-in maps store alignments pooled over many clips ([`pool`]: medoid, then the chordal
//! mean of the clips within [`POOL_INLIER_DEG`] of it) in `rest_alignment_deg`, and the
//! estimate is only used for joints without a stored value.

use aagc_body::rotation::{geodesic_angle, kabsch, matrix_to_axis_angle, project_so3};
use aagc_body::skeleton::{NUM_JOINTS, PARENTS};
use aagc_body::{Mat3, Vec3};

/// A frame is upright when the head is within this angle of vertically above the pelvis.
pub const UPRIGHT_MAX_DEG: f64 = 25.0;
/// Fewest upright frames (fraction of all) for the torso to use only those.
pub const MIN_UPRIGHT_FRACTION: f64 = 0.1;
/// [`pool`]: clips within this angle of the medoid are averaged.
pub const POOL_INLIER_DEG: f64 = 15.0;
/// A vector shorter than this is treated as zero (metres, or unit vectors).
const MIN_LEN: f64 = 1e-9;

/// SMPL torso, head and collar joints, aligned by the mean heading frame (module doc, step 1).
const TORSO: [usize; 8] = [0, 3, 6, 9, 12, 15, 13, 14];
/// (upper, lower, end) SMPL joints of each limb: hips and shoulders with knees and elbows.
const LIMBS: [(usize, usize, usize); 4] = [(1, 4, 7), (2, 5, 8), (16, 18, 20), (17, 19, 21)];
/// (joint, parent, child) for the ankles and wrists.
const DISTAL: [(usize, usize, usize); 4] = [(7, 4, 10), (8, 5, 11), (20, 18, 22), (21, 19, 23)];

/// SMPL flexion axis (rest frame) of the hinge below SMPL joint `j`: knees +X (joints 1, 2, 4,
/// 5: hip and knee segments), left elbow −Y (16, 18), right elbow +Y (17, 19).
fn smpl_hinge(j: usize) -> Vec3 {
    match j {
        16 | 18 => -Vec3::y(),
        17 | 19 => Vec3::y(),
        _ => Vec3::x(),
    }
}

/// The result of [`estimate`].
#[derive(Clone, Debug, PartialEq)]
pub struct AutoRest {
    /// `A[j]` per SMPL joint (identity for unmapped joints, which copy their parent).
    pub alignment: [Mat3; NUM_JOINTS],
    /// Frames used for the torso (upright ones, or all).
    pub torso_frames: usize,
    /// Frames in the motion.
    pub frames: usize,
    /// Per limb hinge found: (SMPL joint of the hinge, median flexion °, fraction of the
    /// relative-rotation variance along the axis).
    pub hinges: Vec<(usize, f64, f64)>,
}

/// Signed angle from `a` to `b` about `axis` (degrees), both projected on the plane ⟂ `axis`.
fn signed_angle(a: Vec3, b: Vec3, axis: Vec3) -> f64 {
    let pa = a - axis * axis.dot(&a);
    let pb = b - axis * axis.dot(&b);
    pa.cross(&pb).dot(&axis).atan2(pa.dot(&pb)).to_degrees()
}

/// The flexion axis of the joint between source joints `p` (parent segment) and `c` (child
/// segment) over the frames of `g` (`[T][J]` global rotations): the principal axis of the logs
/// of the relative rotations `G_pᵀ G_c` about their chordal mean, in `p`'s frame and in `c`'s
/// frame, signed so that the child bone `dc` (in `c`'s frame) bends away from the parent bone
/// `dp` (in `p`'s frame) by a positive median angle. Also returns that median flexion (degrees)
/// and the fraction of the variance along the axis. `g` must not be empty.
pub fn hinge_axis(
    g: &[Vec<Mat3>],
    p: usize,
    c: usize,
    dp: Vec3,
    dc: Vec3,
) -> (Vec3, Vec3, f64, f64) {
    let rel: Vec<Mat3> = g.iter().map(|f| f[p].transpose() * f[c]).collect();
    let mean = project_so3(&rel.iter().sum::<Mat3>());
    let mut cov = Mat3::zeros();
    for r in &rel {
        let w = matrix_to_axis_angle(&(r * mean.transpose()));
        cov += w * w.transpose();
    }
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imax();
    let frac = eig.eigenvalues[k] / eig.eigenvalues.sum().max(1e-30);
    let mut hp: Vec3 = eig.eigenvectors.column(k).into();
    let mut angles: Vec<f64> = rel.iter().map(|r| signed_angle(dp, r * dc, hp)).collect();
    angles.sort_by(f64::total_cmp);
    let mut med = angles.get(angles.len() / 2).copied().unwrap_or(0.0);
    if med < 0.0 {
        hp = -hp;
        med = -med;
    }
    (hp, mean.transpose() * hp, med, frac)
}

/// Mean over frames of the position of joint `c` relative to joint `s`, in `s`'s frame.
fn local_dir(g: &[Vec<Mat3>], p: &[Vec<Vec3>], s: usize, c: usize) -> Vec3 {
    let sum: Vec3 = g
        .iter()
        .zip(p)
        .map(|(gt, pt)| gt[s].transpose() * (pt[c] - pt[s]))
        .sum();
    sum / g.len().max(1) as f64
}

/// Chordal mean of the relative rotations `G_jᵀ G_parent` (maps the parent's frame into `j`'s).
fn mean_relative(g: &[Vec<Mat3>], j: usize, parent: usize) -> Mat3 {
    project_so3(&g.iter().map(|f| f[j].transpose() * f[parent]).sum::<Mat3>())
}

/// Estimates the rest alignment of every mapped SMPL joint from the motion (module doc).
///
/// # Shapes
/// `g: [T][J]` source global rotations and `p: [T][J]` source world positions, both in SMPL
/// axes (metres), `T ≥ 1`; `idx[j]`: the source joint of SMPL joint `j`; `end_sites: [J]`
/// End Site offsets in SMPL axes (only their directions are used); `smpl_rest`: SMPL rest joint
/// positions (metres).
pub fn estimate(
    g: &[Vec<Mat3>],
    p: &[Vec<Vec3>],
    idx: &[Option<usize>; NUM_JOINTS],
    end_sites: &[Option<Vec3>],
    smpl_rest: &[Vec3; NUM_JOINTS],
) -> AutoRest {
    let n = g.len();
    let s = |j: usize| idx[j];
    let upright: Vec<usize> = match (s(0), s(15).or(s(12))) {
        (Some(pe), Some(h)) => (0..n)
            .filter(|&t| {
                (p[t][h] - p[t][pe])
                    .try_normalize(MIN_LEN)
                    .is_some_and(|d| d.y > UPRIGHT_MAX_DEG.to_radians().cos())
            })
            .collect(),
        _ => Vec::new(),
    };
    let frames: Vec<usize> =
        if !upright.is_empty() && upright.len() as f64 >= MIN_UPRIGHT_FRACTION * n as f64 {
            upright
        } else {
            (0..n).collect()
        };
    // Heading frames H(t): columns left, up, front.
    let heading = |t: usize| -> Mat3 {
        let left = match (s(1), s(2)) {
            (Some(l), Some(r)) => p[t][l] - p[t][r],
            _ => Vec3::x(),
        };
        let left = Vec3::new(left.x, 0.0, left.z)
            .try_normalize(MIN_LEN)
            .unwrap_or_else(Vec3::x);
        Mat3::from_columns(&[left, Vec3::y(), left.cross(&Vec3::y())])
    };
    let mut a = [Mat3::identity(); NUM_JOINTS];
    let mut done = [false; NUM_JOINTS];
    for j in TORSO {
        if let Some(sj) = s(j) {
            a[j] = project_so3(
                &frames
                    .iter()
                    .map(|&t| g[t][sj].transpose() * heading(t))
                    .sum::<Mat3>(),
            );
            done[j] = true;
        }
    }
    let mut hinges = Vec::new();
    for (up_j, lo_j, end_j) in LIMBS {
        let (Some(su), Some(sl)) = (s(up_j), s(lo_j)) else {
            continue;
        };
        let hinge_smpl = smpl_hinge(up_j);
        let du_src = local_dir(g, p, su, sl);
        let du_smpl = smpl_rest[lo_j] - smpl_rest[up_j];
        let (dl_src, dl_smpl) = match s(end_j) {
            Some(se) => (local_dir(g, p, sl, se), smpl_rest[end_j] - smpl_rest[lo_j]),
            None => (du_src, du_smpl),
        };
        let (Some(du_src), Some(dl_src)) =
            (du_src.try_normalize(MIN_LEN), dl_src.try_normalize(MIN_LEN))
        else {
            continue;
        };
        let (hp, hc, med, frac) = hinge_axis(g, su, sl, du_src, dl_src);
        hinges.push((lo_j, med, frac));
        let w = [1.0, 1.0];
        a[up_j] = kabsch(&[du_smpl.normalize(), hinge_smpl], &[du_src, hp], &w);
        a[lo_j] = kabsch(&[dl_smpl.normalize(), hinge_smpl], &[dl_src, hc], &w);
        done[up_j] = true;
        done[lo_j] = true;
    }
    for (j, parent, child) in DISTAL {
        let (Some(sj), Some(sp)) = (s(j), s(parent)) else {
            continue;
        };
        let rel = mean_relative(g, sj, sp);
        let h_smpl = smpl_hinge(parent);
        let h_src = rel * a[parent] * h_smpl;
        let bone = match s(child) {
            Some(sc) if sc != sj => Some(local_dir(g, p, sj, sc)),
            _ => end_sites.get(sj).copied().flatten(),
        }
        .and_then(|b| b.try_normalize(MIN_LEN));
        a[j] = match bone {
            Some(b) => kabsch(
                &[(smpl_rest[child] - smpl_rest[j]).normalize(), h_smpl],
                &[b, h_src],
                &[1.0, 1.0],
            ),
            None => rel * a[parent],
        };
        done[j] = true;
    }
    for j in 0..NUM_JOINTS {
        let (false, Some(sj), Some(pj)) = (done[j], s(j), PARENTS[j]) else {
            continue;
        };
        a[j] = match s(pj) {
            Some(sp) => mean_relative(g, sj, sp) * a[pj],
            None => a[pj],
        };
    }
    AutoRest {
        alignment: a,
        torso_frames: frames.len(),
        frames: n,
        hinges,
    }
}

/// Pools per-clip alignments of one joint: the medoid (the clip whose summed angle to the
/// others, each capped at 3 × `inlier_deg`, is least), then the chordal mean of the clips within
/// `inlier_deg` of it. Returns the pooled rotation and the fraction of clips averaged
/// (identity and 0 for no clips).
pub fn pool(rs: &[Mat3], inlier_deg: f64) -> (Mat3, f64) {
    let d = |a: &Mat3, b: &Mat3| geodesic_angle(a, b).to_degrees();
    let cost = |a: &Mat3| -> f64 { rs.iter().map(|r| d(a, r).min(3.0 * inlier_deg)).sum() };
    let Some(medoid) = rs.iter().min_by(|a, b| cost(a).total_cmp(&cost(b))) else {
        return (Mat3::identity(), 0.0);
    };
    let inliers: Vec<&Mat3> = rs.iter().filter(|r| d(r, medoid) < inlier_deg).collect();
    let sum: Mat3 = inliers.iter().copied().sum();
    (project_so3(&sum), inliers.len() as f64 / rs.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::axis_angle_to_matrix;
    use aagc_body::skeleton::children;
    use aagc_body::{Body, Skeleton, fk};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Alignments recovered from a synthetic rig agree with the truth to this (the estimate is
    /// exact up to the rounding of the means and Kabsch fits).
    const RECOVER_TOL_DEG: f64 = 1e-6;

    /// A rig built from SMPL whose joint frames are turned by known constant rotations `A[j]ᵀ`:
    /// the source global of SMPL joint `j` is `R_smpl[j] A[j]ᵀ`, so `A` is the exact answer.
    /// The SMPL motion walks in place: flexing knees and elbows, a turning, upright body.
    #[test]
    fn a_rig_with_turned_joint_frames_is_recovered() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let truth: [Mat3; NUM_JOINTS] = std::array::from_fn(|_| {
            let v = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            axis_angle_to_matrix(v * 2.0)
        });
        let skel = Skeleton::smpl(Body::Neutral);
        let frames = 120;
        let mut g = Vec::new();
        let mut p = Vec::new();
        for t in 0..frames {
            let ph = t as f64 * 0.15;
            let mut local = fk::identity_pose();
            local[0] = axis_angle_to_matrix(Vec3::y() * (0.5 * ph.sin()));
            for (j, axis, amp) in [
                (4, Vec3::x(), 0.9),
                (5, Vec3::x(), 0.7),
                (18, -Vec3::y(), 1.1),
                (19, Vec3::y(), 0.8),
            ] {
                local[j] = axis_angle_to_matrix(axis * (amp * (0.6 + 0.4 * (ph + j as f64).sin())));
            }
            for (j, w) in [
                (1, 0.3),
                (2, -0.3),
                (16, 0.4),
                (17, -0.4),
                (7, 0.2),
                (20, 0.3),
            ] {
                local[j] =
                    axis_angle_to_matrix(Vec3::new(w * ph.cos(), 0.1 * w, 0.2 * w * ph.sin()));
            }
            for j in [3, 6, 9, 12, 15, 13, 14] {
                local[j] = axis_angle_to_matrix(Vec3::new(0.05 * ph.sin(), 0.1 * ph.cos(), 0.0));
            }
            let glob = fk::local_to_global(&local);
            let pos = fk::joint_positions(&glob, Vec3::new(0.0, 0.9, 0.0), &skel);
            g.push(
                (0..NUM_JOINTS)
                    .map(|j| glob[j] * truth[j].transpose())
                    .collect(),
            );
            p.push(pos.to_vec());
        }
        let idx: [Option<usize>; NUM_JOINTS] = std::array::from_fn(Some);
        // End sites of the leaves along SMPL's own directions, in the turned frames.
        let ends: Vec<Option<Vec3>> = (0..NUM_JOINTS)
            .map(|j| (children(j).count() == 0).then(|| truth[j].transpose() * Vec3::y() * 0.05))
            .collect();
        let est = estimate(&g, &p, &idx, &ends, &skel.rest_joints);
        assert_eq!(est.frames, frames);
        assert_eq!(est.torso_frames, frames);
        // Torso: the mean heading frame of an upright body whose torso sways symmetrically is
        // SMPL's rest frame only on average, so check the limbs exactly and the torso loosely.
        for j in [1, 2, 4, 5, 16, 17, 18, 19] {
            let e = geodesic_angle(&est.alignment[j], &truth[j]).to_degrees();
            assert!(e < RECOVER_TOL_DEG, "joint {j}: {e}°");
        }
        for j in TORSO {
            let e = geodesic_angle(&est.alignment[j], &truth[j]).to_degrees();
            assert!(e < 10.0, "torso joint {j}: {e}°");
        }
    }

    #[test]
    fn pooling_ignores_outlying_clips() {
        let base = axis_angle_to_matrix(Vec3::new(0.3, -1.0, 0.2));
        let near: Vec<Mat3> = [-2.0, -1.0, 1.0, 2.0]
            .iter()
            .map(|d: &f64| base * axis_angle_to_matrix(Vec3::z() * d.to_radians()))
            .collect();
        let mut all = near.clone();
        all.push(base * axis_angle_to_matrix(Vec3::x() * 1.5));
        all.push(base * axis_angle_to_matrix(Vec3::y() * 2.5));
        let (m, frac) = pool(&all, POOL_INLIER_DEG);
        assert!((frac - 4.0 / 6.0).abs() < 1e-12, "{frac}");
        assert!(geodesic_angle(&m, &base).to_degrees() < 1e-9);
        assert_eq!(pool(&[], POOL_INLIER_DEG), (Mat3::identity(), 0.0));
    }
}
