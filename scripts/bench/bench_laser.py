"""Scans/s of the LDS-01's 2D twin (policy.perception.laser) and ms per PyBullet scan (turtlebot_sim.laser).

    python scripts/bench/bench_laser.py [--humans 9] [--repeat 7]

One process, one thread. 2D: `cast` of 360 beams against the 2H legs of H humans (the complex
scenario's 9: 18 circles), batched over W lock-step worlds, each world its own random crowd within the
4 m circle; beside it `cast` + `measure` (the noisy scan a sensor reports) and the plain dense formula
`cast_dense` (every beam against every circle) as the baseline measured in the same run. Best of
--repeat timings (the machine may be shared). PyBullet: `place` + `scan` of one world's laser, beside
one control step of the deployment world (BulletWorld.step, and its physics alone) on the same case.
"""

import argparse
import math
import os
import platform
import time
import timeit
from importlib.metadata import version

import numpy as np

from policy.crowd.config import CrowdConfig, case_seed
from policy.perception.laser import Gait, LaserConfig, cast, cast_dense, circles, measure
from turtlebot_sim.laser import BulletLaser, base_scan_pose
from turtlebot_sim.world import BulletWorld

WORLDS = (1, 16, 128)
TARGET = 20_000  # scans/s per core at the batched sizes


def crowd(worlds: int, humans: int, rng: np.random.Generator):
    """Per world: a scan origin and heading, and H walking humans' rows within the 4 m circle."""
    angle, radius = rng.uniform(0, 2 * math.pi, (worlds, humans)), 4.0 * np.sqrt(rng.uniform(0, 1, (worlds, humans)))
    vel = rng.uniform(-1, 1, (worlds, humans, 2))
    rows = np.concatenate(
        [np.stack([radius * np.cos(angle), radius * np.sin(angle)], -1), vel, np.full((worlds, humans, 1), 0.3)], -1
    )
    gait = Gait(humans)
    gait.reset(rows)
    legs = gait.step(rows, 0.25)
    return rng.uniform(-0.5, 0.5, (worlds, 2)), rng.uniform(-math.pi, math.pi, worlds), rows, legs


def best(fn, calls: int, repeat: int) -> float:
    """Seconds per call, best of `repeat` timings of `calls` calls."""
    return min(timeit.repeat(fn, number=calls, repeat=repeat)) / calls


def bench_2d(humans: int, repeat: int) -> None:
    cfg, rng = LaserConfig(), np.random.default_rng(0)
    print(f"2D scan: {cfg.beams} beams, {humans} humans = {2 * humans} leg circles")
    print(f"{'W':>4} {'cast scans/s':>13} {'+measure':>10} {'dense scans/s':>14} {'cast/dense':>11} {'us/call':>9}")
    for w in WORLDS:
        origin, yaw, rows, legs = crowd(w, humans, rng)
        centres, radii = circles(rows, legs, cfg)
        assert np.allclose(
            cast(origin, yaw, centres, radii, cfg.beams), cast_dense(origin, yaw, centres, radii, cfg.beams)
        )
        calls = max(10, 2000 // w)
        t_cast = best(lambda: cast(origin, yaw, centres, radii, cfg.beams), calls, repeat)
        noise = np.random.default_rng(1)
        t_scan = best(lambda: measure(cast(origin, yaw, centres, radii, cfg.beams), cfg, noise), calls, repeat)
        t_dense = best(lambda: cast_dense(origin, yaw, centres, radii, cfg.beams), max(1, calls // 10), repeat)
        print(
            f"{w:>4} {w / t_cast:>13,.0f} {w / t_scan:>10,.0f} {w / t_dense:>14,.0f} {t_dense / t_cast:>10.1f}x "
            f"{t_cast * 1e6:>9.0f}"
        )
    print(f"target: >= {TARGET:,} scans/s per core at W = 16 and 128")


def bench_bullet(humans: int, repeat: int) -> None:
    cfg = CrowdConfig(scenario="complex", human_num=humans)
    with BulletWorld(cfg) as world:
        world.reset(case_seed("test", 0))
        physics0 = world.timers["physics"]  # the reset's loading is not a step's
        steps, t0 = 0, time.perf_counter()
        for _ in range(8):  # toward the goal; the case need not end
            world.step((0.0, 0.8))
            steps += 1
        step_s = (time.perf_counter() - t0) / steps
        physics_s = (world.timers["physics"] - physics0) / steps
        rows = world.sensed()
        legs = Gait(humans).reset(rows)
        pose = base_scan_pose(world.client, world.robot.body_id)
        print(
            f"PyBullet: {humans} humans, {world.steps_per_control} physics steps of "
            f"1/{world.deploy.physics_hz} s per control step"
        )
        for body in ("legs", "disc"):
            with BulletLaser(LaserConfig(body=body), humans) as laser:
                where = legs if body == "legs" else rows[:, :2]
                t_scan = best(lambda: (laser.place(where), laser.scan(pose)), 20, repeat)
                t_ray = best(lambda: laser.scan(pose), 20, repeat)
            print(f"  scan ({body}): {t_scan * 1e3:.2f} ms per place + scan, {t_ray * 1e3:.2f} ms per scan alone")
        print(f"  one control step: {step_s * 1e3:.1f} ms (physics alone {physics_s * 1e3:.1f} ms)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--humans", type=int, default=9)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numpy {np.__version__}, pybullet {version('pybullet')}, one thread; "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start"
    )
    bench_2d(args.humans, args.repeat)
    bench_bullet(args.humans, args.repeat)


if __name__ == "__main__":
    main()
