"""The crowd model: scenario spawning, humans that never stop (ORCA, or the social force model
with `CrowdConfig.human_model = "sfm"`), shared by both worlds.

The PyBullet harness drives its pedestrian bodies from this same class with the same seeds, so
case i there is case i here; the spawns, goals and their renewal are the same code under either
model, so case i starts the same among ORCA and social-force humans. The state is kept as plain
lists of (x, y) tuples: at 6-9 agents numpy's per-call overhead costs more than the arithmetic, and
pyrvo takes sequences anyway.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.orca import HumanORCA, preferred_velocity, private_orca_step
from policy.crowd.social_force import HumanSFM

CIRCLE, SQUARE = 0, 1
_MAX_TRIES = 1000  # rejection-sampling cap; never reached at the paper's densities (6 and 9 humans)
_NUMPY_FROM = 32  # points to clear from which numpy's per-call cost pays (400 humans: 112 s -> 15 s a reset)
HUMAN_MODEL_CLASSES = {"orca": HumanORCA, "sfm": HumanSFM}  # CrowdConfig.human_model -> its simulator


class Crowd:
    """Humans' positions, velocities, goals and crossing kinds, stepped by `cfg.human_model`:
    shared-simulator ORCA or the social force model, both seeing the robot only when it is visible."""

    def __init__(self, cfg: CrowdConfig):
        self.cfg = cfg
        n = cfg.human_num
        self.radius = [cfg.radius] * n
        self.v_pref = [cfg.v_pref] * n  # the humans walk at the robot's v_pref (`CrowdConfig.v_pref`)
        robot_radius = cfg.radius if cfg.robot_visible else None
        self.model = HUMAN_MODEL_CLASSES[cfg.human_model](cfg, self.radius, self.v_pref, robot_radius=robot_radius)
        self.pos, self.vel, self.goal, self.kind = [], [], [], []

    # --- scenario rules (CrowdNav's generate_circle/square_crossing_human) -------------------
    def reset(self, rng: np.random.Generator, robot_pos, robot_goal, stop: Callable[[], bool] | None = None):
        """Spawn humans one by one, each clear (r + r + discomfort) of the robot and earlier humans."""
        cfg = self.cfg
        self.rng, self.robot_pos, self.robot_goal = rng, tuple(robot_pos), tuple(robot_goal)
        self.pos, self.goal, self.kind = [], [], []
        w = cfg.square_width
        for _ in range(cfg.human_num):
            if stop is not None and stop():  # a dense crowd spawns for seconds: the caller's stop, between humans
                raise KeyboardInterrupt("stopped")
            if cfg.scenario == "simple" or rng.random() < 0.5:
                p = self._sample(self._circle_point, positions=True, goals=True)
                self._add(CIRCLE, p, (-p[0], -p[1]))
            else:
                sign = -1.0 if rng.random() > 0.5 else 1.0
                p = self._sample(
                    lambda: (rng.random() * w * 0.5 * sign, (rng.random() - 0.5) * w),  # noqa: B023 (called here)
                    positions=True,
                    goals=False,
                )
                g = self._sample(
                    lambda: (rng.random() * w * 0.5 * -sign, (rng.random() - 0.5) * w),  # noqa: B023 (called here)
                    positions=False,
                    goals=True,
                )
                self._add(SQUARE, p, g)
        self.vel = [(0.0, 0.0)] * cfg.human_num
        # RVO2 stores float32: every model starts from the spawn rounded to it, so that case i starts
        # bit for bit the same under either, and ours is exactly what the model sees.
        self.pos = [(float(np.float32(x)), float(np.float32(y))) for x, y in self.pos]
        self.model.reset(self.pos, self.vel)
        self.pos = self.model.positions()

    def _add(self, kind, p, g):
        self.kind.append(kind)
        self.pos.append(p)
        self.goal.append(g)

    def _circle_point(self):
        cfg, rng = self.cfg, self.rng
        angle = rng.random() * np.pi * 2
        noise = (rng.random() - 0.5) * cfg.v_pref, (rng.random() - 0.5) * cfg.v_pref
        return (cfg.circle_radius * math.cos(angle) + noise[0], cfg.circle_radius * math.sin(angle) + noise[1])

    def _sample(self, draw, positions: bool, goals: bool):
        """Draw until the point is clear of the robot and every human so far (positions and/or goals);
        in a crowd too dense for that (more humans than the paper's), the clearest of _MAX_TRIES draws."""
        min_sq = (2 * self.cfg.radius + self.cfg.discomfort_dist) ** 2
        others = ([self.robot_pos] + self.pos if positions else []) + ([self.robot_goal] + self.goal if goals else [])
        if len(others) >= _NUMPY_FROM:  # the same draws and the same IEEE sums, one array op per draw
            ox, oy = np.array(others).T
            clearance = lambda x, y: float(((ox - x) ** 2 + (oy - y) ** 2).min())  # noqa: E731
        else:
            clearance = lambda x, y: min(((a - x) ** 2 + (b - y) ** 2 for a, b in others), default=math.inf)  # noqa: E731
        best, best_sq = None, -1.0
        for _ in range(_MAX_TRIES):
            x, y = draw()
            clear_sq = clearance(x, y)
            if clear_sq >= min_sq:
                return x, y
            if clear_sq > best_sq:
                best, best_sq = (x, y), clear_sq
        return best

    def _new_goal(self, i):
        """Humans never stop (paper, Sec. IV-A): a human at its goal gets a fresh one by its rule."""
        if self.kind[i] == CIRCLE:
            draw = self._circle_point
        else:  # cross to the other half of the square
            rng, w = self.rng, self.cfg.square_width
            sign = 1.0 if self.pos[i][0] >= 0 else -1.0
            draw = lambda: (rng.random() * w * 0.5 * -sign, (rng.random() - 0.5) * w)  # noqa: E731
        self.goal[i] = self._sample(draw, positions=True, goals=True)

    # --- dynamics ---------------------------------------------------------------------------
    def step(self, robot_pos, robot_vel) -> list:
        """Advance every human one dt by its model (they see the robot only when it is visible),
        renew the goals of those that arrived, and return the velocities they moved with."""
        pref = list(map(preferred_velocity, self.pos, self.goal, self.v_pref))
        self.robot_pos = robot_pos
        self.pos, self.vel = self.model.step(pref, robot_pos, robot_vel)
        self._renew_goals()
        return self.vel

    def peek(self, robot_pos, robot_vel) -> tuple[list, list]:
        """The humans' positions and velocities after `step(robot_pos, robot_vel)`, without taking it.

        Either model's state is only positions and velocities, so stepping and restoring them is exact.
        """
        pref = list(map(preferred_velocity, self.pos, self.goal, self.v_pref))
        nxt = self.model.step(pref, robot_pos, robot_vel)
        self.model.reset(self.pos, self.vel)
        return nxt

    def _renew_goals(self):
        for i, ((px, py), (gx, gy), r) in enumerate(zip(self.pos, self.goal, self.radius)):
            if (px - gx) ** 2 + (py - gy) ** 2 < r * r:  # CrowdNav's reached_destination
                self._new_goal(i)

    def observable(self) -> np.ndarray:
        """(H, 5) [px, py, vx, vy, r] in the world frame."""
        return np.array([(p[0], p[1], v[0], v[1], r) for p, v, r in zip(self.pos, self.vel, self.radius)])


class PrivateSimCrowd(Crowd):
    """CrowdNav's structure, kept as the reference: a fresh private simulator per human per step.

    Same scenario code and same answers as `Crowd` (tests/crowd/test_orca.py), about H times the work.
    """

    def __init__(self, cfg: CrowdConfig):
        if cfg.human_model != "orca":
            raise ValueError(
                f"PrivateSimCrowd is ORCA's reference; human_model {cfg.human_model!r} has no private form"
            )
        super().__init__(cfg)

    def step(self, robot_pos, robot_vel) -> list:
        cfg = self.cfg
        self.robot_pos = robot_pos
        extra = [(robot_pos, robot_vel, cfg.radius)] if cfg.robot_visible else []
        moved = [
            private_orca_step(cfg, i, self.pos, self.vel, self.goal, self.radius, self.v_pref, extra=extra)
            for i in range(cfg.human_num)
        ]
        self.pos, self.vel = [m[0] for m in moved], [m[1] for m in moved]
        self._renew_goals()
        return self.vel
