"""CADRL / LSTM-RL / SARL: the networks, CrowdNav's targets, transition counting, resume."""

import os
import signal

import numpy as np
import pytest
import torch

from policy.agents.lookahead import ValuePolicy
from policy.agents.make import make_policy
from policy.algos.value_rl import ReplayMemory, ValueRL, ValueRLConfig, returns
from policy.crowd.config import CrowdConfig
from policy.crowd.world import CrowdWorld
from policy.nets import VALUE_NETS
from policy.runner.rollout import evaluate
from policy.training import value_rl as training_value_rl
from policy.training.value_rl import train_value
from policy.util.errors import UserError

TINY = dict(il_episodes=16, rl_episodes=20, train_batches=2, eval_every=10, eval_cases=4, il_epochs=2, capacity=2_000)


@pytest.mark.parametrize("algo", sorted(VALUE_NETS))
def test_value_nets_ignore_the_order_of_the_humans(algo):
    """CADRL picks the nearest, LSTM-RL sorts, SARL pools: none depends on how rows are listed."""
    torch.manual_seed(0)
    net = VALUE_NETS[algo]().eval()
    x = torch.randn(5, 6, 13)
    x[..., 11] = torch.rand(5, 6) * 5  # distances
    perm = torch.randperm(6)
    with torch.no_grad():
        assert net(x).shape == (5,)
        assert torch.allclose(net(x), net(x[:, perm]), atol=1e-5)


def test_cadrl_reads_only_the_nearest_human():
    torch.manual_seed(0)
    net = VALUE_NETS["cadrl"]().eval()
    x = torch.randn(1, 6, 13)
    x[0, :, 11] = torch.tensor([3.0, 1.0, 4.0, 5.0, 2.0, 6.0])
    y = x.clone()
    y[0, 3, 6:11] += 10.0  # move a far human
    with torch.no_grad():
        assert net(x).item() == pytest.approx(net(y).item())
        y[0, 1, 6:11] += 1.0  # move the nearest
        assert net(x).item() != pytest.approx(net(y).item())


def test_sarl_weights_are_a_distribution():
    net = VALUE_NETS["sarl"]()
    w = net.weights(torch.randn(3, 9, 13))
    assert w.shape == (3, 9) and torch.allclose(w.sum(1), torch.ones(3))


def test_imitation_targets_are_discounted_returns():
    g = 0.9**0.25
    r = np.array([0.1, 0.2, 1.0])
    assert np.allclose(returns(r, g), [0.1 + g * 0.2 + g * g * 1.0, 0.2 + g * 1.0, 1.0])


def test_replay_memory_is_a_ring():
    m = ReplayMemory(5, 2)
    m.push(np.ones((3, 2, 13)), np.arange(3.0))
    m.push(np.ones((4, 2, 13)), np.arange(3.0, 7.0))
    assert m.size == 5 and m.pos == 2
    assert sorted(m.y.tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]  # the oldest two were overwritten


def test_epsilon_schedule_is_crowdnavs():
    cfg = ValueRLConfig()
    assert cfg.epsilon(0) == 0.5 and cfg.epsilon(2000) == pytest.approx(0.3) and cfg.epsilon(4000) == 0.1
    assert cfg.epsilon(9999) == 0.1


def test_every_environment_transition_is_counted(tmp_path, monkeypatch):
    """train_transitions = every step of every demonstration and RL episode, validation excluded."""
    steps = {"n": 0}
    real_step = CrowdWorld.step

    def counting_step(self, action):
        steps["n"] += 1
        return real_step(self, action)

    def uncounted_evaluate(*args, **kwargs):
        before = steps["n"]
        out = evaluate(*args, **kwargs)
        steps["n"] = before
        return out

    monkeypatch.setattr(CrowdWorld, "step", counting_step)
    monkeypatch.setattr(training_value_rl, "evaluate", uncounted_evaluate)
    cfg = ValueRLConfig(algo="cadrl", **TINY)
    path = train_value(cfg, CrowdConfig(), tmp_path / "run", progress=False)
    state = torch.load(tmp_path / "run" / "resume.pt", weights_only=True)["state"]
    assert state["transitions"] == steps["n"] > 16 * 20
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["train_transitions"] <= state["transitions"]  # the count when the best model was saved


def test_resume_reaches_the_same_network(tmp_path):
    cfg = CrowdConfig()
    train_value(ValueRLConfig(algo="lstm_rl", **TINY), cfg, tmp_path / "a", progress=False)
    half = {**TINY, "rl_episodes": 10}
    train_value(ValueRLConfig(algo="lstm_rl", **half), cfg, tmp_path / "b", progress=False)
    train_value(ValueRLConfig(algo="lstm_rl", **TINY), cfg, tmp_path / "b", resume=True, progress=False)
    a = torch.load(tmp_path / "a" / "resume.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "resume.pt", weights_only=True)
    assert a["state"]["transitions"] == b["state"]["transitions"]
    for k, v in a["value_rl"]["net"].items():
        assert torch.equal(v, b["value_rl"]["net"][k]), k
    with pytest.raises(UserError, match="another training config"):
        train_value(
            ValueRLConfig(algo="lstm_rl", **{**TINY, "train_batches": 3}),
            cfg,
            tmp_path / "b",
            resume=True,
            progress=False,
        )


@pytest.mark.parametrize("where", ["episodes", "updates"])
def test_a_signal_inside_a_chunk_stops_there_and_resumes_to_the_same_run(where, tmp_path, monkeypatch):
    """Ctrl-C between two steps of a chunk's episodes (the chunk is replayed) or between two of its updates
    (those due are counted): stopped there, not at the chunk's end, and --resume reaches the same network
    and log as the run never stopped."""
    cfg, conf = CrowdConfig(), ValueRLConfig(algo="cadrl", **TINY)
    train_value(conf, cfg, tmp_path / "a", progress=False)
    real_store, real_update, real_act = ValueRL.store, ValueRL.update, ValuePolicy.act
    count = {"rl": False, "calls": 0}

    def store(self, eps, imitation):
        real_store(self, eps, imitation=imitation)
        count["rl"] |= not imitation

    def update(self, idx):
        loss = real_update(self, idx)
        count["calls"] += count["rl"]
        if count["calls"] == 5:  # of the first chunk's 20
            os.kill(os.getpid(), signal.SIGINT)
        return loss

    def act(self, state, obs=None):
        count["calls"] += self.epsilon > 0  # an exploring policy: training, not validation
        if count["calls"] == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return real_act(self, state, obs)

    monkeypatch.setattr(ValueRL, "store", store)
    if where == "updates":
        monkeypatch.setattr(ValueRL, "update", update)
    else:
        monkeypatch.setattr(ValuePolicy, "act", act)
    with pytest.raises(KeyboardInterrupt, match="updates due" if where == "updates" else "saved at RL episode 0"):
        train_value(conf, cfg, tmp_path / "b", progress=False)
    saved = torch.load(tmp_path / "b" / "resume.pt", weights_only=False)["state"]
    assert (saved["episode"], saved["updates_due"]) == ((10, 15) if where == "updates" else (0, 0))
    monkeypatch.undo()
    train_value(conf, cfg, tmp_path / "b", resume=True, progress=False)
    a, b = (torch.load(tmp_path / r / "resume.pt", weights_only=False) for r in "ab")
    for k, v in a["value_rl"]["net"].items():
        assert torch.equal(v, b["value_rl"]["net"][k]), k
    strip = lambda log: [{k: v for k, v in row.items() if k != "wall_s"} for row in log]  # noqa: E731
    assert strip(a["state"]["log"]) == strip(b["state"]["log"])


def test_trained_checkpoint_acts_in_both_modes(tmp_path):
    cfg = CrowdConfig()
    path = train_value(ValueRLConfig(algo="sarl", **{**TINY, "rl_episodes": 0}), cfg, tmp_path / "r", progress=False)
    for mode in ("query_env", "cv"):
        policy = make_policy(str(path), cfg, lookahead=mode)
        assert policy.name == "sarl" and policy.mode == mode and policy.train_transitions > 0
        m = evaluate(policy, cfg, 3, phase="val", progress=False)
        assert m["episodes"] == 3 and m["efficiency"] is not None
    with pytest.raises(UserError, match="trained with scenario .simple."):
        make_policy(str(path), CrowdConfig(scenario="complex"))


def test_a_running_training_holds_its_folder(tmp_path):
    import subprocess

    holder = subprocess.Popen(["sleep", "30"])
    try:
        (tmp_path / "run").mkdir()
        (tmp_path / "run" / "run.lock").write_text(str(holder.pid))
        with pytest.raises(UserError, match=f"another training run \\(pid {holder.pid}\\)"):
            train_value(
                ValueRLConfig(algo="cadrl", **TINY), CrowdConfig(), tmp_path / "run", force=True, progress=False
            )
        assert [p.name for p in (tmp_path / "run").iterdir()] == ["run.lock"]
    finally:
        holder.kill()
        holder.wait()
