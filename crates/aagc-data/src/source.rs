//! A motion in a source file's own skeleton, units and axes, before retargeting.

use aagc_body::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The vertical axis of a source file's world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpAxis {
    /// +Y up (SMPL, most BVH): axes are kept.
    Y,
    /// +Z up (Blender-style BVH, AMASS): `(x, y, z) → (x, z, −y)` into SMPL axes.
    Z,
}

impl UpAxis {
    /// The proper rotation `C` taking source coordinates to SMPL axes (`v_smpl = C v_src`);
    /// rotations transform as `C R Cᵀ`.
    pub fn to_smpl(self) -> Mat3 {
        match self {
            UpAxis::Y => Mat3::identity(),
            UpAxis::Z => Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0),
        }
    }
}

/// A source skeleton: joints with parents and parent-relative rest offsets in source units and
/// axes. The rest pose is the pose with every local rotation the identity.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceSkeleton {
    /// Joint names as the file spells them.
    pub names: Vec<String>,
    /// Parent of each joint (`None` for the root); parents precede children.
    pub parents: Vec<Option<usize>>,
    /// Rest offset of each joint from its parent (the root's offset is its rest position).
    pub offsets: Vec<Vec3>,
    /// Offset of a joint's end site (BVH `End Site`, ASF leaf bone end), if it has one.
    pub end_sites: Vec<Option<Vec3>>,
}

impl SourceSkeleton {
    /// Number of joints.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// `true` when there are no joints.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The index of a joint by exact name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Rest-pose joint positions (source units and axes), root at its rest offset.
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut p: Vec<Vec3> = Vec::with_capacity(self.len());
        for j in 0..self.len() {
            let base = self.parents[j].map(|q| p[q]).unwrap_or_else(Vec3::zeros);
            p.push(base + self.offsets[j]);
        }
        p
    }
}

/// An articulated motion as read from a file, before retargeting.
///
/// # Shapes
/// `root_pos: [T]` (source units and axes), `local: [T][J]` local rotations relative to the
/// rest pose, in the source axes (`G[j] = G[parent] · local[j]`, `p[j] = p[parent] + G[parent] ·
/// offset[j]`).
#[derive(Clone, Debug, PartialEq)]
pub struct SourceMotion {
    /// The file it came from (for messages).
    pub path: PathBuf,
    /// Source format label, e.g. `"bvh"`, `"asf/amc"`.
    pub format: &'static str,
    /// The skeleton.
    pub skeleton: SourceSkeleton,
    /// Frames per second as stated by the file.
    pub fps: f64,
    /// World position of the root joint per frame.
    pub root_pos: Vec<Vec3>,
    /// Local joint rotations per frame.
    pub local: Vec<Vec<Mat3>>,
    /// Up axis if the format fixes it (ASF/AMC: Y); `None` lets the retargeter detect it.
    pub up: Option<UpAxis>,
}

impl SourceMotion {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.local.len()
    }

    /// Global joint rotations of frame `t` (source axes).
    pub fn global(&self, t: usize) -> Vec<Mat3> {
        let mut g: Vec<Mat3> = Vec::with_capacity(self.skeleton.len());
        for j in 0..self.skeleton.len() {
            let r = match self.skeleton.parents[j] {
                Some(q) => g[q] * self.local[t][j],
                None => self.local[t][j],
            };
            g.push(r);
        }
        g
    }

    /// World joint positions of frame `t` (source units and axes).
    pub fn positions(&self, t: usize) -> Vec<Vec3> {
        let g = self.global(t);
        let mut p: Vec<Vec3> = Vec::with_capacity(self.skeleton.len());
        for j in 0..self.skeleton.len() {
            let v = match self.skeleton.parents[j] {
                Some(q) => p[q] + g[q] * self.skeleton.offsets[j],
                None => self.root_pos[t],
            };
            p.push(v);
        }
        p
    }
}
