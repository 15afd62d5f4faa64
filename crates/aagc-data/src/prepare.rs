//! File discovery and the per-file pipeline of `aagc prepare` (being written).
