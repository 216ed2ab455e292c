"""Env steps/s of the 2D world with the ORCA robot, shared vs private (CrowdNav-style) simulators.

    python scripts/bench_env.py [--cases 100]

One process, one core, the same test cases for every row. "world" is CrowdWorld.step plus the
ORCA robot's decision (what `st2orl evaluate --policy orca` runs); "gym env" adds the (3, H, 13)
observation features of CrowdNavEnv; "private sims" is the same world with CrowdNav's structure,
a fresh RVO2 simulator per human per step (policy.crowd.crowd.PrivateSimCrowd).
"""

import argparse
import platform
import time

from policy.agents.orca import OrcaPolicy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.crowd import Crowd, PrivateSimCrowd
from policy.crowd.env import CrowdNavEnv
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import batch_states, run_episode, run_episodes


def world_rate(cfg, crowd_cls, cases):
    """One world, one case after another, through the common runner."""
    world, robot = CrowdWorld(cfg, crowd_cls), OrcaPolicy(cfg, 0.2)
    t0 = time.perf_counter()
    steps = sum(run_episode(world, robot, case).steps for case in range(cases))
    return steps / (time.perf_counter() - t0)


def lockstep_rate(cfg, cases):
    """All cases in lock-step (what `st2orl evaluate` runs)."""
    worlds, robot = [CrowdWorld(cfg) for _ in range(cases)], OrcaPolicy(cfg, 0.2)
    t0 = time.perf_counter()
    eps = run_episodes(worlds, robot, [case_seed("test", i) for i in range(cases)])
    return sum(e.steps for e in eps) / (time.perf_counter() - t0)


def env_rate(cfg, cases):
    env, robot, steps = CrowdNavEnv(cfg), OrcaPolicy(cfg, 0.2), 0
    t0 = time.perf_counter()
    for case in range(cases):
        obs, info = env.reset(options={"case": case})
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(robot.act(batch_states([info["state"]]), obs)[0])
            done, steps = term or trunc, steps + 1
    return steps / (time.perf_counter() - t0)


def rvo2_floor_us(cfg, reps=5000):
    """Microseconds per step spent in pyrvo alone (the shared human simulator + the ORCA robot's)."""
    world, robot = CrowdWorld(cfg), OrcaPolicy(cfg, 0.2)
    state = world.reset(case_seed("test", 0))
    crowd = world.crowd
    pref = [(0.5, 0.5)] * cfg.human_num
    r = state.robot.tolist()
    t0 = time.perf_counter()
    for _ in range(reps):
        crowd.orca.step(pref)
        robot._orca.act(r[0:2], r[2:4], r[5:7], crowd.pos, crowd.vel)
    return (time.perf_counter() - t0) / reps * 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=100)
    args = ap.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"{args.cases} test cases per row, ORCA robot (safety space 0.2)"
    )
    print(
        f"{'scenario':<8} {'H':>2} {'world steps/s':>14} {'lock-step':>10} {'gym env steps/s':>16} "
        f"{'private sims steps/s':>21} {'shared/private':>15}"
    )
    for scenario in ("simple", "complex"):
        cfg = CrowdConfig(scenario=scenario)
        shared = world_rate(cfg, Crowd, args.cases)
        lockstep = lockstep_rate(cfg, args.cases)
        env = env_rate(cfg, args.cases)
        private = world_rate(cfg, PrivateSimCrowd, args.cases)
        print(
            f"{scenario:<8} {cfg.human_num:>2} {shared:>14,.0f} {lockstep:>10,.0f} {env:>16,.0f} {private:>21,.0f} "
            f"{shared / private:>14.2f}x"
        )
        floor = rvo2_floor_us(cfg)
        print(f"{'':<11} pyrvo calls alone: {floor:.0f} us/step, a ceiling of {1e6 / floor:,.0f} steps/s")


if __name__ == "__main__":
    main()
