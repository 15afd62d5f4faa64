"""Helpers for running an `aagc export` file in onnxruntime (or any ONNX runtime) without
libaagc: the network input built from six sensors exactly as the file's metadata says, and the
projection of the outputs onto rotations.

    import onnxruntime as ort
    from aagc import ort as aort

    sess = ort.InferenceSession("models/aagc-medium.onnx")
    meta = aort.metadata(sess)                        # the file's aagc.* metadata, parsed
    imu = aort.network_input(ori, acc, meta)          # ori [T, 6, 3, 3] or [T, 6, 4] wxyz, acc [T, 6, 3]
    (pose,) = sess.run(["pose"], {"imu": imu})        # [T, 15, 9]
    nodes = aort.project_so3(pose.reshape(-1, 15, 3, 3))  # rotations, det +1

Rules of the graph input (also in the file's `aagc.input`): rank 3 `[T, 15, 12]`, float32,
one sequence per run (no batch axis: run sequences one at a time, or stack them along T only
if you accept that the recurrent state runs across the seam), T >= 1.

Pure numpy: no libaagc needed. Conventions as the rest of the package: sensor order left
forearm, right forearm, left shank, right shank, head, pelvis; orientations map sensor to
world (SMPL axes, +Y up), accelerations are free accelerations in m/s^2, world frame.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Mapping

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["metadata", "network_input", "project_so3", "quat_wxyz_to_matrix"]


def metadata(source: Any) -> Dict[str, Any]:
    """The `aagc.*` metadata of a model, JSON values parsed: from an
    `onnxruntime.InferenceSession`, an `onnx.ModelProto`, or a `{key: text}` mapping."""
    if hasattr(source, "get_modelmeta"):
        props = dict(source.get_modelmeta().custom_metadata_map)
    elif hasattr(source, "metadata_props"):
        props = {p.key: p.value for p in source.metadata_props}
    else:
        props = dict(source)
    missing = [k for k in ("aagc.sensors", "aagc.nodes", "aagc.normalization") if k not in props]
    if missing:
        raise ValueError(f"not an `aagc export` model: metadata {missing} missing")
    out: Dict[str, Any] = {}
    for k, v in props.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out


def quat_wxyz_to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrices `[..., 3, 3]` of quaternions `[..., 4]` (w, x, y, z), normalised first."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    ).reshape(q.shape[:-1] + (3, 3))


def network_input(orientation: ArrayLike, acceleration: ArrayLike, meta: Mapping[str, Any]) -> np.ndarray:
    """The graph input `imu [T, 15, 12]` float32 of `T` frames of six sensors, as the model's
    metadata `meta` (`metadata(...)`) describes it: per graph node fed by sensor `s`, the 9
    entries of `R_p^T R_s` row-major, then `R_p^T (a_s - a_p) * acc_scale`; `p` the pelvis
    sensor (the one that feeds no node); nodes without a sensor all zero.

    `orientation` `[T, 6, 3, 3]` (or `[T, 6, 9]`, or `[T, 6, 4]` wxyz quaternions), sensor ->
    world; `acceleration` `[T, 6, 3]` m/s^2, world frame, gravity removed."""
    ori = np.asarray(orientation, dtype=np.float64)
    acc = np.asarray(acceleration, dtype=np.float64)
    sensors = meta["aagc.sensors"]
    nodes_of = sensors["nodes"]
    n_sensors = len(nodes_of)
    if ori.ndim == 3 and ori.shape[-1] == 4:
        ori = quat_wxyz_to_matrix(ori)
    elif ori.ndim == 3 and ori.shape[-1] == 9:
        ori = ori.reshape(ori.shape[0], ori.shape[1], 3, 3)
    if ori.ndim != 4 or ori.shape[1:] != (n_sensors, 3, 3):
        raise ValueError(f"orientation has shape {np.shape(orientation)}, expected [T, {n_sensors}, 3, 3] or [T, {n_sensors}, 4]")
    if acc.shape != (ori.shape[0], n_sensors, 3):
        raise ValueError(f"acceleration has shape {acc.shape}, expected [{ori.shape[0]}, {n_sensors}, 3]")
    if not (np.isfinite(ori).all() and np.isfinite(acc).all()):
        raise ValueError("orientation or acceleration holds NaN or infinity")
    pelvis = [k for k, n in enumerate(nodes_of) if n is None]
    if len(pelvis) != 1:
        raise ValueError(f"aagc.sensors.nodes {nodes_of}: expected exactly one sensor without a node")
    p = pelvis[0]
    scale = float(meta["aagc.normalization"].get("acc_scale", 1.0))
    n_nodes = len(meta["aagc.nodes"]["smpl_joints"])
    rp_t = np.swapaxes(ori[:, p], -1, -2)  # [T, 3, 3]
    x = np.zeros((ori.shape[0], n_nodes, 12), dtype=np.float64)
    for k, node in enumerate(nodes_of):
        if node is None:
            continue
        r = rp_t @ ori[:, k]
        a = np.einsum("tij,tj->ti", rp_t, acc[:, k] - acc[:, p])
        x[:, node, :9] = r.reshape(-1, 9)
        x[:, node, 9:] = a * scale
    return x.astype(np.float32)


def project_so3(m: ArrayLike) -> np.ndarray:
    """The nearest rotation to each `[..., 3, 3]` (SVD, `U diag(1, 1, det(U V^T)) V^T`): never
    a reflection, which a plain `U V^T` gives whenever the network's output has a negative
    determinant."""
    m = np.asarray(m, dtype=np.float64)
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d = np.where(d == 0, 1.0, d)
    fix = np.ones(m.shape[:-2] + (3,))
    fix[..., 2] = d
    return (u * fix[..., None, :]) @ vt
