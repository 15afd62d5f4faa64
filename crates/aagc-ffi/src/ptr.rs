//! Checked access to the caller's pointers.
//!
//! Inputs are copied out with `read_unaligned` and outputs written with `write_unaligned`, so
//! a caller's misaligned buffer is not undefined behaviour; NULL is an error naming the
//! argument. Handles go through [`crate::handles::Registry`], never through these.

use crate::error::{FfiError, FfiResult};

/// Copies the caller's `*p` (argument `arg`).
///
/// # Safety
/// `p` is NULL or points to a readable `T` (any alignment).
pub(crate) unsafe fn read_in<T: Copy>(p: *const T, arg: &str) -> FfiResult<T> {
    if p.is_null() {
        return Err(FfiError::null(arg));
    }
    // SAFETY: non-NULL and readable by the caller's contract; `T` is plain data of integers
    // and floats (any bit pattern is valid).
    Ok(unsafe { p.read_unaligned() })
}

/// An output argument checked for NULL (checked before any work, so a failing call has no
/// side effect).
pub(crate) struct Out<T>(*mut T);

impl<T> Out<T> {
    /// `p` (argument `arg`) if it is not NULL.
    pub fn new(p: *mut T, arg: &str) -> FfiResult<Out<T>> {
        if p.is_null() {
            Err(FfiError::null(arg))
        } else {
            Ok(Out(p))
        }
    }

    /// `p` unchecked: only [`Out::write_at`] with a count the caller vouched for (0 when NULL).
    pub fn nullable(p: *mut T) -> Out<T> {
        Out(p)
    }

    /// Writes `v` to the caller's location.
    ///
    /// # Safety
    /// The pointer given to [`Out::new`] points to a writable `T` (any alignment).
    pub unsafe fn write(&self, v: T) {
        // SAFETY: non-NULL (checked in `new`) and writable by the caller's contract.
        unsafe { self.0.write_unaligned(v) }
    }

    /// Writes `v` to element `i` of the caller's array.
    ///
    /// # Safety
    /// The pointer given to [`Out::new`] points to at least `i + 1` writable `T`s.
    pub unsafe fn write_at(&self, i: usize, v: T) {
        // SAFETY: in bounds and writable by the caller's contract.
        unsafe { self.0.add(i).write_unaligned(v) }
    }
}

/// Writes NULL to a handle out-parameter if it is not NULL (so `*out` is NULL after any
/// failure).
///
/// # Safety
/// `out` is NULL or points to a writable pointer.
pub(crate) unsafe fn clear_handle_out<T>(out: *mut *mut T) {
    if !out.is_null() {
        // SAFETY: as documented.
        unsafe { out.write_unaligned(std::ptr::null_mut()) }
    }
}

/// The token a handle pointer carries.
pub(crate) fn token<T>(p: *const T) -> usize {
    p.addr()
}

/// The handle pointer of a token (never dereferenced: an opaque value for the caller).
pub(crate) fn handle<T>(token: usize) -> *mut T {
    std::ptr::without_provenance_mut(token)
}
