//! Registries of live handles.
//!
//! A handle given to C is a token, not the address of the object: the object lives in an
//! `Arc` in a per-type registry keyed by the token, and every call looks the token up. So a
//! freed handle, a handle of another type, or any foreign pointer is found missing and the
//! call returns `AAGC_INVALID_HANDLE` — the library never dereferences what the caller passes
//! as a handle. Tokens come from one counter and are never reused (a stale handle can never
//! alias a newer object); the low 4 bits hold the type tag (to name the type in messages).
//!
//! A call clones the `Arc` under the registry lock and releases the lock at once, so one
//! thread freeing a handle while another is inside a call on it is safe: the object lives
//! until that call returns. Mutable objects sit behind their own `Mutex`, which serialises
//! calls on the same session or calibration.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use crate::error::{AagcStatus, FfiError, FfiResult};

/// Type tags in the low bits of a token.
const TAG_BITS: usize = 4;

/// Next token number (shared by all types, starting at 1, so no token is NULL).
static NEXT: AtomicUsize = AtomicUsize::new(1);

/// The names of the handle types by tag (index = tag).
const TYPE_NAMES: [&str; 4] = ["?", "AagcModel", "AagcSession", "AagcCalibration"];

/// A registry of the live objects of one handle type.
pub(crate) struct Registry<T> {
    /// The C type name, e.g. `AagcModel`.
    name: &'static str,
    /// Tag in the token's low bits (1..=3).
    tag: usize,
    live: Mutex<BTreeMap<usize, Arc<T>>>,
}

impl<T> Registry<T> {
    /// An empty registry of the handle type `name` with tag `tag` (index in [`TYPE_NAMES`]).
    pub const fn new(name: &'static str, tag: usize) -> Self {
        Registry {
            name,
            tag,
            live: Mutex::new(BTreeMap::new()),
        }
    }

    fn map(&self) -> MutexGuard<'_, BTreeMap<usize, Arc<T>>> {
        // The map is consistent even if a holder panicked: inserts and removes are single
        // calls.
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Registers `value`; returns its token.
    pub fn insert(&self, value: T) -> usize {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let token = (n << TAG_BITS) | self.tag;
        self.map().insert(token, Arc::new(value));
        token
    }

    /// The object of `token` (argument `arg`), or `AAGC_NULL_ARGUMENT` / `AAGC_INVALID_HANDLE`.
    pub fn get(&self, token: usize, arg: &str) -> FfiResult<Arc<T>> {
        if token == 0 {
            return Err(FfiError::null(arg));
        }
        self.map()
            .get(&token)
            .cloned()
            .ok_or_else(|| self.invalid(token, arg))
    }

    /// Unregisters `token`; returns the object (dropped by the caller, or later by the last
    /// call still holding it).
    pub fn remove(&self, token: usize, arg: &str) -> FfiResult<Arc<T>> {
        self.map()
            .remove(&token)
            .ok_or_else(|| self.invalid(token, arg))
    }

    /// Number of live handles.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.map().len()
    }

    fn invalid(&self, token: usize, arg: &str) -> FfiError {
        let tag = token & ((1 << TAG_BITS) - 1);
        let looks_like = match TYPE_NAMES.get(tag) {
            Some(other) if tag != 0 && tag != self.tag && token >> TAG_BITS != 0 => {
                format!(" (it looks like an {other} handle)")
            }
            _ => String::new(),
        };
        FfiError::new(
            AagcStatus::AAGC_INVALID_HANDLE,
            format!(
                "`{arg}` = {token:#x} is not a live {} handle: already freed, not made by \
                 libaagc, or of another type{looks_like}",
                self.name
            ),
        )
    }
}

/// Locks an object's mutex; a mutex poisoned by a panic in an earlier call is
/// `AAGC_WRONG_STATE` (the object may be half-updated) until cleared (`aagc_session_reset`).
pub(crate) fn lock<'a, T>(m: &'a Mutex<T>, what: &str) -> FfiResult<MutexGuard<'a, T>> {
    m.lock().map_err(|_| {
        FfiError::state(format!(
            "an earlier call on this {what} panicked and may have left it half-updated; \
             reset or free it"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_unique_typed_and_never_reused() {
        static A: Registry<u32> = Registry::new("AagcModel", 1);
        static B: Registry<u32> = Registry::new("AagcSession", 2);
        let a = A.insert(5);
        let b = B.insert(6);
        assert_ne!(a, b);
        assert_eq!((a & 15, b & 15), (1, 2));
        assert_eq!(*A.get(a, "m").unwrap(), 5);
        // Wrong registry, freed, foreign, NULL.
        let e = A.get(b, "m").unwrap_err();
        assert_eq!(e.status, AagcStatus::AAGC_INVALID_HANDLE);
        assert!(e.msg.contains("AagcSession handle"), "{}", e.msg);
        assert_eq!(*A.remove(a, "m").unwrap(), 5);
        assert_eq!(
            A.get(a, "m").unwrap_err().status,
            AagcStatus::AAGC_INVALID_HANDLE
        );
        assert_eq!(
            A.remove(a, "m").unwrap_err().status,
            AagcStatus::AAGC_INVALID_HANDLE
        );
        let foreign = &b as *const usize as usize;
        assert_eq!(
            B.get(foreign, "s").unwrap_err().status,
            AagcStatus::AAGC_INVALID_HANDLE
        );
        assert_eq!(
            B.get(0, "s").unwrap_err().status,
            AagcStatus::AAGC_NULL_ARGUMENT
        );
        let c = A.insert(7);
        assert!(c > a, "a new object never gets a freed token");
        assert_eq!(A.len(), 1);
        A.remove(c, "m").unwrap();
        B.remove(b, "s").unwrap();
    }
}
