"""Table 1 of the paper from a dataset file, with the same metric code as `st2orl evaluate`."""

from __future__ import annotations

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import crowdnav_reward
from policy.data.dataset import EVENT_NAMES, OfflineDataset
from policy.runner.metrics import REWARD, Episode, summarize
from policy.util.errors import UserError

# Table 1 of the paper: Success, Collision, Time (s), Reward, Capacity.
PAPER_TABLE1 = {"simple": (0.927, 0.073, 14.0, 0.779, 500_000), "complex": (0.916, 0.083, 16.2, 0.640, 500_000)}


def episodes_of(ds: OfflineDataset, cfg: CrowdConfig) -> list[Episode]:
    """The complete episodes in the file (a last one cut by the capacity is left out)."""
    ids, events = ds.infos["episode_id"], ds.infos["event"]
    out = []
    for a, b in ds.complete_episodes():
        event = EVENT_NAMES[int(events[b - 1])]
        d_min = ds.infos["d_min"][a:b].astype(float).tolist()
        step_events = [EVENT_NAMES[int(e)] for e in events[a:b]]
        # robot_state is each step's start; the last executed action (holonomic) gives the end.
        xy = ds.infos["robot_state"][a:b, :2].astype(float)
        xy = np.vstack([xy, xy[-1] + ds.actions[b - 1].astype(float) * cfg.dt])
        ep = Episode(
            int(ids[a]),
            -1,
            event,
            rewards=ds.rewards[a:b].astype(float).tolist(),
            rewards_crowdnav=[crowdnav_reward(e, d, cfg.dt, cfg.discomfort_dist) for e, d in zip(step_events, d_min)],
            d_min=d_min,
            robot_xy=[tuple(p) for p in xy],
        )
        out.append(ep)
    return out


def dataset_stats(ds: OfflineDataset, path="dataset") -> dict:
    cfg = CrowdConfig.from_dict(ds.env_config)
    episodes = episodes_of(ds, cfg)
    if not episodes:
        raise UserError(
            f"{path}: no complete episode (its {len(ds):,} transition(s) belong to one cut by the "
            "capacity); collect more transitions"
        )
    m = summarize(episodes, cfg, policy=f"dataset (ORCA + N(0, {ds.attrs['noise_std']}))")
    m.pop("cases")
    m["capacity"] = len(ds)
    m["complete_episodes"] = m.pop("episodes")
    return m


def table1_rows(m: dict) -> list[str]:
    paper = PAPER_TABLE1.get(m["scenario"])
    head = f"{'':<9} {'Success':>8} {'Collision':>9} {'Time':>7} {'Reward':>7} {'Capacity':>10}"
    time_s = "-" if m["nav_time_s"] is None else f"{m['nav_time_s']:.1f}s"  # no success: no time
    ours = (
        f"{'measured':<9} {m['success_rate']:>8.1%} {m['collision_rate']:>9.1%} "
        f"{time_s:>7} {m[REWARD]:>7.3f} {m['capacity']:>10,}"
    )
    n = m["complete_episodes"]
    rows = [f"dataset {m['scenario']}: {n:,} complete episode{'' if n == 1 else 's'}", head, ours]
    if paper:
        rows.append(
            f"{'paper':<9} {paper[0]:>8.1%} {paper[1]:>9.1%} {paper[2]:>6.1f}s {paper[3]:>7.3f} {paper[4]:>10,}"
        )
    return rows
