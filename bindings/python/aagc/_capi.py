"""ctypes declarations of the libaagc C API (`include/aagc.h`) and the library loader.

Private: use the classes of `aagc`. Struct layouts mirror the header exactly (checked by
`tests/test_bindings.py::test_struct_sizes` against the sizes the header implies).
"""

import ctypes
import os
import sys
from ctypes import (
    POINTER,
    c_char,
    c_char_p,
    c_double,
    c_float,
    c_int,
    c_int32,
    c_size_t,
    c_uint8,
    c_uint32,
    c_uint64,
    c_void_p,
)
from pathlib import Path

NUM_SENSORS = 6
NUM_NODES = 15
NUM_JOINTS = 24


# Handles are opaque tokens (never dereferenced), passed as void pointers.
Handle = c_void_p


class AagcModelInfo(ctypes.Structure):
    _fields_ = [
        ("hidden", c_uint32),
        ("layers", c_uint32),
        ("nodes", c_uint32),
        ("bidirectional", c_uint32),
        ("fps", c_double),
        ("has_root", c_uint32),
        ("reserved", c_uint32),
    ]


class AagcFrame(ctypes.Structure):
    _fields_ = [
        ("orientation_kind", c_uint32),
        ("orientation", (c_float * 9) * NUM_SENSORS),
        ("acceleration", (c_float * 3) * NUM_SENSORS),
    ]


class AagcPose(ctypes.Structure):
    _fields_ = [
        ("frame", c_uint64),
        ("nodes", (c_float * 9) * NUM_NODES),
        ("global_", (c_float * 9) * NUM_JOINTS),
        ("local", (c_float * 9) * NUM_JOINTS),
        ("local_quat_wxyz", (c_float * 4) * NUM_JOINTS),
        ("positions", (c_float * 3) * NUM_JOINTS),
        ("has_root", c_uint32),
        ("contact", c_float * 2),
        ("root_velocity", c_float * 3),
        ("translation", c_float * 3),
    ]


class AagcCalibrationOptions(ctypes.Structure):
    _fields_ = [
        ("up", c_double * 3),
        ("gravity", c_double),
        ("max_spread_deg", c_double),
        ("max_rest_acc", c_double),
        ("gravity_included", c_uint32),
        ("acc_frame", c_uint32),
        ("acc_offset", c_uint32),
        ("min_held_frames", c_uint32),
    ]


class AagcHeading(ctypes.Structure):
    _fields_ = [
        ("kind", c_uint32),
        ("sensor", c_uint32),
        ("facing", c_double * 3),
        ("r_mi", c_double * 9),
    ]


class AagcCalibrationParts(ctypes.Structure):
    _fields_ = [
        ("r_mi", c_double * 9),
        ("r_sb", (c_double * 9) * NUM_SENSORS),
        ("acc_offset", (c_double * 3) * NUM_SENSORS),
    ]


def _library_name():
    if sys.platform == "darwin":
        return "libaagc.dylib"
    if sys.platform == "win32":
        return "aagc.dll"
    return "libaagc.so"


HERE = Path(__file__).resolve().parent
# The checkout this file is in, if it is in one (bindings/python/aagc/_capi.py).
REPO = next((p for p in list(HERE.parents)[2:3] if (p / "Cargo.toml").is_file()), None)


def find_library():
    """The path of libaagc: `$AAGC_LIB` if set; else the copy inside this package (an
    installed wheel); else, in a checkout, the newer of `target/release` and `target/debug`;
    else the bare name for the system loader (`LD_LIBRARY_PATH`, installed copies)."""
    env = os.environ.get("AAGC_LIB")
    if env:
        return env
    name = _library_name()
    bundled = HERE / name
    if bundled.is_file():
        return str(bundled)
    if REPO is not None:
        found = [REPO / "target" / d / name for d in ("release", "debug")]
        found = [p for p in found if p.is_file()]
        if found:
            return str(max(found, key=lambda p: p.stat().st_mtime))
    return name


_LIB = None


def lib():
    """The loaded library with its prototypes declared (loaded on first use)."""
    global _LIB
    if _LIB is not None:
        return _LIB
    path = find_library()
    try:
        L = ctypes.CDLL(path)
    except OSError as e:
        raise OSError(
            f"cannot load libaagc from {path!r} ({e}); install the wheel (it bundles the "
            "library: bindings/python/README.md), or build it with "
            "`cargo build --release -p aagc-ffi` and set AAGC_LIB to its path"
        ) from e
    status = c_int
    out_handle = POINTER(Handle)
    protos = {
        "aagc_last_error": (c_size_t, [POINTER(c_char), c_size_t]),
        "aagc_clear_last_error": (None, []),
        "aagc_status_name": (c_char_p, [c_int32]),
        "aagc_version": (c_char_p, []),
        "aagc_model_load": (status, [c_char_p, out_handle]),
        "aagc_model_load_bytes": (status, [c_char_p, c_size_t, out_handle]),
        "aagc_model_load_with_precision": (status, [c_char_p, c_uint32, out_handle]),
        "aagc_model_load_bytes_with_precision": (
            status,
            [c_char_p, c_size_t, c_uint32, out_handle],
        ),
        "aagc_model_free": (status, [Handle]),
        "aagc_model_info": (status, [Handle, POINTER(AagcModelInfo)]),
        "aagc_model_run": (
            status,
            [Handle, POINTER(AagcFrame), c_size_t, Handle, POINTER(AagcPose)],
        ),
        "aagc_session_new": (status, [Handle, c_uint32, out_handle]),
        "aagc_session_free": (status, [Handle]),
        "aagc_session_reset": (status, [Handle]),
        "aagc_session_set_threads": (status, [Handle, c_uint32]),
        "aagc_session_latency": (status, [Handle, POINTER(c_uint32), POINTER(c_double)]),
        "aagc_session_pending": (status, [Handle, POINTER(c_size_t)]),
        "aagc_session_push": (
            status,
            [Handle, POINTER(AagcFrame), POINTER(AagcPose), POINTER(c_uint8)],
        ),
        "aagc_session_flush": (status, [Handle, POINTER(AagcPose), c_size_t, POINTER(c_size_t)]),
        "aagc_session_push_at": (
            status,
            [Handle, c_double, POINTER(AagcFrame), POINTER(AagcPose), c_size_t, POINTER(c_size_t)],
        ),
        "aagc_session_push_at_capacity": (status, [Handle, POINTER(c_size_t)]),
        "aagc_session_set_max_gap": (status, [Handle, c_double]),
        "aagc_sessions_push": (
            status,
            [POINTER(Handle), c_size_t, POINTER(AagcFrame), POINTER(AagcPose), POINTER(c_uint8)],
        ),
        "aagc_session_set_calibration": (status, [Handle, Handle]),
        "aagc_calibration_default_options": (status, [POINTER(AagcCalibrationOptions)]),
        "aagc_calibration_new": (status, [POINTER(AagcCalibrationOptions), out_handle]),
        "aagc_calibration_free": (status, [Handle]),
        "aagc_calibration_add_alignment_frame": (status, [Handle, POINTER(AagcFrame)]),
        "aagc_calibration_add_held_frame": (status, [Handle, c_uint32, POINTER(AagcFrame)]),
        "aagc_calibration_finish": (status, [Handle, POINTER(AagcHeading)]),
        "aagc_calibration_is_finished": (status, [Handle, POINTER(c_uint8)]),
        "aagc_calibration_parts": (status, [Handle, POINTER(AagcCalibrationParts)]),
        "aagc_calibration_from_parts": (
            status,
            [POINTER(AagcCalibrationOptions), POINTER(AagcCalibrationParts), out_handle],
        ),
        "aagc_calibration_apply": (status, [Handle, POINTER(AagcFrame), POINTER(AagcFrame)]),
    }
    for name, (res, args) in protos.items():
        f = getattr(L, name)
        f.restype = res
        f.argtypes = args
    _LIB = L
    return L
