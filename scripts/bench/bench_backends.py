"""The local pool against Ray on the same jobs, side by side: throughput and identical results.

    python scripts/bench/bench_backends.py [--transitions 100000] [--episodes 100] [--workers 1 2]
                                     [--jobs collect ladder] [--nodes]

For each worker count: `collect` of --transitions (simple) and the PyBullet rows of `sim2sim --ladder`
(rungs 4-6, the shipped ST2-ORL on simple's test cases 0..N-1), once on the local pool and once on a
Ray started here with one CPU per worker (`ray.init(num_cpus=...)` before the clock starts, so Ray's
start-up is left out, as for a cluster that is already up; each run's actors are started inside it).
Prints cases (or transitions) per second, the Ray/local ratio and whether the outputs are identical.
With --nodes the Ray side is a simulated cluster instead: one Ray node per worker, one CPU each
(`ray.cluster_utils.Cluster`, a raylet and object store per node), so every actor lives on its own
node and its results cross between object stores as on a real cluster.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import ray
import torch

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.util.executor import Executor
from turtlebot_sim.ladder import LADDER, run_rows
from turtlebot_sim.world import DeployConfig


def arrays(path) -> dict:
    with h5py.File(path) as f:
        out = {}
        f.visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
        return out


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def start_ray(n: int, nodes: bool):
    """A Ray of n CPUs on this machine: one node, or n nodes of one CPU (then the cluster, to stop)."""
    quiet = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    if not nodes:
        ray.init(num_cpus=n, **quiet)
        return None
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    for _ in range(n - 1):
        cluster.add_node(num_cpus=1)
    ray.init(address=cluster.address, **quiet)
    cluster.wait_for_nodes()
    return cluster


def bench_collect(cfg, transitions: int, n: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        secs = {}
        for backend in ("local", "ray"):
            ex = Executor(backend)
            path = Path(tmp) / f"{backend}.h5"
            _, secs[backend] = timed(lambda: collect(cfg, transitions, path, n, progress=False, executor=ex))
        a, b = arrays(Path(tmp) / "local.h5"), arrays(Path(tmp) / "ray.h5")
        same = a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    rate = {b: transitions / s for b, s in secs.items()}
    print(f"| collect {transitions:,} transitions | {n} | {rate['local']:,.0f} | {rate['ray']:,.0f} "
          f"| {rate['ray'] / rate['local']:.2f} | {same} |", flush=True)  # fmt: skip


def bench_ladder(rows, policy, cfg, episodes: int, n: int) -> None:
    res, secs = {}, {}
    for backend in ("local", "ray"):
        ex = Executor(backend)
        res[backend], secs[backend] = timed(
            lambda: run_rows(rows, policy, cfg, DeployConfig(), episodes, workers=n, progress=False, executor=ex)
        )
    same = all(res["local"][r.label]["cases"] == res["ray"][r.label]["cases"] for r in rows)
    rate = {b: len(rows) * episodes / s for b, s in secs.items()}
    print(f"| ladder rungs 4-6, {episodes} cases | {n} | {rate['local']:.2f} | {rate['ray']:.2f} "
          f"| {rate['ray'] / rate['local']:.2f} | {same} |", flush=True)  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--transitions", type=int, default=100_000)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--jobs", nargs="+", choices=("collect", "ladder"), default=["collect", "ladder"])
    ap.add_argument("--nodes", action="store_true", help="Ray: one simulated node per worker, one CPU each")
    args = ap.parse_args()
    os.environ.setdefault("RAY_worker_niceness", "0")  # as policy.util.ray_pool does for a Ray it starts
    torch.set_num_threads(1)  # the commands' rule; and a fork after torch's thread pool started can hang
    cfg = CrowdConfig(scenario="simple")
    policy = make_policy("st2orl", cfg)
    rows = [r for r in LADDER if r.world == "pybullet"]
    ray_col = "ray, a node per worker" if args.nodes else "ray"
    print(f"| job | workers | local /s | {ray_col} /s | ray / local | identical |\n|---|---|---|---|---|---|")
    for n in args.workers:
        cluster = start_ray(n, args.nodes)
        if "collect" in args.jobs:
            bench_collect(cfg, args.transitions, n)
        if "ladder" in args.jobs:
            bench_ladder(rows, policy, cfg, args.episodes, n)
        ray.shutdown()
        if cluster:
            cluster.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
