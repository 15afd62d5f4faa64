//! One `.npy` array (header and data).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::npy(data));
