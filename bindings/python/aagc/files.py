"""Readers of the bindings' scenario and clip files (written by
`tests/tests/bindings_scenario.rs`; layouts documented there and in `bindings/README.md`).

- Sequence file (`frames.bin`, `clip.bin`, ...): magic `AAGCSEQ1`, `u32` frames T, `u32`
  orientation kind (0 quaternion wxyz, 1 row-major matrix), `u32` has-truth, `u32` reserved;
  `f32 orientation [T, 6, 4 | 9]`, `f32 acceleration [T, 6, 3]`, then with truth
  `f32 nodes [T, 15, 9]` and `f32 positions [T, 24, 3]`. Little-endian.
- Pose file (`expected.bin`): magic `AAGCPOS2`, `u32` poses N, `u32` lookahead, `u32` frames
  pushed, `u32` poses returned by the pushes; then N records of 743 `f32` (the float fields
  of `AagcPose`: nodes, global, local, local_quat_wxyz, positions, contact, root_velocity,
  translation).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._capi import NUM_JOINTS, NUM_NODES, NUM_SENSORS

POSE_FLOATS = NUM_NODES * 9 + NUM_JOINTS * (9 + 9 + 4 + 3) + 2 + 3 + 3


@dataclass
class Sequence:
    """Frames of six sensors. `orientation [T, 6, 4]` (wxyz) or `[T, 6, 3, 3]`,
    `acceleration [T, 6, 3]` (m/s²); with truth `nodes [T, 15, 3, 3]` (pelvis-relative node
    rotations) and `positions [T, 24, 3]` (world axes, pelvis at the origin, metres)."""

    orientation: np.ndarray
    acceleration: np.ndarray
    nodes: np.ndarray = None
    positions: np.ndarray = None

    @property
    def frames(self):
        return len(self.acceleration)


@dataclass
class Poses:
    """Reference poses: `lookahead`, `pushed` frames, `from_push` poses came from push; arrays
    `nodes [N, 15, 3, 3]`, `global_ [N, 24, 3, 3]`, `local [N, 24, 3, 3]`,
    `local_quat_wxyz [N, 24, 4]`, `positions [N, 24, 3]`, `contact [N, 2]`,
    `root_velocity [N, 3]`, `translation [N, 3]`."""

    lookahead: int
    pushed: int
    from_push: int
    nodes: np.ndarray
    global_: np.ndarray
    local: np.ndarray
    local_quat_wxyz: np.ndarray
    positions: np.ndarray
    contact: np.ndarray
    root_velocity: np.ndarray
    translation: np.ndarray


def _header(data, magic, path):
    if data[:8] != magic:
        raise ValueError(f"{path}: not a {magic.decode()} file (starts {data[:8]!r})")
    return [int(v) for v in np.frombuffer(data, "<u4", 4, 8)]


def read_sequence(path):
    """Reads a sequence file."""
    path = Path(path)
    data = path.read_bytes()
    frames, kind, has_truth, _ = _header(data, b"AAGCSEQ1", path)
    if kind not in (0, 1):
        raise ValueError(f"{path}: orientation kind {kind}")
    width = 4 if kind == 0 else 9
    counts = [frames * NUM_SENSORS * width, frames * NUM_SENSORS * 3]
    if has_truth:
        counts += [frames * NUM_NODES * 9, frames * NUM_JOINTS * 3]
    floats = np.frombuffer(data, "<f4", offset=24)
    if len(floats) != sum(counts) or len(data) != 24 + 4 * sum(counts):
        raise ValueError(f"{path}: {len(data)} bytes, expected {24 + 4 * sum(counts)}")
    parts = np.split(floats.astype(np.float32), np.cumsum(counts)[:-1])
    ori_shape = (frames, NUM_SENSORS, 4) if kind == 0 else (frames, NUM_SENSORS, 3, 3)
    seq = Sequence(parts[0].reshape(ori_shape), parts[1].reshape(frames, NUM_SENSORS, 3))
    if has_truth:
        seq.nodes = parts[2].reshape(frames, NUM_NODES, 3, 3)
        seq.positions = parts[3].reshape(frames, NUM_JOINTS, 3)
    return seq


def read_poses(path):
    """Reads a pose file."""
    path = Path(path)
    data = path.read_bytes()
    n, lookahead, pushed, from_push = _header(data, b"AAGCPOS2", path)
    if len(data) != 24 + 4 * n * POSE_FLOATS:
        raise ValueError(f"{path}: {len(data)} bytes, expected {24 + 4 * n * POSE_FLOATS}")
    rec = np.frombuffer(data, "<f4", offset=24).astype(np.float32).reshape(n, POSE_FLOATS)
    sizes = [NUM_NODES * 9, NUM_JOINTS * 9, NUM_JOINTS * 9, NUM_JOINTS * 4, NUM_JOINTS * 3, 2, 3, 3]
    cols = np.split(rec, np.cumsum(sizes)[:-1], axis=1)
    return Poses(
        lookahead,
        pushed,
        from_push,
        cols[0].reshape(n, NUM_NODES, 3, 3),
        cols[1].reshape(n, NUM_JOINTS, 3, 3),
        cols[2].reshape(n, NUM_JOINTS, 3, 3),
        cols[3].reshape(n, NUM_JOINTS, 4),
        cols[4].reshape(n, NUM_JOINTS, 3),
        cols[5],
        cols[6],
        cols[7],
    )
