//! CMU ASF/AMC reader (being written).

use crate::{Result, SourceMotion};
use std::path::Path;

/// Reads a skeleton (`.asf`) and a motion (`.amc`) into a source motion whose joints are the ASF
/// bones located at their start points, with world-aligned rest frames.
pub fn read_asf_amc(asf: &Path, amc: &Path) -> Result<SourceMotion> {
    let _ = (asf, amc);
    unimplemented!("asf/amc reader")
}
