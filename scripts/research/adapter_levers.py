"""Try the harness's control levers on validation cases, rung by rung of the sim-to-sim ladder.

    python scripts/research/adapter_levers.py --policy orca --scenario complex --episodes 100 --rungs 3 4 \\
        --variants base robot_velocity=commanded robot_velocity=commanded,offset=0.05

A variant is `base` or comma-separated FIELD=VALUE over DeployConfig's fields (robot_velocity,
physics_hz, control_steps, ...) and AdapterConfig's (offset, gain, turn_first). Rungs: 2 and 3 are
`UnicycleWorld` (cheap), 4 and 5 PyBullet with truth and tracker (minutes per 100 cases). Each
row is compared case by case with rung 1 (the 2D world): the cases that succeed there and fail
here ("lost") and the reverse ("gained"). Validation cases only: the test cases are for the tables.
"""

import argparse
import dataclasses
import sys
import time

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from policy.runner.rollout import evaluate
from turtlebot_sim.adapter import AdapterConfig
from turtlebot_sim.ladder import LADDER, evaluate_unicycle, flips
from turtlebot_sim.workers import evaluate_deploy
from turtlebot_sim.world import DeployConfig

ADAPTER_FIELDS = {f.name: f.type for f in dataclasses.fields(AdapterConfig)}
DEPLOY_FIELDS = {f.name for f in dataclasses.fields(DeployConfig)}


def parse_value(text: str):
    if text == "None":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def variant(spec: str) -> DeployConfig:
    if spec == "base":
        return DeployConfig()
    deploy, adapter = {}, {}
    for item in spec.split(","):
        key, _, value = item.partition("=")
        if key in ADAPTER_FIELDS:
            adapter[key] = parse_value(value)
        elif key in DEPLOY_FIELDS:
            deploy[key] = parse_value(value)
        else:
            sys.exit(f"adapter_levers: unknown field {key!r} in {spec!r}")
    if "offset" in adapter:
        adapter["offset"] = float(adapter["offset"])
    return DeployConfig(adapter=AdapterConfig(**adapter), **deploy)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default="orca")
    ap.add_argument("--scenario", default="complex")
    ap.add_argument("--episodes", type=int, default=100, help="validation cases 0..N-1")
    ap.add_argument("--rungs", type=int, nargs="+", default=[2, 3], choices=(2, 3, 4, 5))
    ap.add_argument("--variants", nargs="+", default=["base"])
    ap.add_argument("--workers", type=int, default=2, help="for the PyBullet rungs")
    args = ap.parse_args()
    if args.policy != "orca":
        import torch

        torch.set_num_threads(1)

    cfg = CrowdConfig(scenario=args.scenario)
    policy = make_policy(args.policy, cfg)
    variants = [(spec, variant(spec)) for spec in args.variants]  # all checked before any run
    first = evaluate(policy, cfg, args.episodes, phase="val", progress=False)
    print(f"{args.policy}, {args.scenario}, validation cases 0..{args.episodes - 1}")
    print("| variant | rung | Success | Collision | Disc overlap | Time (s) | lost vs rung 1 | gained | minutes |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(
        f"| - | 1 | {first['success_rate']:.2f} | {first['collision_rate']:.2f} | {first['collision_rate']:.2f} "
        f"| {first['nav_time_s']:.2f} | | | |",
        flush=True,
    )
    for spec, deploy in variants:
        for rung in args.rungs:
            t0 = time.perf_counter()
            if rung in (2, 3):
                m = evaluate_unicycle(policy, cfg, deploy, LADDER[rung - 1].world, args.episodes, "val", progress=False)
                overlap = m["collision_rate"]
            else:
                d = LADDER[rung - 1].deploy(deploy)
                m = evaluate_deploy(policy, cfg, d, args.episodes, progress=False, phase="val", workers=args.workers)
                overlap = m["deploy"]["model_overlap_rate"]
            f = flips({"1": first, "r": m})["r"]
            t = "-" if m["nav_time_s"] is None else f"{m['nav_time_s']:.2f}"
            print(
                f"| {spec} | {rung} | {m['success_rate']:.2f} | {m['collision_rate']:.2f} | {overlap:.2f} | {t} "
                f"| {len(f['lost'])} {f['lost']} | {len(f['gained'])} {f['gained']} "
                f"| {(time.perf_counter() - t0) / 60:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
