"""CrowdNav's value-network acting: a one-step lookahead over the holonomic action set.

The value of action a in state s is r(s, a) + gamma^(dt * v_pref) * V(s'_a), where s'_a moves the
robot by a for one dt and the humans by one of two models:

- `query_env` (CrowdNav's default): the humans' true next states, from the 2D world's own ORCA
  step (`CrowdWorld.peek_humans`). Exact because the humans react to the robot's current state
  only; privileged, since a real robot cannot ask the crowd where it will be.
- `cv`: the humans keep their observed velocity for one dt. Deployable, and the only mode in PyBullet.

Every (row, action) pair is scored in one batched pass: the reward with the world's swept
collision test and eq. 5, then one forward of V over all N x 81 next states.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from policy.agents.base import Policy
from policy.crowd.config import CrowdConfig
from policy.crowd.reward import COLLISION_PENALTY, SUCCESS_REWARD, step_discount
from policy.crowd.state import GOAL, POS, VEL, CrowdState, from_goal_frame, joint_state
from policy.util.errors import UserError

LOOKAHEADS = ("query_env", "cv")


def action_set(v_pref: float, speeds: int = 5, headings: int = 16) -> np.ndarray:
    """(1 + speeds * headings, 2) holonomic actions in the goal frame: stop, then CrowdNav's
    exponentially spaced speeds (e^((i+1)/n) - 1) / (e - 1) * v_pref at evenly spaced headings
    (heading 0 points at the goal)."""
    s = (np.exp((np.arange(speeds) + 1) / speeds) - 1) / (math.e - 1) * v_pref
    h = np.linspace(0, 2 * np.pi, headings, endpoint=False)
    moves = (s[:, None, None] * np.stack([np.cos(h), np.sin(h)], -1)[None]).reshape(-1, 2)
    return np.concatenate([np.zeros((1, 2)), moves])


def constant_velocity(humans: np.ndarray, dt: float) -> np.ndarray:
    """(N, H, 4) next [px, py, vx, vy] of (N, H, 5) observed humans that keep their velocity."""
    return np.concatenate([humans[..., :2] + humans[..., 2:4] * dt, humans[..., 2:4]], axis=-1)


def lookahead(state: CrowdState, humans_next: np.ndarray, actions: np.ndarray, cfg: CrowdConfig):
    """Every action of every row, one step ahead.

    state: robot (N, 9), humans (N, H, 5); humans_next (N, H, 4); actions (A, 2) in the goal frame.
    Returns reward (N, A) by eq. 5, done (N, A) (collision or goal), the next joint rows
    (N, A, H, 13), and the actions in the world frame (N, A, 2).
    """
    robot, humans = np.asarray(state.robot, float), np.asarray(state.humans, float)
    dt, r = cfg.dt, cfg.radius
    a = from_goal_frame(actions[None], robot[:, None])  # (N, A, 2)
    p = robot[:, None, POS]
    p2 = p + a * dt
    # The world's swept test: closest approach over the step of each human to the moving robot.
    rel = (humans[:, :, :2] - robot[:, None, POS])[:, None]  # (N, 1, H, 2)
    sweep = (humans_next[:, None, :, 2:4] - a[:, :, None]) * dt  # (N, A, H, 2)
    ss = (sweep**2).sum(-1)
    u = np.clip(-(rel * sweep).sum(-1) / np.where(ss > 0, ss, 1.0), 0.0, 1.0) * (ss > 0)
    closest = rel + u[..., None] * sweep
    d_min = (np.hypot(closest[..., 0], closest[..., 1]) - (humans[:, None, :, 4] + r)).min(-1)
    goal = robot[:, None, GOAL]
    dg_prev = np.hypot(*(goal - p).transpose(2, 0, 1))
    dg = np.hypot(*(goal - p2).transpose(2, 0, 1))
    scale = 0.5 * dt if cfg.crowdnav_discomfort else 1.0
    reward = np.select(
        [d_min <= 0, d_min < cfg.discomfort_dist, dg <= r],
        [np.full_like(dg, COLLISION_PENALTY), (d_min - cfg.discomfort_dist) * scale, np.full_like(dg, SUCCESS_REWARD)],
        dg_prev - dg,
    )
    done = (d_min <= 0) | (dg <= r)
    n, A = a.shape[:2]
    robot2 = np.broadcast_to(robot[:, None], (n, A, 9)).copy()
    robot2[..., POS], robot2[..., VEL] = p2, a
    humans2 = np.broadcast_to(np.concatenate([humans_next, humans[..., 4:5]], -1)[:, None], (n, A) + humans.shape[1:])
    return reward, done, joint_state(CrowdState(robot2, humans2)), a


def q_values(
    net: torch.nn.Module, reward: np.ndarray, done: np.ndarray, joint: np.ndarray, gamma_bar: float
) -> torch.Tensor:
    """(N, A) r + gamma_bar * V(s') (no bootstrap past a collision or the goal), one forward."""
    n, A = reward.shape
    x = torch.from_numpy(joint.reshape(n * A, *joint.shape[2:]).astype(np.float32))
    v = net(x).reshape(n, A).double()
    return torch.from_numpy(reward) + gamma_bar * v * torch.from_numpy(~done)


class ValuePolicy(Policy):
    """Greedy (or epsilon-greedy, in training) one-step lookahead on a value network."""

    uses_obs = False
    lockstep = 100  # 100 rows x 81 actions per forward

    def __init__(
        self,
        net: torch.nn.Module,
        cfg: CrowdConfig,
        lookahead: str = "cv",
        name: str = "value",
        train_transitions: int | None = None,
        gamma: float = 0.9,
        epsilon: float = 0.0,
        rng: np.random.Generator | None = None,
    ):
        if lookahead not in LOOKAHEADS:
            raise UserError(f"--lookahead: unknown {lookahead!r}; choose one of {', '.join(LOOKAHEADS)}")
        self.net, self.cfg, self.mode = net.eval(), cfg, lookahead
        self.name, self.train_transitions = name, train_transitions
        self.gamma_bar, self.epsilon = step_discount(gamma, cfg.dt, cfg.v_pref), epsilon
        self.rng = rng or np.random.default_rng(0)
        self.actions = action_set(cfg.v_pref)
        self.worlds = []

    def attach(self, worlds) -> None:
        if self.mode == "query_env" and not all(callable(getattr(w, "peek_humans", None)) for w in worlds):
            raise UserError(
                "--lookahead query_env asks the 2D world's crowd for its next step; "
                "this world has none: use --lookahead cv"
            )
        self.worlds = list(worlds)

    def keep(self, mask: np.ndarray) -> None:
        self.worlds = [w for w, k in zip(self.worlds, mask) if k]

    def humans_next(self, state: CrowdState) -> np.ndarray:
        if self.mode == "query_env":
            return np.stack([w.peek_humans() for w in self.worlds])
        return constant_velocity(np.asarray(state.humans, float), self.cfg.dt)

    def attention(self, robot_states, human_states) -> np.ndarray | None:
        """(T, H) SARL's attention over the humans in each recorded state (None for other nets)."""
        if not hasattr(self.net, "weights"):
            return None
        x = joint_state(CrowdState(np.asarray(robot_states), np.asarray(human_states)))
        with torch.inference_mode():
            return self.net.weights(torch.from_numpy(x.astype(np.float32))).numpy()

    def act(self, state: CrowdState, obs=None) -> np.ndarray:
        reward, done, joint, world_actions = lookahead(state, self.humans_next(state), self.actions, self.cfg)
        with torch.inference_mode():
            best = q_values(self.net, reward, done, joint, self.gamma_bar).argmax(1).numpy()
        if self.epsilon > 0:
            explore = self.rng.random(len(best)) < self.epsilon
            best = np.where(explore, self.rng.integers(0, len(self.actions), len(best)), best)
        return world_actions[np.arange(len(best)), best]
