"""ONNX export: the graph's geometry equals the numpy path, and an exported policy acts as its checkpoint
(the Waffle's unicycle head: tests/turtlebot_sim/test_export.py)."""

import math
import sys

import numpy as np
import pytest
import torch

pytest.importorskip("onnx", reason="the onnx extra is not installed (pip install 'st2orl[onnx]')")
pytest.importorskip("onnxruntime", reason="the onnx extra is not installed (pip install 'st2orl[onnx]')")
pytest.importorskip("onnxscript", reason="the onnx extra is not installed (pip install 'st2orl[onnx]')")

from policy.agents.checkpoint import read_checkpoint  # noqa: E402
from policy.agents.export import ego_rows, export_onnx, joint_rows  # noqa: E402
from policy.agents.features import ego_frames  # noqa: E402
from policy.agents.make import make_policy  # noqa: E402
from policy.cli.main import main  # noqa: E402
from policy.crowd.config import CrowdConfig  # noqa: E402
from policy.crowd.state import CrowdState, FrameStack, joint_state  # noqa: E402
from policy.runner.rollout import evaluate  # noqa: E402
from policy.util.errors import UserError  # noqa: E402


def random_states(rng, n=7, frames=3, h=6):
    robot = np.zeros((n, frames, 9))
    robot[..., 0:2] = rng.uniform(-4, 4, (n, frames, 2))
    robot[..., 2:4] = rng.uniform(-1, 1, (n, frames, 2))
    robot[..., 4], robot[..., 7] = 0.3, 1.0
    robot[..., 5:7] = rng.uniform(-4, 4, (n, 1, 2))
    robot[..., 8] = rng.uniform(-math.pi, math.pi, (n, frames))
    humans = np.concatenate(
        [rng.uniform(-5, 5, (n, frames, h, 2)), rng.uniform(-1, 1, (n, frames, h, 2)), np.full((n, frames, h, 1), 0.3)],
        -1,
    )
    return robot, humans


def test_the_graph_geometry_is_the_numpy_features():
    robot, humans = random_states(np.random.default_rng(0))
    joint = joint_state(CrowdState(robot, humans))
    got = joint_rows(torch.from_numpy(robot), torch.from_numpy(humans)).numpy()
    np.testing.assert_allclose(got, joint, atol=1e-12)
    obs, hist = joint.astype(np.float32), robot.astype(np.float32)
    np.testing.assert_allclose(
        ego_rows(torch.from_numpy(obs), torch.from_numpy(hist)).numpy(), ego_frames(obs, hist), atol=1e-6
    )


def test_at_the_goal_the_direction_is_the_numpy_one():
    robot, humans = random_states(np.random.default_rng(1), n=2)
    robot[..., 5:7] = robot[..., 0:2]  # the goal under the robot: arctan2(0, 0) = 0
    got = joint_rows(torch.from_numpy(robot), torch.from_numpy(humans)).numpy()
    np.testing.assert_allclose(got, joint_state(CrowdState(robot, humans)), atol=1e-12)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("onnx")
    out = {}
    for name in ("st2orl", "iql", "dsrnn", "sarl"):
        out[name] = folder / f"{name}.onnx"
        export_onnx(read_checkpoint(f"policy/checkpoints/{name}_simple.pt"), out[name])
    return out


@pytest.mark.parametrize("name", ["st2orl", "iql", "dsrnn", "sarl"])
def test_an_exported_policy_plays_the_same_cases_as_its_checkpoint(exported, name):
    cfg = CrowdConfig(scenario="simple")
    torch_run = evaluate(make_policy(name, cfg), cfg, 12, progress=False)
    onnx_run = evaluate(make_policy(str(exported[name]), cfg), cfg, 12, progress=False)
    assert [(c["event"], c["time_s"]) for c in onnx_run["cases"]] == [
        (c["event"], c["time_s"]) for c in torch_run["cases"]
    ]


@pytest.mark.parametrize("name", ["st2orl", "dsrnn"])
def test_exported_actions_are_the_checkpoints_within_1e_5(exported, name):
    cfg = CrowdConfig(scenario="simple")
    a, b = make_policy(name, cfg), make_policy(str(exported[name]), cfg)
    robot, humans = random_states(np.random.default_rng(3), n=5, frames=4)
    a.reset(5), b.reset(5)
    stack = FrameStack()
    for t in range(4):  # the history fills up and rolls over, and the recurrent state carries
        state = CrowdState(robot[:, t], humans[:, t])
        obs = (stack.reset if t == 0 else stack.push)(joint_state(state))
        np.testing.assert_allclose(b.act(state, None), a.act(state, obs), atol=1e-5)


def test_the_export_refuses_what_it_cannot_make(tmp_path, capsys):
    assert main(["export", "--policy", "sarl", "--out", str(tmp_path / "s.onnx"), "--unicycle"]) == 2
    assert "value network returns values" in capsys.readouterr().err
    assert main(["export", "--policy", "st2orl", "--out", str(tmp_path / "s.txt")]) == 2
    assert "must end in .onnx" in capsys.readouterr().err
    assert main(["export", "--policy", "orca", "--out", str(tmp_path / "s.onnx")]) == 2
    assert "not a learned policy" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_an_onnx_policy_is_checked_against_the_world(exported, tmp_path):
    with pytest.raises(UserError, match="trained with scenario 'simple'.*matching --scenario"):
        make_policy(str(exported["st2orl"]), CrowdConfig(scenario="complex"))
    with pytest.raises(UserError, match="no such ONNX file"):
        make_policy(str(tmp_path / "missing.onnx"), CrowdConfig())
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(UserError, match="not a readable ONNX model"):
        make_policy(str(junk), CrowdConfig())


def test_an_onnx_policy_without_onnxruntime_is_one_line(exported, monkeypatch):
    """Asked where the session is built, so a worker unpickling a policy without the extra says so too."""
    import pickle

    from policy.agents.onnx import open_session

    session, _ = open_session(exported["st2orl"])
    data = pickle.dumps(session)
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # `import onnxruntime` now raises ImportError
    for build in (lambda: open_session(exported["st2orl"]), lambda: pickle.loads(data)):
        with pytest.raises(UserError, match=r"needs onnxruntime; pip install 'st2orl\[onnx\]'"):
            build()


def test_a_perception_trained_policy_exports_with_its_mask(tmp_path):
    """Rows the tracker does not hold reach the graph with radius 0: it plays the checkpoint's cases."""
    from policy.crowd.world import CrowdWorld
    from policy.perception.centres import DetectorConfig
    from policy.perception.sensor import SensorConfig

    out = tmp_path / "lds.onnx"
    info = export_onnx(read_checkpoint("policy/checkpoints/st2orl_lds_simple.pt"), out)
    assert info["mask_unseen"] and info["sensor"]["detector"]["max_range"] == 3.5
    cfg = CrowdConfig(scenario="simple")
    lds = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5))
    world = lambda: CrowdWorld(cfg, sensor=lds)  # noqa: E731
    torch_run = evaluate(make_policy("st2orl_lds", cfg), cfg, 12, progress=False, world=world)
    onnx_policy = make_policy(str(out), cfg)
    onnx_run = evaluate(onnx_policy, cfg, 12, progress=False, world=world)
    assert onnx_policy.name == "st2orl_lds" and SensorConfig.from_dict(onnx_policy.trained_sensor) == lds
    assert [(c["event"], c["time_s"]) for c in onnx_run["cases"]] == [
        (c["event"], c["time_s"]) for c in torch_run["cases"]
    ]


def _with_metadata(src, dst, meta: str):
    import onnx

    model = onnx.load(str(src))
    for prop in model.metadata_props:
        if prop.key == "st2orl":
            prop.value = meta
    onnx.save(model, str(dst))
    return str(dst)


def test_a_foreign_graph_with_our_metadata_key_is_one_line(exported, tmp_path):
    import json

    import onnx
    from onnx import TensorProto, helper

    cfg = CrowdConfig(scenario="simple")
    good = json.loads(onnx.load(str(exported["st2orl"])).metadata_props[0].value)
    for meta, says in (
        ("{not json", "not an export's description"),
        ("[1, 2]", "not an export's description"),
        (json.dumps({k: v for k, v in good.items() if k != "acting"}), "lacks acting"),
        (json.dumps({**good, "acting": "value", "gamma": 0.9}), "takes \\['joint'\\].*this graph takes"),
        (json.dumps({**good, "env_config": {}}), "has env_config.scenario None, not one of"),
        (json.dumps({**good, "env_config": {**good["env_config"], "human_num": "six"}}), "env_config.human_num 'six'"),
        (json.dumps({**good, "train_transitions": "lots"}), "train_transitions 'lots', not a count"),
        (json.dumps({**good, "algo": ["zzz"]}), "has algo \\['zzz'\\], not one of"),
    ):
        with pytest.raises(UserError, match=says):
            make_policy(_with_metadata(exported["st2orl"], tmp_path / "bad.onnx", meta), cfg)
    # the right names, the wrong shape: action is the robot's own history, 27 numbers a row
    inputs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, None) for n in ("robot", "humans")]
    out = [helper.make_tensor_value_info("action", TensorProto.FLOAT, None)]
    graph = helper.make_graph([helper.make_node("Identity", ["robot"], ["action"])], "g", inputs, out)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    helper.set_model_props(model, {"st2orl": json.dumps(good)})
    onnx.save(model, str(tmp_path / "shape.onnx"))
    with pytest.raises(UserError, match="'action' came back \\[2, 3, 9\\] for 2 rows, not 2 a row"):
        evaluate(make_policy(str(tmp_path / "shape.onnx"), cfg), cfg, 2, progress=False)


@pytest.mark.parametrize("name", ["orca", "st2orl", "sarl", "dsrnn", "st2orl.onnx", "dsrnn.onnx", "sarl.onnx"])
def test_every_policy_kind_pickles_and_acts_the_same(exported, name):
    """Ray ships a policy to its workers by pickle; RVO2's simulator and ORT's session do not pickle,
    so they travel as their arguments and bytes, and must act bit for bit as before."""
    import pickle

    cfg = CrowdConfig(scenario="simple")
    spec = str(exported[name.removesuffix(".onnx")]) if name.endswith(".onnx") else name
    a = make_policy(spec, cfg)
    b = pickle.loads(pickle.dumps(a))
    robot, humans = random_states(np.random.default_rng(5), n=4, frames=3)
    a.reset(4), b.reset(4)
    stack = FrameStack()
    for t in range(3):
        state = CrowdState(robot[:, t], humans[:, t])
        obs = (stack.reset if t == 0 else stack.push)(joint_state(state))
        np.testing.assert_array_equal(b.act(state, obs), a.act(state, obs))
