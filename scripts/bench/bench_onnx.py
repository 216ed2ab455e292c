"""Batch-1 latency of each shipped learned policy: the torch checkpoint against its ONNX export.

    python scripts/bench/bench_onnx.py [--calls 2000] [--scenario simple]

One thread for both (torch.set_num_threads(1); ONNX Runtime intra-op 1), one robot (batch 1), the
step a robot runs: from a world-frame state to the world-frame action. For the torch policy that
includes building its inputs as the runner does (`joint_state` and the frame stack); the ONNX
graph does that inside. Value methods: the whole cv lookahead over 81 actions around V. The two
are timed alternately on the same states, so both see the same machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from policy.agents.checkpoint import read_checkpoint
from policy.agents.export import export_onnx
from policy.agents.make import make_policy
from policy.crowd.config import SCENARIOS, CrowdConfig
from policy.crowd.state import FrameStack, joint_state
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import batch_states

KINDS = ("st2orl", "iql", "bc", "dsrnn", "sarl", "lstm_rl", "cadrl")


def states(cfg: CrowdConfig, n: int):
    """n consecutive states of one test episode under ORCA-like straight driving (restarted at its end)."""
    world, out = CrowdWorld(cfg), []
    world.reset(1000)
    while len(out) < n:
        s = world.state()
        out.append(batch_states([s]))
        g = s.robot[5:7] - s.robot[0:2]
        if world.step(g / max(np.hypot(*g), 1e-9)).done:
            world.reset(1000 + len(out))
    return out


def step_time(policy, seq) -> np.ndarray:
    """Seconds per call of the robot's step, one per state of seq."""
    frames, times = FrameStack(), []
    policy.reset(1)
    policy.attach([])
    for t, state in enumerate(seq):
        t0 = time.perf_counter()
        obs = None
        if policy.uses_obs:
            obs = (frames.reset if t == 0 else frames.push)(joint_state(state))
        policy.act(state, obs)
        times.append(time.perf_counter() - t0)
    return np.array(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="simple")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = CrowdConfig(scenario=args.scenario)
    seq = states(cfg, args.calls)
    print(f"batch 1, one thread, {args.calls} calls each, {args.scenario}; median / p90 per step")
    print(f"{'policy':8s} {'torch (ms)':>16s} {'onnx (ms)':>16s} {'speed-up':>9s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in KINDS:
            path = Path(tmp) / f"{name}.onnx"
            export_onnx(read_checkpoint(f"policy/checkpoints/{name}_{args.scenario}.pt"), path)
            a, b = make_policy(name, cfg), make_policy(str(path), cfg)
            ta, tb = [], []
            for chunk in range(0, len(seq), 100):  # alternate, so load changes hit both alike
                ta.append(step_time(a, seq[chunk : chunk + 100]))
                tb.append(step_time(b, seq[chunk : chunk + 100]))
            ta, tb = np.concatenate(ta) * 1e3, np.concatenate(tb) * 1e3
            ma, mb = np.median(ta), np.median(tb)
            print(
                f"{name:8s} {ma:7.3f} / {np.percentile(ta, 90):6.3f} {mb:7.3f} / {np.percentile(tb, 90):6.3f} "
                f"{ma / mb:8.1f}x",
                flush=True,
            )


if __name__ == "__main__":
    main()
