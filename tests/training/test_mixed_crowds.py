"""One offline policy trained on datasets of several crowd sizes (`train --dataset A.h5 B.h5`)."""

import numpy as np
import pytest
import torch

from policy.agents.features import ObsSpec
from policy.agents.make import make_policy
from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.data.dataset import dataset_header, load_dataset
from policy.runner.rollout import evaluate
from policy.training.offline import Batches, TrainConfig, train
from policy.util.errors import UserError

TINY_ST2 = {"kind": "st2", "d": 8, "heads": 2, "d_ff": 16, "frames": 3}


@pytest.fixture(scope="module")
def crowds(tmp_path_factory):
    """Two simple datasets among 3 and 5 humans (600 and 900 transitions) and one complex."""
    root = tmp_path_factory.mktemp("mixed")
    paths = {}
    for name, cfg, n in (
        ("h3", CrowdConfig(human_num=3), 600),
        ("h5", CrowdConfig(human_num=5), 900),
        ("complex", CrowdConfig(scenario="complex", human_num=3), 600),
    ):
        paths[name] = root / f"{name}.h5"
        collect(cfg, n, paths[name], progress=False)
    return paths


def test_each_batch_is_one_crowd_drawn_by_size_and_one_normalisation_covers_both(crowds):
    spec = ObsSpec(frames=3)
    datasets = [load_dataset(crowds[k]) for k in ("h3", "h5")]
    batches = Batches(datasets, CrowdConfig(human_num=3), spec, "cpu")
    assert batches.n == 1500 and np.allclose(batches.p, [0.4, 0.6])
    rng = np.random.default_rng(0)
    sizes = [batches.sample(8, rng)["x"].shape[2] for _ in range(2000)]
    assert set(sizes) == {3, 5}
    assert abs(np.mean(np.array(sizes) == 5) - 0.6) < 0.04  # 2000 draws: a standard error of 0.011
    alone = [Batches([ds], CrowdConfig(human_num=3), spec, "cpu") for ds in datasets]
    assert not np.allclose(alone[0].mean, alone[1].mean)  # the two crowds differ, and the joint mean is
    rows = np.array([len(ds) * 3 * h for ds, h in zip(datasets, (3, 5))])  # their row-weighted mean
    assert np.allclose(batches.mean, (rows[:, None] * [b.mean for b in alone]).sum(0) / rows.sum(), atol=1e-5)


def test_one_dataset_draws_nothing_more_from_the_rng(crowds):
    """A single-dataset run stays the run it was: its batches use the rng as before, index draws only."""
    batches = Batches([load_dataset(crowds["h3"])], CrowdConfig(human_num=3), ObsSpec(frames=3), "cpu")
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    batches.sample(16, a)
    b.integers(0, batches.n, 16)
    assert a.bit_generator.state == b.bit_generator.state


def test_a_policy_trained_on_two_crowds_acts_in_both(crowds, tmp_path):
    cfg = TrainConfig(algo="st2orl", updates=6, eval_every=6, eval_cases=2, learner={"encoder": TINY_ST2, "hidden": 16})
    path = train(cfg, [crowds["h3"], crowds["h5"]], tmp_path / "run", progress=False)
    ck = torch.load(path, weights_only=True)
    assert [d["path"] for d in ck["dataset"]] == [str(crowds["h3"]), str(crowds["h5"])]
    assert ck["train_transitions"] == 1500 and ck["env_config"]["human_num"] == 3  # validated among the first
    for humans in (3, 5, 8):
        env = CrowdConfig(human_num=humans)
        m = evaluate(make_policy(str(path), env), env, 3, phase="test", progress=False)
        assert m["episodes"] == 3


@pytest.mark.parametrize(
    "algo, other, needle",
    [
        ("st2orl", "complex", "differs from"),
        ("iql", "h5", "reads a fixed number of humans"),
    ],
)
def test_datasets_that_cannot_train_together_are_refused_in_one_line(crowds, tmp_path, capsys, algo, other, needle):
    out = tmp_path / "run"
    argv = ["train", "--algo", algo, "--dataset", str(crowds["h3"]), str(crowds[other]), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_check_mixable_names_what_differs(crowds):
    from policy.training.offline import check_mixable

    headers = [dataset_header(crowds[k]) for k in ("h3", "complex")]
    with pytest.raises(UserError, match="scenario"):
        check_mixable([crowds["h3"], crowds["complex"]], headers, "bc")


def test_datasets_are_refused_before_any_is_loaded(crowds, tmp_path, monkeypatch, capsys):
    """A mix that cannot train fails on the files' attributes: no array of either file is read."""
    import policy.training.offline as offline

    def no_loading(*args, **kwargs):
        raise AssertionError("a dataset was loaded before the mix was checked")

    monkeypatch.setattr(offline, "load_dataset", no_loading)
    argv = ["train", "--algo", "iql", "--dataset", str(crowds["h3"]), str(crowds["h5"]), "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    assert "reads a fixed number of humans" in capsys.readouterr().err
