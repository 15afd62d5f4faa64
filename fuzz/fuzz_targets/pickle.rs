//! A pickle through the safe reader (nothing is executed).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::pickle(data));
