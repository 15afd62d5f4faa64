#!/usr/bin/env python3
"""Streams a real six-IMU recording through the installed `aagc` package, frame by frame, and
prints what came out: poses per frame, time per frame, where the head and the feet were, and
(with a model that has a root-motion head, as the shipped one) how far the root travelled.

A recording is a folder with `ori.npy` `[T, 6, 3, 3]` (sensor -> world, calibrated into the
SMPL frame: +Y up) and `acc.npy` `[T, 6, 3]` (free acceleration, m/s^2, world frame) at 60 Hz,
sensors in the order left forearm, right forearm, left shank, right shank, head, pelvis; the
TransPose example in `../shared/data/imu/transpose_example` is one (`aagc check-recording DIR`
checks yours).

Needs the wheel installed (bindings/python/README.md), nothing from the checkout:

    python -m pip install dist/aagc-*.whl
    python examples/python/stream_recording.py MODEL RECORDING [LOOKAHEAD]

MODEL is an `aagc export` file, e.g. the shipped `models/aagc-medium.onnx`; LOOKAHEAD defaults
to 5 frames (83 ms).
"""

import sys
import time
from pathlib import Path

import numpy as np

import aagc

HEAD, LEFT_FOOT, RIGHT_FOOT = 15, 10, 11  # SMPL joints


def main() -> int:
    if len(sys.argv) not in (3, 4):
        print("usage: stream_recording.py MODEL RECORDING [LOOKAHEAD]", file=sys.stderr)
        return 2
    model_path, rec = Path(sys.argv[1]), Path(sys.argv[2])
    lookahead = int(sys.argv[3]) if len(sys.argv) == 4 else 5
    for f in (model_path, rec / "ori.npy", rec / "acc.npy"):
        if not f.is_file():
            print(f"error: {f} not found", file=sys.stderr)
            return 1
    ori, acc = np.load(rec / "ori.npy"), np.load(rec / "acc.npy")
    print(f"aagc {aagc.version()} from {Path(aagc.__file__).parent}")
    print(f"library: {aagc.find_library()}")
    try:
        with aagc.Model(model_path) as model, model.session(lookahead) as s:
            info = model.info
            print(f"model: {model_path.name}, hidden {info.hidden}, {info.layers} layers, {info.fps:g} Hz")
            start = time.perf_counter()
            poses = s.push_many(ori, acc)
            poses += s.flush()
            elapsed = time.perf_counter() - start
    except aagc.AagcError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    frames = len(ori)
    pos = np.stack([p.positions for p in poses])
    head_up = float(np.mean(pos[:, HEAD, 1] > 0.3))
    feet_down = float(np.mean(np.minimum(pos[:, LEFT_FOOT, 1], pos[:, RIGHT_FOOT, 1]) < -0.6))
    print(f"{frames} frames -> {len(poses)} poses, lookahead {lookahead}: "
          f"{1e3 * elapsed / frames:.2f} ms per frame")
    print(f"head above the pelvis in {100 * head_up:.1f} % of frames, "
          f"a foot 0.6 m below it in {100 * feet_down:.1f} %")
    if info.has_root:
        path = np.stack([p.translation for p in poses])
        walked = float(np.sum(np.linalg.norm(np.diff(path[:, [0, 2]], axis=0), axis=1)))
        end = path[-1]
        print(f"root: {walked:.2f} m of horizontal path, ending at x {end[0]:+.2f} m, "
              f"y {end[1]:+.2f} m, z {end[2]:+.2f} m from where it started")
    ok = len(poses) == frames and [p.frame for p in poses] == list(range(frames))
    if not ok:
        print("error: the poses are not one per frame in order", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
