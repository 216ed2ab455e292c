"""The one training Run: resume refusals that name the flag, a signal inside a validation (saved,
then repeated on resume, the log and weights as an uninterrupted run's), and the budget check."""

import json
import os
import signal

import pytest
import torch

from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.runner.metrics import REWARD
from policy.training import offline
from policy.training.offline import TrainConfig, train
from policy.training.run import Run, identity_diff
from policy.util.errors import UserError


def _metrics(success: float) -> dict:
    return {"success_rate": success, "collision_rate": 1 - success, "nav_time_s": 10.0, REWARD: 0.5}


def _toy(out, steps: int, resume=False, cut_at: int | None = None, seed: int = 0) -> list[dict]:
    """A trainer of one number that validates every 2 steps; `cut_at`: SIGINT inside that validation."""
    run = Run(
        out,
        resume=resume,
        force=False,
        version=1,
        key="toy",
        identity={"toy": {"seed": seed}},
        counters={"step": 0, "x": 0.0},
        budget=("step", steps, "--steps"),
    )
    with run:
        s = run.state

        def measure(stop):
            if s["step"] == cut_at and not resume:
                os.kill(os.getpid(), signal.SIGINT)  # taken by the Run's handler: stop() is now true
            if stop():
                raise KeyboardInterrupt("stopped")
            return _metrics(min(1.0, s["x"] / 10))

        run.start(parts=lambda: {"toy": s["x"]}, measure=measure, keep=lambda: None)
        while s["step"] < steps:
            run.check_stop(f"step {s['step']}")
            s["x"] += 1.0
            s["step"] += 1
            if s["step"] % 2 == 0:
                run.validate({"step": s["step"]})
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in map(json.loads, (out / "log.jsonl").open())]


def test_a_signal_inside_a_validation_saves_and_the_resume_repeats_it(tmp_path):
    whole = _toy(tmp_path / "whole", 8)
    with pytest.raises(KeyboardInterrupt, match="during a validation"):
        _toy(tmp_path / "cut", 8, cut_at=4)
    saved = torch.load(tmp_path / "cut" / "resume.pt", weights_only=True)
    assert saved["state"]["pending"] == {"step": 4} and len(saved["state"]["log"]) == 1
    assert _toy(tmp_path / "cut", 8, resume=True) == whole
    assert [r["step"] for r in whole] == [2, 4, 6, 8]


def test_resume_refusals_name_the_flag_and_the_budget(tmp_path):
    _toy(tmp_path / "a", 4)
    with pytest.raises(UserError, match=r"seed: 0 there, 1 now"):
        _toy(tmp_path / "a", 4, resume=True, seed=1)
    with pytest.raises(UserError, match=r"is at step 4, past --steps 2"):
        _toy(tmp_path / "a", 2, resume=True)


def test_identity_diff_names_world_and_dataset():
    from policy.agents.features import ObsSpec
    from policy.algos.iql import IQLConfig
    from policy.algos.value_rl import ValueRLConfig
    from policy.training.offline import TrainConfig

    a = {"train": {"learner": {"beta": 100}}, "dataset_sha256": "a" * 64, "env_config": {"human_num": 6}}
    b = {"train": {"learner": {"beta": 30}}, "dataset_sha256": "b" * 64, "env_config": {"human_num": 9}}
    text = identity_diff(a, b, (TrainConfig, ObsSpec, IQLConfig))
    assert "--beta: 100 there, 30 now" in text
    assert "--dataset (its SHA-256): 'aaaaaaaaaaaa...' there" in text
    assert "--scenario (the world's config: human_num): 6 there, 9 now" in text
    # a field whose flag is not its name is said as its flag; one without a flag by its name
    obs = identity_diff(
        {"train": {"obs": {"ego_history": True}}}, {"train": {"obs": {"ego_history": False}}}, (ObsSpec,)
    )
    assert obs == "--raw-history: True there, False now"
    value = identity_diff(
        {"sarl": {"rl_episodes": 5, "il_lr": 0.01}}, {"sarl": {"rl_episodes": 6, "il_lr": 0.1}}, (ValueRLConfig,)
    )
    assert value == "il_lr: 0.01 there, 0.1 now, --episodes: 5 there, 6 now"


def test_offline_training_cut_inside_a_validation_resumes_to_the_same_run(tmp_path, monkeypatch):
    data = tmp_path / "tiny.h5"
    collect(CrowdConfig(), 600, data, progress=False)
    cfg = TrainConfig(algo="bc", updates=6, eval_every=2, eval_cases=2)
    train(cfg, str(data), str(tmp_path / "whole"), progress=False)

    real, calls = offline.evaluate, []

    def cut_second(*a, **kw):  # SIGINT arrives while the second validation runs
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **kw)

    monkeypatch.setattr(offline, "evaluate", cut_second)
    with pytest.raises(KeyboardInterrupt, match="during a validation"):
        train(cfg, str(data), str(tmp_path / "cut"), progress=False)
    monkeypatch.setattr(offline, "evaluate", real)
    train(cfg, str(data), str(tmp_path / "cut"), resume=True, progress=False)

    def log(run):
        rows = map(json.loads, (tmp_path / run / "log.jsonl").open())
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    assert log("cut") == log("whole")
    assert [r["update"] for r in log("whole")] == [2, 4, 6]
    a, b = (torch.load(tmp_path / r / "resume.pt", weights_only=True)["learner"] for r in ("whole", "cut"))
    for part in a:
        for k, v in a[part].items():
            if isinstance(v, torch.Tensor):
                assert torch.equal(v, b[part][k]), (part, k)
