"""Env steps/s of the 2D world with the ORCA robot, shared vs private (CrowdNav-style) simulators.

    python scripts/bench/bench_env.py [--cases 100] [--human-models]

One process, one core, the same test cases for every row. "world" is CrowdWorld.step plus the
ORCA robot's decision (what `st2orl evaluate --policy orca` runs); "gym env" adds the (3, H, 13)
observation features of CrowdNavEnv; "private sims" is the same world with CrowdNav's structure,
a fresh RVO2 simulator per human per step (policy.crowd.crowd.PrivateSimCrowd). The last table puts
the social-force crowd (`--human-model sfm`, policy.crowd.social_force) beside the ORCA crowd: one
`Crowd.step` alone (timed inside the episodes), and the world with the ORCA robot among each (the
target: sfm <= 2x ORCA), the two taking turns case by case.
"""

import argparse
import platform
import time

from policy.agents.orca import OrcaPolicy
from policy.crowd.config import HUMAN_MODELS, SCENARIOS, CrowdConfig, case_seed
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
        crowd.model.step(pref)
        robot._orca.act(r[0:2], r[2:4], r[5:7], crowd.pos, crowd.vel)
    return (time.perf_counter() - t0) / reps * 1e6


class TimedStep:
    """Wraps a crowd's `step`, adding up its wall time."""

    def __init__(self, step):
        self.step, self.seconds, self.calls = step, 0.0, 0

    def __call__(self, *args):
        t0 = time.perf_counter()
        out = self.step(*args)
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return out


def human_model_costs(scenario, cases):
    """{model: (crowd us/step, world steps/s)}: the ORCA robot among each model's humans, the two
    models taking turns case by case, so that a shared machine's load falls on both alike."""
    worlds = {m: CrowdWorld(CrowdConfig(scenario=scenario, human_model=m)) for m in HUMAN_MODELS}
    robots = {m: OrcaPolicy(w.cfg, 0.2) for m, w in worlds.items()}
    timers = {m: TimedStep(w.crowd.step) for m, w in worlds.items()}
    wall, steps = dict.fromkeys(HUMAN_MODELS, 0.0), dict.fromkeys(HUMAN_MODELS, 0)
    for m, w in worlds.items():
        w.crowd.step = timers[m]
    for case in range(cases):
        for m in HUMAN_MODELS:
            t0 = time.perf_counter()
            steps[m] += run_episode(worlds[m], robots[m], case).steps
            wall[m] += time.perf_counter() - t0
    return {m: (timers[m].seconds / timers[m].calls * 1e6, steps[m] / wall[m]) for m in HUMAN_MODELS}


def human_model_rows(cases):
    print(
        f"\n{'scenario':<8} {'H':>2} {'ORCA crowd us/step':>19} {'sfm crowd us/step':>18} {'sfm/ORCA':>9} "
        f"{'world ORCA steps/s':>19} {'world sfm steps/s':>18} {'ORCA/sfm':>9}"
    )
    for scenario in ("simple", "complex"):
        c = human_model_costs(scenario, cases)
        (us_orca, rate_orca), (us_sfm, rate_sfm) = c["orca"], c["sfm"]
        print(
            f"{scenario:<8} {SCENARIOS[scenario]:>2} {us_orca:>19.0f} {us_sfm:>18.0f} {us_sfm / us_orca:>8.2f}x "
            f"{rate_orca:>19,.0f} {rate_sfm:>18,.0f} {rate_orca / rate_sfm:>8.2f}x"
        )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--human-models", action="store_true", help="only the ORCA vs social-force crowd table")
    args = ap.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"{args.cases} test cases per row, ORCA robot (safety space 0.2)"
    )
    if args.human_models:
        human_model_rows(args.cases)
        return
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
    human_model_rows(args.cases)


if __name__ == "__main__":
    main()
