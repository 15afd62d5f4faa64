//! A motion on the SMPL skeleton: per-frame global joint rotations and pelvis positions.

use crate::fk::{self, Pose};
use crate::skeleton::{NUM_JOINTS, Skeleton};
use crate::{Vec3, rotation};

/// A motion on the SMPL skeleton, world frame (SMPL axes, +Y up), metres.
///
/// # Shapes
/// `global: [T][24]` global joint rotations, `pelvis: [T]` world positions of joint 0.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    /// Frames per second (60 after the data pipeline).
    pub fps: f64,
    /// The skeleton the motion drives (rest joints and sensor offsets).
    pub skeleton: Skeleton,
    /// World position of the pelvis joint per frame, metres.
    pub pelvis: Vec<Vec3>,
    /// Global joint rotations per frame.
    pub global: Vec<Pose>,
}

/// What is wrong with a motion, found by [`Motion::validate`].
#[derive(Clone, Debug, PartialEq)]
pub enum MotionDefect {
    /// `pelvis` and `global` have different lengths.
    LengthMismatch {
        /// Frames of `pelvis`.
        pelvis: usize,
        /// Frames of `global`.
        global: usize,
    },
    /// The frame rate is not finite and positive.
    BadFps(f64),
    /// A value is NaN or infinite.
    NonFinite {
        /// Frame index.
        frame: usize,
    },
    /// A rotation is not orthonormal (max abs entry of `RᵀR − I` above 1e-4).
    NotARotation {
        /// Frame index.
        frame: usize,
        /// SMPL joint.
        joint: usize,
    },
}

impl std::fmt::Display for MotionDefect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MotionDefect::LengthMismatch { pelvis, global } => {
                write!(f, "{pelvis} pelvis positions but {global} poses")
            }
            MotionDefect::BadFps(x) => write!(f, "frame rate {x} is not positive"),
            MotionDefect::NonFinite { frame } => write!(f, "frame {frame}: NaN or infinite value"),
            MotionDefect::NotARotation { frame, joint } => write!(
                f,
                "frame {frame}: joint {} is not a rotation",
                crate::skeleton::JOINT_NAMES[*joint]
            ),
        }
    }
}

impl Motion {
    /// A motion from local rotations (`[T][24]`) and pelvis positions.
    pub fn from_local(fps: f64, skeleton: Skeleton, pelvis: Vec<Vec3>, local: &[Pose]) -> Self {
        Motion {
            fps,
            skeleton,
            pelvis,
            global: local.iter().map(fk::local_to_global).collect(),
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.global.len()
    }

    /// Duration, seconds.
    pub fn seconds(&self) -> f64 {
        self.frames() as f64 / self.fps
    }

    /// Local rotations per frame, `[T][24]`.
    pub fn local(&self) -> Vec<Pose> {
        self.global.iter().map(fk::global_to_local).collect()
    }

    /// Joint positions per frame, `[T][24]`, world, metres.
    pub fn joint_positions(&self) -> Vec<[Vec3; NUM_JOINTS]> {
        let off = self.skeleton.offsets();
        self.global
            .iter()
            .zip(&self.pelvis)
            .map(|(g, p)| fk::joint_positions_with_offsets(g, *p, &off))
            .collect()
    }

    /// Frames `range` as a new motion.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Self {
        Motion {
            fps: self.fps,
            skeleton: self.skeleton.clone(),
            pelvis: self.pelvis[range.clone()].to_vec(),
            global: self.global[range].to_vec(),
        }
    }

    /// Checks lengths, frame rate, finiteness and orthonormality; the first defect found.
    pub fn validate(&self) -> Result<(), MotionDefect> {
        if self.pelvis.len() != self.global.len() {
            return Err(MotionDefect::LengthMismatch {
                pelvis: self.pelvis.len(),
                global: self.global.len(),
            });
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(MotionDefect::BadFps(self.fps));
        }
        for (t, (g, p)) in self.global.iter().zip(&self.pelvis).enumerate() {
            if !p.iter().all(|v| v.is_finite())
                || !g.iter().all(|r| r.iter().all(|v| v.is_finite()))
            {
                return Err(MotionDefect::NonFinite { frame: t });
            }
            if let Some(j) = g.iter().position(|r| !rotation::is_rotation(r, 1e-4)) {
                return Err(MotionDefect::NotARotation { frame: t, joint: j });
            }
        }
        Ok(())
    }
}
