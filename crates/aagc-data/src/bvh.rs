//! BVH reader (being written): hierarchy, any channel order per joint, CRLF, any indentation.

use crate::{Result, SourceMotion};
use std::path::Path;

/// Parses BVH text; `path` is used for messages only.
pub fn parse_bvh(path: &Path, text: &str) -> Result<SourceMotion> {
    let _ = (path, text);
    unimplemented!("bvh reader")
}

/// Reads and parses a BVH file.
pub fn read_bvh(path: &Path) -> Result<SourceMotion> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::DataError::io(path, e))?;
    parse_bvh(path, &text)
}
