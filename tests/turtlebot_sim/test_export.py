"""The Waffle's unicycle head on an exported policy: the adapter's law within the Waffle's limits, inside the graph."""

import json
import math

import numpy as np
import pytest
import torch

from turtlebot_sim import adapter
from turtlebot_sim.export import unicycle
from turtlebot_sim.waffle import MAX_ANGULAR, MAX_LINEAR, MAX_WHEEL_SPEED


def test_the_unicycle_output_is_the_adapter_law_within_the_waffle_limits():
    rng = np.random.default_rng(2)
    action, yaw = rng.uniform(-1.5, 1.5, (50, 2)), rng.uniform(-math.pi, math.pi, 50)
    got = unicycle(torch.from_numpy(action), torch.from_numpy(yaw), 1.0, 0.2, 0.05).numpy()
    for (vx, vy), th, (v, w) in zip(action, yaw, got):
        keep = min(1.0, 1.0 / math.hypot(vx, vy))
        want = adapter.limit_unicycle(*adapter.holonomic_to_unicycle(vx * keep * 0.2, vy * keep * 0.2, th, 0.05))
        assert (v, w) == pytest.approx(want, abs=1e-9)
        assert abs(v) <= MAX_LINEAR + 1e-9 and abs(w) <= MAX_ANGULAR + 1e-9
        assert max(map(abs, adapter.unicycle_to_wheels(v, w))) <= MAX_WHEEL_SPEED + 1e-9


@pytest.mark.parametrize("name", ["iql", "dsrnn"])
def test_the_exported_unicycle_is_the_law_of_the_exported_action(tmp_path, capsys, name):
    """`st2orl export --unicycle`: the graph's extra output is its action through the Waffle's law."""
    pytest.importorskip("onnxscript", reason="the onnx extra is not installed (pip install 'st2orl[onnx]')")
    ort = pytest.importorskip("onnxruntime", reason="the onnx extra is not installed (pip install 'st2orl[onnx]')")
    from policy.cli.main import main

    out = tmp_path / f"{name}_complex.onnx"
    argv = [
        "export",
        "--policy",
        name,
        "--scenario",
        "complex",
        "--out",
        str(out),
        "--unicycle",
        "--speed-scale",
        "0.1948",
    ]
    assert main(argv) == 0
    assert "unicycle" in capsys.readouterr().out.split("outputs")[1]
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    meta = json.loads(session.get_modelmeta().custom_metadata_map["st2orl"])
    assert meta["unicycle"] == {"speed_scale": 0.1948, "offset": 0.05}
    rng = np.random.default_rng(4)
    robot = rng.uniform(-4, 4, (6, 3, 9))
    robot[..., 4], robot[..., 7] = 0.3, 1.0
    h = meta["env_config"]["human_num"]
    humans = np.concatenate([rng.uniform(-5, 5, (6, 3, h, 4)), np.full((6, 3, h, 1), 0.3)], -1)
    feed = {"robot": robot.astype(np.float32), "humans": humans.astype(np.float32)}
    if name == "dsrnn":
        feed = {"robot": feed["robot"][:, -1], "humans": feed["humans"][:, -1]}
        feed["hidden"] = np.zeros([6, *session.get_inputs()[2].shape[1:]], np.float32)
    outputs = dict(zip([o.name for o in session.get_outputs()], session.run(None, feed)))
    yaw = feed["robot"][..., 8] if name == "dsrnn" else feed["robot"][:, -1, 8]
    want = unicycle(torch.from_numpy(outputs["action"]).double(), torch.from_numpy(yaw).double(), 1.0, 0.1948, 0.05)
    np.testing.assert_allclose(outputs["unicycle"], want.numpy(), atol=1e-5)
    # and the loader runs the file through the one runner, in the scenario it records, the head ignored
    assert main(["evaluate", "--policy", str(out), "--episodes", "3", "--json", str(tmp_path / "m.json")]) == 0
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["scenario"] == "complex" and m["policy"] == name and len(m["cases"]) == 3
