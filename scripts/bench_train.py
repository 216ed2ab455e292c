"""Training speed of the offline learners at batch 128 (python scripts/bench_train.py [--threads 1]).

For each of st2orl, iql and bc on both scenarios: updates/s of the real learner
(`policy.train.make_learner`) on random batches of the dataset's shapes, and, in the same run, the
same IQL update with every ST2 encoder replaced by a naive eager ST2 on nn.MultiheadAttention
(scripts/bench_nets.py's NaiveST2), with the ratio; then the batch-1 acting latency.
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from policy.nets import keep_freed_memory  # noqa: E402
from policy.train import TrainConfig, make_learner  # noqa: E402
from scripts.bench_nets import NaiveST2  # noqa: E402


def batch(h: int, frames: int, n: int = 128) -> dict:
    x = torch.randn(n, frames, h, 13)
    return {"x": x, "r": x[:, -1, 0, :6], "a": torch.randn(n, 2), "rew": torch.randn(n),
            "done": torch.zeros(n), "x2": x.clone(), "r2": x[:, -1, 0, :6].clone()}


def rate(learner, b: dict, seconds: float) -> float:
    for _ in range(3):
        learner.update(b)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        learner.update(b)
        n += 1
    return n / (time.perf_counter() - t0)


def naive(learner):
    """The same learner with each network's ST2 encoder swapped for the naive one."""
    for net in (learner.actor, learner.v, learner.q.q1, learner.q.q2, learner.q_target.q1, learner.q_target.q2):
        net.encoder = NaiveST2()
    learner.actor_opt = torch.optim.Adam(learner.actor.parameters(), lr=5e-4)
    learner.q_opt = torch.optim.Adam(learner.q.parameters(), lr=5e-4)
    learner.v_opt = torch.optim.Adam(learner.v.parameters(), lr=5e-4)
    return learner


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    keep_freed_memory()
    print(f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{args.threads} thread(s), batch 128, {args.seconds:g} s per row")
    print(f"{'algo':<8} {'scenario':<8} {'updates/s':>10}   (naive MHA ST2: updates/s, speed-up)")
    for scenario, h in (("simple", 6), ("complex", 9)):
        for algo, frames in (("st2orl", 3), ("iql", 1), ("bc", 3)):
            cfg = TrainConfig(algo=algo, obs={"frames": frames, "robot_velocity": False, "ego_history": True,
                                              "sort_humans": True})
            torch.manual_seed(0)
            b = batch(h, frames)
            r = rate(make_learner(cfg, h), b, args.seconds)
            line = f"{algo:<8} {scenario:<8} {r:>10.1f}"
            if algo == "st2orl":
                rn = rate(naive(make_learner(cfg, h)), b, args.seconds)
                line += f"   ({rn:.1f}, {r / rn:.2f}x)"
            print(line, flush=True)
    from policy.nets import GaussianPolicy
    for h in (6, 9):
        pi = GaussianPolicy(encoder={"kind": "st2"}).eval()
        x = torch.randn(1, 3, h, 13)
        with torch.inference_mode():
            for _ in range(50):
                pi.act(x, x[:, -1, 0, :6])
            t0 = time.perf_counter()
            for _ in range(500):
                pi.act(x, x[:, -1, 0, :6])
        print(f"ST2 policy act, batch 1, H={h}: {(time.perf_counter() - t0) / 500 * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
