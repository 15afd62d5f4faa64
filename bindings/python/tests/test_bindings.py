"""The bindings scenario (CONVENTIONS.md item 13) through the Python package `aagc` (ctypes).

`cargo test -p aagc-tests --test bindings_scenario` writes `target/tmp/bindings-scenario/`
(layouts in `tests/tests/bindings_scenario.rs` and `bindings/README.md`): `model.onnx`,
`frames.bin`, `expected.bin` (the Rust runtime's poses, lookahead 5) and the calibration
recordings with `expected_calibrated.bin`. These tests stream the same frames through libaagc
and compare every field within 1e-5; they also try bad input and threads.

Run: `tools/check`, or
`cargo test -p aagc-tests --test bindings_scenario && cargo build -p aagc-ffi &&
AAGC_LIB=target/debug/libaagc.so .venv/bin/python -m pytest bindings/python/tests/test_bindings.py`.
The folder can be moved with AAGC_SCENARIO; with AAGC_REQUIRE_CASES=1 (set by tools/check)
missing files fail instead of skipping.
"""

import ctypes
import os
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import aagc  # noqa: E402
from aagc import AagcError, Status  # noqa: E402
from aagc import _capi  # noqa: E402
from aagc.files import read_poses, read_sequence  # noqa: E402

# The bindings vs the Rust runtime, max abs difference per float (issue 5).
SCENARIO_ABS_TOL = 1e-5
LOOKAHEAD = 5

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = Path(os.environ.get("AAGC_SCENARIO", ROOT / "target" / "tmp" / "bindings-scenario"))


def scenario_file(name):
    p = SCENARIO / name
    if not p.is_file():
        msg = f"{p} not found: run `cargo test -p aagc-tests --test bindings_scenario`"
        if os.environ.get("AAGC_REQUIRE_CASES") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return p


@pytest.fixture(scope="module")
def model():
    with aagc.Model(scenario_file("model.onnx")) as m:
        yield m


def quat_to_matrix(q):
    """wxyz `[..., 4]` -> `[..., 3, 3]` (float64)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def stream(session, seq, orientation=None):
    """Pushes every frame; returns (poses, how many came from push, push results per frame)."""
    ori = seq.orientation if orientation is None else orientation
    got = [session.push(ori[t], seq.acceleration[t]) for t in range(seq.frames)]
    from_push = [p for p in got if p is not None]
    return from_push + session.flush(), len(from_push), got


def max_diff(poses, ref):
    """Max abs difference over every field of every pose (quaternions up to sign), the root
    fields included (the scenario model has a root-motion head)."""
    assert len(poses) == len(ref.nodes)
    worst = 0.0
    for i, p in enumerate(poses):
        assert p.frame == i
        assert p.translation is not None, "the scenario model's poses carry a root"
        for name in ["nodes", "global_", "local", "positions", "contact", "root_velocity", "translation"]:
            worst = max(worst, float(np.abs(getattr(p, name) - getattr(ref, name)[i]).max()))
        q, r = p.local_quat_wxyz, ref.local_quat_wxyz[i]
        worst = max(worst, float(np.minimum(np.abs(q - r), np.abs(q + r)).max()))
    return worst


def test_struct_sizes():
    # The sizes the header's layouts imply (C alignment rules, no packing).
    assert ctypes.sizeof(_capi.AagcFrame) == 4 + 6 * 9 * 4 + 6 * 3 * 4
    # u64 frame, 735 pose floats, u32 has_root, 8 root floats (no padding).
    assert ctypes.sizeof(_capi.AagcPose) == 8 + 735 * 4 + 4 + 8 * 4 == 2984
    assert ctypes.sizeof(_capi.AagcModelInfo) == 4 * 4 + 8 + 2 * 4
    assert ctypes.sizeof(_capi.AagcCalibrationOptions) == 6 * 8 + 4 * 4
    assert ctypes.sizeof(_capi.AagcHeading) == 2 * 4 + 12 * 8
    assert ctypes.sizeof(_capi.AagcCalibrationParts) == (9 + 54 + 18) * 8


def test_version():
    v = aagc.version()
    assert v == "0.1.0", v


def test_model_info(model):
    assert model.info == aagc.ModelInfo(
        hidden=64, layers=2, nodes=15, bidirectional=True, fps=60.0, has_root=True
    )


def test_scenario_matches_rust(model):
    seq = read_sequence(scenario_file("frames.bin"))
    ref = read_poses(scenario_file("expected.bin"))
    assert (ref.lookahead, ref.pushed) == (LOOKAHEAD, seq.frames)
    with aagc.Session(model, LOOKAHEAD) as s:
        assert s.latency == (LOOKAHEAD, pytest.approx(LOOKAHEAD / 60.0))
        poses, from_push, got = stream(s, seq)
        assert all(p is None for p in got[:LOOKAHEAD])
        assert all(p is not None for p in got[LOOKAHEAD:])
        assert from_push == ref.from_push
        err = max_diff(poses, ref)
        print(f"python scenario: {len(poses)} poses, max abs diff vs Rust {err:.2e}")
        assert err < SCENARIO_ABS_TOL
        # After a flush the stream has ended; reset starts it again, bit-identically.
        with pytest.raises(AagcError) as e:
            s.push(seq.orientation[0], seq.acceleration[0])
        assert e.value.status == Status.WRONG_STATE
        s.reset()
        again, _, _ = stream(s, seq)
        assert all(np.array_equal(a.nodes, b.nodes) and np.array_equal(a.positions, b.positions)
                   and np.array_equal(a.translation, b.translation)
                   for a, b in zip(again, poses))
        # The root moves (the scenario checks a translation, not zeros).
        assert float(np.linalg.norm(poses[-1].translation)) > 0.05
        # Two threads give the same poses; 0 threads is refused.
        s.reset()
        s.set_threads(2)
        two, _, _ = stream(s, seq)
        assert all(np.array_equal(a.nodes, b.nodes) for a, b in zip(two, poses))
        with pytest.raises(AagcError) as e:
            s.set_threads(0)
        assert e.value.status == Status.BAD_VALUE


def test_matrix_input_matches(model):
    seq = read_sequence(scenario_file("frames.bin"))
    ref = read_poses(scenario_file("expected.bin"))
    mats = quat_to_matrix(seq.orientation).astype(np.float32)
    with model.session(LOOKAHEAD) as s:
        poses, _, _ = stream(s, seq, orientation=mats)
    assert max_diff(poses, ref) < SCENARIO_ABS_TOL


def test_calibrated_scenario_matches_rust(model):
    align = read_sequence(scenario_file("calib_align.bin"))
    held = read_sequence(scenario_file("calib_held.bin"))
    raw = read_sequence(scenario_file("calib_raw.bin"))
    ref = read_poses(scenario_file("expected_calibrated.bin"))
    with aagc.Calibration() as cal, model.session(LOOKAHEAD) as s:
        with pytest.raises(AagcError) as e:
            s.set_calibration(cal)
        assert e.value.status == Status.WRONG_STATE and e.value.message
        for t in range(align.frames):
            cal.add_alignment_frame(align.orientation[t], align.acceleration[t])
        for t in range(held.frames):
            cal.add_held_frame(held.orientation[t], held.acceleration[t], aagc.HeldPose.TPOSE)
        assert not cal.finished
        cal.finish(aagc.Heading.ALIGNED_SENSOR, sensor=0)
        assert cal.finished
        s.set_calibration(cal)
        poses, _, _ = stream(s, raw)
    err = max_diff(poses, ref)
    print(f"python calibrated scenario: max abs diff vs Rust {err:.2e}")
    assert err < SCENARIO_ABS_TOL


def test_sessions_on_threads(model):
    seq = read_sequence(scenario_file("frames.bin"))
    ref = read_poses(scenario_file("expected.bin"))
    results = [None] * 4

    def run(i):
        with model.session(LOOKAHEAD) as s:
            results[i] = max_diff(stream(s, seq)[0], ref)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(results))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(r is not None and r < SCENARIO_ABS_TOL for r in results), results


def frame0():
    seq = read_sequence(scenario_file("frames.bin"))
    return seq.orientation[0].copy(), seq.acceleration[0].copy()


BAD_INPUTS = [
    "NaN quaternion",
    "non-unit quaternion",
    "Inf acceleration",
    "scaled matrix",
    "orientation [6, 5]",
    "acceleration [5, 3]",
]


def bad_input(name):
    ori, acc = frame0()
    nan_ori = ori.copy()
    nan_ori[2, 1] = np.nan
    long_q = ori.copy()
    long_q[3] *= 1.01
    inf_acc = acc.copy()
    inf_acc[5, 0] = np.inf
    scaled = quat_to_matrix(ori).astype(np.float32)
    scaled[1] *= 2.0
    cases = [
        ("NaN quaternion", nan_ori, acc, Status.BAD_VALUE, "sensor 2"),
        ("non-unit quaternion", long_q, acc, Status.BAD_VALUE, "sensor 3"),
        ("Inf acceleration", ori, inf_acc, Status.BAD_VALUE, "sensor 5"),
        ("scaled matrix", scaled, acc, Status.BAD_VALUE, "sensor 1"),
        ("orientation [6, 5]", np.zeros((6, 5)), acc, Status.BAD_LENGTH, "orientation"),
        ("acceleration [5, 3]", ori, acc[:5], Status.BAD_LENGTH, "acceleration"),
    ]
    cases = {c[0]: c[1:] for c in cases}
    assert list(cases) == BAD_INPUTS
    return cases[name]


@pytest.mark.parametrize("name", BAD_INPUTS)
def test_bad_frames_raise_and_do_not_consume(model, name):
    ori, acc, status, needle = bad_input(name)
    with model.session(0) as s:
        with pytest.raises(AagcError) as e:
            s.push(ori, acc)
        assert e.value.status == status
        assert needle in e.value.message, e.value.message
        assert s.pending == 0
        good = frame0()
        assert s.push(*good) is not None


def test_load_errors(tmp_path):
    with pytest.raises(AagcError) as e:
        aagc.Model(tmp_path / "missing.onnx")
    assert e.value.status == Status.IO and "missing.onnx" in e.value.message
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model at all")
    with pytest.raises(AagcError) as e:
        aagc.Model(junk)
    assert e.value.status == Status.BAD_MODEL and e.value.message
    truncated = tmp_path / "truncated.onnx"
    truncated.write_bytes(scenario_file("model.onnx").read_bytes()[:5000])
    with pytest.raises(AagcError) as e:
        aagc.Model(truncated)
    assert e.value.status == Status.BAD_MODEL


def test_closed_and_freed_handles(model):
    s = model.session(LOOKAHEAD)
    s.close()
    s.close()  # idempotent
    with pytest.raises(AagcError) as e:
        s.reset()
    assert e.value.status == Status.INVALID_HANDLE
    # Behind the wrapper's back: a freed handle is detected by the library.
    h = _capi.Handle()
    lib = _capi.lib()
    assert lib.aagc_session_new(model._handle(), 0, ctypes.byref(h)) == Status.OK
    assert lib.aagc_session_free(h) == Status.OK
    assert lib.aagc_session_reset(h) == Status.INVALID_HANDLE
    assert lib.aagc_session_free(h) == Status.INVALID_HANDLE
    # A model handle where a session is expected.
    assert lib.aagc_session_reset(model._handle()) == Status.INVALID_HANDLE
    assert lib.aagc_session_reset(None) == Status.NULL_ARGUMENT


def test_model_closed_while_session_lives():
    seq = read_sequence(scenario_file("frames.bin"))
    ref = read_poses(scenario_file("expected.bin"))
    m = aagc.Model(scenario_file("model.onnx"))
    s = m.session(LOOKAHEAD)
    m.close()
    with pytest.raises(AagcError):
        m.session(0)
    assert max_diff(stream(s, seq)[0], ref) < SCENARIO_ABS_TOL
    s.close()


def test_error_names_status():
    e = AagcError(3, "x")
    assert e.status is Status.BAD_VALUE and str(e) == "BAD_VALUE: x"
    assert AagcError(99, "y").status == 99


# Calibrated raw readings vs the scenario's calibrated frames they were made from (f32 data,
# a calibration estimated from f32 recordings), per matrix entry and m/s².
CALIB_RECOVER_ABS = 1e-4


def recorded_calibration(**options):
    align = read_sequence(scenario_file("calib_align.bin"))
    held = read_sequence(scenario_file("calib_held.bin"))
    cal = aagc.Calibration(**options)
    for t in range(align.frames):
        cal.add_alignment_frame(align.orientation[t], align.acceleration[t])
    for t in range(held.frames):
        cal.add_held_frame(held.orientation[t], held.acceleration[t])
    cal.finish(aagc.Heading.ALIGNED_SENSOR)
    return cal


def test_calibration_apply_recovers_the_mounted_frames():
    raw = read_sequence(scenario_file("calib_raw.bin"))
    seq = read_sequence(scenario_file("frames.bin"))
    truth = quat_to_matrix(seq.orientation)
    with recorded_calibration() as cal:
        worst_r = worst_a = 0.0
        for t in range(raw.frames):
            ori, acc = cal.apply(raw.orientation[t], raw.acceleration[t])
            worst_r = max(worst_r, float(np.abs(ori - truth[t]).max()))
            worst_a = max(worst_a, float(np.abs(acc - seq.acceleration[t]).max()))
    print(f"calibration recovers the frames: rotation {worst_r:.2e}, acceleration {worst_a:.2e} m/s²")
    assert worst_r < CALIB_RECOVER_ABS and worst_a < CALIB_RECOVER_ABS


def test_calibration_parts_round_trip(model):
    raw = read_sequence(scenario_file("calib_raw.bin"))
    ref = read_poses(scenario_file("expected_calibrated.bin"))
    with recorded_calibration() as cal:
        parts = cal.parts
    assert parts.r_mi.shape == (3, 3) and parts.r_sb.shape == (6, 3, 3) and parts.acc_offset.shape == (6, 3)
    # The heading was a turn of 2.2 rad about the inertial up (+Z) after Y-up -> Z-up.
    np.testing.assert_allclose(parts.r_mi @ parts.r_mi.T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(parts.r_mi @ [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], atol=1e-5)
    with aagc.Calibration.from_parts(parts) as restored, model.session(LOOKAHEAD) as s:
        assert restored.finished
        s.set_calibration(restored)
        assert max_diff(stream(s, raw)[0], ref) < SCENARIO_ABS_TOL


def test_calibration_options_and_order():
    with pytest.raises(AagcError) as e:
        aagc.Calibration(up=[0.0, 0.0, 0.0])
    assert e.value.status == Status.BAD_VALUE and "up" in e.value.message
    with pytest.raises(AagcError) as e:
        aagc.Calibration(colour="blue")
    assert e.value.status == Status.BAD_VALUE
    # Default options written back explicitly are accepted; too few frames is a bad value.
    with aagc.Calibration(up=[0, 0, 1], gravity_included=False, acc_frame=aagc.AccFrame.INERTIAL,
                          min_held_frames=100) as cal:
        held = read_sequence(scenario_file("calib_held.bin"))
        with pytest.raises(AagcError) as e:
            cal.finish(aagc.Heading.ALIGNED_SENSOR)
        assert e.value.status == Status.WRONG_STATE  # no frames yet
        for t in range(held.frames):
            cal.add_held_frame(held.orientation[t], held.acceleration[t])
        with pytest.raises(AagcError) as e:
            cal.finish(aagc.Heading.KNOWN, r_mi=np.eye(3))
        assert e.value.status == Status.BAD_VALUE  # 40 < 100 held frames
        with pytest.raises(AagcError) as e:
            cal.parts
        assert e.value.status == Status.WRONG_STATE


def test_batched_push_equals_separate_sessions(model):
    seq = read_sequence(scenario_file("frames.bin"))
    lookaheads = [LOOKAHEAD, 0, 2]
    shift = [0, 3, 5]
    alone = [model.session(la) for la in lookaheads]
    together = [model.session(la) for la in lookaheads]
    want = [[] for _ in lookaheads]
    got = [[] for _ in lookaheads]
    for t in range(seq.frames):
        idx = [(t + d) % seq.frames for d in shift]
        ori = [seq.orientation[i] for i in idx]
        acc = [seq.acceleration[i] for i in idx]
        for k, s in enumerate(alone):
            want[k].append(s.push(ori[k], acc[k]))
        for k, p in enumerate(aagc.push_sessions(together, ori, acc)):
            got[k].append(p)
    fields = ["frame", "nodes", "global_", "local", "local_quat_wxyz", "positions", "translation"]
    for k in range(len(lookaheads)):
        assert [p is None for p in got[k]] == [p is None for p in want[k]]
        for a, b in zip(got[k], want[k]):
            if a is not None:
                assert all(np.array_equal(getattr(a, f), getattr(b, f)) for f in fields)
    # A bad frame names its index and changes no session; a repeated session is refused.
    acc = [seq.acceleration[0].copy() for _ in lookaheads]
    acc[1][2, 0] = np.nan
    ori = [seq.orientation[0]] * len(lookaheads)
    before = [s.pending for s in together]
    with pytest.raises(AagcError) as e:
        aagc.push_sessions(together, ori, acc)
    assert e.value.status == Status.BAD_VALUE and "frames[1]" in e.value.message, e.value.message
    assert [s.pending for s in together] == before
    with pytest.raises(AagcError) as e:
        aagc.push_sessions([together[0], together[0]], ori[:2], [seq.acceleration[0]] * 2)
    assert e.value.status == Status.BAD_VALUE and "same session" in e.value.message, e.value.message
    with pytest.raises(ValueError):
        aagc.push_sessions(together, ori[:1], acc[:1])
    assert aagc.push_sessions([], [], []) == []
    for s in alone + together:
        s.close()


def test_model_from_bytes_equals_model_from_file(model):
    seq = read_sequence(scenario_file("frames.bin"))
    data = scenario_file("model.onnx").read_bytes()
    with aagc.Model.from_bytes(bytearray(data)) as m, m.session(LOOKAHEAD) as s:
        poses, _, _ = stream(s, seq)
    with model.session(LOOKAHEAD) as s:
        want, _, _ = stream(s, seq)
    assert all(np.array_equal(a.nodes, b.nodes) for a, b in zip(poses, want))
    assert len(poses) == len(want) == seq.frames
    with pytest.raises(AagcError) as e:
        aagc.Model.from_bytes(b"not a model")
    assert e.value.status == Status.BAD_MODEL and "<memory>" in e.value.message


def test_bf16_weights_stream_close_to_f32(model):
    """A model loaded with bf16 weights (path and bytes alike) streams poses close to the f32
    model's but not equal to them; an unknown precision is refused, naming it."""
    seq = read_sequence(scenario_file("frames.bin"))
    path = scenario_file("model.onnx")
    with model.session(LOOKAHEAD) as s:
        want, _, _ = stream(s, seq)
    for m in (
        aagc.Model(path, aagc.Precision.BF16),
        aagc.Model.from_bytes(path.read_bytes(), precision=aagc.Precision.BF16),
    ):
        with m, m.session(LOOKAHEAD) as s:
            poses, _, _ = stream(s, seq)
        assert len(poses) == len(want) == seq.frames
        diff = max(float(np.abs(a.nodes - b.nodes).max()) for a, b in zip(poses, want))
        assert 0.0 < diff < 1e-2, diff
    with pytest.raises(AagcError) as e:
        aagc.Model(path, 5)
    assert e.value.status == Status.BAD_VALUE and "`precision` = 5" in e.value.message


def test_timestamped_pushes_resample_onto_the_grid(model):
    seq = read_sequence(scenario_file("frames.bin"))
    with model.session(LOOKAHEAD) as s:
        want, _, _ = stream(s, seq)
    # 120 Hz: each frame on the 60 Hz grid, and a sample between (the frame again) that the
    # grid never lands on; the grid frames are the samples themselves, bit for bit.
    with model.session(LOOKAHEAD) as s:
        got = []
        for i in range(seq.frames):
            o, a = seq.orientation[i], seq.acceleration[i]
            got += s.push_at(10.0 + i / 60.0, o, a)
            if i + 1 < seq.frames:
                got += s.push_at(10.0 + i / 60.0 + 1 / 120.0, o, a)
        got += s.flush()
    assert [p.frame for p in got] == list(range(seq.frames))
    assert all(np.array_equal(a.nodes, b.nodes) for a, b in zip(got, want))
    with model.session(LOOKAHEAD) as s:
        s.push_at(0.0, seq.orientation[0], seq.acceleration[0])
        with pytest.raises(AagcError) as e:
            s.push_at(-1.0, seq.orientation[1], seq.acceleration[1])
        assert e.value.status == Status.BAD_VALUE and "before the previous sample" in e.value.message
        with pytest.raises(AagcError) as e:
            s.push(seq.orientation[1], seq.acceleration[1])
        assert e.value.status == Status.WRONG_STATE
        with pytest.raises(AagcError) as e:
            s.set_max_gap(5.0)
        assert e.value.status == Status.BAD_VALUE
        s.set_max_gap(1.0)
        # A 3 s gap: the pending poses come out, then a new stream at frame 180.
        poses = s.push_at(3.0, seq.orientation[1], seq.acceleration[1])
        assert [p.frame for p in poses] == [0]
        for j in range(LOOKAHEAD):
            poses = s.push_at(3.0 + (j + 1) / 60.0, seq.orientation[2], seq.acceleration[2])
        assert [p.frame for p in poses] == [180]


def test_push_many_equals_pushes_and_names_a_bad_frame(model):
    seq = read_sequence(scenario_file("frames.bin"))
    with model.session(LOOKAHEAD) as s:
        want, _, _ = stream(s, seq)
    with model.session(LOOKAHEAD) as s:
        got = s.push_many(seq.orientation, seq.acceleration)
        assert len(got) == seq.frames - LOOKAHEAD
        got += s.flush()
    assert all(np.array_equal(a.nodes, b.nodes) for a, b in zip(got, want))
    acc = np.array(seq.acceleration, copy=True)
    acc[7, 2, 0] = np.nan
    with model.session(LOOKAHEAD) as s:
        with pytest.raises(AagcError) as e:
            s.push_many(seq.orientation, acc)
        assert e.value.status == Status.BAD_VALUE and e.value.message.startswith("frame 7: ")
        assert s.pending == LOOKAHEAD  # frames 0..6 were pushed, 2 poses out
        with pytest.raises(AagcError) as e:
            s.push_many(seq.orientation[:3], seq.acceleration[:2])
        assert e.value.status == Status.BAD_LENGTH


def test_onnxruntime_helpers_match_the_session(model):
    """`aagc.ort` (numpy only) builds the input from six sensors and projects the output as
    libaagc does: onnxruntime on its input equals a session whose window covers the stream."""
    import onnxruntime as ort

    from aagc import ort as aort

    seq = read_sequence(scenario_file("frames.bin"))
    sess = ort.InferenceSession(str(scenario_file("model.onnx")), providers=["CPUExecutionProvider"])
    meta = aort.metadata(sess)
    assert meta["aagc.sensors"]["nodes"] == [13, 14, 3, 4, 10, None]
    x = aort.network_input(seq.orientation, seq.acceleration, meta)  # quaternions [T, 6, 4]
    assert x.shape == (seq.frames, 15, 12) and x.dtype == np.float32
    mats = aort.quat_wxyz_to_matrix(seq.orientation)
    assert np.allclose(aort.network_input(mats, seq.acceleration, meta), x, atol=1e-6)
    (pose,) = sess.run(["pose"], {"imu": x})
    nodes = aort.project_so3(pose.reshape(-1, 15, 3, 3))
    with model.session(seq.frames) as s:  # lookahead >= T: the offline result
        poses = s.push_many(seq.orientation, seq.acceleration) + s.flush()
    want = np.stack([p.nodes for p in poses]).astype(np.float64)
    err = float(np.max(np.abs(nodes - want)))
    print(f"aagc.ort + onnxruntime vs the session: max abs diff {err:.2e}")
    assert err < 1e-4
    with pytest.raises(ValueError, match="orientation has shape"):
        aort.network_input(seq.orientation[:, :5], seq.acceleration, meta)
    with pytest.raises(ValueError, match="NaN"):
        bad = np.array(seq.acceleration, copy=True)
        bad[3, 1, 2] = np.nan
        aort.network_input(seq.orientation, bad, meta)
    with pytest.raises(ValueError, match="not an `aagc export` model"):
        aort.metadata({"producer": "x"})


def test_project_so3_never_reflects():
    from aagc import ort as aort

    rng = np.random.default_rng(3)
    m = rng.normal(size=(200, 3, 3))
    m[:100] *= np.array([1.0, 1.0, -1.0])  # half of them with a negative determinant
    r = aort.project_so3(m)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-12)
    u, _, vt = np.linalg.svd(m)
    naive = u @ vt
    assert (np.linalg.det(naive) < 0).sum() > 50, "the plain U V^T reflects these"
    # A rotation is its own projection.
    q = aort.quat_wxyz_to_matrix(rng.normal(size=(10, 4)))
    assert np.allclose(aort.project_so3(q), q, atol=1e-12)


def test_model_run_equals_a_session_covering_the_stream(model):
    seq = read_sequence(scenario_file("frames.bin"))
    offline = model.run(seq.orientation, seq.acceleration)
    assert [p.frame for p in offline] == list(range(seq.frames))
    with model.session(seq.frames) as s:
        streamed = s.push_many(seq.orientation, seq.acceleration) + s.flush()
    err = max(float(np.max(np.abs(a.nodes - b.nodes))) for a, b in zip(offline, streamed))
    assert err < SCENARIO_ABS_TOL, err
    acc = np.array(seq.acceleration, copy=True)
    acc[9, 1, 1] = np.inf
    with pytest.raises(AagcError) as e:
        model.run(seq.orientation, acc)
    assert e.value.status == Status.BAD_VALUE and "frames[9]" in e.value.message
    assert model.run(seq.orientation[:0], seq.acceleration[:0]) == []
