//! An `.npz` (zip) archive: the directory, then every entry as an array.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::npz(data));
