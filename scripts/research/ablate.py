"""Quick BC/IQL ablations on validation cases (research script; results go to docs/learning_notes.md).

python scripts/research/ablate.py --name NAME --dataset data/simple.h5 [--frames 1] [--robot-velocity] ...
"""

import argparse
import json
import time

import numpy as np
import torch
import torch.nn as nn

from policy.agents.features import ObsSpec, dataset_robot_history, norm_stats, select
from policy.agents.learned import LearnedPolicy
from policy.crowd.config import CrowdConfig
from policy.crowd.state import to_goal_frame
from policy.data.dataset import load_dataset
from policy.nets import mlp
from policy.runner.rollout import evaluate


class MLPActor(nn.Module):
    def __init__(self, in_dim, hidden=256, layers=2):
        super().__init__()
        self.body = mlp([in_dim, *[hidden] * layers, 2])

    def act(self, x, r=None):
        return self.body(x.flatten(1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", required=True)
    ap.add_argument("--dataset", default="data/simple.h5")
    ap.add_argument("--frames", type=int, default=1)
    ap.add_argument("--robot-velocity", action="store_true")
    ap.add_argument("--no-ego", action="store_true")
    ap.add_argument("--world-frame", action="store_true")
    ap.add_argument("--updates", type=int, default=60000)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--hidden", type=int, default=256)
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--eval-every", type=int, default=10000)
    ap.add_argument("--cosine", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sort", action="store_true", help="humans by distance (an MLP has slots)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    ds = load_dataset(args.dataset)
    cfg = CrowdConfig.from_dict(ds.env_config)
    spec = ObsSpec(args.frames, args.robot_velocity, not args.no_ego, args.sort)
    hist, _ = dataset_robot_history(
        ds.infos["robot_state"], ds.infos["step"], ds.infos["episode_id"], ds.actions, cfg.dt
    )
    x = select(ds.observations, hist, spec)
    mean, scale = norm_stats(x, spec)
    x = torch.from_numpy((x - mean) * scale)
    a = ds.actions if args.world_frame else to_goal_frame(ds.actions, ds.infos["robot_state"])
    a = torch.from_numpy(np.asarray(a, np.float32))
    actor = MLPActor(x[0].numel(), args.hidden, args.layers)
    opt = torch.optim.Adam(actor.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.updates) if args.cosine else None
    log = open(f"runs/ablate_{args.name}.jsonl", "w")
    t0 = time.time()
    for u in range(1, args.updates + 1):
        idx = torch.from_numpy(rng.integers(0, len(a), args.batch))
        loss = ((actor.act(x[idx]) - a[idx]) ** 2).sum(1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if sched:
            sched.step()
        if u % args.eval_every == 0:
            cls = WorldFramePolicy if args.world_frame else LearnedPolicy
            pol = cls(actor, spec, mean, scale, name=args.name)
            m = evaluate(pol, cfg, 100, phase="val", progress=False)
            actor.train()
            row = {
                "update": u,
                "loss": loss.item(),
                "val_success": m["success_rate"],
                "val_collision": m["collision_rate"],
                "val_time": m["nav_time_s"],
                "wall_s": time.time() - t0,
            }
            print(json.dumps(row), flush=True)
            log.write(json.dumps(row) + "\n")
            log.flush()


class WorldFramePolicy(LearnedPolicy):
    """The world-frame ablation: the network's output is used as it is."""

    def to_world(self, action, robot):
        return action


if __name__ == "__main__":
    main()
