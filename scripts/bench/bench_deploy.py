"""Deploy speed: a 30 s episode's real-time factor and time split (no video, 320x240, 640x480), then
throughput in cases per minute at 1 and 2 workers and per physics rate (and solver iterations),
side by side.

    python scripts/bench/bench_deploy.py [--scenario complex] [--perception tracker] [--repeats 3]
                                   [--cases 16] [--configs 240:50 120:20] [--workers 1 2] [--no-video]

The first table's baseline, measured in the same run, is a bare loop of the same scene: plane,
Waffle and H pedestrians stepped at the deployment's physics rate and solver iterations with fixed
wheel commands and nothing else. Each row is the median of --repeats episodes (test case 0, ORCA
policy); the time split is that of the median run. The throughput table runs validation cases
0..cases-1 (ORCA, whole episodes) through `evaluate_deploy`, wall clock from start to end (worker
start-up included); its baseline is the first config on one worker.
"""

import argparse
import math
import os
import platform
import statistics
import tempfile
import time

import pybullet as p

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from policy.util.video import VideoRecorder
from turtlebot_sim import bodies
from turtlebot_sim.camera import CameraConfig
from turtlebot_sim.episode import run_episode
from turtlebot_sim.workers import evaluate_deploy
from turtlebot_sim.world import TIMERS, BulletWorld, DeployConfig

EPISODE_S = 30.0  # simulated seconds


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown cpu"


def bare_rtf(human_num: int, seconds: float, hz: int, iterations: int) -> float:
    """The same bodies, stepped with nothing around them."""
    c = p.connect(p.DIRECT)
    try:
        bodies.ground_scene(c, hz, iterations)
        robot = bodies.load_waffle(c, (0.0, -4.0), math.pi / 2)
        for i in range(human_num):
            a = 2 * math.pi * i / human_num
            b = bodies.add_pedestrian(c, (4 * math.cos(a), 4 * math.sin(a)))
            bodies.set_pedestrian_velocity(c, b, (4 * math.cos(a), 4 * math.sin(a)), (-0.2 * math.cos(a), 0.0))
        robot.set_wheel_speeds(7.0, 7.5)
        n = round(seconds * hz)
        t0 = time.perf_counter()
        for _ in range(n):
            p.stepSimulation(physicsClientId=c)
        return seconds / (time.perf_counter() - t0)
    finally:
        p.disconnect(physicsClientId=c)


def run(cfg, deploy, policy, size, tmp):
    """One episode of test case 0; returns its DeployStats."""
    with BulletWorld(cfg, deploy) as world:
        if size is None:
            return run_episode(world, policy, 0)[1]
        path = os.path.join(tmp, "bench.mp4")
        with VideoRecorder(path, fps=deploy.frames_per_step / cfg.dt, size=size) as rec:
            stats = run_episode(world, policy, 0, recorder=rec)[1]
        return stats


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="complex", help="simple (6 humans) or complex (9)")
    ap.add_argument("--perception", default="tracker", help="truth or tracker")
    ap.add_argument("--speed-mode", default="similarity", help="similarity or real")
    ap.add_argument("--frames-per-step", type=int, default=1, help="video frames per model step")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", type=int, default=16, help="validation cases per throughput cell")
    ap.add_argument(
        "--configs",
        nargs="+",
        default=["240:50", "120:50", "120:20", "60:50"],
        help="physics Hz:solver iterations of the throughput rows",
    )
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-video", action="store_true", help="skip the real-time factor table")
    args = ap.parse_args()

    base = CrowdConfig(scenario=args.scenario)
    deploy = DeployConfig(perception=args.perception, speed_mode=args.speed_mode, frames_per_step=args.frames_per_step)
    probe = BulletWorld(base, deploy)
    steps = round(EPISODE_S / probe.control_period)  # model steps in 30 simulated seconds
    probe.close()
    # Time limit = the 30 s, so every run simulates the same span (ORCA needs longer to arrive).
    cfg = base.replace(time_limit=steps * base.dt)
    policy = make_policy("orca", cfg)

    print(f"machine: {platform.platform()}, {cpu_name()}, {os.cpu_count()} cpus, python {platform.python_version()}")
    print(
        f"scene: {args.scenario} ({cfg.human_num} humans), perception {args.perception}, "
        f"speed mode {args.speed_mode}, {steps} model steps = {steps * probe.control_period:.2f} s simulated, "
        f"{args.frames_per_step} frame(s) per model step when recording"
    )
    bare = statistics.median(
        bare_rtf(cfg.human_num, EPISODE_S, deploy.physics_hz, deploy.solver_iterations) for _ in range(args.repeats)
    )
    print(
        f"baseline: bare stepSimulation of the same bodies at {deploy.physics_hz} Hz, {deploy.solver_iterations} "
        f"solver iterations: {bare:.1f}x real time\n"
    )

    if not args.no_video:
        video_table(args, cfg, deploy, policy, steps, bare)
    throughput_table(args, base, deploy)


def video_table(args, cfg, deploy, policy, steps, bare):
    header = f"{'video':<10} {'frames':>6} {'RTF':>7} {'vs bare':>7}  " + " ".join(
        f"{t:>9}" for t in (*TIMERS, "other")
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        for label, size in (("none", None), ("320x240", (320, 240)), ("640x480", (640, 480))):
            d = deploy if size is None else deploy.replace(camera=CameraConfig(width=size[0], height=size[1]))
            runs = sorted(
                (run(cfg, d, policy, size, tmp) for _ in range(args.repeats)), key=lambda s: s.real_time_factor
            )
            mid = runs[len(runs) // 2]
            parts = dict(mid.timers)
            parts["other"] = max(0.0, mid.wall_time_s - sum(parts.values()))
            frames = 0 if size is None else 1 + steps * args.frames_per_step
            print(
                f"{label:<10} {frames:>6} {mid.real_time_factor:>6.1f}x {mid.real_time_factor / bare:>7.2f}  "
                + " ".join(f"{parts[t] / mid.wall_time_s:>9.1%}" for t in (*TIMERS, "other"))
            )
    print(
        f"\nRTF = simulated seconds / wall seconds (median of {args.repeats}); "
        f"targets: >= 20x without video, >= 3x at 320x240\n"
    )


def throughput_table(args, cfg, deploy):
    """Cases per minute, validation cases 0..cases-1, whole episodes (ORCA within the 50 s limit)."""
    policy = make_policy("orca", cfg)
    configs = [tuple(map(int, c.split(":"))) for c in args.configs]
    print(
        f"throughput: {args.cases} validation cases, {args.scenario}, {args.perception}, whole episodes; "
        f"cases per minute (x vs {args.configs[0]} on {args.workers[0]} worker)"
    )
    print(
        "| physics Hz:iterations | steps per model step | " + " | ".join(f"{w} worker(s)" for w in args.workers) + " |"
    )
    print("|---|---|" + "---|" * len(args.workers))
    base = None
    for hz, iterations in configs:
        d = deploy.replace(physics_hz=hz, solver_iterations=iterations)
        cells = []
        for w in args.workers:
            t0 = time.perf_counter()
            evaluate_deploy(policy, cfg, d, args.cases, phase="val", workers=w, progress=False)
            per_min = args.cases / (time.perf_counter() - t0) * 60
            base = base or per_min
            cells.append(f"{per_min:.1f} ({per_min / base:.2f}x)")
        print(f"| {hz}:{iterations} | {d.timing(cfg)[0]} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
