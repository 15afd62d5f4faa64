//! libaagc: the C ABI of the AAGC-LSTM streaming runtime. The header is `include/aagc.h`,
//! generated from this crate by cbindgen (pinned in the workspace `Cargo.toml`); the test
//! `header` fails when the committed copy is stale (refresh:
//! `AAGC_UPDATE_HEADER=1 cargo test -p aagc-ffi --test header`).
//!
//! # Conventions of the ABI
//! - **Status and errors**: every fallible function returns an [`AagcStatus`] (explicit,
//!   never renumbered values) and on failure sets the calling thread's last error
//!   ([`aagc_last_error`]), a UTF-8 message starting with the function's name. A successful
//!   call leaves the last error unchanged. Every body runs inside `catch_unwind`: a panic is
//!   `AAGC_PANIC` with its message, never an unwind into C (the crate keeps `panic = "unwind"`
//!   so that this works).
//! - **Handles** ([`AagcModel`], [`AagcSession`], [`AagcCalibration`]) are opaque tokens, not
//!   addresses: objects live in per-type registries ([`handles`]) and every call looks its
//!   handle up, so freed, foreign and wrong-type handles are `AAGC_INVALID_HANDLE`. Tokens are
//!   never reused. Constructors return the handle through an out-parameter (set to NULL on
//!   failure); `*_free` accepts NULL and reports a double free as `AAGC_INVALID_HANDLE`.
//! - **Pointers**: every pointer argument is checked for NULL (`AAGC_NULL_ARGUMENT` naming
//!   it) before any work, so a failing call has no side effect. Structs are copied in and out
//!   unaligned. Output structs are caller-owned; the library keeps no pointer to caller
//!   memory after a call returns.
//! - **Numbers**: `float` frames and poses, row-major 3×3 rotations, quaternions **wxyz**,
//!   accelerations m/s², positions metres, SMPL world axes (+Y up). Sensor order: left
//!   forearm, right forearm, left shank, right shank, head, pelvis.
//! - **Threads**: models are immutable and shared freely; a session or calibration has an
//!   internal lock (concurrent calls on one object are serialised, never a data race); the
//!   last error is per thread.
//!
//! # Decisions (where DESIGN.md is silent)
//! - Handles are registry tokens rather than `Box` pointers: detection of use after free does
//!   not depend on the allocator not reusing an address, and the library never dereferences a
//!   handle the caller passes.
//! - `*_free` returns a status (`AAGC_OK` for NULL and live handles), so a double free is
//!   reported rather than silently ignored.
//! - After `aagc_session_flush` the stream has ended: pushing again is `AAGC_WRONG_STATE`
//!   until `aagc_session_reset` (the carried state of the ended stream would silently leak
//!   into the next one otherwise).
//! - Quaternions must have a norm within [`AAGC_QUAT_NORM_TOL`] (1e-3) of 1 and are
//!   normalised; matrices must be rotations within the runtime's `ROTATION_TOL` (1e-3) and are
//!   used as given.

// The crate is the C boundary: raw pointers from C must be read and written. Every unsafe
// block states why it is sound; the rest of the workspace denies unsafe code.
#![allow(unsafe_code)]

pub mod calibration;
pub mod error;
pub mod handles;
pub mod model;
mod ptr;
pub mod session;
pub mod types;

use std::ffi::c_char;

pub use calibration::*;
pub use error::{
    AagcStatus, aagc_clear_last_error, aagc_last_error, aagc_status_name, last_error_message,
};
pub use model::{
    AAGC_PRECISION_BF16, AAGC_PRECISION_F32, AagcModel, aagc_model_free, aagc_model_info,
    aagc_model_load, aagc_model_load_bytes, aagc_model_load_bytes_with_precision,
    aagc_model_load_with_precision,
};
pub use session::*;
pub use types::*;

/// Major version of libaagc (equal to the crate version's; a test checks).
pub const AAGC_VERSION_MAJOR: u32 = 0;
/// Minor version of libaagc.
pub const AAGC_VERSION_MINOR: u32 = 1;
/// Patch version of libaagc.
pub const AAGC_VERSION_PATCH: u32 = 0;

/// The library's version, e.g. `"0.1.0"`: a static NUL-terminated string, never NULL, never
/// to be freed. Thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn aagc_version() -> *const c_char {
    const V: &std::ffi::CStr = match std::ffi::CStr::from_bytes_with_nul(
        concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes(),
    ) {
        Ok(v) => v,
        Err(_) => panic!("the crate version holds a NUL"),
    };
    V.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_constants_are_the_crate_version() {
        let want = [
            env!("CARGO_PKG_VERSION_MAJOR"),
            env!("CARGO_PKG_VERSION_MINOR"),
            env!("CARGO_PKG_VERSION_PATCH"),
        ];
        let have =
            [AAGC_VERSION_MAJOR, AAGC_VERSION_MINOR, AAGC_VERSION_PATCH].map(|v| v.to_string());
        assert_eq!(have, want);
        // SAFETY: a static C string.
        let v = unsafe { std::ffi::CStr::from_ptr(aagc_version()) };
        assert_eq!(v.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
    }
}
