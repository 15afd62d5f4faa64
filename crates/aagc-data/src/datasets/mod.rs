//! Real datasets: AMASS with the SMPL model, DIP-IMU and DIP's files, TotalCapture as DIP
//! distributes it, what their readers share ([`measured`]: gap filling, measured IMUs to a
//! prepared sequence) and their built-in splits. Built on [`crate::formats`] (the file readers)
//! and [`crate::pipeline`] (a sequence to network tensors).

pub mod amass;
pub mod dip;
pub mod measured;
pub mod splits;
pub mod totalcapture;
