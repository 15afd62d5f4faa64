//! Pelvis normalisation and the network's tensors.
//!
//! Input `X[T, 15, 12]`: for sensor k < 5 on node `SENSOR_NODES[k]`, the 9 entries (row-major)
//! of `R_pᵀ R_k` then the 3 of `R_pᵀ (a_k − a_p)`, with p the pelvis sensor; zeros on nodes
//! without a sensor. Pelvis frame, m/s², no acceleration scale (the standalone model of the
//! paper). Target `Y[T, 15, 9]`: row-major `R_pelvisᵀ R_joint` of each node's joint.
//! Both are flat row-major `f32` vectors.

use crate::graph::{NODE_JOINTS, NUM_NODES};
use crate::imu::Imu;
use crate::motion::Motion;
use crate::sensors::{NUM_SENSORS, PELVIS_SENSOR, SENSOR_NODES};
use crate::{Mat3, Vec3};

/// Features per input node: 9 rotation entries then 3 acceleration values.
pub const INPUT_FEATURES: usize = 12;
/// Features per output node: 9 rotation entries.
pub const OUTPUT_FEATURES: usize = 9;

fn push_rows(out: &mut [f32], r: &Mat3) {
    for i in 0..3 {
        for j in 0..3 {
            out[3 * i + j] = r[(i, j)] as f32;
        }
    }
}

/// The pelvis-relative sensor orientations and accelerations of one frame: `[5]` (sensors
/// 0..5, pelvis excluded) of (`R_pᵀ R_k`, `R_pᵀ (a_k − a_p)`).
pub fn normalize_frame(
    ori: &[Mat3; NUM_SENSORS],
    acc: &[Vec3; NUM_SENSORS],
) -> [(Mat3, Vec3); NUM_SENSORS - 1] {
    let rp_t = ori[PELVIS_SENSOR].transpose();
    let ap = acc[PELVIS_SENSOR];
    std::array::from_fn(|k| (rp_t * ori[k], rp_t * (acc[k] - ap)))
}

/// Network input `X[T, 15, 12]` (flat, row-major, f32) from IMU data.
pub fn network_input(imu: &Imu) -> Vec<f32> {
    let mut x = vec![0f32; imu.frames() * NUM_NODES * INPUT_FEATURES];
    for (t, (ori, acc)) in imu.ori.iter().zip(&imu.acc).enumerate() {
        for (k, (r, a)) in normalize_frame(ori, acc).iter().enumerate() {
            let base = (t * NUM_NODES + SENSOR_NODES[k]) * INPUT_FEATURES;
            push_rows(&mut x[base..base + 9], r);
            for i in 0..3 {
                x[base + 9 + i] = a[i] as f32;
            }
        }
    }
    x
}

/// Pelvis-relative global rotations of the 15 nodes for every frame, `[T][15]`.
pub fn node_rotations(motion: &Motion) -> Vec<[Mat3; NUM_NODES]> {
    motion
        .global
        .iter()
        .map(|g| {
            let rp_t = g[0].transpose();
            std::array::from_fn(|n| rp_t * g[NODE_JOINTS[n]])
        })
        .collect()
}

/// Network target `Y[T, 15, 9]` (flat, row-major, f32) from a motion.
pub fn network_target(motion: &Motion) -> Vec<f32> {
    let mut y = vec![0f32; motion.frames() * NUM_NODES * OUTPUT_FEATURES];
    for (t, nodes) in node_rotations(motion).iter().enumerate() {
        for (n, r) in nodes.iter().enumerate() {
            let base = (t * NUM_NODES + n) * OUTPUT_FEATURES;
            push_rows(&mut y[base..base + 9], r);
        }
    }
    y
}

/// Reads one node's 3×3 block (row-major, 9 floats) into a matrix.
pub fn mat_from_row_major(v: &[f32]) -> Mat3 {
    Mat3::from_fn(|i, j| f64::from(v[3 * i + j]))
}

/// The 15 node rotations of one frame of network output or target (`[15, 9]`, flat row-major
/// f32, pelvis frame: `R_pelvisᵀ R_node`), projected onto SO(3) (nearest rotation, SVD) when
/// `project` is set. Extra values after the first `15 · 9` are ignored.
///
/// # Panics
/// If `frame` holds fewer than `15 · 9` values.
pub fn output_frame_rotations(frame: &[f32], project: bool) -> [Mat3; NUM_NODES] {
    std::array::from_fn(|n| {
        let m = mat_from_row_major(&frame[n * OUTPUT_FEATURES..(n + 1) * OUTPUT_FEATURES]);
        if project {
            crate::rotation::project_so3(&m)
        } else {
            m
        }
    })
}

/// Network output or target `[T, 15, 9]` (flat row-major f32, pelvis frame) as `[T][15]` node
/// rotations ([`output_frame_rotations`] per frame; a trailing partial frame is ignored).
/// `project`: project every 3×3 onto SO(3) (a raw network output is not a rotation; a target,
/// or an output already projected, is).
pub fn output_rotations(flat: &[f32], project: bool) -> Vec<[Mat3; NUM_NODES]> {
    flat.chunks_exact(NUM_NODES * OUTPUT_FEATURES)
        .map(|f| output_frame_rotations(f, project))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{axis_angle_to_matrix, is_rotation};

    /// f32 storage of unit-scale matrix entries, read back in f64.
    const F32_TOL: f64 = 1e-6;

    /// A target written by [`network_target`]'s layout reads back as the same matrices, and a
    /// scaled rotation projects back onto the rotation.
    #[test]
    fn output_rotations_read_the_layout() {
        let r: Vec<Mat3> = (0..2 * NUM_NODES)
            .map(|i| axis_angle_to_matrix(Vec3::new(0.1 * i as f64, -0.2, 0.3)))
            .collect();
        let mut flat = vec![0f32; 2 * NUM_NODES * OUTPUT_FEATURES];
        for (i, m) in r.iter().enumerate() {
            push_rows(&mut flat[i * 9..i * 9 + 9], m);
        }
        // (project, scale of the stored matrices): a scaled matrix projects onto the rotation.
        let cases = [(false, 1.0), (true, 1.0), (true, 1.3)];
        for (project, scale) in cases {
            let scaled: Vec<f32> = flat.iter().map(|v| v * scale as f32).collect();
            let got = output_rotations(&scaled, project);
            assert_eq!(got.len(), 2);
            for (t, frame) in got.iter().enumerate() {
                for (n, m) in frame.iter().enumerate() {
                    let want = r[t * NUM_NODES + n];
                    assert!(
                        (m - want).abs().max() < F32_TOL,
                        "{project} {scale} {t} {n}"
                    );
                    assert!(!project || is_rotation(m, F32_TOL));
                }
            }
        }
        // A trailing partial frame is ignored.
        assert_eq!(output_rotations(&flat[..NUM_NODES * 9 + 5], false).len(), 1);
    }
}
