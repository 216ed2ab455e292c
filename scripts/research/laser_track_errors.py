"""Where the laser's position errors are: the detector's people, tracks just updated, tracks coasting.

    python scripts/research/laser_track_errors.py [--scenario complex] [--cases 8] [--policy orca]

Validation cases 0..N-1 in the 2D world through `--perception laser`: at every step, each detection's
distance to the nearest true human, and each live track's error against its matched human (Hungarian,
`policy.perception.tracker.tracking_errors`), split by whether the track was updated this step or coasts.
"""

from __future__ import annotations

import argparse

import numpy as np

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from policy.crowd.world import CrowdWorld
from policy.perception.sensor import SensorConfig
from policy.perception.tracker import tracking_errors
from policy.runner.rollout import run_episode


class Errors:
    def __init__(self):
        self.updated, self.coasting, self.detections = [], [], []

    def on_reset(self, i, world, ep) -> None:
        self.look(world)

    def on_step(self, i, world, ep, res) -> None:
        self.look(world)

    def look(self, world) -> None:
        sensor, truth = world.sensor, world.crowd.observable()[:, :4]
        live = sensor.tracker.live
        err, _ = tracking_errors(world.humans, truth, live)
        coasting = sensor.tracker._misses[live] > 0
        self.coasting += err[coasting].tolist()
        self.updated += err[~coasting].tolist()
        people = sensor.people[0]
        if len(people):
            self.detections += np.linalg.norm(people[:, None] - truth[None, :, :2], axis=2).min(axis=1).tolist()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="complex")
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--policy", default="orca")
    args = ap.parse_args()
    cfg, errors = CrowdConfig(scenario=args.scenario), Errors()
    policy = make_policy(args.policy, cfg, lookahead="cv")
    for case in range(args.cases):
        run_episode(CrowdWorld(cfg, sensor=SensorConfig("laser")), policy, case, phase="val", observers=[errors])
    print("| what | count | within 0.5 m | RMS error (m) | 99th percentile (m) |\n|---|---|---|---|---|")
    for name in ("detections", "updated", "coasting"):
        e = np.array(getattr(errors, name))
        e = e[~np.isnan(e)]
        rms, p99 = np.sqrt(np.mean(e**2)), np.percentile(e, 99)
        print(f"| {name} | {len(e)} | {np.mean(e < 0.5):.3f} | {rms:.3f} | {p99:.2f} |")


if __name__ == "__main__":
    main()
