//! Rotation representations and SO(3) helpers.
//!
//! All functions take and return rotation matrices acting on column vectors. Quaternions are
//! **wxyz**. Axis-angle vectors are `axis * angle` in radians. The 6D representation is the first
//! two **columns** of the matrix (Zhou et al. 2019), laid out `[r00, r10, r20, r01, r11, r21]`.

use crate::{Mat3, Vec3};
use nalgebra::{Rotation3, Unit, UnitQuaternion};

/// A coordinate axis, used by Euler-angle channel orders (BVH, ASF/AMC).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The x axis.
    X,
    /// The y axis.
    Y,
    /// The z axis.
    Z,
}

impl Axis {
    /// The unit vector of this axis.
    pub fn unit(self) -> Vec3 {
        match self {
            Axis::X => Vec3::x(),
            Axis::Y => Vec3::y(),
            Axis::Z => Vec3::z(),
        }
    }
}

/// Rotation by `angle` radians about one coordinate axis.
pub fn axis_rotation(axis: Axis, angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    match axis {
        Axis::X => Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        Axis::Y => Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        Axis::Z => Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
    }
}

/// Euler angles composed in the listed order: `R = R_{a0}(θ0) · R_{a1}(θ1) · …`.
///
/// This is the BVH convention (channels listed left to right are applied as intrinsic rotations,
/// the first listed outermost). For ASF/AMC "static xyz" order (`R = Rz Ry Rx` for dofs listed
/// `rx ry rz`), pass the axes reversed. Angles in radians. Panics if the lengths differ.
pub fn euler_to_matrix(axes: &[Axis], angles: &[f64]) -> Mat3 {
    assert_eq!(axes.len(), angles.len(), "one angle per Euler axis");
    axes.iter()
        .zip(angles)
        .fold(Mat3::identity(), |r, (&a, &t)| r * axis_rotation(a, t))
}

/// Axis-angle (`axis * angle`, radians) to a rotation matrix (Rodrigues).
pub fn axis_angle_to_matrix(aa: Vec3) -> Mat3 {
    Rotation3::new(aa).into_inner()
}

/// Rotation matrix to axis-angle (`axis * angle`, angle in `[0, π]`). The input is projected to
/// SO(3) first, so slightly non-orthonormal matrices are accepted. Computed through the unit
/// quaternion (`2 atan2(|v|, w)`), which stays finite at the identity: `Rotation3::scaled_axis`
/// takes the arccos of an unclamped trace and gave NaN for about half of the products `R Rᵀ`.
pub fn matrix_to_axis_angle(r: &Mat3) -> Vec3 {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(project_so3(r)))
        .scaled_axis()
}

/// A **wxyz** quaternion (any non-zero norm; it is normalised) to a rotation matrix.
pub fn quat_wxyz_to_matrix(q: [f64; 4]) -> Mat3 {
    let uq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    uq.to_rotation_matrix().into_inner()
}

/// A rotation matrix to a unit **wxyz** quaternion with `w >= 0`.
pub fn matrix_to_quat_wxyz(r: &Mat3) -> [f64; 4] {
    let uq =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(project_so3(r)));
    let q = uq.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.w, s * q.i, s * q.j, s * q.k]
}

/// The 6D representation: the first two columns, `[r00, r10, r20, r01, r11, r21]`.
pub fn matrix_to_r6d(r: &Mat3) -> [f64; 6] {
    [
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
    ]
}

/// The 6D representation back to a rotation by Gram–Schmidt (Zhou et al. 2019). Degenerate
/// input (parallel or zero columns) returns the identity.
pub fn r6d_to_matrix(v: [f64; 6]) -> Mat3 {
    let a = Vec3::new(v[0], v[1], v[2]);
    let b = Vec3::new(v[3], v[4], v[5]);
    let Some(x) = a.try_normalize(1e-12) else {
        return Mat3::identity();
    };
    let Some(y) = (b - x * x.dot(&b)).try_normalize(1e-12) else {
        return Mat3::identity();
    };
    let z = x.cross(&y);
    Mat3::from_columns(&[x, y, z])
}

/// The nearest rotation to `m` in the Frobenius norm: `U diag(1, 1, det(U Vᵀ)) Vᵀ` from the SVD
/// `m = U Σ Vᵀ`. Used to turn the network's 3×3 outputs into rotations.
pub fn project_so3(m: &Mat3) -> Mat3 {
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Mat3::identity();
    };
    let d = (u * v_t).determinant();
    let s = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, d.signum()));
    u * s * v_t
}

/// The geodesic angle between two rotations, `‖log(aᵀ b)‖`, in radians, in `[0, π]`.
///
/// Computed from the trace with clamping, which is exact for proper rotations; inputs are not
/// projected (project network outputs with [`project_so3`] first).
pub fn geodesic_angle(a: &Mat3, b: &Mat3) -> f64 {
    let r = a.transpose() * b;
    let c = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    // acos loses precision near 0; use atan2 of the skew part's norm for accuracy there.
    let s = Vec3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    )
    .norm()
        * 0.5;
    s.atan2(c)
}

/// Spherical linear interpolation from `a` (at `t = 0`) to `b` (at `t = 1`) along the shorter arc.
pub fn slerp(a: &Mat3, b: &Mat3, t: f64) -> Mat3 {
    let qa = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*a));
    let mut qb = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*b));
    if qa.coords.dot(&qb.coords) < 0.0 {
        qb = UnitQuaternion::new_unchecked(-qb.into_inner());
    }
    let q = qa
        .try_slerp(&qb, t, 1e-12)
        .unwrap_or_else(|| qa.nlerp(&qb, t));
    // Renormalise: slerp's sin-weighted sum drifts off unit length by ~1e-8 for close inputs.
    UnitQuaternion::new_normalize(q.into_inner())
        .to_rotation_matrix()
        .into_inner()
}

/// The smallest rotation taking direction `from` to direction `to` (neither needs unit length).
/// Antiparallel input picks an arbitrary perpendicular axis; a zero vector gives the identity.
pub fn rotation_between(from: &Vec3, to: &Vec3) -> Mat3 {
    let (Some(f), Some(t)) = (from.try_normalize(1e-12), to.try_normalize(1e-12)) else {
        return Mat3::identity();
    };
    // atan2 of |f × t| and f · t stays finite and accurate for nearly parallel directions,
    // where an acos of the rounded dot product would not.
    let cross = f.cross(&t);
    let angle = cross.norm().atan2(f.dot(&t));
    match cross.try_normalize(1e-15) {
        Some(axis) => axis_angle_to_matrix(axis * angle),
        None if angle < 1.0 => Mat3::identity(),
        None => {
            // Antiparallel: rotate by π about any axis perpendicular to `f`.
            let helper = if f.x.abs() < 0.9 {
                Vec3::x()
            } else {
                Vec3::y()
            };
            let axis = Unit::new_normalize(f.cross(&helper));
            Rotation3::from_axis_angle(&axis, std::f64::consts::PI).into_inner()
        }
    }
}

/// The rotation `R` minimising `Σ w_i ‖R a_i − b_i‖²` (Kabsch / orthogonal Procrustes). With a
/// single pair, or pairs that are all parallel, it falls back to [`rotation_between`] of the
/// weighted first pair.
pub fn kabsch(a: &[Vec3], b: &[Vec3], w: &[f64]) -> Mat3 {
    assert!(
        a.len() == b.len() && a.len() == w.len(),
        "kabsch: one weight per pair"
    );
    let mut h = Mat3::zeros();
    for ((ai, bi), wi) in a.iter().zip(b).zip(w) {
        h += *wi * bi * ai.transpose();
    }
    let svd = h.svd(true, true);
    let rank = svd
        .singular_values
        .iter()
        .filter(|s| **s > 1e-9 * svd.singular_values.max().max(1e-300))
        .count();
    if rank < 2 {
        return match a.first().zip(b.first()) {
            Some((a0, b0)) => rotation_between(a0, b0),
            None => Mat3::identity(),
        };
    }
    project_so3(&h)
}

/// `true` when `r` is orthonormal with determinant +1 within `tol` (max abs entry of `RᵀR − I`).
pub fn is_rotation(r: &Mat3, tol: f64) -> bool {
    let e = r.transpose() * r - Mat3::identity();
    e.amax() <= tol && (r.determinant() - 1.0).abs() <= 3.0 * tol
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const TOL: f64 = 1e-10;

    fn arb_rotation() -> impl Strategy<Value = Mat3> {
        (prop::array::uniform3(-1.0f64..1.0), 0.0f64..3.1).prop_map(|(a, ang)| {
            let v = Vec3::from(a);
            let v = v.try_normalize(1e-6).unwrap_or(Vec3::x());
            axis_angle_to_matrix(v * ang)
        })
    }

    proptest! {
        #[test]
        fn quaternion_round_trip(r in arb_rotation()) {
            let q = matrix_to_quat_wxyz(&r);
            prop_assert!((quat_wxyz_to_matrix(q) - r).amax() < TOL);
        }

        #[test]
        fn axis_angle_round_trip(r in arb_rotation()) {
            prop_assert!((axis_angle_to_matrix(matrix_to_axis_angle(&r)) - r).amax() < 1e-9);
        }

        #[test]
        fn r6d_round_trip(r in arb_rotation()) {
            prop_assert!((r6d_to_matrix(matrix_to_r6d(&r)) - r).amax() < TOL);
        }

        #[test]
        fn projection_is_identity_on_rotations_and_lands_in_so3(r in arb_rotation(), noise in prop::array::uniform9(-0.1f64..0.1)) {
            prop_assert!((project_so3(&r) - r).amax() < 1e-9);
            let m = r + Mat3::from_row_slice(&noise);
            prop_assert!(is_rotation(&project_so3(&m), 1e-9));
        }

        #[test]
        fn geodesic_angle_of_axis_angle(r in arb_rotation(), ang in 0.0f64..3.1) {
            let d = axis_angle_to_matrix(Vec3::new(0.3, -0.5, 0.8).normalize() * ang);
            prop_assert!((geodesic_angle(&r, &(r * d)) - ang).abs() < 1e-9);
        }

        /// Regression: slerp of nearby rotations was up to 7.4e-9 off orthonormal.
        #[test]
        fn slerp_stays_orthonormal(a in arb_rotation(), d in prop::array::uniform3(-1e-3f64..1e-3), t in 0.0f64..1.0) {
            let b = a * axis_angle_to_matrix(Vec3::from(d));
            prop_assert!(is_rotation(&slerp(&a, &b, t), 1e-12));
        }

        #[test]
        fn slerp_halfway_halves_the_angle(a in arb_rotation(), b in arb_rotation()) {
            let m = slerp(&a, &b, 0.5);
            let full = geodesic_angle(&a, &b);
            prop_assert!((geodesic_angle(&a, &m) - full / 2.0).abs() < 1e-8);
            prop_assert!((geodesic_angle(&m, &b) - full / 2.0).abs() < 1e-8);
        }

        #[test]
        fn kabsch_recovers_a_rotation(r in arb_rotation()) {
            let a = [Vec3::x(), Vec3::new(0.0, 2.0, 0.5), Vec3::new(-1.0, 0.2, 0.3)];
            let b: Vec<Vec3> = a.iter().map(|v| r * v).collect();
            prop_assert!((kabsch(&a, &b, &[1.0, 1.0, 1.0]) - r).amax() < 1e-9);
        }
    }

    #[test]
    fn euler_order_is_left_to_right() {
        let (a, b) = (0.3, -0.7);
        let r = euler_to_matrix(&[Axis::Z, Axis::X], &[a, b]);
        assert!((r - axis_rotation(Axis::Z, a) * axis_rotation(Axis::X, b)).amax() < TOL);
    }

    /// Regression: nearly parallel directions whose rounded dot product exceeds 1 gave NaN.
    #[test]
    fn rotation_between_nearly_parallel_is_finite() {
        let a = Vec3::new(
            -0.990106584178824,
            -0.07157411090876516,
            -0.12069009326933693,
        );
        let b = Vec3::new(
            -0.9901065841788239,
            -0.07157411090876524,
            -0.12069009326933715,
        );
        let r = rotation_between(&a, &b);
        assert!(is_rotation(&r, 1e-12));
        assert!((r * a.normalize() - b.normalize()).norm() < 1e-12);
    }

    proptest! {
        #[test]
        fn rotation_between_maps_from_onto_to(a in prop::array::uniform3(-1.0f64..1.0), b in prop::array::uniform3(-1.0f64..1.0)) {
            let (a, b) = (Vec3::from(a), Vec3::from(b));
            prop_assume!(a.norm() > 1e-3 && b.norm() > 1e-3);
            let r = rotation_between(&a, &b);
            prop_assert!(is_rotation(&r, 1e-9));
            prop_assert!((r * a.normalize() - b.normalize()).norm() < 1e-9);
        }
    }

    #[test]
    fn rotation_between_handles_antiparallel() {
        let r = rotation_between(&Vec3::x(), &-Vec3::x());
        assert!((r * Vec3::x() + Vec3::x()).norm() < 1e-12);
        assert!(is_rotation(&r, 1e-12));
    }

    #[test]
    fn geodesic_angle_is_accurate_near_zero() {
        let d = axis_rotation(Axis::Y, 1e-7);
        assert!((geodesic_angle(&Mat3::identity(), &d) - 1e-7).abs() < 1e-15);
    }

    /// Regression: `R Rᵀ` (the identity up to rounding) gave NaN through `Rotation3::scaled_axis`.
    #[test]
    fn axis_angle_of_near_identity_and_half_turns_is_finite() {
        const AA_TOL: f64 = 1e-9;
        let mut worst: f64 = 0.0;
        for i in 0..1000 {
            let aa = Vec3::new((i as f64 * 0.37).sin(), (i as f64 * 1.3).cos(), 0.5) * 2.9;
            let r = axis_angle_to_matrix(aa);
            let v = matrix_to_axis_angle(&(r * r.transpose()));
            assert!(v.iter().all(|x| x.is_finite()), "NaN at {i}");
            worst = worst.max(v.norm());
            let back = matrix_to_axis_angle(&r);
            assert!(
                geodesic_angle(&axis_angle_to_matrix(back), &r) < AA_TOL,
                "{i}"
            );
        }
        assert!(worst < AA_TOL, "{worst}");
        let half = axis_angle_to_matrix(Vec3::new(0.0, std::f64::consts::PI, 0.0));
        assert!((matrix_to_axis_angle(&half).norm() - std::f64::consts::PI).abs() < 1e-6);
    }
}
