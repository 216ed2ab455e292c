"""The one episode runner: any `Policy` in any `World`, N worlds in lock-step.

Each step builds the batched `CrowdState` (and the (N, 3, H, 13) stack if the policy reads it) of
the worlds still running, asks the policy once for all of them, and steps each world. Finished
worlds drop out (`Policy.keep` is told which rows remain); episodes come back in input order.
What only one world has (deployment timers, video frames, tracker errors) hangs on observers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.state import POS, VEL, CrowdState, FrameStack, joint_state
from policy.crowd.world import CrowdWorld, StepResult
from policy.runner.metrics import Episode, summarize
from policy.util.errors import UserError
from policy.util.interrupt import signalled
from policy.util.progress import progress_bar


class World(Protocol):
    cfg: CrowdConfig

    def reset(self, seed: int, stop: Callable[[], bool] | None = None) -> CrowdState: ...

    def step(self, action) -> StepResult: ...

    def state(self) -> CrowdState: ...


class Observer(Protocol):
    """Hooks for one world's extras; `i` is the row of the world in the batch."""

    def on_reset(self, i: int, world: World, ep: Episode) -> None: ...

    def on_step(self, i: int, world: World, ep: Episode, res: StepResult) -> None: ...


def batch_states(states: Sequence[CrowdState]) -> CrowdState:
    seen = None
    if any(s.seen is not None for s in states):
        seen = np.array([np.ones(len(s.humans), bool) if s.seen is None else s.seen for s in states])
    return CrowdState(np.array([s.robot for s in states]), np.array([s.humans for s in states]), seen)


def run_episodes(
    worlds: Sequence[World],
    policy,
    seeds: Sequence[int],
    cases: Sequence[int] | None = None,
    record: bool = False,
    observers: Sequence[Observer] = (),
    stop: Callable[[], bool] | None = None,
) -> list[Episode]:
    """One episode per world, all in lock-step: world i plays episode seeds[i].

    `record` keeps every state (start included) and every executed action (the robot's velocity
    after the step). Each Episode's `policy_s` is its share of the batched act and feature time.
    `stop()`, asked before every step, ends the run with KeyboardInterrupt when it is true, as does a
    signal to the command line (`policy.util.interrupt.signalled`).
    """
    n = len(worlds)
    cases = list(range(n)) if cases is None else list(cases)
    halt = lambda: signalled() or (stop is not None and stop())  # noqa: E731
    states = [w.reset(s, halt) for w, s in zip(worlds, seeds)]
    eps = [Episode(c, int(s), robot_xy=[st.robot[POS].tolist()]) for c, s, st in zip(cases, seeds, states)]
    t0 = time.perf_counter()
    policy.reset(n)
    policy.attach(worlds)
    frames = FrameStack()
    obs = frames.reset(joint_state(batch_states(states))) if policy.uses_obs else None
    share = (time.perf_counter() - t0) / n
    for i, (w, ep) in enumerate(zip(worlds, eps)):
        ep.policy_s += share
        for o in observers:
            o.on_reset(i, w, ep)
    active = list(range(n))
    while active:
        if halt():
            raise KeyboardInterrupt("stopped")
        t0 = time.perf_counter()
        state = batch_states([states[i] for i in active])
        actions = np.asarray(policy.act(state, obs), dtype=float)
        if actions.shape != (len(active), 2):
            raise RuntimeError(
                f"{type(policy).__name__}.act returned shape {actions.shape}, expected ({len(active)}, 2)"
            )
        if not np.isfinite(actions).all():  # before any world moves, so no metrics are written
            i = active[int(np.flatnonzero(~np.isfinite(actions).all(axis=1))[0])]
            raise UserError(
                f"policy {policy.name}: non-finite action {actions[active.index(i)].tolist()} in case "
                f"{cases[i]} (seed {seeds[i]}) at step {len(eps[i].rewards)}; its checkpoint or its "
                "inputs are damaged"
            )
        share = (time.perf_counter() - t0) / len(active)
        running = []
        for j, (i, action) in enumerate(zip(active, actions.tolist())):  # plain floats: cheaper per row
            w, ep = worlds[i], eps[i]
            res = w.step(action)
            states[i] = w.state()
            ep.policy_s += share
            ep.rewards.append(res.reward)
            ep.rewards_crowdnav.append(res.reward_crowdnav)
            ep.d_min.append(res.d_min)
            ep.robot_xy.append(states[i].robot[POS].tolist())
            if record:
                ep.robot_states.append(state.robot[j])
                ep.human_states.append(state.humans[j])
                ep.actions.append(tuple(states[i].robot[VEL]))
            for o in observers:
                o.on_step(i, w, ep, res)
            running.append(not res.done)
            if res.done:
                ep.event = res.event
                if record:
                    ep.robot_states.append(states[i].robot)
                    ep.human_states.append(states[i].humans)
        if not all(running):
            active = [i for i, r in zip(active, running) if r]
            policy.keep(np.array(running))
        if policy.uses_obs and active:
            t0 = time.perf_counter()
            live = batch_states([states[i] for i in active])
            obs = frames.push(joint_state(live), np.array(active))
            share = (time.perf_counter() - t0) / len(active)
            for i in active:
                eps[i].policy_s += share
    return eps


def run_episode(
    world: World,
    policy,
    case: int,
    phase: str = "test",
    record: bool = False,
    seed: int | None = None,
    observers: Sequence[Observer] = (),
) -> Episode:
    """Case `case` of `phase` (or raw episode `seed`) in one world."""
    seed = case_seed(phase, case) if seed is None else seed
    return run_episodes([world], policy, [seed], [case], record, observers)[0]


def evaluate(
    policy,
    cfg: CrowdConfig,
    episodes: int,
    phase: str = "test",
    batch: int | None = None,
    progress: bool = True,
    extra_config: dict | None = None,
    stop: Callable[[], bool] | None = None,
    world: Callable[[], World] | None = None,
) -> dict:
    """Cases 0..episodes-1 of `phase`, `batch` (default: the policy's `lockstep`) worlds in lock-step;
    the metrics dict. `world()` makes one world (default: the 2D `CrowdWorld`); `stop` as in
    `run_episodes`."""
    seeds = [case_seed(phase, i) for i in range(episodes)]  # checks the range before any work
    worlds = [(world or (lambda: CrowdWorld(cfg)))() for _ in range(min(batch or policy.lockstep, episodes))]
    eps = []
    with progress_bar(
        total=episodes, desc=f"{policy.name} {cfg.scenario}", unit="ep", disable=not progress, leave=False
    ) as bar:
        for first in range(0, episodes, len(worlds)):
            chunk = range(first, min(first + len(worlds), episodes))
            eps += run_episodes(worlds[: len(chunk)], policy, seeds[first : chunk.stop], chunk, stop=stop)
            bar.update(len(chunk))
    return summarize(eps, cfg, policy.name, policy.train_transitions, extra_config)
