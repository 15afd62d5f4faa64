//! Test helper: where the shared data lives.

use std::path::PathBuf;

/// `../shared/data` beside the workspace (see its `SOURCES.md`), or `None` after printing
/// `skipped: <path> not found` when this checkout has none.
pub fn shared_data() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"));
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: {} not found", p.display());
        None
    }
}
