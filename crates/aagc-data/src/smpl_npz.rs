//! SMPL-parameter npz readers: AMASS and AIST++ (being written).
