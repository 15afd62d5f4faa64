//! The 15-node graph of AAGC-LSTM and its joint sets.
//!
//! Nodes are SMPL joints `[1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19]` in this order
//! (node 0 = L_Hip … node 14 = R_Elbow). Root, ankles, feet, wrists and hands are not nodes.

use crate::skeleton::{MIRROR_JOINTS, Skeleton};

/// Number of graph nodes.
pub const NUM_NODES: usize = 15;

/// The SMPL joint of each node.
pub const NODE_JOINTS: [usize; NUM_NODES] = [1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19];

/// Leg nodes (LLW weight 1.0).
pub const LEG_NODES: [usize; 4] = [0, 1, 3, 4];
/// Arm nodes (LLW weight 0.5).
pub const ARM_NODES: [usize; 6] = [8, 9, 11, 12, 13, 14];
/// Torso nodes (LLW weight 0.25).
pub const TORSO_NODES: [usize; 5] = [2, 5, 6, 7, 10];
/// Nodes of the DIP error (hips and shoulders).
pub const DIP_NODES: [usize; 4] = [0, 1, 11, 12];

/// Longitudinal loss weights λ per node (paper Eq. 5): legs 1.0, arms 0.5, torso 0.25.
pub const LLW_WEIGHTS: [f64; NUM_NODES] = {
    let mut w = [0.0; NUM_NODES];
    let mut i = 0;
    while i < LEG_NODES.len() {
        w[LEG_NODES[i]] = 1.0;
        i += 1;
    }
    i = 0;
    while i < ARM_NODES.len() {
        w[ARM_NODES[i]] = 0.5;
        i += 1;
    }
    i = 0;
    while i < TORSO_NODES.len() {
        w[TORSO_NODES[i]] = 0.25;
        i += 1;
    }
    w
};

/// The contralateral node of each node.
pub const MIRROR_NODES: [usize; NUM_NODES] = {
    let mut out = [0; NUM_NODES];
    let mut n = 0;
    while n < NUM_NODES {
        let mj = MIRROR_JOINTS[NODE_JOINTS[n]];
        let mut m = 0;
        while m < NUM_NODES {
            if NODE_JOINTS[m] == mj {
                out[n] = m;
            }
            m += 1;
        }
        n += 1;
    }
    out
};

/// The node of a SMPL joint, if that joint is a node.
pub fn node_of_joint(j: usize) -> Option<usize> {
    NODE_JOINTS.iter().position(|&x| x == j)
}

/// Euclidean distances between the nodes' rest-pose joints, `[15][15]`, metres.
pub fn rest_distances(skeleton: &Skeleton) -> [[f64; NUM_NODES]; NUM_NODES] {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            (skeleton.rest_joints[NODE_JOINTS[i]] - skeleton.rest_joints[NODE_JOINTS[j]]).norm()
        })
    })
}

/// Hop distances between nodes on the SMPL tree restricted to the nodes (the tree path length in
/// bones between the two joints, through non-node joints too), `[15][15]`.
pub fn hop_distances() -> [[f64; NUM_NODES]; NUM_NODES] {
    use crate::skeleton::PARENTS;
    let depth_path = |mut j: usize| {
        let mut path = vec![j];
        while let Some(p) = PARENTS[j] {
            path.push(p);
            j = p;
        }
        path
    };
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let a = depth_path(NODE_JOINTS[i]);
            let b = depth_path(NODE_JOINTS[j]);
            let common = a
                .iter()
                .position(|x| b.contains(x))
                .expect("tree has one root");
            let lca = a[common];
            let db = b
                .iter()
                .position(|&x| x == lca)
                .expect("lca is on both paths");
            (common + db) as f64
        })
    })
}

/// The AAGC adjacency initialisation of paper Eq. 2: `A_ij = 1 − d_ij / Σ_k d_ik`, row-major
/// `[15][15]`, from a distance matrix (rest-pose Euclidean by default, see [`rest_distances`],
/// or [`hop_distances`]).
pub fn adjacency_init(d: &[[f64; NUM_NODES]; NUM_NODES]) -> [[f64; NUM_NODES]; NUM_NODES] {
    std::array::from_fn(|i| {
        let s: f64 = d[i].iter().sum();
        std::array::from_fn(|j| 1.0 - d[i][j] / s)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sensors' nodes are their joints' nodes, and mirroring maps sensors as it maps their
    /// joints (kept here, not in `sensors`, so that `sensors` depends on nothing).
    #[test]
    fn sensor_nodes_are_the_sensor_joints() {
        use crate::sensors::{MIRROR_SENSORS, NUM_SENSORS, SENSOR_JOINTS, SENSOR_NODES};
        for k in 0..NUM_SENSORS - 1 {
            assert_eq!(NODE_JOINTS[SENSOR_NODES[k]], SENSOR_JOINTS[k]);
        }
        for k in 0..NUM_SENSORS {
            assert_eq!(
                SENSOR_JOINTS[MIRROR_SENSORS[k]],
                MIRROR_JOINTS[SENSOR_JOINTS[k]]
            );
        }
    }

    #[test]
    fn joint_sets_partition_the_nodes() {
        let mut seen = [0; NUM_NODES];
        for n in LEG_NODES.iter().chain(&ARM_NODES).chain(&TORSO_NODES) {
            seen[*n] += 1;
        }
        assert_eq!(seen, [1; NUM_NODES]);
        assert_eq!(
            LLW_WEIGHTS,
            [
                1.0, 1.0, 0.25, 1.0, 1.0, 0.25, 0.25, 0.25, 0.5, 0.5, 0.25, 0.5, 0.5, 0.5, 0.5
            ]
        );
        for n in 0..NUM_NODES {
            assert_eq!(MIRROR_NODES[MIRROR_NODES[n]], n);
            assert_eq!(LLW_WEIGHTS[MIRROR_NODES[n]], LLW_WEIGHTS[n]);
        }
    }

    #[test]
    fn adjacency_rows_are_one_on_the_diagonal() {
        let a = adjacency_init(&rest_distances(&Skeleton::default()));
        for i in 0..NUM_NODES {
            assert_eq!(a[i][i], 1.0);
            // Row sum is N - 1 by construction.
            assert!((a[i].iter().sum::<f64>() - (NUM_NODES as f64 - 1.0)).abs() < 1e-12);
        }
        let h = hop_distances();
        assert_eq!(h[0][1], 2.0); // L_Hip - Pelvis - R_Hip
        assert_eq!(h[13][11], 1.0); // L_Elbow - L_Shoulder
    }
}
