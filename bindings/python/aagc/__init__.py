"""Python bindings of libaagc (ctypes over the C API of `include/aagc.h`), numpy in and out.

Full-body pose from six IMUs, one frame at a time::

    import aagc
    with aagc.Model("model.onnx") as model, aagc.Session(model, lookahead=5) as s:
        for ori, acc in frames:                  # ori [6, 4] wxyz or [6, 3, 3]; acc [6, 3]
            pose = s.push(ori, acc)              # the pose of frame t - 5, or None
            if pose is not None:
                print(pose.frame, pose.positions[20])
        rest = s.flush()                         # the last 5 poses

Frames and units (as the C API): SMPL world axes (+Y up, +Z the subject's front, +X the
subject's left, right-handed), metres, m/s². Orientations map sensor to world; quaternions are
**wxyz**; matrices are row-major as numpy stores them (`ori[k] @ v` maps sensor coordinates to
world). Sensor order: left forearm, right forearm, left shank, right shank, head, pelvis.
Without a calibration the input is calibrated data (each sensor's bone global rotation and
free acceleration); with a `Calibration` attached, raw sensor data.

The library is found through `$AAGC_LIB` (a path), else the newer of `target/release` and
`target/debug` of this checkout (`cargo build -p aagc-ffi`), else the system loader.

Every failure raises `AagcError` with the C status (`Status`) and the library's
thread-local message. Shapes are checked here (`Status.BAD_LENGTH`); values (NaN, non-unit
quaternions, ...) by the library (`Status.BAD_VALUE`).

Thread safety (the C API's): a `Model` is shared by any number of sessions on any threads;
each `Session` is one stream (calls on one session are serialised by the library). ctypes
releases the GIL during calls, so sessions on several Python threads run in parallel.
"""

from __future__ import annotations

import ctypes
import enum
import os
from ctypes import byref, c_double, c_size_t, c_uint8, c_uint32
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple, TypeVar, Union

import numpy as np
from numpy.typing import ArrayLike

from . import _capi
from ._capi import NUM_JOINTS, NUM_NODES, NUM_SENSORS, find_library

__all__ = [
    "AagcError",
    "AccFrame",
    "Calibration",
    "CalibrationParts",
    "Heading",
    "HeldPose",
    "Model",
    "ModelInfo",
    "NODE_JOINTS",
    "NUM_JOINTS",
    "NUM_NODES",
    "NUM_SENSORS",
    "Precision",
    "Pose",
    "Session",
    "Status",
    "find_library",
    "push_sessions",
    "version",
]

# SMPL joint index of each of the 15 graph nodes (the order of `Pose.nodes`).
NODE_JOINTS = (1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19)

ORIENTATION_QUAT_WXYZ = 0
ORIENTATION_MATRIX = 1


class Status(enum.IntEnum):
    """`AagcStatus` (explicit values, never renumbered)."""

    OK = 0
    NULL_ARGUMENT = 1
    BAD_LENGTH = 2
    BAD_VALUE = 3
    IO = 4
    BAD_MODEL = 5
    WRONG_STATE = 6
    INVALID_HANDLE = 7
    PANIC = 8
    INTERNAL = 9


class Precision(enum.IntEnum):
    """How a model stores its recurrent weights (`AAGC_PRECISION_F32`, `AAGC_PRECISION_BF16`):
    f32 as trained, or bf16 with f32 arithmetic (half the bytes; faster streaming of large
    models)."""

    F32 = 0
    BF16 = 1


class HeldPose(enum.IntEnum):
    """The pose held during calibration (`AAGC_TPOSE`, `AAGC_NPOSE`)."""

    TPOSE = 0
    NPOSE = 1


class AagcError(Exception):
    """A libaagc call failed: `status` (a `Status`, or the raw int for an unknown value) and
    `message` (the library's last-error text for this thread, or the binding's own)."""

    def __init__(self, status: Union[Status, int], message: str) -> None:
        try:
            status = Status(status)
        except ValueError:
            pass
        self.status = status
        self.message = message
        name = status.name if isinstance(status, Status) else str(status)
        super().__init__(f"{name}: {message}")


def _last_error() -> str:
    lib = _capi.lib()
    n = lib.aagc_last_error(None, 0)
    buf = ctypes.create_string_buffer(n + 1)
    lib.aagc_last_error(buf, n + 1)
    return buf.value.decode("utf-8", "replace")


def _check(status: int) -> None:
    if status != Status.OK:
        raise AagcError(status, _last_error())


def version() -> str:
    """The library's version string (`aagc_version`, e.g. "0.1.0")."""
    return _capi.lib().aagc_version().decode()


@dataclass(frozen=True)
class ModelInfo:
    """`AagcModelInfo`: hidden size, LSTM layers, graph nodes, bidirectional, frame rate (Hz),
    and whether the model has a root-motion head (poses then carry `translation`)."""

    hidden: int
    layers: int
    nodes: int
    bidirectional: bool
    fps: float
    has_root: bool = False


@dataclass
class Pose:
    """The pose of one frame (`AagcPose`), float32 arrays.

    - `frame`: index of the frame (0 = first frame pushed since creation or reset);
    - `nodes [15, 3, 3]`: the graph nodes' global rotations relative to the pelvis sensor
      (order `NODE_JOINTS`);
    - `global_ [24, 3, 3]`: world-frame global rotations of the 24 SMPL joints (`global` in C);
    - `local [24, 3, 3]`: SMPL local rotations (child relative to parent; non-predicted joints
      identity), ready for an SMPL-style rig;
    - `local_quat_wxyz [24, 4]`: the same as wxyz quaternions;
    - `positions [24, 3]`: joint positions by FK on the SMPL neutral skeleton, world axes,
      metres, pelvis at the origin (add `translation` to place the body in the world);
    - with a model that has a root-motion head (`aagc fit-root`; else `None`):
      `contact [2]` the probability that the left and right foot are planted,
      `root_velocity [3]` (world axes, m/s) and `translation [3]`, the root's position (world
      axes, metres, from the origin at the first frame since creation or reset).
    """

    frame: int
    nodes: np.ndarray
    global_: np.ndarray
    local: np.ndarray
    local_quat_wxyz: np.ndarray
    positions: np.ndarray
    contact: Optional[np.ndarray] = None
    root_velocity: Optional[np.ndarray] = None
    translation: Optional[np.ndarray] = None

    @staticmethod
    def _from_c(p: _capi.AagcPose) -> Pose:
        def arr(field, shape):
            return np.ctypeslib.as_array(field).reshape(shape).copy()

        return Pose(
            frame=int(p.frame),
            nodes=arr(p.nodes, (NUM_NODES, 3, 3)),
            global_=arr(p.global_, (NUM_JOINTS, 3, 3)),
            local=arr(p.local, (NUM_JOINTS, 3, 3)),
            local_quat_wxyz=arr(p.local_quat_wxyz, (NUM_JOINTS, 4)),
            positions=arr(p.positions, (NUM_JOINTS, 3)),
            contact=arr(p.contact, (2,)) if p.has_root else None,
            root_velocity=arr(p.root_velocity, (3,)) if p.has_root else None,
            translation=arr(p.translation, (3,)) if p.has_root else None,
        )


def _frame(orientation: ArrayLike, acceleration: ArrayLike) -> _capi.AagcFrame:
    """An `AagcFrame` from `orientation` `[6, 4]` (wxyz) or `[6, 3, 3]` / `[6, 9]` (row-major)
    and `acceleration` `[6, 3]` (m/s²)."""
    ori = np.asarray(orientation, dtype=np.float32)
    acc = np.asarray(acceleration, dtype=np.float32)
    f = _capi.AagcFrame()
    if ori.shape == (NUM_SENSORS, 4):
        f.orientation_kind = ORIENTATION_QUAT_WXYZ
        np.ctypeslib.as_array(f.orientation)[:, :4] = ori
    elif ori.shape in ((NUM_SENSORS, 3, 3), (NUM_SENSORS, 9)):
        f.orientation_kind = ORIENTATION_MATRIX
        np.ctypeslib.as_array(f.orientation)[:] = ori.reshape(NUM_SENSORS, 9)
    else:
        raise AagcError(
            Status.BAD_LENGTH,
            f"orientation has shape {ori.shape}, expected [6, 4] (wxyz) or [6, 3, 3]",
        )
    if acc.shape != (NUM_SENSORS, 3):
        raise AagcError(Status.BAD_LENGTH, f"acceleration has shape {acc.shape}, expected [6, 3]")
    np.ctypeslib.as_array(f.acceleration)[:] = acc
    return f


def _sequence(orientations: ArrayLike, accelerations: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """`T` frames as float32 arrays, their shapes checked: `[T, 6, 4]` or `[T, 6, 3, 3]` and
    `[T, 6, 3]` (each frame's own shape is checked by `_frame`)."""
    ori = np.asarray(orientations, dtype=np.float32)
    acc = np.asarray(accelerations, dtype=np.float32)
    if ori.ndim not in (3, 4) or acc.ndim != 3 or len(ori) != len(acc):
        raise AagcError(
            Status.BAD_LENGTH,
            f"orientations {ori.shape} and accelerations {acc.shape}: expected [T, 6, 4] or "
            "[T, 6, 3, 3] and [T, 6, 3] with the same T",
        )
    return ori, acc


_H = TypeVar("_H", bound="_Handle")


class _Handle:
    """Owns one C handle; freed by `close()`, the context manager or garbage collection."""

    _free = None
    _kind = "handle"

    def __init__(self):
        self._h = None

    def _handle(self):
        if self._h is None:
            raise AagcError(Status.INVALID_HANDLE, f"the {self._kind} is closed")
        return self._h

    def close(self) -> None:
        """Frees the C object (idempotent)."""
        h, self._h = self._h, None
        if h is not None:
            _check(getattr(_capi.lib(), self._free)(h))

    def __enter__(self: _H) -> _H:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class Model(_Handle):
    """A loaded model file (`aagc export`, ONNX). Thread-safe; sessions keep what they need, so
    a model may be closed while its sessions live on."""

    _free = "aagc_model_free"
    _kind = "model"

    def __init__(
        self, path: Union[str, os.PathLike], precision: Precision = Precision.F32
    ) -> None:
        """Loads `path`; `precision` is how the recurrent weights are stored (`Precision`)."""
        super().__init__()
        h = _capi.Handle()
        _check(
            _capi.lib().aagc_model_load_with_precision(
                os.fsencode(path), int(precision), byref(h)
            )
        )
        self._h = h

    @classmethod
    def from_bytes(
        cls,
        data: Union[bytes, bytearray, memoryview],
        precision: Precision = Precision.F32,
    ) -> Model:
        """A model from the bytes of an `aagc export` file (`bytes`, `bytearray` or
        `memoryview`), e.g. read from a package or a download; errors name it `<memory>`. The
        bytes are copied by the call and may be dropped afterwards. `precision` as in
        `Model(path, precision)`."""
        data = bytes(data)
        m = cls.__new__(cls)
        _Handle.__init__(m)
        h = _capi.Handle()
        _check(
            _capi.lib().aagc_model_load_bytes_with_precision(
                data, len(data), int(precision), byref(h)
            )
        )
        m._h = h
        return m

    @property
    def info(self) -> ModelInfo:
        """The model's `ModelInfo`."""
        i = _capi.AagcModelInfo()
        _check(_capi.lib().aagc_model_info(self._handle(), byref(i)))
        return ModelInfo(
            int(i.hidden),
            int(i.layers),
            int(i.nodes),
            bool(i.bidirectional),
            float(i.fps),
            bool(i.has_root),
        )

    def run(
        self,
        orientations: ArrayLike,
        accelerations: ArrayLike,
        calibration: Optional[Calibration] = None,
    ) -> List[Pose]:
        """Runs a whole recording offline (`aagc_model_run`): `orientations` `[T, 6, 4]`
        (wxyz) or `[T, 6, 3, 3]`, `accelerations` `[T, 6, 3]`, raw when a finished
        `calibration` is given. Returns one `Pose` per frame: what a session whose lookahead
        covers the recording gives (within 1e-5), computed at once. A bad frame raises
        `AagcError` naming its index."""
        ori, acc = _sequence(orientations, accelerations)
        n = len(ori)
        frames = (_capi.AagcFrame * max(n, 1))()
        for t in range(n):
            frames[t] = _frame(ori[t], acc[t])
        poses = (_capi.AagcPose * max(n, 1))()
        cal = calibration._handle() if calibration is not None else None
        _check(_capi.lib().aagc_model_run(self._handle(), frames, n, cal, poses))
        return [Pose._from_c(poses[t]) for t in range(n)]

    def session(self, lookahead: int = 0) -> Session:
        """A new `Session` on this model."""
        return Session(self, lookahead)


class Heading(enum.IntEnum):
    """How a calibration finds its heading (`AagcHeading.kind`)."""

    ALIGNED_SENSOR = 0
    FACING = 1
    KNOWN = 2
    TPOSE_NPOSE = 3


class AccFrame(enum.IntEnum):
    """The frame raw accelerations are given in (`AagcCalibrationOptions.acc_frame`)."""

    INERTIAL = 0
    SENSOR = 1


@dataclass
class CalibrationParts:
    """The numbers of a finished calibration: `r_mi [3, 3]` (inertial -> SMPL world),
    `r_sb [6, 3, 3]` (bone -> sensor), `acc_offset [6, 3]` (m/s², SMPL world frame); float64."""

    r_mi: np.ndarray
    r_sb: np.ndarray
    acc_offset: np.ndarray


_OPTION_NAMES = (
    "up",
    "gravity",
    "max_spread_deg",
    "max_rest_acc",
    "gravity_included",
    "acc_frame",
    "acc_offset",
    "min_held_frames",
)


def _options(options):
    """`AagcCalibrationOptions`: the library's defaults with `options` (keywords) set."""
    unknown = set(options) - set(_OPTION_NAMES)
    if unknown:
        raise AagcError(Status.BAD_VALUE, f"unknown calibration options {sorted(unknown)}; known: {_OPTION_NAMES}")
    o = _capi.AagcCalibrationOptions()
    _check(_capi.lib().aagc_calibration_default_options(byref(o)))
    for name, v in options.items():
        if name == "up":
            up = np.asarray(v, dtype=np.float64)
            if up.shape != (3,):
                raise AagcError(Status.BAD_LENGTH, f"up has shape {up.shape}, expected [3]")
            o.up[:] = up.tolist()
        elif name in ("gravity_included", "acc_offset"):
            setattr(o, name, int(bool(v)))
        else:
            setattr(o, name, int(v) if name in ("acc_frame", "min_held_frames") else float(v))
    return o


def _frame_out(f):
    """Calibrated `AagcFrame` (matrix kind) -> (`[6, 3, 3]`, `[6, 3]`) float32."""
    ori = np.ctypeslib.as_array(f.orientation).reshape(NUM_SENSORS, 3, 3).copy()
    return ori, np.ctypeslib.as_array(f.acceleration).copy()


class Calibration(_Handle):
    """Calibration of raw sensors (`aagc_calibration_*`; conventions in the runtime's
    calibration module doc and the header): record alignment frames (for
    `Heading.ALIGNED_SENSOR`) and held-pose frames, then `finish(...)`; attach it with
    `Session.set_calibration`.

    Raw frames: orientations sensor -> the sensors' inertial frame (wxyz `[6, 4]` or
    `[6, 3, 3]`), accelerations `[6, 3]` m/s² as the options say. Options (keywords; the
    library's defaults otherwise): `up` (inertial up, default (0, 0, 1); NED (0, 0, -1), Y-up
    (0, 1, 0)), `gravity_included` (default False), `gravity` (9.80665 m/s²), `acc_frame`
    (`AccFrame.INERTIAL` default, or `SENSOR`), `acc_offset` (True), `min_held_frames` (30),
    `max_spread_deg` (5), `max_rest_acc` (2 m/s²).
    """

    _free = "aagc_calibration_free"
    _kind = "calibration"

    def __init__(self, **options: object) -> None:
        super().__init__()
        h = _capi.Handle()
        opts = _options(options) if options else None
        _check(_capi.lib().aagc_calibration_new(byref(opts) if opts is not None else None, byref(h)))
        self._h = h

    @classmethod
    def from_parts(cls, parts: CalibrationParts, **options: object) -> Calibration:
        """A finished calibration from stored `CalibrationParts` and the options it was
        made with."""
        p = _capi.AagcCalibrationParts()
        for name, shape in (("r_mi", (9,)), ("r_sb", (NUM_SENSORS, 9)), ("acc_offset", (NUM_SENSORS, 3))):
            v = np.asarray(getattr(parts, name), dtype=np.float64)
            if v.size != int(np.prod(shape)):
                raise AagcError(Status.BAD_LENGTH, f"parts.{name} has shape {v.shape}")
            np.ctypeslib.as_array(getattr(p, name))[...] = v.reshape(shape)
        self = cls.__new__(cls)
        _Handle.__init__(self)
        h = _capi.Handle()
        opts = _options(options) if options else None
        _check(
            _capi.lib().aagc_calibration_from_parts(
                byref(opts) if opts is not None else None, byref(p), byref(h)
            )
        )
        self._h = h
        return self

    def add_alignment_frame(self, orientation: ArrayLike, acceleration: ArrayLike) -> None:
        """Adds one raw frame of the aligned-sensor recording (`Heading.ALIGNED_SENSOR`: one
        sensor held still with its axes on the SMPL axes, x left, y up, z forward)."""
        f = _frame(orientation, acceleration)
        _check(_capi.lib().aagc_calibration_add_alignment_frame(self._handle(), byref(f)))

    def add_held_frame(
        self, orientation: ArrayLike, acceleration: ArrayLike, pose: HeldPose = HeldPose.TPOSE
    ) -> None:
        """Adds one raw frame of the subject holding `pose` (T-pose or N-pose)."""
        f = _frame(orientation, acceleration)
        _check(_capi.lib().aagc_calibration_add_held_frame(self._handle(), int(pose), byref(f)))

    def finish(
        self,
        heading: Heading = Heading.ALIGNED_SENSOR,
        *,
        sensor: int = 0,
        facing: Optional[ArrayLike] = None,
        r_mi: Optional[ArrayLike] = None,
    ) -> None:
        """Computes the calibration. `heading`: `ALIGNED_SENSOR` (with `sensor`, default 0,
        the left forearm), `FACING` (with `facing [3]`, inertial coordinates), `KNOWN` (with
        `r_mi [3, 3]`, inertial -> SMPL world) or `TPOSE_NPOSE` (held frames of both poses)."""
        h = _capi.AagcHeading()
        h.kind = int(heading)
        h.sensor = int(sensor)
        if facing is not None:
            h.facing[:] = np.asarray(facing, dtype=np.float64).reshape(3).tolist()
        if r_mi is not None:
            h.r_mi[:] = np.asarray(r_mi, dtype=np.float64).reshape(9).tolist()
        _check(_capi.lib().aagc_calibration_finish(self._handle(), byref(h)))

    @property
    def finished(self) -> bool:
        """Whether `finish` succeeded."""
        v = c_uint8()
        _check(_capi.lib().aagc_calibration_is_finished(self._handle(), byref(v)))
        return bool(v.value)

    @property
    def parts(self) -> CalibrationParts:
        """The finished calibration's `CalibrationParts` (to store it)."""
        p = _capi.AagcCalibrationParts()
        _check(_capi.lib().aagc_calibration_parts(self._handle(), byref(p)))
        return CalibrationParts(
            np.ctypeslib.as_array(p.r_mi).reshape(3, 3).copy(),
            np.ctypeslib.as_array(p.r_sb).reshape(NUM_SENSORS, 3, 3).copy(),
            np.ctypeslib.as_array(p.acc_offset).copy(),
        )

    def apply(self, orientation: ArrayLike, acceleration: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
        """One raw frame -> calibrated (bone rotations `[6, 3, 3]` and free accelerations
        `[6, 3]` in the SMPL world frame, float32): what a session takes without calibration."""
        f = _frame(orientation, acceleration)
        out = _capi.AagcFrame()
        _check(_capi.lib().aagc_calibration_apply(self._handle(), byref(f), byref(out)))
        return _frame_out(out)


class Session(_Handle):
    """One stream of frames through a model with a fixed lookahead L (frames): `push` returns
    the pose of frame `pushed - 1 - L` once L + 1 frames are in; `flush` ends the stream."""

    _free = "aagc_session_free"
    _kind = "session"

    def __init__(self, model: Model, lookahead: int = 0) -> None:
        super().__init__()
        h = _capi.Handle()
        _check(_capi.lib().aagc_session_new(model._handle(), int(lookahead), byref(h)))
        self._h = h
        self._pose = _capi.AagcPose()

    @property
    def latency(self) -> Tuple[int, float]:
        """`(frames, seconds)`: the lookahead L and L / fps."""
        frames, seconds = c_uint32(), c_double()
        _check(_capi.lib().aagc_session_latency(self._handle(), byref(frames), byref(seconds)))
        return int(frames.value), float(seconds.value)

    @property
    def pending(self) -> int:
        """Frames pushed but not yet emitted (what `flush` returns)."""
        n = c_size_t()
        _check(_capi.lib().aagc_session_pending(self._handle(), byref(n)))
        return int(n.value)

    def reset(self) -> None:
        """Forgets every frame and state (keeps the calibration): the next push is frame 0."""
        _check(_capi.lib().aagc_session_reset(self._handle()))

    def set_threads(self, threads: int) -> None:
        """Lets this session's large matrix products (paper size) use up to `threads` threads
        (1 to 16; 1 by default). Poses are bitwise those of one thread."""
        _check(_capi.lib().aagc_session_set_threads(self._handle(), threads))

    def set_calibration(self, calibration: Calibration) -> None:
        """Attaches a copy of a finished `Calibration`: `push` then takes raw sensor data.
        Call before the first push or right after `reset`."""
        _check(_capi.lib().aagc_session_set_calibration(self._handle(), calibration._handle()))

    def push(self, orientation: ArrayLike, acceleration: ArrayLike) -> Optional[Pose]:
        """Pushes one frame: `orientation` `[6, 4]` wxyz quaternions or `[6, 3, 3]` rotation
        matrices (sensor → world), `acceleration` `[6, 3]` m/s². Returns a `Pose` or None."""
        f = _frame(orientation, acceleration)
        has = c_uint8()
        _check(_capi.lib().aagc_session_push(self._handle(), byref(f), byref(self._pose), byref(has)))
        return Pose._from_c(self._pose) if has.value else None

    def push_many(self, orientations: ArrayLike, accelerations: ArrayLike) -> List[Pose]:
        """Pushes `T` frames in order, as `T` calls of `push`: `orientations` `[T, 6, 4]` (wxyz)
        or `[T, 6, 3, 3]`, `accelerations` `[T, 6, 3]`. Returns the poses that came out, in
        frame order (`T - L` of them on a fresh session; `flush` gives the rest). A bad frame
        raises `AagcError` naming its index; the frames before it stay pushed."""
        ori, acc = _sequence(orientations, accelerations)
        out = []
        for t in range(len(ori)):
            try:
                pose = self.push(ori[t], acc[t])
            except AagcError as e:
                raise AagcError(e.status, f"frame {t}: {e.message}") from None
            if pose is not None:
                out.append(pose)
        return out

    def push_at(
        self, timestamp: float, orientation: ArrayLike, acceleration: ArrayLike
    ) -> List[Pose]:
        """Pushes one sample taken at `timestamp` seconds (any origin, increasing), from
        sensors at any rate: the session resamples onto the model's 60 Hz grid
        (`aagc_session_push_at`: slerp and linear interpolation, repeated timestamps ignored,
        gaps up to `set_max_gap` bridged, a longer gap restarts the stream after returning its
        pending poses). Returns the list of poses that became ready (often one, sometimes
        none or several); `Pose.frame / 60` is the time since the first sample. A session takes
        `push_at` or `push`, not both, until `reset`."""
        f = _frame(orientation, acceleration)
        cap = c_size_t()
        _check(_capi.lib().aagc_session_push_at_capacity(self._handle(), byref(cap)))
        buf = (_capi.AagcPose * cap.value)()
        written = c_size_t()
        _check(
            _capi.lib().aagc_session_push_at(
                self._handle(), float(timestamp), byref(f), buf, cap.value, byref(written)
            )
        )
        return [Pose._from_c(buf[i]) for i in range(written.value)]

    def set_max_gap(self, seconds: float) -> None:
        """The longest gap between timestamped samples (`push_at`) bridged by interpolation,
        seconds (default 0.25; 2/60 to 2). A longer gap restarts the stream."""
        _check(_capi.lib().aagc_session_set_max_gap(self._handle(), float(seconds)))

    def flush(self) -> List[Pose]:
        """Ends the stream: the poses still pending, in frame order. Push needs `reset` after."""
        n = self.pending
        buf = (_capi.AagcPose * max(n, 1))()
        written = c_size_t()
        _check(_capi.lib().aagc_session_flush(self._handle(), buf, n, byref(written)))
        return [Pose._from_c(buf[i]) for i in range(written.value)]
def push_sessions(
    sessions: Sequence[Session], orientations: Sequence[ArrayLike], accelerations: Sequence[ArrayLike]
) -> List[Optional[Pose]]:
    """Pushes one frame into each of several sessions of one model in one call
    (`aagc_sessions_push`): frame `k` (`orientations[k]`, `accelerations[k]`, as
    `Session.push` takes them) into `sessions[k]`. The matrix products of all sessions run
    together; poses are bitwise those of separate pushes. Returns a list with a `Pose` or None
    per session. On any error (it names the session's index) no session changes."""
    sessions = list(sessions)
    n = len(sessions)
    if len(orientations) != n or len(accelerations) != n:
        raise ValueError(
            f"{len(orientations)} orientations and {len(accelerations)} accelerations "
            f"for {n} sessions (one frame each)"
        )
    if n == 0:
        return []
    handles = (_capi.Handle * n)(*[s._handle() for s in sessions])
    frames = (_capi.AagcFrame * n)(*[_frame(o, a) for o, a in zip(orientations, accelerations)])
    poses = (_capi.AagcPose * n)()
    has = (c_uint8 * n)()
    _check(_capi.lib().aagc_sessions_push(handles, n, frames, poses, has))
    return [Pose._from_c(poses[k]) if has[k] else None for k in range(n)]


