//! Status codes, the thread-local last error and the guard every entry point runs in.

use aagc_body::isolate::catch;
use std::cell::RefCell;
use std::ffi::{CStr, c_char};

use aagc_onnx::OnnxError;
use aagc_runtime::RuntimeError;

/// The result of every fallible `aagc_` function. Values are explicit and never renumbered;
/// new codes are only ever appended.
#[repr(C)]
#[allow(non_camel_case_types)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AagcStatus {
    /// Success.
    AAGC_OK = 0,
    /// A required pointer argument was NULL.
    AAGC_NULL_ARGUMENT = 1,
    /// A buffer is too small or a length does not match (for example the capacity given to
    /// `aagc_session_flush`).
    AAGC_BAD_LENGTH = 2,
    /// A value is out of its domain: NaN or infinity, a quaternion that is not unit within
    /// 1e-3, a matrix that is not a rotation within 1e-3, an unknown kind or option, a
    /// lookahead a causal model cannot use.
    AAGC_BAD_VALUE = 3,
    /// A file could not be opened or read.
    AAGC_IO = 4,
    /// The file is not a model libaagc reads (truncated, not ONNX, wrong op domain or
    /// version, missing or bad metadata).
    AAGC_BAD_MODEL = 5,
    /// The call is not allowed in the object's current state (calibration not finished or
    /// already finished, push after flush without reset, ...).
    AAGC_WRONG_STATE = 6,
    /// The handle is not a live handle of the expected type: already freed, never created by
    /// libaagc, or a handle of another type.
    AAGC_INVALID_HANDLE = 7,
    /// A Rust panic was caught at the boundary (a bug in libaagc: please report it with the
    /// message).
    AAGC_PANIC = 8,
    /// An internal error that is not the caller's fault (a bug in libaagc).
    AAGC_INTERNAL = 9,
}

use AagcStatus::*;

impl AagcStatus {
    /// The constant's name, e.g. `"AAGC_BAD_VALUE"`.
    pub fn name(self) -> &'static str {
        // The C strings are ASCII.
        self.c_name().to_str().unwrap_or("AAGC_UNKNOWN_STATUS")
    }

    /// The constant's name as a static C string.
    pub fn c_name(self) -> &'static CStr {
        match self {
            AAGC_OK => c"AAGC_OK",
            AAGC_NULL_ARGUMENT => c"AAGC_NULL_ARGUMENT",
            AAGC_BAD_LENGTH => c"AAGC_BAD_LENGTH",
            AAGC_BAD_VALUE => c"AAGC_BAD_VALUE",
            AAGC_IO => c"AAGC_IO",
            AAGC_BAD_MODEL => c"AAGC_BAD_MODEL",
            AAGC_WRONG_STATE => c"AAGC_WRONG_STATE",
            AAGC_INVALID_HANDLE => c"AAGC_INVALID_HANDLE",
            AAGC_PANIC => c"AAGC_PANIC",
            AAGC_INTERNAL => c"AAGC_INTERNAL",
        }
    }
}

/// Every status, in value order (module-level, not an associated constant, so that cbindgen
/// does not export it as a macro).
pub const ALL_STATUSES: [AagcStatus; 10] = [
    AAGC_OK,
    AAGC_NULL_ARGUMENT,
    AAGC_BAD_LENGTH,
    AAGC_BAD_VALUE,
    AAGC_IO,
    AAGC_BAD_MODEL,
    AAGC_WRONG_STATE,
    AAGC_INVALID_HANDLE,
    AAGC_PANIC,
    AAGC_INTERNAL,
];

/// A failed call: the status to return and the message for `aagc_last_error`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct FfiError {
    pub status: AagcStatus,
    pub msg: String,
}

impl FfiError {
    pub fn new(status: AagcStatus, msg: impl Into<String>) -> Self {
        FfiError {
            status,
            msg: msg.into(),
        }
    }

    /// `AAGC_NULL_ARGUMENT` naming the argument.
    pub fn null(arg: &str) -> Self {
        FfiError::new(AAGC_NULL_ARGUMENT, format!("`{arg}` is NULL"))
    }

    /// `AAGC_BAD_VALUE`.
    pub fn value(msg: impl Into<String>) -> Self {
        FfiError::new(AAGC_BAD_VALUE, msg)
    }

    /// `AAGC_WRONG_STATE`.
    pub fn state(msg: impl Into<String>) -> Self {
        FfiError::new(AAGC_WRONG_STATE, msg)
    }

    /// For an `AAGC_WRONG_STATE` error, names the C function that gets out of that state
    /// (the runtime's messages name its operations, not the C entry points).
    pub fn hint_state(mut self, c_function: &str) -> Self {
        if self.status == AAGC_WRONG_STATE {
            self.msg = format!("{} ({c_function})", self.msg);
        }
        self
    }
}

impl From<RuntimeError> for FfiError {
    fn from(e: RuntimeError) -> Self {
        let status = match &e {
            RuntimeError::Load {
                source: OnnxError::Io { .. },
                ..
            } => AAGC_IO,
            RuntimeError::Load { .. } | RuntimeError::Tract { .. } => AAGC_BAD_MODEL,
            RuntimeError::Input { .. } => AAGC_BAD_VALUE,
            RuntimeError::State { .. } => AAGC_WRONG_STATE,
            RuntimeError::Capacity { .. } => AAGC_BAD_LENGTH,
            _ => AAGC_INTERNAL,
        };
        // A load error names its file once already (`RuntimeError::Load`'s display).
        FfiError::new(status, e.to_string())
    }
}

/// Result of the bodies of the entry points.
pub(crate) type FfiResult<T = ()> = Result<T, FfiError>;

thread_local! {
    /// The calling thread's last error message (`None`: no error since the start or the last
    /// `aagc_clear_last_error`).
    static LAST_ERROR: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Records `msg` as the calling thread's last error (NUL bytes replaced by spaces so the C
/// string is the whole message).
pub(crate) fn set_last_error(msg: String) {
    let msg = if msg.contains('\0') {
        msg.replace('\0', " ")
    } else {
        msg
    };
    LAST_ERROR.with(|e| *e.borrow_mut() = Some(msg));
}

/// The calling thread's last error message, if any.
pub fn last_error_message() -> Option<String> {
    LAST_ERROR.with(|e| e.borrow().clone())
}

/// Runs the body of the entry point `name`: its error or a caught panic becomes the status
/// and the thread's last error (`"<name>: <message>"`); success leaves the last error as it
/// was.
pub(crate) fn guard(name: &str, body: impl FnOnce() -> FfiResult) -> AagcStatus {
    // A panic is caught without the hook printing it into the host's stderr: the last error
    // is its one report.
    let (status, msg) = match catch(body) {
        Ok(Ok(())) => return AAGC_OK,
        Ok(Err(e)) => (e.status, e.msg),
        Err(text) => (AAGC_PANIC, format!("panic (a bug in libaagc): {text}")),
    };
    // Formatting cannot panic short of allocation failure, which aborts anyway.
    set_last_error(format!("{name}: {msg}"));
    status
}

/// Runs `body` for an entry point that cannot return a status; a panic is recorded as the
/// last error and `fallback` is returned.
pub(crate) fn guard_value<T>(name: &str, fallback: T, body: impl FnOnce() -> T) -> T {
    match catch(body) {
        Ok(v) => v,
        Err(text) => {
            set_last_error(format!("{name}: panic (a bug in libaagc): {text}"));
            fallback
        }
    }
}

/// Copies the calling thread's last error message into `buf`.
///
/// Writes at most `len - 1` bytes of the message and a terminating NUL (nothing when `buf` is
/// NULL or `len` is 0) and returns the message's full length in bytes, without the NUL (0 when
/// there is no error). A message longer than `len - 1` is cut, at a UTF-8 character boundary
/// (so the copy is valid UTF-8, possibly a few bytes shorter than `len - 1`); call again with
/// a larger buffer (`returned + 1` bytes) to get all of it.
///
/// Every failing `aagc_` call sets the message (UTF-8, starting with the function's name); a
/// successful call leaves it unchanged.
///
/// # Ownership and threads
/// The caller owns `buf`. The message is per thread: each thread sees only its own errors.
///
/// # Safety
/// `buf`, when not NULL, must point to `len` writable bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_last_error(buf: *mut c_char, len: usize) -> usize {
    guard_value("aagc_last_error", 0, || {
        LAST_ERROR.with(|e| {
            let e = e.borrow();
            let Some(msg) = e.as_deref() else {
                if !buf.is_null() && len > 0 {
                    // SAFETY: the caller guarantees `len >= 1` writable bytes at `buf`.
                    unsafe { buf.write(0) };
                }
                return 0;
            };
            if !buf.is_null() && len > 0 {
                // Cut at a character boundary: the copy is always valid UTF-8.
                let mut n = msg.len().min(len - 1);
                while !msg.is_char_boundary(n) {
                    n -= 1;
                }
                // SAFETY: `n + 1 <= len` bytes are writable at `buf` (the caller's contract);
                // `msg` is a live Rust string that does not overlap the caller's buffer.
                unsafe {
                    std::ptr::copy_nonoverlapping(msg.as_ptr().cast::<c_char>(), buf, n);
                    buf.add(n).write(0);
                }
            }
            msg.len()
        })
    })
}

/// Forgets the calling thread's last error: `aagc_last_error` returns 0 until the next
/// failing call on this thread. Thread-safe; affects only the calling thread.
#[unsafe(no_mangle)]
pub extern "C" fn aagc_clear_last_error() {
    guard_value("aagc_clear_last_error", (), || {
        LAST_ERROR.with(|e| *e.borrow_mut() = None)
    })
}

/// The name of a status value, e.g. `"AAGC_BAD_VALUE"`; `"AAGC_UNKNOWN_STATUS"` for a value
/// that is no status.
///
/// Returns a static NUL-terminated string: never NULL, never to be freed. Takes an `int32_t`
/// (not the enum) so any integer is safe to pass. Thread-safe.
#[unsafe(no_mangle)]
pub extern "C" fn aagc_status_name(status: i32) -> *const c_char {
    const UNKNOWN: &CStr = c"AAGC_UNKNOWN_STATUS";
    guard_value("aagc_status_name", UNKNOWN.as_ptr(), || match ALL_STATUSES
        .iter()
        .find(|s| **s as i32 == status)
    {
        Some(s) => s.c_name().as_ptr(),
        None => UNKNOWN.as_ptr(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_values_are_the_documented_ones() {
        let want = [
            ("AAGC_OK", 0),
            ("AAGC_NULL_ARGUMENT", 1),
            ("AAGC_BAD_LENGTH", 2),
            ("AAGC_BAD_VALUE", 3),
            ("AAGC_IO", 4),
            ("AAGC_BAD_MODEL", 5),
            ("AAGC_WRONG_STATE", 6),
            ("AAGC_INVALID_HANDLE", 7),
            ("AAGC_PANIC", 8),
            ("AAGC_INTERNAL", 9),
        ];
        for (s, (name, value)) in ALL_STATUSES.iter().zip(want) {
            assert_eq!((s.name(), *s as i32), (name, value));
            // SAFETY: aagc_status_name returns a static C string.
            let c = unsafe { CStr::from_ptr(aagc_status_name(value)) };
            assert_eq!(c.to_str().unwrap(), name);
        }
        for bad in [-1, 10, i32::MAX, i32::MIN] {
            // SAFETY: as above.
            let c = unsafe { CStr::from_ptr(aagc_status_name(bad)) };
            assert_eq!(c.to_str().unwrap(), "AAGC_UNKNOWN_STATUS");
        }
    }

    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        aagc_clear_last_error();
        let s = guard("aagc_test", || panic!("boom {}", 42));
        assert_eq!(s, AAGC_PANIC);
        let m = last_error_message().unwrap();
        assert!(
            m.starts_with("aagc_test: panic") && m.contains("boom 42"),
            "{m}"
        );
        // A successful call leaves the message; an error replaces it.
        assert_eq!(guard("aagc_ok", || Ok(())), AAGC_OK);
        assert_eq!(last_error_message().unwrap(), m);
        let s = guard("aagc_x", || Err(FfiError::null("out")));
        assert_eq!(s, AAGC_NULL_ARGUMENT);
        assert_eq!(last_error_message().unwrap(), "aagc_x: `out` is NULL");
        assert_eq!(guard_value("aagc_v", 7, || panic!("p")), 7);
        assert!(last_error_message().unwrap().starts_with("aagc_v: panic"));
    }

    #[test]
    fn last_error_copies_truncates_and_reports_the_full_length() {
        set_last_error("abc\0def".to_string());
        let mut buf = [b'x' as c_char; 8];
        let cases: [(usize, &str); 4] = [(8, "abc def"), (4, "abc"), (1, ""), (0, "")];
        for (len, want) in cases {
            buf.fill(b'x' as c_char);
            // SAFETY: `len <= buf.len()` writable bytes.
            let n = unsafe { aagc_last_error(buf.as_mut_ptr(), len) };
            assert_eq!(n, 7);
            if len > 0 {
                // SAFETY: the function NUL-terminated the buffer.
                let got = unsafe { CStr::from_ptr(buf.as_ptr()) };
                assert_eq!(got.to_str().unwrap(), want);
            } else {
                assert_eq!(buf[0], b'x' as c_char, "len 0 writes nothing");
            }
        }
        // SAFETY: NULL is allowed.
        assert_eq!(unsafe { aagc_last_error(std::ptr::null_mut(), 100) }, 7);
        aagc_clear_last_error();
        // SAFETY: 8 writable bytes.
        assert_eq!(unsafe { aagc_last_error(buf.as_mut_ptr(), 8) }, 0);
        assert_eq!(buf[0], 0);
        // Per thread: another thread sees its own (empty) message.
        set_last_error("mine".into());
        let other = std::thread::spawn(last_error_message).join().unwrap();
        assert_eq!(other, None);
    }

    #[test]
    fn last_error_cuts_at_a_character_boundary() {
        // "ab" then "°" (2 bytes) then "€" (3 bytes): every buffer length gives valid UTF-8,
        // the longest prefix of whole characters that fits.
        let msg = "ab°€";
        set_last_error(msg.to_string());
        for len in 1..=msg.len() + 1 {
            let mut buf = vec![b'x' as c_char; len];
            // SAFETY: `len` writable bytes.
            let n = unsafe { aagc_last_error(buf.as_mut_ptr(), len) };
            assert_eq!(n, msg.len());
            // SAFETY: the function NUL-terminated the buffer.
            let got = unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str();
            let got = got.unwrap_or_else(|e| panic!("len {len}: not UTF-8: {e}"));
            let want = (0..len).rev().find(|&k| msg.is_char_boundary(k)).unwrap();
            assert_eq!(got, &msg[..want], "len {len}");
        }
    }
}
