//! A joint-map JSON file (`--joint-map FILE`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::jointmap(data));
