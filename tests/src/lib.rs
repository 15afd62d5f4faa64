//! Helpers shared by the cross-crate tests.

use std::path::PathBuf;

/// The shared data folder (`<workspace>/../shared/data`, see its `SOURCES.md`):
/// [`aagc_testkit::shared_data`] (`None` after printing `skipped: …` without it; a failure
/// when `CI` is set, so that CI never passes by skipping).
#[track_caller]
pub fn shared_data() -> Option<PathBuf> {
    aagc_testkit::shared_data()
}
