"""Parity of every shipped learned policy with its ONNX export on the test cases.

    python scripts/research/onnx_parity.py [--episodes 500] [--json results/onnx_parity.json]

For each policy and scenario: export it (`policy.agents.export`), then
- the checkpoint plays the cases while the export shadows it on the same states: the largest
  |action difference| over every step, and the steps whose actions differ by more than 1e-5 (a value
  method's argmax over 81 actions can flip on a near-tie); for the value methods also the largest
  |V difference| over every state the lookahead scored;
- the export plays the cases alone: its per-case events and times against the checkpoint's.
Value methods use the deployable constant-velocity lookahead in both. One torch thread.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from policy.agents.base import Policy
from policy.agents.checkpoint import read_checkpoint
from policy.agents.export import export_onnx
from policy.agents.make import make_policy
from policy.agents.methods import LEARNED
from policy.crowd.config import SCENARIOS, CrowdConfig
from policy.runner.rollout import evaluate
from policy.util.io import write_json


class SameV:
    """The export's V, with the checkpoint's V computed on the same rows: the largest difference."""

    def __init__(self, onnx_net, torch_net):
        self.onnx_net, self.torch_net, self.worst = onnx_net, torch_net, 0.0

    def eval(self):
        return self

    def __call__(self, x):
        v = self.onnx_net(x)
        with torch.inference_mode():
            self.worst = max(self.worst, float((v - self.torch_net(x)).abs().max()))
        return v


class Shadow(Policy):
    """Acts as `main`; asks `shadow` the same question and keeps the largest difference."""

    def __init__(self, main: Policy, shadow: Policy):
        self.main, self.shadow, self.worst, self.steps, self.differ = main, shadow, 0.0, 0, 0
        if hasattr(shadow, "mode"):  # a value lookahead: compare V itself too
            shadow.net = SameV(shadow.net, main.net)
        self.name, self.uses_obs, self.lockstep = main.name, main.uses_obs, main.lockstep
        self.train_transitions = main.train_transitions

    def reset(self, n):
        self.main.reset(n), self.shadow.reset(n)

    def attach(self, worlds):
        self.main.attach(worlds), self.shadow.attach(worlds)

    def keep(self, mask):
        self.main.keep(mask), self.shadow.keep(mask)

    def act(self, state, obs):
        a = self.main.act(state, obs)
        gap = np.abs(self.shadow.act(state, None) - a).max(axis=1)
        self.worst, self.steps, self.differ = (
            max(self.worst, float(gap.max())),
            self.steps + len(gap),
            self.differ + int((gap > 1e-5).sum()),
        )
        return a


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--policies", nargs="+", default=list(LEARNED))
    ap.add_argument("--json", default="results/onnx_parity.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.policies:
            for scenario in sorted(SCENARIOS):
                cfg = CrowdConfig(scenario=scenario)
                path = Path(tmp) / f"{name}_{scenario}.onnx"
                export_onnx(read_checkpoint(f"policy/checkpoints/{name}_{scenario}.pt"), path)
                shadow = Shadow(make_policy(name, cfg), make_policy(str(path), cfg))
                t0 = time.perf_counter()
                ref = evaluate(shadow, cfg, args.episodes, progress=False)
                t1 = time.perf_counter()
                got = evaluate(make_policy(str(path), cfg), cfg, args.episodes, progress=False)
                t2 = time.perf_counter()
                same = sum(
                    (a["event"], a["time_s"]) == (b["event"], b["time_s"]) for a, b in zip(ref["cases"], got["cases"])
                )
                rows.append(
                    {
                        "policy": name,
                        "scenario": scenario,
                        "cases": args.episodes,
                        "identical_cases": same,
                        "max_action_diff": shadow.worst,
                        "steps": shadow.steps,
                        "steps_action_differs": shadow.differ,
                        "max_value_diff": getattr(getattr(shadow.shadow, "net", None), "worst", None),
                        "success_torch": ref["success_rate"],
                        "success_onnx": got["success_rate"],
                        "onnx_eval_s": t2 - t1,
                        "shadowed_eval_s": t1 - t0,
                    }
                )
                r = rows[-1]
                dv = "" if r["max_value_diff"] is None else f"  max |dV| {r['max_value_diff']:.1e}"
                print(
                    f"{name:8s} {scenario:8s} identical {same}/{args.episodes}  max |da| {r['max_action_diff']:.1e} "
                    f"({r['steps_action_differs']} of {r['steps']} steps > 1e-5){dv}  "
                    f"success {r['success_torch']:.3f} / {r['success_onnx']:.3f}",
                    flush=True,
                )
    command = f"python scripts/research/onnx_parity.py --episodes {args.episodes} --policies {' '.join(args.policies)}"
    write_json(args.json, {"command": command, "rows": rows})
    print(f"-> {args.json}")


if __name__ == "__main__":
    main()
