"""Collection speed (1 vs 2 workers), time for a full dataset, file size, loader throughput.

    python scripts/bench/bench_collect.py [--scenarios simple complex] [--probe 50000] [--full 500000]

Writes its datasets to a temp folder and deletes them afterwards.
"""

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.data.dataset import load_dataset
from policy.data.stats import dataset_stats, table1_rows


def timed_collect(cfg, n, path, workers):
    t0 = time.perf_counter()
    collect(cfg, n, path, workers=workers, seed=0, force=True, progress=False)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", nargs="+", default=["simple", "complex"])
    ap.add_argument("--probe", type=int, default=50_000, help="transitions for the 1- vs 2-worker rates")
    ap.add_argument("--full", type=int, default=500_000, help="transitions of the full run (2 workers)")
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in args.scenarios:
            cfg = CrowdConfig(scenario=scenario)
            path = Path(tmp) / f"{scenario}.h5"
            r1 = args.probe / timed_collect(cfg, args.probe, path, 1)
            r2 = args.probe / timed_collect(cfg, args.probe, path, 2)
            full_s = timed_collect(cfg, args.full, path, 2)
            size = path.stat().st_size / args.full * 1e5 / 2**20
            t0 = time.perf_counter()
            ds = load_dataset(path, scenario=scenario)
            load_s = time.perf_counter() - t0
            rng, k = np.random.default_rng(0), 2000
            ds.sample(128, rng)  # imports torch outside the timing
            t0 = time.perf_counter()
            for _ in range(k):
                ds.sample(128, rng)
            batches = k / (time.perf_counter() - t0)
            print(
                f"\n{scenario}: 1 worker {r1:,.0f} tr/s | 2 workers {r2:,.0f} tr/s ({r2 / r1:.2f}x) | "
                f"{args.full:,} transitions in {full_s:.1f} s (2 workers)"
            )
            print(
                f"  file {size:.1f} MiB per 1e5 transitions | load + validate {load_s:.1f} s | "
                f"{batches:,.0f} batches of 128 per s"
            )
            print("  " + "\n  ".join(table1_rows(dataset_stats(ds))))


if __name__ == "__main__":
    main()
