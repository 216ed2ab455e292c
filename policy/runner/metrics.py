"""Episode records and the paper's metrics (Success, Collision, Time, Reward, Efficiency) plus CrowdNav's."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import COLLISION, SUCCESS, TIMEOUT, discounted_return

REWARD_GAMMA = 0.99  # the paper's Reward column: CrowdNav's return at this (per-second) discount
GAMMAS = (0.9, REWARD_GAMMA)
REWARD = f"reward_crowdnav_g{REWARD_GAMMA}"  # the metrics key of that column


@dataclass
class Episode:
    case: int
    seed: int
    event: str = "running"
    rewards: list = field(default_factory=list)  # paper's eq. 5
    rewards_crowdnav: list = field(default_factory=list)  # CrowdNav's env reward
    d_min: list = field(default_factory=list)
    robot_xy: list = field(default_factory=list)  # (x, y) at every step, start included
    # Recorded on request: the CrowdState at every step (start included) and the executed actions.
    robot_states: list = field(default_factory=list)  # (9,) each
    human_states: list = field(default_factory=list)  # (H, 5) each
    actions: list = field(default_factory=list)  # (vx, vy) each
    policy_s: float = 0.0  # wall time of act and features (its share)

    @property
    def steps(self) -> int:
        return len(self.rewards)

    @property
    def humans_xy(self) -> np.ndarray:
        return np.asarray(self.human_states)[:, :, :2]

    def path_length(self) -> float:
        xy = np.asarray(self.robot_xy)
        return float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0


def _mean(values):
    return float(np.mean(values)) if len(values) else None


def summarize(
    episodes: list[Episode],
    cfg: CrowdConfig,
    policy: str,
    train_transitions: int | None = None,
    extra_config: dict | None = None,
) -> dict:
    """Mean metrics over all episodes; Time is over successful ones only, as in the paper."""
    n = len(episodes)
    events = [e.event for e in episodes]
    successes = [e for e in episodes if e.event == SUCCESS]
    out = {
        "policy": policy,
        "scenario": cfg.scenario,
        "episodes": n,
        "success_rate": events.count(SUCCESS) / n,
        "collision_rate": events.count(COLLISION) / n,
        "timeout_rate": events.count(TIMEOUT) / n,
        "nav_time_s": _mean([e.steps * cfg.dt for e in successes]),
    }
    returns = {g: [discounted_return(e.rewards_crowdnav, g, cfg.dt, cfg.v_pref) for e in episodes] for g in GAMMAS}
    for g in GAMMAS:
        out[f"reward_crowdnav_g{g}"] = _mean(returns[g])
    # The paper's Reward column matches CrowdNav's return at gamma 0.99; eq. 5 rewards at the same gamma.
    out["reward_paper"] = _mean([discounted_return(e.rewards, REWARD_GAMMA, cfg.dt, cfg.v_pref) for e in episodes])
    out["efficiency"] = out[REWARD] / train_transitions * 1e5 if train_transitions else None
    d_all = np.concatenate([e.d_min for e in episodes if e.steps]) if n else np.zeros(0)
    out["min_separation_m"] = _mean([min(e.d_min) for e in episodes if e.steps])
    out["discomfort_frequency"] = float(np.mean(d_all < cfg.discomfort_dist)) if d_all.size else None
    out["path_length_m"] = _mean([e.path_length() for e in successes])
    out["train_transitions"] = train_transitions
    out["config"] = {**cfg.to_dict(), **(extra_config or {})}
    out["seeds"] = [min(e.seed for e in episodes), max(e.seed for e in episodes)] if n else None  # first, last
    out["cases"] = [
        {"case": e.case, "seed": e.seed, "event": e.event, "time_s": e.steps * cfg.dt, "reward": r}  # r: its Reward
        for e, r in zip(episodes, returns[REWARD_GAMMA])
    ]
    return out


def table_header() -> str:
    return (
        f"{'policy':<10} {'scenario':<8} {'N':>4} {'Success':>8} {'Collision':>9} {'Timeout':>8} "
        f"{'Time':>6} {'Reward':>7} {'Efficiency':>10}"
    )


def table_row(m: dict) -> str:
    t = f"{m['nav_time_s']:.1f}s" if m["nav_time_s"] is not None else "-"
    eff = f"{m['efficiency']:.3f}" if m["efficiency"] is not None else "-"
    return (
        f"{m['policy']:<10} {m['scenario']:<8} {m['episodes']:>4} {m['success_rate']:>8.1%} "
        f"{m['collision_rate']:>9.1%} {m['timeout_rate']:>8.1%} {t:>6} "
        f"{m[REWARD]:>7.3f} {eff:>10}"
    )
