//! Test helpers: where the shared data lives, and hand-built motions.

use aagc_body::fk::{self, Pose};
use aagc_body::{Motion, Skeleton, Vec3};
use std::path::PathBuf;

/// `../shared/data` beside the workspace (see its `SOURCES.md`): [`aagc_testkit::shared_data`]
/// (`None` after printing `skipped: …` without it; a failure when `CI` is set).
#[track_caller]
pub fn shared_data() -> Option<PathBuf> {
    aagc_testkit::shared_data()
}

/// A motion whose joint `j` rotates about `axis` by the angles `deg`, one frame each, all
/// other local rotations identity.
pub fn motion_of(j: usize, axis: Vec3, deg: &[f64]) -> Motion {
    let local: Vec<Pose> = deg
        .iter()
        .map(|d| {
            let mut p = fk::identity_pose();
            p[j] = aagc_body::rotation::axis_angle_to_matrix(axis * d.to_radians());
            p
        })
        .collect();
    let n = local.len();
    Motion::from_local(60.0, Skeleton::default(), vec![Vec3::zeros(); n], &local)
}
