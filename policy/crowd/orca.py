"""ORCA through RVO2 (pyrvo), with CrowdNav's rules.

CrowdNav gives every agent a private simulator per step. RVO2 computes an agent's new velocity
from its own preferred velocity and its neighbours' *current* positions, velocities and radii, so
one shared simulator gives every human exactly its private answer (tests/crowd/test_orca.py
proves it). The ORCA robot still needs its own simulator: its safety space inflates the humans
too, and the humans must not see an invisible robot.
"""

from __future__ import annotations

import pyrvo

from policy.crowd.config import CrowdConfig
from policy.util.errors import UserError


def preferred_velocity(pos, goal, v_pref: float):
    """CrowdNav: towards the goal, normalised to v_pref only when the goal is more than 1 m away."""
    dx, dy = goal[0] - pos[0], goal[1] - pos[1]
    dist = (dx * dx + dy * dy) ** 0.5
    if dist > 1.0:
        return dx / dist * v_pref, dy / dist * v_pref
    return dx, dy


class _Simulator:
    """An RVO2 simulator with a fixed set of agents whose state is overwritten each step."""

    def __init__(self, cfg: CrowdConfig, radii, max_speeds, thinking):
        self.sim = pyrvo.RVOSimulator()
        self.sim.set_time_step(cfg.dt)
        for r, vmax, think in zip(radii, max_speeds, thinking):
            # Agents whose own answer we never read get no neighbours: RVO2 then skips their LP.
            self.sim.add_agent(
                [0.0, 0.0],
                cfg.neighbor_dist if think else 0.0,
                cfg.max_neighbors if think else 0,
                cfg.time_horizon,
                cfg.time_horizon_obst,
                float(r),
                float(vmax),
                [0.0, 0.0],
            )


class HumanORCA:
    """One shared simulator for all humans (plus the robot as an obstacle when it is visible).

    The hot path of both worlds: it takes and returns plain lists, since pyrvo takes lists and
    numpy's per-call overhead would dominate at 6-9 agents.
    """

    def __init__(self, cfg: CrowdConfig, radii, v_prefs, robot_radius: float | None = None):
        self.n = len(radii)
        self.robot_visible = robot_radius is not None
        radii = [float(r) + 0.01 for r in radii]  # CrowdNav: radius + 0.01 + safety_space (0)
        speeds, thinking = [float(v) for v in v_prefs], [True] * self.n
        if self.robot_visible:
            radii.append(robot_radius + 0.01)
            speeds.append(1.0)
            thinking.append(False)
        self._sim = _Simulator(cfg, radii, speeds, thinking).sim

    def reset(self, pos: list, vel: list):
        for i in range(self.n):
            self._sim.set_agent_position(i, pos[i])
            self._sim.set_agent_velocity(i, vel[i])

    def positions(self) -> list:
        return [self._sim.get_agent_position(i).to_tuple() for i in range(self.n)]

    def step(self, pref: list, robot_pos=None, robot_vel=None) -> tuple[list, list]:
        """Advance the humans one dt; returns their new positions and velocities.

        RVO2 keeps each agent's position and velocity between steps and integrates them itself
        (in float32), so only the preferred velocities go in: the crowd's state *is* RVO2's.
        """
        sim = self._sim
        for i in range(self.n):
            sim.set_agent_pref_velocity(i, pref[i])
        if self.robot_visible:
            sim.set_agent_position(self.n, robot_pos)
            sim.set_agent_velocity(self.n, robot_vel)
        sim.do_step()
        return self.positions(), [sim.get_agent_velocity(i).to_tuple() for i in range(self.n)]


class RobotORCA:
    """CrowdNav's ORCA robot policy: agent 0 is the robot, every agent is inflated by safety_space."""

    def __init__(self, cfg: CrowdConfig, human_radii, safety_space: float = 0.0):
        if not (isinstance(safety_space, (int, float)) and 0 <= safety_space < float("inf")):
            raise UserError(f"safety_space: must be a number >= 0, got {safety_space!r}")
        self.cfg, self.safety_space, self.n = cfg, float(safety_space), len(human_radii)
        self._human_radii = [float(r) for r in human_radii]
        radii = [cfg.radius + 0.01 + self.safety_space] + [r + 0.01 + self.safety_space for r in self._human_radii]
        speeds = [cfg.v_pref] + [1.0] * self.n
        self._sim = _Simulator(cfg, radii, speeds, [True] + [False] * self.n).sim

    def __reduce__(self):
        # RVO2's simulator cannot be pickled (Ray ships policies to its workers); every `act` sets every
        # agent's state, so a fresh simulator from the same arguments acts bit for bit the same.
        return RobotORCA, (self.cfg, self._human_radii, self.safety_space)

    def act(self, robot_pos, robot_vel, goal, human_pos: list, human_vel: list) -> tuple:
        sim = self._sim
        sim.set_agent_position(0, robot_pos)
        sim.set_agent_velocity(0, robot_vel)
        sim.set_agent_pref_velocity(0, preferred_velocity(robot_pos, goal, self.cfg.v_pref))
        for i in range(self.n):
            sim.set_agent_position(i + 1, human_pos[i])
            sim.set_agent_velocity(i + 1, human_vel[i])
        sim.do_step()
        return sim.get_agent_velocity(0).to_tuple()


def private_orca_step(cfg: CrowdConfig, i: int, pos, vel, goal, radius, v_pref, safety_space: float = 0.0, extra=()):
    """CrowdNav's orca.py for agent i: a fresh private simulator with agent i first and every other
    agent at its current velocity with preferred velocity 0. `extra` holds (pos, vel, radius) of
    further agents (a visible robot). Returns agent i's new (position, velocity) after one step.
    The reference that the shared simulator is tested and benchmarked against."""
    sim = pyrvo.RVOSimulator()
    sim.set_time_step(cfg.dt)
    args = (cfg.neighbor_dist, cfg.max_neighbors, cfg.time_horizon, cfg.time_horizon_obst)
    sim.add_agent(list(pos[i]), *args, radius[i] + 0.01 + safety_space, v_pref[i], list(vel[i]))
    sim.set_agent_pref_velocity(0, preferred_velocity(pos[i], goal[i], v_pref[i]))
    others = [(pos[j], vel[j], radius[j]) for j in range(len(pos)) if j != i] + list(extra)
    for k, (p, v, r) in enumerate(others, start=1):
        sim.add_agent(list(p), *args, r + 0.01 + safety_space, 1.0, list(v))
        sim.set_agent_pref_velocity(k, (0.0, 0.0))
    sim.do_step()
    return sim.get_agent_position(0).to_tuple(), sim.get_agent_velocity(0).to_tuple()
