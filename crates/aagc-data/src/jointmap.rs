//! Joint maps from source skeleton namings to the 24 SMPL joints (being written).

use crate::UpAxis;
use aagc_body::skeleton::NUM_JOINTS;

/// A map from a source naming to SMPL joints: for each SMPL joint, the source joint whose
/// global frame drives the same body segment (`None`: no counterpart, local rotation identity).
#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    /// Convention name, e.g. `cmu_bvh_motionbuilder`.
    pub name: String,
    /// Source joint per SMPL joint.
    pub map: [Option<String>; NUM_JOINTS],
    /// Up axis if the convention fixes it; else detected from the rest skeleton.
    pub up: Option<UpAxis>,
    /// Metres per source unit if the convention fixes it; else detected or given by `--unit`.
    pub unit_m: Option<f64>,
    /// Leading frames that are a reference pose, not motion (cgspeed MotionBuilder BVH: 1).
    pub reference_frames: usize,
}
