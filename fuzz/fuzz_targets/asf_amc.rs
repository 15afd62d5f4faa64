//! ASF skeleton and AMC motion text (the input split at its first NUL byte), then (when they
//! parse) the rest of `aagc prepare`'s path in memory.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::asf_amc(data));
