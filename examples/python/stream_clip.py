#!/usr/bin/env python3
"""Streams a prepared real clip through a libaagc session and prints per-frame and mean pose
error (Ang Err: mean angle over the 15 nodes, degrees; Pos Err: mean position error over the
15 node joints, cm; the paper's definitions).

Run from the repository root:

    cargo build --release -p aagc-cli -p aagc-ffi   # target/release/aagc, libaagc.so
    target/release/aagc prepare ../shared/data/mocap/cmu/131_01.bvh --out target/examples/prepared
    target/release/aagc infer --model models/aagc-medium.onnx --input target/examples/prepared \
        --stream-file target/examples/clip.bin     # CMU 131_01: virtual IMUs and ground truth
    .venv/bin/python examples/python/stream_clip.py [MODEL] [CLIP] [LOOKAHEAD]

Defaults: models/aagc-medium.onnx (the shipped model: about 11 degrees Ang Err, 5 cm Pos Err on
this clip of a subject it was not trained on), target/examples/clip.bin (any stream file that
`aagc infer --stream-file` writes from a prepared sequence, which holds the ground truth) and
lookahead 5. Needs numpy; the library is found via $AAGC_LIB or target/{release,debug}.
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bindings" / "python"))

import aagc  # noqa: E402
from aagc.files import read_sequence  # noqa: E402

MODEL = ROOT / "models" / "aagc-medium.onnx"
CLIP = ROOT / "target" / "examples" / "clip.bin"


def angle_deg(a, b):
    """Geodesic angle between rotation matrices `[..., 3, 3]`, degrees."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    cos = (np.einsum("...ij,...ij->...", a, b) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def main():
    model_path = Path(sys.argv[1]) if len(sys.argv) > 1 else MODEL
    clip_path = Path(sys.argv[2]) if len(sys.argv) > 2 else CLIP
    lookahead = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    if not model_path.is_file():
        sys.exit(f"error: model {model_path} not found")
    if not clip_path.is_file():
        sys.exit(f"error: {clip_path} not found (write a clip with `aagc infer --stream-file`: see "
                 "the top of examples/python/stream_clip.py)")
    clip = read_sequence(clip_path)
    if clip.nodes is None:
        sys.exit(f"{clip_path} has no ground truth")
    joints = list(aagc.NODE_JOINTS)
    ang, pos = [], []

    def report(p):
        t = p.frame
        a = float(angle_deg(p.nodes, clip.nodes[t]).mean())
        d = np.linalg.norm(p.positions[joints].astype(np.float64) - clip.positions[t, joints], axis=-1)
        ang.append(a)
        pos.append(100.0 * float(d.mean()))
        print(f"frame {t:5d}  Ang Err {a:8.3f} deg  Pos Err {pos[-1]:8.3f} cm")

    with aagc.Model(model_path) as model, model.session(lookahead) as session:
        print(f"model {model_path}: {model.info}; clip {clip_path}: {clip.frames} frames; "
              f"lookahead {lookahead} ({session.latency[1] * 1000:.1f} ms)")
        for t in range(clip.frames):
            pose = session.push(clip.orientation[t], clip.acceleration[t])
            if pose is not None:
                report(pose)
        for pose in session.flush():
            report(pose)
    print(f"mean over {len(ang)} frames: Ang Err {np.mean(ang):.3f} deg, Pos Err {np.mean(pos):.3f} cm")


if __name__ == "__main__":
    main()
