//! Retargeting a source motion onto the SMPL skeleton (being written).

use crate::jointmap::JointMap;
use crate::{Result, SourceMotion};
use aagc_body::{Body, Motion};

/// Options of [`retarget`].
#[derive(Clone, Debug, Default)]
pub struct RetargetOptions {
    /// The SMPL body the motion is put on.
    pub body: Body,
    /// Metres per source unit; overrides the map's and the detected unit.
    pub unit_m: Option<f64>,
}

/// Retargets `src` onto the SMPL skeleton with a per-segment rest alignment; the result keeps the
/// source frame rate (see [`crate::resample`]).
pub fn retarget(src: &SourceMotion, map: &JointMap, opts: &RetargetOptions) -> Result<Motion> {
    let _ = (src, map, opts);
    unimplemented!("retarget")
}
