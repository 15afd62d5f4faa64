//! `aagc_model_*`: loading an exported model.

use std::ffi::{CStr, c_char};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use aagc_runtime::{LoadOptions, Model};

use crate::error::{AagcStatus, FfiError, FfiResult, guard};
use crate::handles::Registry;
use crate::ptr::{Out, clear_handle_out, handle, token};
use crate::types::AagcModelInfo;

/// A loaded model (opaque). Immutable: one model serves any number of sessions on any number
/// of threads.
pub struct AagcModel {
    _opaque: [u8; 0],
}

/// The live models.
pub(crate) static MODELS: Registry<Model> = Registry::new("AagcModel", 1);

/// The model behind a handle argument.
pub(crate) fn model_of(model: *const AagcModel, arg: &str) -> FfiResult<Arc<Model>> {
    MODELS.get(token(model), arg)
}

/// A C path: bytes on Unix, UTF-8 elsewhere.
fn c_path(path: &CStr) -> FfiResult<PathBuf> {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(PathBuf::from(std::ffi::OsStr::from_bytes(path.to_bytes())))
    }
    #[cfg(not(unix))]
    {
        path.to_str()
            .map(PathBuf::from)
            .map_err(|e| FfiError::value(format!("`path` is not UTF-8: {e}")))
    }
}

/// `precision` of `aagc_model_load_with_precision`: the recurrent weights in f32, as trained
/// (what `aagc_model_load` does).
pub const AAGC_PRECISION_F32: u32 = 0;
/// `precision`: the recurrent weights stored as bf16, f32 arithmetic: half the bytes, a
/// paper-sized push ~0.8× the f32 time on a 2-core machine, ~0.01° from f32 on the shipped
/// model (docs/benchmarks.md, "bf16 weights").
pub const AAGC_PRECISION_BF16: u32 = 1;

/// The load options of a C `precision` value.
fn load_options(precision: u32) -> FfiResult<LoadOptions> {
    let precision = match precision {
        AAGC_PRECISION_F32 => aagc_runtime::Precision::F32,
        AAGC_PRECISION_BF16 => aagc_runtime::Precision::Bf16,
        other => {
            return Err(FfiError::value(format!(
                "`precision` = {other}: expected AAGC_PRECISION_F32 (0) or AAGC_PRECISION_BF16 \
                 (1)"
            )));
        }
    };
    Ok(LoadOptions {
        precision,
        ..LoadOptions::default()
    })
}

/// Loads a model file written by `aagc export` (ONNX with the `ai.aagc` domain).
///
/// - `path`: NUL-terminated file name (bytes on Unix, UTF-8 on Windows); borrowed for the
///   call. Must not be NULL.
/// - `out`: receives the new handle, owned by the caller, to be released with
///   `aagc_model_free`; set to NULL on failure. Must not be NULL.
///
/// Returns `AAGC_IO` (missing or unreadable file), `AAGC_BAD_MODEL` (truncated, not ONNX,
/// wrong domain, version or metadata), `AAGC_NULL_ARGUMENT`.
///
/// Thread-safe.
///
/// # Safety
/// `path` is NULL or a NUL-terminated string; `out` is NULL or points to a writable
/// `AagcModel *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_load(
    path: *const c_char,
    out: *mut *mut AagcModel,
) -> AagcStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe { load_path("aagc_model_load", path, AAGC_PRECISION_F32, out) }
}

/// `aagc_model_load` with the recurrent weights stored in `precision` (`AAGC_PRECISION_F32`
/// or `AAGC_PRECISION_BF16`); every session made from the model uses them.
///
/// Returns what `aagc_model_load` returns, and `AAGC_BAD_VALUE` for another `precision`
/// (naming it).
///
/// Thread-safe.
///
/// # Safety
/// As `aagc_model_load`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_load_with_precision(
    path: *const c_char,
    precision: u32,
    out: *mut *mut AagcModel,
) -> AagcStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe { load_path("aagc_model_load_with_precision", path, precision, out) }
}

/// The body of `aagc_model_load` and `aagc_model_load_with_precision`.
///
/// # Safety
/// As `aagc_model_load`.
unsafe fn load_path(
    name: &'static str,
    path: *const c_char,
    precision: u32,
    out: *mut *mut AagcModel,
) -> AagcStatus {
    guard(name, || {
        // SAFETY: `out` is NULL or writable (the caller's contract).
        unsafe { clear_handle_out(out) };
        let out = Out::new(out, "out")?;
        if path.is_null() {
            return Err(FfiError::null("path"));
        }
        let options = load_options(precision)?;
        // SAFETY: non-NULL and NUL-terminated by the caller's contract.
        let path = c_path(unsafe { CStr::from_ptr(path) })?;
        let model = Model::load(&path, options)?;
        let t = MODELS.insert(model);
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(handle(t)) };
        Ok(())
    })
}

/// Loads a model from the bytes of an `aagc export` file held in memory: for a model shipped
/// where the C API cannot open it by path (inside an Android APK, a Unity `TextAsset`, an
/// embedded resource, a download).
///
/// - `bytes`: caller-owned, read during the call only (the library keeps no pointer to it: it
///   may be freed as soon as the call returns). May be NULL only when `len` is 0.
/// - `len`: the number of bytes.
/// - `out`: receives the new handle, owned by the caller, to be released with
///   `aagc_model_free`; set to NULL on failure. Must not be NULL.
///
/// Returns `AAGC_BAD_MODEL` for bytes that are not a model (truncated, not ONNX, wrong domain,
/// version or metadata; messages name the model `<memory>`), `AAGC_NULL_ARGUMENT`. The model
/// behaves exactly as one loaded from a file with the same bytes.
///
/// Thread-safe.
///
/// # Safety
/// `bytes` is NULL or points to `len` readable bytes; `out` is NULL or points to a writable
/// `AagcModel *`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_load_bytes(
    bytes: *const u8,
    len: usize,
    out: *mut *mut AagcModel,
) -> AagcStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe { load_bytes("aagc_model_load_bytes", bytes, len, AAGC_PRECISION_F32, out) }
}

/// `aagc_model_load_bytes` with the recurrent weights stored in `precision`
/// (`AAGC_PRECISION_F32` or `AAGC_PRECISION_BF16`).
///
/// Returns what `aagc_model_load_bytes` returns, and `AAGC_BAD_VALUE` for another
/// `precision`.
///
/// Thread-safe.
///
/// # Safety
/// As `aagc_model_load_bytes`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_load_bytes_with_precision(
    bytes: *const u8,
    len: usize,
    precision: u32,
    out: *mut *mut AagcModel,
) -> AagcStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe {
        load_bytes(
            "aagc_model_load_bytes_with_precision",
            bytes,
            len,
            precision,
            out,
        )
    }
}

/// The body of `aagc_model_load_bytes` and `aagc_model_load_bytes_with_precision`.
///
/// # Safety
/// As `aagc_model_load_bytes`.
unsafe fn load_bytes(
    name: &'static str,
    bytes: *const u8,
    len: usize,
    precision: u32,
    out: *mut *mut AagcModel,
) -> AagcStatus {
    guard(name, || {
        // SAFETY: `out` is NULL or writable (the caller's contract).
        unsafe { clear_handle_out(out) };
        let out = Out::new(out, "out")?;
        let data: &[u8] = if len == 0 {
            &[]
        } else if bytes.is_null() {
            return Err(FfiError::null("bytes"));
        } else {
            // SAFETY: non-NULL and `len` readable bytes by the caller's contract; `u8` has no
            // alignment or validity requirement; the slice does not outlive the call.
            unsafe { std::slice::from_raw_parts(bytes, len) }
        };
        let options = load_options(precision)?;
        let model = Model::from_bytes(data, Path::new("<memory>"), options)?;
        let t = MODELS.insert(model);
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(handle(t)) };
        Ok(())
    })
}

/// Releases a model. NULL is allowed (no-op, `AAGC_OK`). Sessions made from it stay valid
/// (they keep what they need). A handle that was already freed, or was never a model, gives
/// `AAGC_INVALID_HANDLE` and changes nothing.
///
/// Thread-safe; a call running on the model in another thread finishes normally.
///
/// # Safety
/// None beyond passing a value received from `aagc_model_load` (any other value is detected).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_free(model: *mut AagcModel) -> AagcStatus {
    guard("aagc_model_free", || {
        if !model.is_null() {
            drop(MODELS.remove(token(model), "model")?);
        }
        Ok(())
    })
}

/// Writes the model's sizes and facts to `*out` (caller-owned, must not be NULL). `model`
/// must be a live handle (not NULL). Thread-safe.
///
/// # Safety
/// `out` is NULL or points to a writable `AagcModelInfo`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn aagc_model_info(
    model: *const AagcModel,
    out: *mut AagcModelInfo,
) -> AagcStatus {
    guard("aagc_model_info", || {
        let out = Out::new(out, "out")?;
        let m = model_of(model, "model")?;
        let meta = m.metadata();
        let c = &meta.config;
        let u32_of = |v: usize, what: &str| {
            u32::try_from(v).map_err(|_| {
                FfiError::new(AagcStatus::AAGC_INTERNAL, format!("{what} {v} exceeds u32"))
            })
        };
        let info = AagcModelInfo {
            hidden: u32_of(c.hidden, "hidden")?,
            layers: u32_of(c.layers, "layers")?,
            nodes: u32_of(c.nodes, "nodes")?,
            bidirectional: u32::from(c.bidirectional),
            fps: meta.fps,
            has_root: u32::from(m.root_head().is_some()),
            reserved: 0,
        };
        // SAFETY: checked non-NULL, writable by the caller's contract.
        unsafe { out.write(info) };
        Ok(())
    })
}
