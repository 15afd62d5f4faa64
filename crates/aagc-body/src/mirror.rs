//! Contralateral mirroring (CDA): reflect x with `M = diag(−1, 1, 1)` (`R → M R M`, `a → M a`,
//! `p → M p`) and swap left and right joints, nodes and sensors.
//!
//! A mirrored [`Motion`] carries the mirrored skeleton ([`Skeleton::mirrored`]), so positions,
//! sensor positions and accelerations of the mirrored motion are exactly the mirrored
//! quantities of the original, although the SMPL mean shapes are slightly asymmetric.
//!
//! [`Skeleton::mirrored`]: crate::skeleton::Skeleton::mirrored

use crate::graph::{MIRROR_NODES, NUM_NODES};
use crate::imu::Imu;
use crate::motion::Motion;
use crate::normalize::{INPUT_FEATURES, OUTPUT_FEATURES};
use crate::sensors::MIRROR_SENSORS;
use crate::skeleton::MIRROR_JOINTS;
use crate::{Mat3, Vec3};

/// Signs of `M = diag(−1, 1, 1)`.
const S: [f32; 3] = [-1.0, 1.0, 1.0];

/// `M R M`: the mirror image of a rotation (a proper rotation again).
pub fn mirror_rotation(r: &Mat3) -> Mat3 {
    Mat3::from_fn(|i, j| f64::from(S[i] * S[j]) * r[(i, j)])
}

/// `M v`: the mirror image of a position, velocity or acceleration.
pub fn mirror_vector(v: &Vec3) -> Vec3 {
    Vec3::new(-v.x, v.y, v.z)
}

/// The contralateral motion (and skeleton).
pub fn mirror_motion(m: &Motion) -> Motion {
    Motion {
        fps: m.fps,
        skeleton: m.skeleton.mirrored(),
        pelvis: m.pelvis.iter().map(mirror_vector).collect(),
        global: m
            .global
            .iter()
            .map(|g| std::array::from_fn(|j| mirror_rotation(&g[MIRROR_JOINTS[j]])))
            .collect(),
    }
}

/// The contralateral IMU data: sensors swapped, orientations and accelerations reflected.
pub fn mirror_imu(imu: &Imu) -> Imu {
    Imu {
        fps: imu.fps,
        ori: imu
            .ori
            .iter()
            .map(|o| std::array::from_fn(|k| mirror_rotation(&o[MIRROR_SENSORS[k]])))
            .collect(),
        acc: imu
            .acc
            .iter()
            .map(|a| std::array::from_fn(|k| mirror_vector(&a[MIRROR_SENSORS[k]])))
            .collect(),
    }
}

/// Mirrors flat node tensors `[T, 15, F]` whose per-node features start with a row-major 3×3
/// rotation and, when `F = 12`, continue with a 3-vector.
fn mirror_nodes(v: &[f32], features: usize) -> Vec<f32> {
    assert_eq!(
        v.len() % (NUM_NODES * features),
        0,
        "tensor is [T, 15, {features}]"
    );
    let mut out = vec![0f32; v.len()];
    for (src, dst) in v
        .chunks_exact(NUM_NODES * features)
        .zip(out.chunks_exact_mut(NUM_NODES * features))
    {
        for n in 0..NUM_NODES {
            let from = &src[MIRROR_NODES[n] * features..(MIRROR_NODES[n] + 1) * features];
            let to = &mut dst[n * features..(n + 1) * features];
            for i in 0..3 {
                for j in 0..3 {
                    to[3 * i + j] = S[i] * S[j] * from[3 * i + j];
                }
            }
            for i in 9..features {
                to[i] = S[i - 9] * from[i];
            }
        }
    }
    out
}

/// Mirrors a network input `X[T, 15, 12]` (flat): identical to normalising the mirrored IMUs,
/// because `M R_pᵀ M · M R_k M = M (R_pᵀ R_k) M` and likewise for accelerations.
pub fn mirror_input(x: &[f32]) -> Vec<f32> {
    mirror_nodes(x, INPUT_FEATURES)
}

/// Mirrors a network target `Y[T, 15, 9]` (flat).
pub fn mirror_target(y: &[f32]) -> Vec<f32> {
    mirror_nodes(y, OUTPUT_FEATURES)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imu::{DEFAULT_SMOOTHING, synthesize};
    use crate::normalize::{network_input, network_target};
    use crate::testutil::random_motion;
    use crate::{Body, Skeleton};
    use proptest::prelude::*;

    const EXACT: f64 = 1e-9;
    /// Accelerations are differences scaled by fps²/n², so their rounding is larger, m/s².
    const ACC_TOL: f64 = 1e-6;

    fn body() -> impl Strategy<Value = Body> {
        prop::sample::select(Body::ALL.to_vec())
    }

    proptest! {
        /// Acceptance: mirroring twice is the identity (motion, IMUs, X, Y).
        #[test]
        fn mirroring_twice_is_the_identity(seed in any::<u64>(), b in body()) {
            let m = random_motion(seed, 12, Skeleton::smpl(b));
            let mm = mirror_motion(&mirror_motion(&m));
            prop_assert_eq!(&mm.skeleton, &m.skeleton);
            for (a, b) in mm.global.iter().flatten().zip(m.global.iter().flatten()) {
                prop_assert!((a - b).amax() < EXACT);
            }
            let imu = synthesize(&m, DEFAULT_SMOOTHING);
            let ii = mirror_imu(&mirror_imu(&imu));
            prop_assert_eq!(&ii, &imu);
            let x = network_input(&imu);
            prop_assert_eq!(mirror_input(&mirror_input(&x)), x);
            let y = network_target(&m);
            prop_assert_eq!(mirror_target(&mirror_target(&y)), y);
        }

        /// Acceptance: the virtual IMUs of the mirrored motion equal the mirrored virtual IMUs,
        /// and so do the network tensors.
        #[test]
        fn imus_of_the_mirror_are_the_mirrored_imus(seed in any::<u64>(), b in body(), n in 1usize..5) {
            let m = random_motion(seed, 40, Skeleton::smpl(b));
            let a = synthesize(&mirror_motion(&m), n);
            let b = mirror_imu(&synthesize(&m, n));
            for (ra, rb) in a.ori.iter().flatten().zip(b.ori.iter().flatten()) {
                prop_assert!((ra - rb).amax() < EXACT);
            }
            for (va, vb) in a.acc.iter().flatten().zip(b.acc.iter().flatten()) {
                prop_assert!((va - vb).amax() < ACC_TOL, "{va} vs {vb}");
            }
            let xa = network_input(&a);
            let xb = mirror_input(&network_input(&synthesize(&m, n)));
            for (p, q) in xa.iter().zip(&xb) {
                prop_assert!((p - q).abs() < 1e-4 * (1.0 + q.abs()));
            }
            let ya = network_target(&mirror_motion(&m));
            let yb = mirror_target(&network_target(&m));
            for (p, q) in ya.iter().zip(&yb) {
                prop_assert!((p - q).abs() < 1e-6);
            }
        }

        /// Positions of the mirrored motion are the mirrored, swapped positions.
        #[test]
        fn positions_mirror_exactly(seed in any::<u64>()) {
            let m = random_motion(seed, 5, Skeleton::smpl(Body::Female));
            let pm = mirror_motion(&m).joint_positions();
            for (t, p) in m.joint_positions().iter().enumerate() {
                for j in 0..24 {
                    prop_assert!((pm[t][MIRROR_JOINTS[j]] - mirror_vector(&p[j])).amax() < EXACT);
                }
            }
        }
    }
}
