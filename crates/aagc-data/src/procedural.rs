//! Seeded procedural whole-body motion (being written).
