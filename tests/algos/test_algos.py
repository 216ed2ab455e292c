"""The learners: the expectile loss, IQL and BC updates on a tiny dataset, resume equality, bad input."""

import json

import numpy as np
import pytest
import torch

from policy.agents.features import ObsSpec
from policy.agents.make import make_policy
from policy.algos.iql import IQL, IQLConfig, expectile_loss
from policy.algos.ppo import PPOConfig
from policy.algos.value_rl import ValueRLConfig
from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.crowd.reward import step_discount
from policy.data.collect import collect
from policy.training.offline import TrainConfig, train

MLP = {"kind": "mlp", "n_humans": 6, "robot_dim": 0}
TINY_ST2 = {"kind": "st2", "d": 8, "heads": 2, "d_ff": 16, "frames": 3}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("algos") / "tiny.h5"
    collect(CrowdConfig(), 1200, path, progress=False)
    return path


def test_expectile_loss_hand_cases():
    d = torch.tensor([1.0, -1.0, 2.0, 0.0])
    assert expectile_loss(d, 0.8).item() == pytest.approx((0.8 * 1 + 0.2 * 1 + 0.8 * 4 + 0) / 4)
    assert expectile_loss(d, 0.5).item() == pytest.approx(0.5 * (d**2).mean().item())
    # The minimiser of E[L_tau(x - v)] over v is the tau-expectile: above the mean for tau > 0.5.
    x = torch.tensor([0.0, 0.0, 0.0, 1.0])
    v = torch.zeros((), requires_grad=True)
    opt = torch.optim.SGD([v], lr=0.5)
    for _ in range(500):
        opt.zero_grad()
        expectile_loss(x - v, 0.8).backward()
        opt.step()
    assert v.item() == pytest.approx(0.8 / (0.8 + 3 * 0.2), abs=1e-4)  # 0.571 > mean 0.25


def _batch(n=64, h=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 3, h, 13, generator=g)
    return {
        "x": x,
        "robot": x[:, -1, 0, :6],
        "a": torch.randn(n, 2, generator=g) * 0.5,
        "rew": torch.randn(n, generator=g) * 0.1,
        "done": (torch.rand(n, generator=g) < 0.1).float(),
        "x2": x + 0.01,
        "robot2": x[:, -1, 0, :6] + 0.01,
    }


@pytest.mark.parametrize("encoder", [MLP, TINY_ST2], ids=["mlp", "st2"])
def test_iql_updates_lower_their_losses(encoder):
    torch.manual_seed(0)
    iql = IQL(IQLConfig(encoder=encoder, hidden=32, lr=2e-3))
    b = _batch(n=32)
    with torch.no_grad():
        lp0 = iql.actor.log_prob(b["x"], b["robot"], b["a"]).mean()
    first = iql.update(b)
    for _ in range(60):
        last = iql.update(b)
    assert last["q_loss"] < 0.5 * first["q_loss"] and last["v_loss"] < first["v_loss"]
    with torch.no_grad():  # the weighted loss moves with the weights; the likelihood must rise
        assert iql.actor.log_prob(b["x"], b["robot"], b["a"]).mean() > lp0
    # The target network trails the online one by Polyak averaging, neither equal nor frozen.
    p, pt = next(iql.q.parameters()), next(iql.q_target.parameters())
    assert not torch.equal(p, pt) and not pt.requires_grad


RUN = """
import sys, torch
torch.set_num_threads(1)
from policy.training.offline import TrainConfig, train
cfg = TrainConfig(algo="iql", updates=200, eval_every=20, eval_cases=1,
                  learner={"encoder": %r, "hidden": 32})
train(cfg, sys.argv[1], sys.argv[2], resume=len(sys.argv) > 3, progress=False)
""" % (MLP,)


def _train(*args, wait=True):
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-c", RUN, *map(str, args)])
    return p.wait() if wait else p


def test_resume_after_kill_9_reaches_the_same_weights(tiny, tmp_path):
    import signal
    import time

    assert _train(tiny, tmp_path / "whole") == 0
    p = _train(tiny, tmp_path / "killed", wait=False)
    resume = tmp_path / "killed" / "resume.pt"
    deadline = time.monotonic() + 120
    while not resume.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    p.send_signal(signal.SIGKILL)
    p.wait()
    killed_at = torch.load(resume, weights_only=True)["state"]["update"]
    assert 0 < killed_at < 200  # it really died mid-run
    assert _train(tiny, tmp_path / "killed", "--resume") == 0
    a = torch.load(tmp_path / "whole" / "resume.pt", weights_only=True)
    b = torch.load(resume, weights_only=True)
    assert a["state"]["update"] == b["state"]["update"] == 200
    for net in ("actor", "q", "v"):
        for k, v in a["learner"][net].items():
            assert torch.equal(v, b["learner"][net][k]), (net, k)
    rows = [json.loads(x) for x in (tmp_path / "killed" / "log.jsonl").read_text().splitlines()]
    assert [r["update"] for r in rows] == list(range(20, 201, 20))  # no line lost or repeated


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--updates", "0"], "--updates"),
        (["--out", "/proc/nope/run"], "does not exist"),
        (["--out", "/proc/run"], "not writable"),
        (["--resume"], "no checkpoint"),
    ],
)
def test_train_bad_input_is_one_line(tiny, tmp_path, capsys, extra, needle):
    argv = ["train", "--algo", "bc", "--dataset", str(tiny), "--out", str(tmp_path / "run"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_train_refuses_other_scenario_nan_and_changed_config(tiny, tmp_path, capsys):
    import shutil

    import h5py

    bad = tmp_path / "nan.h5"
    shutil.copy(tiny, bad)
    with h5py.File(bad, "r+") as f:
        f["rewards"][3] = np.nan
    assert main(["train", "--algo", "bc", "--dataset", str(bad), "--out", str(tmp_path / "a")]) == 2
    assert "NaN" in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                "--algo",
                "bc",
                "--dataset",
                str(tiny),
                "--out",
                str(tmp_path / "b"),
                "--updates",
                "2",
                "--eval-every",
                "2",
            ]
        )
        == 0
    )
    assert main(["train", "--algo", "bc", "--dataset", str(tiny), "--out", str(tmp_path / "b")]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                "--algo",
                "bc",
                "--dataset",
                str(tiny),
                "--out",
                str(tmp_path / "b"),
                "--updates",
                "2",
                "--seed",
                "1",
                "--resume",
            ]
        )
        == 2
    )
    assert "another training config" in capsys.readouterr().err
    # A flattening run can be extended: more updates on resume.
    assert (
        main(
            [
                "train",
                "--algo",
                "bc",
                "--dataset",
                str(tiny),
                "--out",
                str(tmp_path / "b"),
                "--updates",
                "4",
                "--eval-every",
                "2",
                "--resume",
            ]
        )
        == 0
    )
    assert torch.load(tmp_path / "b" / "resume.pt", weights_only=True)["state"]["update"] == 4


def test_one_backward_gives_each_network_its_own_gradient():
    """IQL.update sums the three losses for one backward: each network's gradient must equal that of
    its own loss alone, with the other networks untouched by it."""
    torch.manual_seed(0)
    iql = IQL(IQLConfig(encoder=TINY_ST2, hidden=16))
    b, cfg = _batch(n=16), iql.cfg
    with torch.no_grad():
        q_t = torch.min(*iql.q_target(b["x"], b["robot"], b["a"]))
        target = b["rew"] + (1.0 - b["done"]) * iql.gamma * iql.v(b["x2"], b["robot2"])
    adv = q_t - iql.v(b["x"], b["robot"])
    q1, q2 = iql.q(b["x"], b["robot"], b["a"])
    losses = {
        "v": expectile_loss(adv, cfg.tau),
        "q": 0.5 * ((q1 - target).square().mean() + (q2 - target).square().mean()),
        "actor": -(
            torch.exp(cfg.beta * adv.detach()).clamp(max=cfg.exp_clip) * iql.actor.log_prob(b["x"], b["robot"], b["a"])
        ).mean(),
    }
    nets = {"v": iql.v, "q": iql.q, "actor": iql.actor}
    alone = {k: torch.autograd.grad(losses[k], list(nets[k].parameters()), retain_graph=True) for k in nets}
    summed = torch.autograd.grad(sum(losses.values()), [p for k in nets for p in nets[k].parameters()])
    flat = [g for k in nets for g in alone[k]]
    assert len(flat) == len(summed)
    for a, s in zip(flat, summed):
        torch.testing.assert_close(a, s, rtol=0, atol=1e-7)


def test_the_same_command_gives_the_same_run(tiny, tmp_path):
    """Same config, dataset and thread count: an identical log (but for wall time) and identical weights."""
    cfg = TrainConfig(
        algo="st2orl", updates=40, eval_every=20, eval_cases=2, learner={"encoder": TINY_ST2, "hidden": 16}
    )
    runs = [train(cfg, tiny, tmp_path / name, progress=False).parent for name in ("a", "b")]
    logs = [
        [
            {k: v for k, v in json.loads(x).items() if k != "wall_s"}
            for x in (run / "log.jsonl").read_text().splitlines()
        ]
        for run in runs
    ]
    assert logs[0] == logs[1] and len(logs[0]) == 2
    states = [torch.load(run / "resume.pt", weights_only=True)["learner"] for run in runs]
    for net in ("actor", "q", "q_target", "v"):
        for k, v in states[0][net].items():
            assert torch.equal(v, states[1][net][k]), (net, k)
    policies = [torch.load(run / "policy.pt", weights_only=True) for run in runs]
    assert policies[0]["threads"] == 1 == policies[0]["train"]["threads"]
    for k, v in policies[0]["network"]["state_dict"].items():
        assert torch.equal(v, policies[1]["network"]["state_dict"][k]), k


def test_threads_are_part_of_the_run(tiny, tmp_path):
    from policy.util.errors import UserError
    from policy.util.threads import usable_cores

    with pytest.raises(UserError, match="--threads: 1.."):
        TrainConfig(threads=0)
    with pytest.raises(UserError, match="--threads: 1.."):
        TrainConfig(threads=usable_cores() + 1)
    cfg = TrainConfig(algo="bc", updates=4, eval_every=4, eval_cases=1, learner={"encoder": TINY_ST2, "hidden": 8})
    train(cfg, tiny, tmp_path / "run", progress=False)
    if usable_cores() > 1:
        with pytest.raises(UserError, match="--threads"):
            train(
                TrainConfig(**{**cfg.__dict__, "threads": 2, "updates": 8}),
                tiny,
                tmp_path / "run",
                resume=True,
                progress=False,
            )


def test_actor_lr_decay_is_a_cosine_to_zero():
    iql = IQL(IQLConfig(encoder=MLP, hidden=8, lr=1e-3, actor_lr_decay=4))
    lrs = []
    for _ in range(6):
        iql.update(_batch(n=8))
        lrs.append(iql.opt.param_groups[1]["lr"])
    assert lrs == pytest.approx([1e-3, 1e-3 * (1 + 2**-0.5) / 2, 5e-4, 1e-3 * (1 - 2**-0.5) / 2, 0.0, 0.0])
    assert all(g == 1e-3 for g in [iql.opt.param_groups[0]["lr"]])  # V and Q keep theirs


def test_actor_ema_is_what_is_validated_and_shipped(tiny, tmp_path):
    cfg = TrainConfig(
        algo="bc", updates=6, eval_every=6, eval_cases=1, actor_ema=0.5, learner={"encoder": TINY_ST2, "hidden": 8}
    )
    train(cfg, tiny, tmp_path / "run", progress=False)
    saved = torch.load(tmp_path / "run" / "resume.pt", weights_only=True)
    shipped = torch.load(tmp_path / "run" / "policy.pt", weights_only=True)["network"]["state_dict"]
    for k, v in shipped.items():
        assert torch.equal(v, saved["ema"][k]), k
    assert any(not torch.equal(v, saved["learner"]["actor"][k]) for k, v in shipped.items())


def test_temporal_pos_trains_an_encoder_that_knows_the_frames_order(tiny, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--algo", "bc", "--temporal-pos", "--dataset", str(tiny), "--out", str(out)]
    assert main([*argv, "--updates", "3", "--eval-every", "3", "--eval-cases", "1", "--threads", "1"]) == 0
    enc = make_policy(str(out / "policy.pt"), CrowdConfig()).actor.encoder
    assert enc.config["temporal_pos"] and enc.pos.abs().sum() > 0  # trained away from its zero start
    x, r = torch.randn(2, 3, 6, 13), torch.randn(2, 6)
    assert not torch.allclose(enc(x, r), enc(x.flip(1), r))  # the frames' order now changes the state
    capsys.readouterr()
    with pytest.raises(SystemExit):  # the IQL baseline's MLP has no frames to embed: the flag is not its
        main(["train", "--algo", "iql", "--temporal-pos", "--dataset", str(tiny), "--out", str(tmp_path / "i")])
    assert "--temporal-pos: a setting of st2orl, bc, not of --algo iql" in capsys.readouterr().err


def test_force_leaves_no_file_of_the_previous_run(tmp_path):
    from policy.util.io import RUN_FILES, run_folder

    out = tmp_path / "run"
    out.mkdir()
    for name in RUN_FILES:
        (out / name).write_text("old run")
    (out / "notes.txt").write_text("the user's")
    with run_folder(out, resume=False, force=True):
        assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "run.lock"]


def test_a_killed_runs_folder_advises_what_works(tmp_path):
    from policy.util.errors import UserError
    from policy.util.io import run_folder

    out = tmp_path / "run"
    out.mkdir()
    (out / "run.lock").write_text("999999999")  # its process is gone
    with run_folder(out, resume=False, force=False):  # only a stale lock: as good as empty
        pass
    (out / "log.jsonl").write_text("")
    with pytest.raises(UserError, match="pass --force to start over$"):  # no resume.pt: no --resume advice
        with run_folder(out, resume=False, force=False):
            pass


def test_sigterm_saves_like_ctrl_c(tiny, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    argv = [
        sys.executable,
        "-m",
        "policy",
        "train",
        "--algo",
        "iql",
        "--dataset",
        str(tiny),
        "--out",
        str(out),
        "--eval-cases",
        "1",
    ]
    p = subprocess.Popen(argv + ["--updates", "1000000", "--eval-every", "500000"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "run.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(3)  # into the update loop
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=20) == 130
    assert "continue with --resume" in p.stderr.read()
    update = torch.load(out / "resume.pt", weights_only=True)["state"]["update"]  # 0 on a slow machine
    done = subprocess.run(argv + ["--updates", str(update + 10), "--eval-every", "500000", "--resume"])
    assert done.returncode == 0


@pytest.mark.parametrize(("algo", "perception"), [("st2orl", "tracker"), ("iql", "tracker"), ("st2orl", "laser")])
def test_perceived_training_masks_validates_through_the_sensor_and_says_so(algo, perception, tmp_path, capsys):
    from policy.agents.make import make_policy
    from policy.perception.centres import DetectorConfig
    from policy.perception.sensor import SensorConfig
    from policy.util.errors import DatasetError

    if perception == "laser":
        lds, flags, suffix = SensorConfig("laser"), ["--perception", "laser"], "_laser"
    else:
        lds, suffix = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5)), "_lds"
        flags = ["--perception", "tracker", "--max-range", "3.5", "--miss-prob", "0.1"]
    data = tmp_path / "lds.h5"
    collect(CrowdConfig(), 1200, data, progress=False, sensor=lds)
    encoder = TINY_ST2 if algo == "st2orl" else MLP
    cfg = TrainConfig(
        algo=algo,
        updates=4,
        eval_every=4,
        eval_cases=3,
        obs=ObsSpec(frames=3 if algo == "st2orl" else 1, mask_unseen=True),
        also_true=algo == "st2orl",  # both views: twice the rows, the same dataset
        learner={"encoder": encoder, "hidden": 8},
    )
    policy_file = train(cfg, data, tmp_path / "run", progress=False)
    ckpt = torch.load(policy_file, weights_only=True)
    assert SensorConfig.from_dict(ckpt["sensor"]) == lds and ckpt["obs_spec"]["mask_unseen"]
    assert ckpt["network"]["kwargs"]["encoder"].get("mask_col") == (10 if algo == "st2orl" else None)
    assert ckpt["norm"]["scale"][10] < 0  # the flag column
    assert ckpt["train_transitions"] == 1200  # the Efficiency's count: the dataset's, once
    # validation looked through the sensor: the same success as an evaluation with it
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    val = next(r for r in log if "val_success" in r)["val_success"]
    assert main(
        [
            "evaluate",
            "--policy",
            str(policy_file),
            "--episodes",
            "3",
            "--phase",
            "val",
            *flags,
        ]
    ) in (0, None)
    assert f"{val:.1%}" in capsys.readouterr().out
    main(["evaluate", "--policy", str(policy_file), "--episodes", "1", "--phase", "val"])
    assert "was trained on what a sensor showed" in capsys.readouterr().err
    loaded = make_policy(str(policy_file), CrowdConfig())
    assert loaded.trained_sensor == lds.to_dict() and loaded.name == algo + suffix  # st2orl_laser: the shipped name
    plain = tmp_path / "plain.h5"
    collect(CrowdConfig(), 300, plain, progress=False)
    with pytest.raises(DatasetError, match="no perceived observations"):
        train(cfg, plain, tmp_path / "run2", progress=False)


def test_every_gamma_is_per_second_of_travel():
    """One discount convention: each config's gamma is per second; `step_discount` makes the defaults
    the per-step values the shipped runs trained with, bit for bit."""
    env = CrowdConfig()
    assert IQL(IQLConfig(encoder=MLP, hidden=8), env).gamma == 0.9**0.25  # the paper's 0.9 per second
    assert step_discount(PPOConfig().gamma, env.dt, env.v_pref) == 0.99  # the DS-RNN authors' per step
    assert step_discount(ValueRLConfig(algo="sarl").gamma, env.dt, env.v_pref) == 0.9**0.25
    assert IQL(IQLConfig(encoder=MLP, hidden=8, gamma=0.5), CrowdConfig(dt=0.5)).gamma == 0.5**0.5
