//! BVH text: the parser, then (when it parses) the rest of `aagc prepare`'s path in memory.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::bvh(data));
