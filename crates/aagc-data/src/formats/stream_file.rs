//! The stream file: six sensors' frames (and optionally their ground truth) in the flat binary
//! layout the examples and bindings read (`bindings/README.md`, "Sequence file"; readers in
//! `bindings/cpp/aagc_files.hpp`, `bindings/python/aagc/files.py`,
//! `bindings/csharp/Runtime/AagcFiles.cs`). `aagc infer --stream-file` writes one from a
//! prepared sequence or a recording.
//!
//! Layout, little-endian, `f32` IEEE 754 binary32: a 24-byte header (magic [`MAGIC`], `u32`
//! frames `T`, `u32` orientation kind ([`KIND_QUAT`] or [`KIND_MATRIX`]), `u32` has-truth 0/1,
//! `u32` reserved 0), then `f32 orientation[T][6][4|9]` (sensor → world, SMPL axes),
//! `f32 acceleration[T][6][3]` (free acceleration, world, m/s²) and, with truth,
//! `f32 nodes[T][15][9]` (true pelvis-relative node rotations, as `AagcPose.nodes`) and
//! `f32 positions[T][24][3]` (true joint positions as `AagcPose.positions` gives them: see
//! [`truth_positions`]).

use std::path::Path;

use aagc_body::fk;
use aagc_body::graph::NUM_NODES;
use aagc_body::imu::Imu;
use aagc_body::metrics::pose_from_nodes;
use aagc_body::sensors::{NUM_SENSORS, PELVIS_SENSOR};
use aagc_body::skeleton::NUM_JOINTS;
use aagc_body::{Body, Mat3, Skeleton, Vec3};

use crate::{DataError, Result};

/// The file's first eight bytes.
pub const MAGIC: &[u8; 8] = b"AAGCSEQ1";
/// Orientation kind: a quaternion wxyz per sensor (4 floats; `AAGC_ORIENTATION_QUAT_WXYZ`).
pub const KIND_QUAT: u32 = 0;
/// Orientation kind: a row-major rotation matrix per sensor (9 floats; `AAGC_ORIENTATION_MATRIX`).
pub const KIND_MATRIX: u32 = 1;
/// Header bytes.
pub const HEADER_BYTES: usize = 24;

/// A stream file's content.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamFile {
    /// [`KIND_QUAT`] or [`KIND_MATRIX`].
    pub kind: u32,
    /// `[T][6][4|9]` orientations.
    pub ori: Vec<f32>,
    /// `[T][6][3]` accelerations.
    pub acc: Vec<f32>,
    /// `(nodes [T][15][9], positions [T][24][3])`, when the truth is known.
    pub truth: Option<(Vec<f32>, Vec<f32>)>,
}

/// The true world-frame joint positions a session's `positions` are compared with: forward
/// kinematics on the SMPL neutral skeleton of `R_p · pose_from_nodes(nodes)` (non-node joints
/// with identity local rotation, as the session fills them), pelvis at the origin.
pub fn truth_positions(
    pelvis: &Mat3,
    nodes: &[Mat3; NUM_NODES],
    skeleton: &Skeleton,
) -> [Vec3; NUM_JOINTS] {
    let rel = pose_from_nodes(nodes);
    let world: fk::Pose = std::array::from_fn(|j| pelvis * rel[j]);
    fk::joint_positions(&world, Vec3::zeros(), skeleton)
}

fn mat_f32(r: &Mat3) -> impl Iterator<Item = f32> + '_ {
    (0..9).map(move |e| r[(e / 3, e % 3)] as f32)
}

impl StreamFile {
    /// The frames of `imu` as matrices; with `nodes` (`[T][15][9]` row-major true node
    /// rotations, e.g. a prepared sequence's target `y`) also the truth, positions computed by
    /// [`truth_positions`].
    ///
    /// # Errors
    /// `nodes` of another length than `T · 135`.
    pub fn from_imu(imu: &Imu, nodes: Option<&[f32]>) -> std::result::Result<Self, String> {
        let frames = imu.frames();
        let ori = imu.ori.iter().flatten().flat_map(mat_f32).collect();
        let acc = imu
            .acc
            .iter()
            .flatten()
            .flat_map(|a| a.iter().map(|&v| v as f32))
            .collect();
        let truth = match nodes {
            None => None,
            Some(y) if y.len() != frames * NUM_NODES * 9 => {
                return Err(format!(
                    "{} truth values for {frames} frames (expected {})",
                    y.len(),
                    frames * NUM_NODES * 9
                ));
            }
            Some(y) => {
                let skeleton = Skeleton::smpl(Body::Neutral);
                let positions = y
                    .chunks_exact(NUM_NODES * 9)
                    .zip(&imu.ori)
                    .flat_map(|(f, ori)| {
                        let n: [Mat3; NUM_NODES] = std::array::from_fn(|k| {
                            Mat3::from_fn(|i, j| f64::from(f[9 * k + 3 * i + j]))
                        });
                        truth_positions(&ori[PELVIS_SENSOR], &n, &skeleton)
                    })
                    .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
                    .collect();
                Some((y.to_vec(), positions))
            }
        };
        Ok(StreamFile {
            kind: KIND_MATRIX,
            ori,
            acc,
            truth,
        })
    }

    /// Frames `T`.
    pub fn frames(&self) -> usize {
        self.acc.len() / (NUM_SENSORS * 3)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        for v in [
            self.frames() as u32,
            self.kind,
            u32::from(self.truth.is_some()),
            0,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let truth = self.truth.iter().flat_map(|(n, p)| n.iter().chain(p));
        for x in self.ori.iter().chain(&self.acc).chain(truth) {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b
    }

    /// Writes the file atomically (a temporary file beside it, then a rename).
    ///
    /// # Errors
    /// The file cannot be written.
    pub fn write(&self, path: &Path) -> Result<()> {
        aagc_body::atomic::write_atomic(path, &self.to_bytes())
            .map_err(|e| DataError::invalid(path, e.to_string()))
    }

    /// Parses a stream file.
    ///
    /// # Errors
    /// A wrong magic, an unknown kind or truth flag, or a length that is not the header's.
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self> {
        let bad = |msg: String| DataError::invalid(path, msg);
        if bytes.len() < HEADER_BYTES || &bytes[..8] != MAGIC {
            return Err(bad("not a stream file (no AAGCSEQ1 header)".into()));
        }
        let word = |i: usize| {
            u32::from_le_bytes(bytes[8 + 4 * i..12 + 4 * i].try_into().expect("4 bytes"))
        };
        let (frames, kind, has_truth) = (word(0) as usize, word(1), word(2));
        let per = match kind {
            KIND_QUAT => 4,
            KIND_MATRIX => 9,
            k => return Err(bad(format!("orientation kind {k} (0 or 1)"))),
        };
        if has_truth > 1 {
            return Err(bad(format!("has-truth {has_truth} (0 or 1)")));
        }
        let sizes = [
            frames * NUM_SENSORS * per,
            frames * NUM_SENSORS * 3,
            frames * NUM_NODES * 9 * has_truth as usize,
            frames * NUM_JOINTS * 3 * has_truth as usize,
        ];
        let want = HEADER_BYTES + 4 * sizes.iter().sum::<usize>();
        if bytes.len() != want {
            return Err(bad(format!(
                "{} bytes, the header ({frames} frames) says {want}",
                bytes.len()
            )));
        }
        let mut floats = bytes[HEADER_BYTES..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")));
        let mut take = |n: usize| -> Vec<f32> { floats.by_ref().take(n).collect() };
        let (ori, acc) = (take(sizes[0]), take(sizes[1]));
        let truth = (has_truth == 1).then(|| (take(sizes[2]), take(sizes[3])));
        Ok(StreamFile {
            kind,
            ori,
            acc,
            truth,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aagc_body::rotation::{Axis, axis_rotation};

    fn imu(frames: usize) -> Imu {
        Imu {
            fps: 60.0,
            ori: (0..frames)
                .map(|t| std::array::from_fn(|k| axis_rotation(Axis::Y, 0.1 * (t + k) as f64)))
                .collect(),
            acc: (0..frames)
                .map(|t| std::array::from_fn(|k| Vec3::new(t as f64, k as f64, -1.0)))
                .collect(),
        }
    }

    #[test]
    fn round_trip_with_and_without_truth() {
        let i = imu(4);
        let bare = StreamFile::from_imu(&i, None).unwrap();
        assert_eq!(bare.to_bytes().len(), HEADER_BYTES + 4 * 4 * 6 * 12);
        assert_eq!(
            StreamFile::parse(&bare.to_bytes(), Path::new("x")).unwrap(),
            bare
        );
        // Identity nodes: every joint at its rest position turned by the pelvis sensor.
        let nodes: Vec<f32> = (0..4 * NUM_NODES)
            .flat_map(|_| [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
            .collect();
        let full = StreamFile::from_imu(&i, Some(&nodes)).unwrap();
        let (_, pos) = full.truth.as_ref().unwrap();
        assert_eq!(pos.len(), 4 * NUM_JOINTS * 3);
        assert_eq!(&pos[..3], &[0.0, 0.0, 0.0], "pelvis at the origin");
        assert_eq!(
            StreamFile::parse(&full.to_bytes(), Path::new("x")).unwrap(),
            full
        );
        assert!(StreamFile::from_imu(&i, Some(&nodes[..9])).is_err());
    }

    #[test]
    fn bad_files_are_named() {
        let b = StreamFile::from_imu(&imu(2), None).unwrap().to_bytes();
        for (bytes, needle) in [
            (
                &b"AAGCPOS1........................"[..],
                "not a stream file",
            ),
            (&b[..b.len() - 4], "the header (2 frames) says"),
        ] {
            let e = StreamFile::parse(bytes, Path::new("clip.bin")).unwrap_err();
            assert!(e.to_string().contains("clip.bin"), "{e}");
            assert!(e.to_string().contains(needle), "{e}");
        }
        let mut k = b.clone();
        k[12] = 7;
        let e = StreamFile::parse(&k, Path::new("c")).unwrap_err();
        assert!(e.to_string().contains("orientation kind 7"), "{e}");
    }
}
