//! Forward kinematics on the SMPL tree: local ↔ global rotations and joint positions.
//!
//! A *local* rotation is relative to the parent joint's frame; a *global* rotation maps the
//! joint's rest frame to the world: `G[j] = G[parent(j)] · L[j]`, `G[0] = L[0]`.

use crate::skeleton::{NUM_JOINTS, PARENTS, Skeleton};
use crate::{Mat3, Vec3};

/// One frame of 24 joint rotations (local or global, as the function says).
pub type Pose = [Mat3; NUM_JOINTS];

/// The identity pose (the rest T-pose).
pub fn identity_pose() -> Pose {
    [Mat3::identity(); NUM_JOINTS]
}

/// Local rotations to global rotations.
pub fn local_to_global(local: &Pose) -> Pose {
    let mut g = *local;
    for j in 1..NUM_JOINTS {
        let p = PARENTS[j].expect("non-root joints have parents");
        g[j] = g[p] * local[j];
    }
    g
}

/// Global rotations to local rotations: `L[j] = G[parent]ᵀ · G[j]`.
pub fn global_to_local(global: &Pose) -> Pose {
    let mut l = *global;
    for j in 1..NUM_JOINTS {
        let p = PARENTS[j].expect("non-root joints have parents");
        l[j] = global[p].transpose() * global[j];
    }
    l
}

/// Joint positions (world, metres) from global rotations and the pelvis position:
/// `p[j] = p[parent] + G[parent] · offset[j]`.
pub fn joint_positions(global: &Pose, pelvis: Vec3, skeleton: &Skeleton) -> [Vec3; NUM_JOINTS] {
    joint_positions_with_offsets(global, pelvis, &skeleton.offsets())
}

/// As [`joint_positions`] with precomputed parent-relative offsets ([`Skeleton::offsets`]).
pub fn joint_positions_with_offsets(
    global: &Pose,
    pelvis: Vec3,
    offsets: &[Vec3; NUM_JOINTS],
) -> [Vec3; NUM_JOINTS] {
    let mut p = [pelvis; NUM_JOINTS];
    for j in 1..NUM_JOINTS {
        let q = PARENTS[j].expect("non-root joints have parents");
        p[j] = p[q] + global[q] * offsets[j];
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::axis_angle_to_matrix;
    use proptest::prelude::*;

    fn arb_pose() -> impl Strategy<Value = Pose> {
        prop::collection::vec(prop::array::uniform3(-2.0f64..2.0), NUM_JOINTS)
            .prop_map(|v| std::array::from_fn(|j| axis_angle_to_matrix(Vec3::from(v[j]))))
    }

    proptest! {
        /// Acceptance: local → global → local is the identity.
        #[test]
        fn local_global_local_round_trip(local in arb_pose()) {
            let back = global_to_local(&local_to_global(&local));
            for j in 0..NUM_JOINTS {
                prop_assert!((back[j] - local[j]).amax() < 1e-12);
            }
        }

        #[test]
        fn global_local_global_round_trip(global in arb_pose()) {
            let back = local_to_global(&global_to_local(&global));
            for j in 0..NUM_JOINTS {
                prop_assert!((back[j] - global[j]).amax() < 1e-12);
            }
        }

        /// Bone lengths are preserved by any pose.
        #[test]
        fn fk_preserves_bone_lengths(global in arb_pose()) {
            let s = Skeleton::default();
            let p = joint_positions(&global, Vec3::new(0.1, 0.9, -0.3), &s);
            let off = s.offsets();
            for j in 1..NUM_JOINTS {
                let q = PARENTS[j].unwrap();
                prop_assert!(((p[j] - p[q]).norm() - off[j].norm()).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn rest_pose_reproduces_rest_joints() {
        let s = Skeleton::default();
        let p = joint_positions(&identity_pose(), s.rest_joints[0], &s);
        for j in 0..NUM_JOINTS {
            assert!((p[j] - s.rest_joints[j]).norm() < 1e-12);
        }
    }
}
