"""A learned policy through the whole seam: train, save, load by path and by name, every command."""

import json
import shutil

import numpy as np
import pytest
import torch

from policy.agents import make as agents
from policy.agents.checkpoint import read_checkpoint
from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.training.offline import TrainConfig, train

MLP = {"encoder": {"kind": "mlp", "n_humans": 9, "robot_dim": 0}}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A small BC-MLP, a few hundred updates on a tiny complex dataset (complex, so that
    `--scenario` must default to the checkpoint's own)."""
    root = tmp_path_factory.mktemp("learned")
    collect(CrowdConfig(scenario="complex"), 1500, root / "tiny.h5", progress=False)
    torch.set_num_threads(1)
    path = train(
        TrainConfig(algo="bc", updates=300, eval_every=150, eval_cases=4, learner=MLP),
        root / "tiny.h5",
        root / "run",
        progress=False,
    )
    return root, path


def test_checkpoint_contents(trained):
    root, path = trained
    ck = read_checkpoint(path)
    assert ck["algo"] == "bc" and ck["env_config"]["scenario"] == "complex"
    assert ck["train_transitions"] == 1500 and len(ck["dataset"]["sha256"]) == 64
    assert ck["obs_spec"]["human_num"] == 9 and ck["network"]["class"] == "GaussianPolicy"
    log = [json.loads(line) for line in (root / "run" / "log.jsonl").read_text().splitlines()]
    assert [row["update"] for row in log] == [150, 300] and all("val_success" in row for row in log)


def test_every_command_runs_it_by_path(trained, tmp_path, capsys):
    root, path = trained
    out = tmp_path / "m.json"
    assert main(["evaluate", "--policy", str(path), "--episodes", "3", "--json", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["scenario"] == "complex" and m["policy"] == "bc"  # the checkpoint's scenario by default
    assert m["efficiency"] == pytest.approx(m["reward_crowdnav_g0.99"] / 1500 * 1e5)
    assert "safety_space" not in m["config"] and m["config"]["checkpoint"] == str(path)
    assert (
        main(
            [
                "render",
                "--policy",
                "orca",
                str(path),
                "--scenario",
                "complex",
                "--case",
                "0",
                "--out",
                str(tmp_path / "t.png"),
                "--time-limit",
                "3",
            ]
        )
        == 0
    )  # one panel per policy
    import matplotlib.image

    h, w, _ = matplotlib.image.imread(tmp_path / "t.png").shape
    assert w > 1.6 * h
    assert main(["deploy", "--policy", str(path), "--episodes", "1", "--time-limit", "2"]) == 0
    assert "bc" in capsys.readouterr().out


def test_shipped_name_resolves_to_the_scenario(trained, tmp_path, monkeypatch):
    root, path = trained
    monkeypatch.setattr(agents, "SHIPPED_DIR", tmp_path)
    shutil.copy(path, tmp_path / "bc_complex.pt")
    policy = agents.make_policy("bc", CrowdConfig(scenario="complex"))
    obs = np.zeros((2, 3, 9, 13), np.float32)
    robot = np.tile([0, -4, 0, 0, 0.3, 0, 4, 1, 0], (2, 1)).astype(float)
    policy.reset(2)
    from policy.crowd.state import CrowdState

    assert policy.act(CrowdState(robot, np.zeros((2, 9, 5))), obs).shape == (2, 2)
    with pytest.raises(ValueError, match="no shipped checkpoint for scenario simple"):
        agents.make_policy("bc", CrowdConfig(scenario="simple"))


def _edited(path, folder, change):
    ck = torch.load(path, weights_only=True)
    ck["env_config"]["scenario"], ck["env_config"]["human_num"] = "simple", 6  # past the scenario check
    change(ck)
    torch.save(ck, folder / "edited.pt")
    return folder / "edited.pt"


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda p, d: p, "trained with scenario 'complex'"),  # the other scenario
        (lambda p, d: (d / "x.pt").write_text("hello") and d / "x.pt", "not a PyTorch checkpoint"),
        (lambda p, d: d / "missing.pt", "no such checkpoint"),
        (lambda p, d: p.parent / "resume.pt", "not an st2orl policy checkpoint"),
        (lambda p, d: _edited(p, d, lambda c: c["network"].update({"class": "VNet"})), "not an acting network"),
        (lambda p, d: _edited(p, d, lambda c: c.pop("norm")), "lacks norm"),
        (lambda p, d: _edited(p, d, lambda c: c["norm"].update({"mean": torch.zeros(4)})), "damaged checkpoint"),
    ],
)
def test_mismatched_or_foreign_checkpoint_is_one_line(trained, tmp_path, capsys, make, needle):
    root, path = trained
    bad = make(path, tmp_path)
    assert main(["evaluate", "--policy", str(bad), "--scenario", "simple", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
