//! Motion statistics: per-joint angle ranges (being written).
