//! Helpers shared by the cross-crate tests.

use std::path::PathBuf;

/// The shared data folder (`<workspace>/../shared/data`, see its `SOURCES.md`), or `None` after
/// printing `skipped: <path> not found` when this checkout has no `../shared` beside it.
pub fn shared_data() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data"));
    if p.is_dir() {
        Some(p)
    } else {
        println!("skipped: {} not found", p.display());
        None
    }
}
