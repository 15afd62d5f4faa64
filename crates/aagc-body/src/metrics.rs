//! The paper's metrics (being written).
