//! Resampling motions to 60 Hz (being written).
