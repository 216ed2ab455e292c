"""Choose the PyBullet physics rate (and solver iterations) by measurement: the same cases at
240 Hz with PyBullet's 50 iterations and at cheaper settings.

    python scripts/research/physics_rate.py [--scenario complex] [--policy orca] [--episodes 100]
                                   [--configs 240:50 120:50 60:50 120:20]

For each HZ:ITERATIONS: the Waffle driven open-loop against the ideal unicycle (rung 3's
kinematics: the same wheel targets and ramp), then the validation cases with true perception,
compared case by case with the first config (events, and navigation time where both succeed).
A lower rate rounds the control period to whole steps at its own rate (k = 0.2586 at 120 and 60 Hz
against 0.2597 at 240), so a second row, the reference with a control period one physics step
longer, shows how many cases flip from so small a perturbation alone: the noise floor. --set gives
every row the same control levers.
"""

import argparse
import math
import statistics
import time

import pybullet as p
from adapter_levers import variant

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from turtlebot_sim import bodies
from turtlebot_sim.adapter import wheels_to_unicycle
from turtlebot_sim.kinematic import advance, ramp_wheels
from turtlebot_sim.workers import evaluate_deploy

# Open-loop wheel commands (left, right rad/s) and how long each is held: straight at full speed,
# an arc at the wheel limit, a turn in place, a stop.
DRIVE = (((7.88, 7.88), 3.0), ((8.06, 2.0), 2.0), ((-6.0, 6.0), 1.0), ((0.0, 0.0), 1.0))


def drive_error(hz: int, adapter_steps: int, iterations: int) -> tuple[float, float]:
    """Final position (m) and heading (rad) error of PyBullet against the ideal unicycle."""
    c = p.connect(p.DIRECT)
    try:
        bodies.ground_scene(c, hz, iterations)
        robot = bodies.load_waffle(c, (0.0, 0.0), 0.0)
        ideal, wheels, ramp_dt = (0.0, 0.0, 0.0), (0.0, 0.0), adapter_steps / hz
        for (left, right), seconds in DRIVE:
            for _ in range(round(seconds * hz / adapter_steps)):
                robot.set_wheel_speeds(left, right, dt=ramp_dt)
                wheels = ramp_wheels(left, right, wheels, ramp_dt, bodies.MAX_WHEEL_SPEED, bodies.WHEEL_RADIUS)
                ideal = advance(*ideal, *wheels_to_unicycle(*wheels), ramp_dt)
                for _ in range(adapter_steps):
                    p.stepSimulation(physicsClientId=c)
        x, y, yaw = robot.pose()
        return math.hypot(x - ideal[0], y - ideal[1]), abs(math.remainder(yaw - ideal[2], math.tau))
    finally:
        p.disconnect(physicsClientId=c)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="complex")
    ap.add_argument("--policy", default="orca")
    ap.add_argument("--episodes", type=int, default=50, help="validation cases 0..N-1")
    ap.add_argument(
        "--configs",
        nargs="+",
        default=["240:50", "120:50", "60:50", "120:20"],
        help="physics Hz:solver iterations; the first is the reference",
    )
    ap.add_argument(
        "--set",
        default="base",
        help="the control of every row, as adapter_levers.py's variants "
        "(e.g. robot_velocity=commanded,speed_fraction=0.75,offset=0.05)",
    )
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    if args.policy != "orca":
        import torch

        torch.set_num_threads(1)

    cfg = CrowdConfig(scenario=args.scenario)
    policy = make_policy(args.policy, cfg)
    base = variant(args.set)
    configs = [tuple(map(int, c.split(":"))) for c in args.configs]
    rows = [(f"{hz} Hz, {it} iterations", base.replace(physics_hz=hz, solver_iterations=it)) for hz, it in configs]
    n0, _ = rows[0][1].timing(cfg)  # the reference with its control period one physics step longer (k
    rows.insert(1, (rows[0][0] + ", period + 1 step", rows[0][1].replace(control_steps=n0 + 1)))  # 0.4% lower)

    print(
        f"{args.policy}, {args.scenario}, validation cases 0..{args.episodes - 1}, true perception, "
        f"{args.workers} worker(s), control {args.set}"
    )
    print(
        "| physics | steps per model step | k | drive error mm / mrad | Success | Collision | Disc overlap "
        "| flips vs first row | same time ±1 step | median / max abs dTime (s) | cases per min |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    ref = None
    for label, d in rows:
        n, k = d.timing(cfg)
        pos_err, yaw_err = drive_error(d.physics_hz, d.adapter_steps_at_rate, d.solver_iterations)
        t0 = time.perf_counter()
        m = evaluate_deploy(policy, cfg, d, args.episodes, phase="val", workers=args.workers, progress=False)
        rate = args.episodes / (time.perf_counter() - t0) * 60
        cases = {c["case"]: c for c in m["cases"]}
        ref = ref or cases
        flipped = [i for i in cases if cases[i]["event"] != ref[i]["event"]]
        dt = [
            abs(cases[i]["time_s"] - ref[i]["time_s"])
            for i in cases
            if cases[i]["event"] == ref[i]["event"] == "success"
        ]
        print(
            f"| {label} | {n} | {k:.4f} | {pos_err * 1e3:.1f} / {yaw_err * 1e3:.1f} | {m['success_rate']:.2f} "
            f"| {m['collision_rate']:.2f} | {m['deploy']['model_overlap_rate']:.2f} | {len(flipped)} {flipped} "
            f"| {sum(t <= 0.25 for t in dt) / max(1, len(dt)):.2f} | {statistics.median(dt or [0]):.2f} / "
            f"{max(dt, default=0):.2f} | {rate:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
