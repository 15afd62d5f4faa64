#!/usr/bin/env python3
"""Offline inference throughput of libaagc's runtime against onnxruntime, on the same files.

For each preset, exports an untrained network with `aagc export --preset P` (throughput does
not depend on the parameter values), times `aagc infer --bench` (tract with the native
AagcLstm kernel, and with the function bodies inlined) and onnxruntime (CPU provider, graph
optimisation disabled and fully enabled), one thread each, on one random sequence, and prints
frames per second with ratios.

Run (after `cargo build --release -p aagc-cli`; needs numpy and onnxruntime):
    python tools/bench_onnx.py [--frames 600] [--seconds 2] [--presets small paper]
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort

ROOT = Path(__file__).resolve().parents[1]


def ort_fps(path, x, level, seconds):
    options = ort.SessionOptions()
    options.graph_optimization_level = level
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    session.run(["pose"], {"imu": x})  # warm-up
    runs, t0 = 0, time.perf_counter()
    while runs == 0 or time.perf_counter() - t0 < seconds:
        session.run(["pose"], {"imu": x})
        runs += 1
    return runs * x.shape[0] / (time.perf_counter() - t0), runs


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aagc", default=str(ROOT / "target" / "release" / "aagc"))
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--presets", nargs="+", default=["small", "paper"])
    args = ap.parse_args()
    if not Path(args.aagc).is_file():
        sys.exit(f"{args.aagc} not found: run `cargo build --release -p aagc-cli` first")
    x = np.random.default_rng(0).uniform(-1, 1, (args.frames, 15, 12)).astype(np.float32)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            path = Path(tmp) / f"{preset}.onnx"
            subprocess.run([args.aagc, "export", "--preset", preset, "-o", str(path)],
                           check=True, stdout=subprocess.DEVNULL)
            out = subprocess.run(
                [args.aagc, "infer", "--bench", "--json", "--model", str(path),
                 "--frames", str(args.frames), "--seconds", str(args.seconds)],
                check=True, capture_output=True, text=True).stdout
            for r in json.loads(out)["results"]:
                rows.append((preset, f"libaagc tract, {r['kernel']} kernel", r["frames_per_s"]))
            for name, level in [("disabled", ort.GraphOptimizationLevel.ORT_DISABLE_ALL),
                                ("all", ort.GraphOptimizationLevel.ORT_ENABLE_ALL)]:
                fps, _ = ort_fps(path, x, level, args.seconds)
                rows.append((preset, f"onnxruntime {ort.__version__}, optimisation {name}", fps))
    print(f"offline inference, one {args.frames}-frame sequence, 1 thread")
    print(f"| preset | runtime | frames/s | × onnxruntime (all) |")
    print(f"|---|---|---:|---:|")
    for preset in args.presets:
        base = next(f for p, n, f in rows if p == preset and n.endswith("optimisation all"))
        for p, n, f in rows:
            if p == preset:
                print(f"| {p} | {n} | {f:.1f} | {f / base:.2f}× |")


if __name__ == "__main__":
    main()
