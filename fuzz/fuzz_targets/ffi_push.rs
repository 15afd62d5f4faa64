//! The C ABI: sessions on a small exported model, driven by operations read from the input
//! (push valid, raw or poked frames with NaN / infinity / huge values, repeat, reset, flush
//! with short or NULL buffers, timestamped samples (forward, repeated, backward, after gaps,
//! NaN) with short buffers, max gaps, last_error with small buffers, new sessions with
//! various lookaheads on a bidirectional or causal model, use after free). The only bug is a
//! crash, or a call that reports AAGC_PANIC / AAGC_INTERNAL.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| aagc_fuzz::ffi_push(data));
