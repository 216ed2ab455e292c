"""DS-RNN trained with PPO in the 2D world (the authors' pytorch-a2c-ppo-acktr recipe).

`n_envs` worlds run in lock-step for `n_steps` steps; a world whose episode ends starts the next
training episode at once, and its row's hidden state is zeroed at that step (mask 0), in acting
and in the update alike. Then GAE(lambda), advantages normalised over the rollout, and `epochs`
passes of PPO's clipped objective with the authors' clipped value loss; each minibatch is whole
`n_steps` sequences of a subset of the envs, replayed from the hidden state the rollout started
with. The reward is the paper's eq. 5, shared by every method (`reward="dsrnn"` gives the DS-RNN
authors' instead, for the ablation in docs/learning_notes.md); a timeout ends the episode as in the
authors' code (no bootstrap).

Each update also reports CleanRL's diagnostics (ppo.py): approx-KL, clip fraction, entropy and
the critic's explained variance; they are read off the losses' tensors without a gradient or a
random draw, so the update's numbers are those it had without them.

Every environment transition is counted (for Efficiency); validation episodes are not. The run
folder gets policy.pt (best validation success), log.jsonl and resume.pt, saved at rollout
boundaries. Resume is exact: each world's running episode is rebuilt by replaying its seed and
actions, and the hidden states, optimiser and generator come back as they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from policy.agents.learned import RecurrentPolicy
from policy.algos.online import check_online
from policy.crowd.config import CrowdConfig, train_seed
from policy.crowd.reward import COLLISION, GAMMA_HELP, SUCCESS, step_discount
from policy.crowd.state import from_goal_frame, joint_state
from policy.crowd.world import CrowdWorld
from policy.nets.dsrnn import DSRNN
from policy.runner.rollout import batch_states
from policy.util.errors import UserError, check_counts
from policy.util.settings import setting

REWARDS = ("paper", "dsrnn")


@dataclass
class PPOConfig:
    env_steps: int = setting(  # the paper's Efficiency budget (Reward 0.905 / Efficiency 0.090)
        1_000_000, "environment transitions to train for (default {default}, the paper's budget)"
    )
    n_envs: int = 16  # the authors' help text: 16 processes
    n_steps: int = 30  # the authors' rollout and sequence length
    epochs: int = 5
    minibatches: int = 2
    lr: float = 3e-4  # the authors' 4e-5 is for 1e7 steps; see docs/deviations.md
    adam_eps: float = 1e-5
    gamma: float = setting(0.99**4, GAMMA_HELP + "; default {default}, the authors' 0.99 per 0.25 s step")
    gae_lambda: float = 0.95
    clip: float = 0.2
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    max_grad_norm: float = 0.5
    reward: str = "paper"  # paper: eq. 5 | dsrnn: the DS-RNN authors' (+10 / -20 / discomfort / 2 x progress)
    eval_every: int = setting(50_000, "env steps between validation runs")
    eval_cases: int = setting(100, "validation cases 0..N-1 behind each selection")
    seed: int = setting(0, "network initialisation, the rollouts and their episodes")
    save_every_s: float = 120.0
    net: dict = field(default_factory=dict)  # DSRNN kwargs beyond human_num

    def __post_init__(self):
        check_counts(self, env_steps=1, eval_every=1, n_envs=1, n_steps=1, epochs=1, minibatches=1)
        if self.minibatches > self.n_envs:
            raise UserError(f"minibatches ({self.minibatches}) cannot exceed n_envs ({self.n_envs})")
        check_online(self)
        if self.reward not in REWARDS:
            raise UserError(f"reward: unknown {self.reward!r}; choose one of {', '.join(REWARDS)}")


# --- the maths, pure functions -------------------------------------------------------------------
def gae(
    rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_value: np.ndarray, gamma: float, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and returns (T, N) of a rollout; dones[t] is True where step t ended an episode
    (nothing is bootstrapped across it) and last_value is V of the state after the last step."""
    adv = np.zeros_like(rewards)
    running = np.zeros_like(last_value)
    for t in range(len(rewards) - 1, -1, -1):
        next_value = last_value if t == len(rewards) - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * alive - values[t]
        running = delta + gamma * lam * alive * running
        adv[t] = running
    return adv, adv + values


def ppo_losses(
    logp: torch.Tensor,
    logp_old: torch.Tensor,
    adv: torch.Tensor,
    value: torch.Tensor,
    value_old: torch.Tensor,
    returns: torch.Tensor,
    clip: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """PPO's clipped surrogate (to minimise) and the authors' clipped value loss."""
    ratio = torch.exp(logp - logp_old)
    policy = -torch.min(ratio * adv, ratio.clamp(1 - clip, 1 + clip) * adv).mean()
    value_clipped = value_old + (value - value_old).clamp(-clip, clip)
    value_loss = 0.5 * torch.max((value - returns) ** 2, (value_clipped - returns) ** 2).mean()
    return policy, value_loss


def ppo_diagnostics(logp: torch.Tensor, logp_old: torch.Tensor, clip: float) -> tuple[float, float]:
    """CleanRL's approx-KL, mean((ratio - 1) - log ratio) (Schulman's low-variance estimator of
    KL(old || new): >= 0 sample by sample), and the fraction of samples whose ratio left [1 - clip, 1 + clip]."""
    with torch.no_grad():
        log_ratio = logp - logp_old
        ratio = log_ratio.exp()
        approx_kl = ((ratio - 1) - log_ratio).mean()
        clip_fraction = ((ratio - 1).abs() > clip).float().mean()
    return approx_kl.item(), clip_fraction.item()


def explained_variance(values: np.ndarray, returns: np.ndarray) -> float | None:
    """1 - Var[returns - values] / Var[returns]: 1 for a perfect critic, 0 for one no better than a
    constant, below 0 for a worse one (at most 1); None where the returns do not vary."""
    var = float(np.var(returns))
    return None if var == 0 else 1.0 - float(np.var(returns - values)) / var


def dsrnn_reward(event: str, d_min: float, progress: float, dt: float) -> float:
    """The DS-RNN authors' reward (crowd_nav/configs/config.py): collision -20, goal +10, discomfort
    10 * dt * (d_min - 0.25) within 0.25 m, else twice the progress towards the goal."""
    if event == COLLISION:
        return -20.0
    if event == SUCCESS:
        return 10.0
    if d_min < 0.25:
        return 10.0 * dt * (d_min - 0.25)
    return 2.0 * progress


def gaussian_logp(mean: torch.Tensor, log_std: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    return (-0.5 * ((action - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


# --- the worlds ----------------------------------------------------------------------------------
class VecCrowd:
    """`n` 2D worlds; one whose episode ends starts the next training episode of the run at once.

    Each world remembers its episode's seed and actions, so `load_state_dict` rebuilds it exactly
    by replaying them (RVO2's simulator cannot be pickled).
    """

    def __init__(self, env: CrowdConfig, n: int, run_seed: int, reward: str = "paper"):
        self.worlds = [CrowdWorld(env) for _ in range(n)]
        self.run_seed, self.reward, self.next_episode = run_seed, reward, 0
        self.episode, self.actions = [0] * n, [[] for _ in range(n)]

    def _start(self, i: int) -> None:
        self.episode[i], self.actions[i] = self.next_episode, []
        self.next_episode += 1
        self.worlds[i].reset(train_seed(self.run_seed, self.episode[i]))

    def reset(self) -> None:
        for i in range(len(self.worlds)):
            self._start(i)

    def states(self):
        return batch_states([w.state() for w in self.worlds])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """World-frame (n, 2) actions -> rewards (n,), dones (n,), and the events of the episodes that ended."""
        rewards, dones, events = np.zeros(len(self.worlds)), np.zeros(len(self.worlds)), []
        for i, (w, a) in enumerate(zip(self.worlds, actions.tolist())):
            dg = w.goal_distance()
            res = w.step(a)
            self.actions[i].append(a)
            rewards[i] = (
                res.reward
                if self.reward == "paper"
                else dsrnn_reward(res.event, res.d_min, dg - w.goal_distance(), w.cfg.dt)
            )
            if res.done:
                dones[i] = 1.0
                events.append(res.event)
                self._start(i)
        return rewards, dones, events

    def state_dict(self) -> dict:
        return {
            "next_episode": self.next_episode,
            "episode": list(self.episode),
            "actions": [list(a) for a in self.actions],
        }

    def load_state_dict(self, d: dict) -> None:
        self.next_episode, self.episode = d["next_episode"], list(d["episode"])
        self.actions = [list(a) for a in d["actions"]]
        for w, ep, actions in zip(self.worlds, self.episode, self.actions):
            w.reset(train_seed(self.run_seed, ep))
            for a in actions:
                w.step(a)


# --- the trainer ---------------------------------------------------------------------------------
class PPO:
    """The network, its optimiser, the worlds and their running hidden states."""

    def __init__(self, cfg: PPOConfig, env: CrowdConfig):
        self.cfg, self.env = cfg, env
        torch.manual_seed(cfg.seed)
        self.net = DSRNN(env.human_num, **cfg.net)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
        self.rng = np.random.default_rng(cfg.seed)
        self.envs = VecCrowd(env, cfg.n_envs, cfg.seed, cfg.reward)
        self.envs.reset()
        self.hidden = self.net.initial_hidden(cfg.n_envs)
        self.masks = torch.ones(cfg.n_envs)  # 0 where a row's episode starts at the next step

    def observe(self):
        state = self.envs.states()
        return state, torch.from_numpy(joint_state(state).astype(np.float32))

    def rollout(self) -> dict:
        """`n_steps` lock-step steps of every world with sampled actions; the buffer of the update."""
        cfg, net = self.cfg, self.net
        T, N = cfg.n_steps, cfg.n_envs
        buf = {
            "obs": [],
            "masks": [],
            "actions": [],
            "logp": [],
            "values": [],
            "rewards": np.zeros((T, N)),
            "dones": np.zeros((T, N)),
            "hidden0": self.hidden,
            "events": [],
        }
        net.eval()
        with torch.no_grad():
            for t in range(T):
                state, joint = self.observe()
                mean, value, self.hidden = net(joint[None], self.hidden, self.masks[None])
                noise = torch.from_numpy(self.rng.standard_normal((N, 2)).astype(np.float32))
                action = mean[0] + net.log_std.exp() * noise
                world_action = from_goal_frame(action.numpy().astype(float), state.robot)
                buf["rewards"][t], buf["dones"][t], events = self.envs.step(world_action)
                buf["events"] += events
                for key, x in (
                    ("obs", joint),
                    ("masks", self.masks),
                    ("actions", action),
                    ("values", value[0]),
                    ("logp", gaussian_logp(mean[0], net.log_std, action)),
                ):
                    buf[key].append(x)
                self.masks = torch.from_numpy(1.0 - buf["dones"][t]).float()
            _, joint = self.observe()
            _, last_value, _ = net(joint[None], self.hidden, self.masks[None])
        for key in ("obs", "masks", "actions", "logp", "values"):
            buf[key] = torch.stack(buf[key])
        adv, ret = gae(
            buf["rewards"],
            buf["values"].numpy().astype(float),
            buf["dones"],
            last_value[0].numpy().astype(float),
            step_discount(cfg.gamma, self.env.dt, self.env.v_pref),
            cfg.gae_lambda,
        )
        buf["returns"] = torch.from_numpy(ret).float()
        buf["adv"] = torch.from_numpy((adv - adv.mean()) / (adv.std() + 1e-5)).float()
        return buf

    def update(self, buf: dict) -> dict:
        cfg, net = self.cfg, self.net
        net.train()
        stats = []
        for _ in range(cfg.epochs):
            for rows in np.array_split(self.rng.permutation(cfg.n_envs), cfg.minibatches):
                rows = torch.from_numpy(rows)
                mean, value, _ = net(buf["obs"][:, rows], buf["hidden0"][rows], buf["masks"][:, rows])
                logp = gaussian_logp(mean, net.log_std, buf["actions"][:, rows])
                policy_loss, value_loss = ppo_losses(
                    logp,
                    buf["logp"][:, rows],
                    buf["adv"][:, rows],
                    value,
                    buf["values"][:, rows],
                    buf["returns"][:, rows],
                    cfg.clip,
                )
                entropy = (net.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()
                approx_kl, clip_fraction = ppo_diagnostics(logp, buf["logp"][:, rows], cfg.clip)
                loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm)
                self.opt.step()
                stats.append((policy_loss.item(), value_loss.item(), approx_kl, clip_fraction, entropy.item()))
        means = [float(np.mean(column)) for column in zip(*stats)]  # over the minibatches, as SB3's PPO logs them
        return {
            **dict(zip(("policy_loss", "value_loss", "approx_kl", "clip_fraction", "entropy"), means)),
            # the critic that collected the rollout (its values) against the returns they bootstrapped
            "explained_variance": explained_variance(
                buf["values"].numpy().astype(float), buf["returns"].numpy().astype(float)
            ),
        }

    def policy(self, transitions: int | None = None) -> RecurrentPolicy:
        return RecurrentPolicy(self.net, name="dsrnn", train_transitions=transitions)

    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "opt": self.opt.state_dict(),
            "rng": self.rng.bit_generator.state,
            "envs": self.envs.state_dict(),
            "hidden": self.hidden,
            "masks": self.masks,
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.opt.load_state_dict(d["opt"])
        self.rng.bit_generator.state = d["rng"]
        self.envs.load_state_dict(d["envs"])
        self.hidden, self.masks = d["hidden"], d["masks"]
