"""onnxruntime and onnx.checker on the files exported by the Rust cross-check test.

`cargo test -p aagc-tests --test onnx_cross` writes, per preset (`small`, `paper`),
`target/tmp/onnx-cases/<preset>/model.onnx`, `cases.npz` (`<case>_x` float32 [T, 15, 12] and
`<case>_ref` float64 [T, 15, 9], the f64 reference forward of aagc_model) and `cases.json`.
This file checks the model with `onnx.checker.check_model(full_check=True)` and runs it in
onnxruntime (CPU, graph optimisation disabled and fully enabled) against the reference.

Run: `tools/check` (which runs cargo test first), or
`cargo test -p aagc-tests --test onnx_cross && python -m pytest bindings/python -s`.
The directory can be moved with AAGC_ONNX_CASES; with AAGC_REQUIRE_CASES=1 (set by
tools/check) missing cases fail instead of skipping.
"""

import json
import os
from pathlib import Path

import numpy as np
import onnx
import onnx.version_converter
import onnxruntime as ort
import pytest

# onnxruntime (f32) vs the f64 reference forward, max abs error (issue 4).
ORT_ABS_TOL = 1e-4

ROOT = Path(__file__).resolve().parents[3]
CASES = Path(os.environ.get("AAGC_ONNX_CASES", ROOT / "target" / "tmp" / "onnx-cases"))
# small-tp: the TransPose-style pipeline, three networks (several AagcLstm nodes) in one file.
PRESETS = ["small", "paper", "small-tp"]
LEVELS = {
    "disabled": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}
METADATA_KEYS = [
    "aagc.format", "aagc.format_version", "aagc.config", "aagc.nodes", "aagc.sensors",
    "aagc.input", "aagc.output", "aagc.units", "aagc.normalization", "aagc.training",
]


def preset_dir(preset):
    d = CASES / preset
    if not (d / "model.onnx").is_file():
        msg = f"{d}/model.onnx not found: run `cargo test -p aagc-tests --test onnx_cross`"
        if os.environ.get("AAGC_REQUIRE_CASES") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return d


def cases(preset):
    d = preset_dir(preset)
    names = [c["name"] for c in json.loads((d / "cases.json").read_text())["cases"]]
    data = np.load(d / "cases.npz")
    return [(n, data[f"{n}_x"], data[f"{n}_ref"]) for n in names]


def has_root(preset):
    """Whether the preset's cross-check model has a root-motion head (`small` does)."""
    return json.loads((preset_dir(preset) / "cases.json").read_text()).get("root", False)


def root_refs(preset, name):
    """The f64 reference `contact [T, 2]` and `root_velocity [T, 3]` of a case."""
    data = np.load(preset_dir(preset) / "cases.npz")
    return {"contact": data[f"{name}_contact_ref"], "root_velocity": data[f"{name}_root_velocity_ref"]}


def output_names(preset):
    return ["pose", "contact", "root_velocity"] if has_root(preset) else ["pose"]


@pytest.mark.parametrize("preset", PRESETS)
def test_checker_full_check(preset):
    model = onnx.load(preset_dir(preset) / "model.onnx")
    onnx.checker.check_model(model, full_check=True)
    assert [f.name for f in model.functions] == ["AagcLstm"]
    assert {o.domain: o.version for o in model.opset_import} == {"": 18, "ai.aagc": 1}
    assert [o.name for o in model.graph.output] == output_names(preset)
    assert has_root(preset) == (preset == "small"), "one preset with a root head, the others without"


@pytest.mark.parametrize("preset", PRESETS)
def test_metadata(preset):
    model = onnx.load(preset_dir(preset) / "model.onnx")
    props = {p.key: p.value for p in model.metadata_props}
    assert sorted(props) == sorted(METADATA_KEYS)
    config = json.loads(props["aagc.config"])
    assert config["name"] == preset
    sensors = json.loads(props["aagc.sensors"])
    assert sensors["smpl_joints"] == [18, 19, 4, 5, 15, 0]
    assert json.loads(props["aagc.nodes"])["smpl_joints"] == [
        1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19]


@pytest.mark.parametrize("level", sorted(LEVELS))
@pytest.mark.parametrize("preset", PRESETS)
def test_onnxruntime_matches_reference(preset, level):
    options = ort.SessionOptions()
    options.graph_optimization_level = LEVELS[level]
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(
        str(preset_dir(preset) / "model.onnx"), options, providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["imu"]
    assert session.get_inputs()[0].shape == ["T", 15, 12]
    found = cases(preset)
    assert len(found) >= 2, "random input and at least one real clip"
    for name, x, ref in found:
        outs = dict(zip(output_names(preset), session.run(output_names(preset), {"imu": x})))
        pose = outs["pose"]
        assert pose.shape == ref.shape
        err = float(np.max(np.abs(pose.astype(np.float64) - ref)))
        if has_root(preset):
            for key, want in root_refs(preset, name).items():
                assert outs[key].shape == want.shape
                err = max(err, float(np.max(np.abs(outs[key].astype(np.float64) - want))))
        print(f"{preset} {name} ({x.shape[0]} frames) onnxruntime {level}: max abs err {err:.2e}")
        assert err < ORT_ABS_TOL, f"{preset} {name}: {err}"


def test_a_wrong_input_shape_is_refused_by_onnxruntime():
    session = ort.InferenceSession(
        str(preset_dir("small") / "model.onnx"), providers=["CPUExecutionProvider"])
    with pytest.raises(Exception, match="imu"):
        session.run(["pose"], {"imu": np.zeros((4, 15, 11), np.float32)})


def all_nodes(graph):
    """Every node of `graph` and of its subgraphs (the Scan body)."""
    for n in graph.node:
        yield n
        for a in n.attribute:
            if a.type == onnx.AttributeProto.GRAPH:
                yield from all_nodes(a.g)


@pytest.mark.parametrize("preset", PRESETS)
def test_inlined_model_is_standard_onnx_and_runs_the_same(preset):
    d = preset_dir(preset)
    inlined = onnx.load(d / "model-inline.onnx")
    onnx.checker.check_model(inlined, full_check=True)
    assert len(inlined.functions) == 0
    assert {o.domain for o in inlined.opset_import} == {""}
    assert all(n.domain in ("", "ai.onnx") for n in all_nodes(inlined.graph))
    # What the inlined copy is for: the version converter keeps it whole (it drops the local
    # function of the regular file), and onnxruntime gives the same poses.
    converted = onnx.version_converter.convert_version(inlined, 21)
    onnx.checker.check_model(converted, full_check=True)
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    run = {
        name: ort.InferenceSession(m.SerializeToString(), options, providers=["CPUExecutionProvider"])
        for name, m in [("regular", onnx.load(d / "model.onnx")), ("inlined", inlined),
                        ("opset 21", converted)]
    }
    outputs = output_names(preset)
    for case, x, ref in cases(preset):
        want = run["regular"].run(outputs, {"imu": x})
        for name in ("inlined", "opset 21"):
            got = run[name].run(outputs, {"imu": x})
            for o, g, w in zip(outputs, got, want):
                err = float(np.max(np.abs(g - w)))
                assert err < 1e-6, f"{preset} {case} {name} {o}: {err}"
            assert float(np.max(np.abs(got[0].astype(np.float64) - ref))) < ORT_ABS_TOL
