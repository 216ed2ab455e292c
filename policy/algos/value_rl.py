"""CADRL, LSTM-RL and SARL trained as CrowdNav trains them (train.config, policy.config).

1. Imitation: `il_episodes` ORCA episodes (safety space 0.15); every state of an episode that ends
   in the goal or a collision is stored with its discounted return as the value target; V is
   fitted for `il_epochs` epochs (SGD, momentum 0.9, lr 0.01, batch 100).
2. RL: epsilon-greedy lookahead episodes (epsilon 0.5 -> 0.1 over 4,000 episodes); each stored state
   gets r + gamma_bar * V_target(s_next) at the time it is stored (CrowdNav's rule: targets are fixed
   in the replay memory, capacity 100k), and `train_batches` batches of 100 follow every episode.
   The target network is copied every 50 episodes; lr 1e-3.

Episodes are sampled `lockstep` at a time (one batched lookahead serves them all), followed by
their `lockstep * train_batches` updates: the same counts as CrowdNav's one-at-a-time loop, with a
policy up to `lockstep` episodes staler. Every environment transition, demonstrations included,
is counted for Efficiency. Validation cases only select the shipped network.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from policy.agents import OrcaPolicy
from policy.checkpoint import save_checkpoint
from policy.crowd.config import SEED_CAPACITY, CrowdConfig, train_seed
from policy.crowd.reward import COLLISION, SUCCESS
from policy.crowd.state import CrowdState, joint_state
from policy.crowd.world import CrowdWorld
from policy.errors import UserError
from policy.interrupt import CtrlC
from policy.io import run_folder
from policy.lookahead import LOOKAHEADS, ValuePolicy, discount
from policy.nets import VALUE_NETS
from policy.rollout import evaluate, run_episodes
from policy.run_state import Autosave, load_matching, save_run, validation_row

RESUME_VERSION = 1


@dataclass
class ValueRLConfig:
    algo: str = "sarl"
    lookahead: str = "query_env"
    gamma: float = 0.9
    il_episodes: int = 3_000
    il_epochs: int = 50
    il_lr: float = 0.01
    il_safety_space: float = 0.15
    rl_episodes: int = 10_000
    rl_lr: float = 1e-3
    train_batches: int = 100  # value updates after each RL episode
    batch_size: int = 100
    capacity: int = 100_000
    target_update: int = 50  # episodes between target-network copies
    eps_start: float = 0.5
    eps_end: float = 0.1
    eps_decay: int = 4_000
    lockstep: int = 10  # episodes sampled together
    eval_every: int = 1_000  # RL episodes between validation runs
    eval_cases: int = 100
    seed: int = 0
    save_every_s: float = 120.0

    def __post_init__(self):
        if self.algo not in VALUE_NETS:
            raise UserError(f"--algo: unknown {self.algo!r}; choose one of {', '.join(VALUE_NETS)}")
        if self.lookahead not in LOOKAHEADS:
            raise UserError(f"--lookahead: unknown {self.lookahead!r}; choose one of {', '.join(LOOKAHEADS)}")
        for flag, value, low in (
            ("--il-episodes", self.il_episodes, 1),
            ("--episodes", self.rl_episodes, 0),
            ("--train-batches", self.train_batches, 1),
            ("--il-epochs", self.il_epochs, 1),
            ("--eval-every", self.eval_every, 1),
        ):
            if value < low:
                raise UserError(f"{flag}: must be >= {low}, got {value}")
        if not 1 <= self.eval_cases <= SEED_CAPACITY["val"]:
            raise UserError(f"eval_cases: 1..{SEED_CAPACITY['val']} validation cases, got {self.eval_cases}")
        if not 0 < self.gamma < 1:  # NaN fails too
            raise UserError(f"--gamma: must be in (0, 1), got {self.gamma}")
        if not 0 <= self.seed < 2000:
            raise UserError(f"--seed: must be in 0..1999, got {self.seed}")

    def epsilon(self, episode: int) -> float:
        if episode < self.eps_decay:
            return self.eps_start + (self.eps_end - self.eps_start) / self.eps_decay * episode
        return self.eps_end


class ReplayMemory:
    """CrowdNav's ring buffer of (joint rows, value target) pairs."""

    def __init__(self, capacity: int, human_num: int):
        self.x = torch.zeros(capacity, human_num, 13)
        self.y = torch.zeros(capacity)
        self.capacity, self.pos, self.size = capacity, 0, 0

    def push(self, x: np.ndarray, y: np.ndarray) -> None:
        """Append rows, overwriting the oldest; more rows than the capacity keep the newest."""
        n = len(x)
        x, y = x[-self.capacity :], y[-self.capacity :]
        idx = (self.pos + n - len(x) + np.arange(len(x))) % self.capacity
        self.x[idx], self.y[idx] = torch.from_numpy(x.astype(np.float32)), torch.from_numpy(y.astype(np.float32))
        self.pos, self.size = (self.pos + n) % self.capacity, min(self.capacity, self.size + n)

    def state_dict(self) -> dict:
        return {"x": self.x[: self.size].clone(), "y": self.y[: self.size].clone(), "pos": self.pos}

    def load_state_dict(self, d: dict) -> None:
        self.size, self.pos = len(d["y"]), d["pos"]
        self.x[: self.size], self.y[: self.size] = d["x"], d["y"]


def returns(rewards: np.ndarray, gamma_bar: float) -> np.ndarray:
    """The imitation target of each state: its discounted return to the end of the episode."""
    out, g = np.empty(len(rewards)), 0.0
    for i in range(len(rewards) - 1, -1, -1):
        g = rewards[i] + gamma_bar * g
        out[i] = g
    return out


def episode_states(ep) -> np.ndarray:
    """(T + 1, H, 13) joint rows of the states before each action and the final one."""
    return joint_state(CrowdState(np.array(ep.robot_states), np.array(ep.human_states))).astype(np.float32)


class ValueRL:
    """The network, its target copy, the optimiser and the replay memory."""

    def __init__(self, cfg: ValueRLConfig, env: CrowdConfig):
        self.cfg, self.env = cfg, env
        self.gamma_bar = discount(env, cfg.gamma)
        torch.manual_seed(cfg.seed)
        self.net = VALUE_NETS[cfg.algo]()
        self.target = copy.deepcopy(self.net)
        self.memory = ReplayMemory(cfg.capacity, env.human_num)
        self.set_lr(cfg.il_lr)

    def set_lr(self, lr: float) -> None:
        self.opt = torch.optim.SGD(self.net.parameters(), lr=lr, momentum=0.9)

    def update(self, idx: torch.Tensor) -> float:
        self.net.train()
        loss = torch.nn.functional.mse_loss(self.net(self.memory.x[idx]), self.memory.y[idx])
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return loss.item()

    def store(self, episodes, imitation: bool) -> None:
        """CrowdNav keeps the episodes that end in the goal or a collision (not timeouts)."""
        for ep in episodes:
            if ep.event not in (SUCCESS, COLLISION):
                continue
            x, rew = episode_states(ep), np.asarray(ep.rewards)
            if imitation:
                y = returns(rew, self.gamma_bar)
            else:  # r + gamma_bar * V_target(s_next); the last state's target is its reward
                with torch.no_grad():
                    v_next = self.target(torch.from_numpy(x[1:-1])).numpy() if len(rew) > 1 else np.zeros(0)
                y = rew + self.gamma_bar * np.append(v_next, 0.0)
            self.memory.push(x[:-1], y)

    def policy(self, lookahead: str, epsilon: float = 0.0, rng=None) -> ValuePolicy:
        return ValuePolicy(
            self.net, self.env, lookahead, name=self.cfg.algo, gamma=self.cfg.gamma, epsilon=epsilon, rng=rng
        )

    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "target": self.target.state_dict(),
            "opt": self.opt.state_dict(),
            "memory": self.memory.state_dict(),
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.target.load_state_dict(d["target"])
        self.opt.load_state_dict(d["opt"])
        self.memory.load_state_dict(d["memory"])


def train_value(
    cfg: ValueRLConfig, env: CrowdConfig, out, resume: bool = False, force: bool = False, progress: bool = True
) -> Path:
    """Imitation then RL in `out`: log.jsonl, policy.pt (best validation success), resume.pt."""
    with run_folder(out, resume, force):
        return _train(cfg, env, Path(out), resume, progress)


def _train(cfg: ValueRLConfig, env: CrowdConfig, out: Path, resume: bool, progress: bool) -> Path:
    resume_file, policy_file = out / "resume.pt", out / "policy.pt"
    # What a resumed run must share; --episodes may grow, so a rising curve can be extended.
    run = {
        "value_rl": {k: v for k, v in asdict(cfg).items() if k not in ("rl_episodes", "save_every_s")},
        "env_config": env.to_dict(),
    }
    algo = ValueRL(cfg, env)
    rng = np.random.default_rng(cfg.seed)
    s = {"il_done": False, "episode": 0, "transitions": 0, "best": -1.0, "log": []}
    if resume:
        saved = load_matching(
            resume_file, RESUME_VERSION, "value_rl", run, "--algo/--scenario/--lookahead/--seed (--episodes may grow)"
        )
        if saved["state"]["episode"] > cfg.rl_episodes:
            raise UserError(
                f"--resume: {resume_file} is at RL episode {saved['state']['episode']}, "
                f"past --episodes {cfg.rl_episodes}"
            )
        if saved["state"]["il_done"]:
            algo.set_lr(cfg.rl_lr)
        algo.load_state_dict(saved["value_rl"])
        rng.bit_generator.state = saved["rng"]
        s = saved["state"]
    t0 = time.monotonic() - s.get("wall_s", 0.0)

    def clock() -> float:
        return round(time.monotonic() - t0, 1)

    def save_resume():
        s["wall_s"] = clock()
        save_run(
            out,
            s["log"],
            {
                "resume_version": RESUME_VERSION,
                "run": run,
                "value_rl": algo.state_dict(),
                "rng": rng.bit_generator.state,
                "state": s,
            },
        )

    def validate(phase: str):
        m = evaluate(algo.policy(cfg.lookahead), env, cfg.eval_cases, phase="val", progress=progress)  # ~20 s: a bar
        row = {
            "phase": phase,
            "episode": s["episode"],
            "transitions": s["transitions"],
            **validation_row(m),
            "memory": algo.memory.size,
            "wall_s": clock(),
        }
        s["log"].append(row)
        if m["success_rate"] > s["best"]:
            s["best"] = m["success_rate"]
            save_checkpoint(
                policy_file,
                algo=cfg.algo,
                actor=algo.net,
                cfg=env,
                train_transitions=s["transitions"],
                extra={"value_rl": asdict(cfg), "episode": s["episode"], "val_success": s["best"]},
            )
        return row

    def seeds(first: int, n: int) -> list[int]:
        """Training episodes first..first+n-1: demonstrations first, then RL; never a val or test case."""
        return [train_seed(cfg.seed, first + i) for i in range(n)]

    with CtrlC() as ctrl_c:  # taken between chunks: the saved state is always whole episodes and updates
        if not s["il_done"]:
            _imitate(algo, cfg, env, s, seeds, rng, progress, ctrl_c)
            algo.target.load_state_dict(algo.net.state_dict())
            algo.set_lr(cfg.rl_lr)
            s["il_done"] = True
            validate("il")
            save_resume()
        _reinforce(algo, cfg, env, s, seeds, rng, progress, validate, save_resume, ctrl_c, clock)
    save_resume()
    return policy_file


def _imitate(
    algo: ValueRL, cfg: ValueRLConfig, env: CrowdConfig, s: dict, seeds, rng, progress: bool, ctrl_c: CtrlC
) -> None:
    stopped = "stopped during imitation, before the first checkpoint: run the same command again"
    demo = OrcaPolicy(env, cfg.il_safety_space)
    worlds = [CrowdWorld(env) for _ in range(demo.lockstep)]
    for first in tqdm(
        range(0, cfg.il_episodes, len(worlds)), desc=f"{cfg.algo} demos", disable=not progress, leave=False
    ):
        ctrl_c.check(stopped)
        n = min(len(worlds), cfg.il_episodes - first)
        eps = run_episodes(worlds[:n], demo, seeds(first, n), record=True)
        s["transitions"] += sum(ep.steps for ep in eps)
        algo.store(eps, imitation=True)
    size, bs = algo.memory.size, cfg.batch_size
    for _ in tqdm(range(cfg.il_epochs), desc=f"{cfg.algo} imitation", disable=not progress, leave=False):
        ctrl_c.check(stopped)
        perm = torch.from_numpy(rng.permutation(size))
        losses = [algo.update(perm[i : i + bs]) for i in range(0, size, bs)]
    s["log"].append(
        {
            "phase": "il_fit",
            "epochs": cfg.il_epochs,
            "memory": size,
            "loss": float(np.mean(losses)),
            "transitions": s["transitions"],
        }
    )


def _reinforce(algo: ValueRL, cfg, env, s: dict, seeds, rng, progress, validate, save_resume, ctrl_c, clock) -> None:
    worlds = [CrowdWorld(env) for _ in range(cfg.lockstep)]
    recent, losses = [], []  # since the last log row
    bar = tqdm(
        total=cfg.rl_episodes,
        initial=s["episode"],
        desc=f"train {cfg.algo} {env.scenario}",
        unit="ep",
        disable=not progress,
        smoothing=0.05,
    )
    autosave = Autosave(save_resume, cfg.save_every_s)
    try:
        while s["episode"] < cfg.rl_episodes:
            if ctrl_c.hit:
                save_resume()
                raise KeyboardInterrupt(f"saved at RL episode {s['episode']}; continue with --resume")
            ep0 = s["episode"]
            # A chunk never crosses a target copy or a validation point.
            n = min(
                cfg.lockstep,
                cfg.rl_episodes - ep0,
                cfg.target_update - ep0 % cfg.target_update,
                cfg.eval_every - ep0 % cfg.eval_every,
            )
            policy = algo.policy(cfg.lookahead, cfg.epsilon(ep0), rng)
            eps = run_episodes(worlds[:n], policy, seeds(cfg.il_episodes + ep0, n), record=True)
            s["transitions"] += sum(ep.steps for ep in eps)
            algo.store(eps, imitation=False)
            losses += [
                algo.update(torch.from_numpy(rng.integers(0, algo.memory.size, cfg.batch_size)))
                for _ in range(cfg.train_batches * n)
            ]
            recent += [e.event for e in eps]
            s["episode"] += n
            bar.update(n)
            if s["episode"] % cfg.target_update == 0:
                algo.target.load_state_dict(algo.net.state_dict())
            if s["episode"] % 100 < n:
                s["log"].append(
                    {
                        "phase": "rl",
                        "episode": s["episode"],
                        "transitions": s["transitions"],
                        "epsilon": round(cfg.epsilon(ep0), 4),
                        "loss": float(np.mean(losses)),
                        "train_success": recent.count(SUCCESS) / len(recent),
                        "train_collision": recent.count(COLLISION) / len(recent),
                        "wall_s": clock(),
                    }
                )
                recent, losses = [], []
            validating = s["episode"] % cfg.eval_every == 0 or s["episode"] == cfg.rl_episodes
            if validating:
                bar.set_postfix_str(f"val success {validate('rl')['val_success']:.0%}")
            autosave(now=validating)
    finally:
        bar.close()
