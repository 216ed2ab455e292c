"""The settings both online learners (value RL, PPO) check the same way."""

from __future__ import annotations

from policy.crowd.config import SEED_CAPACITY
from policy.util.errors import SettingError, check_count


def check_online(cfg) -> None:
    """The checks of `cfg`'s (a ValueRLConfig's or a PPOConfig's) eval_cases, gamma and seed."""
    c = type(cfg)
    check_count("eval_cases", cfg.eval_cases, 1, SEED_CAPACITY["val"], config=c)
    if not 0 < cfg.gamma < 1:  # NaN fails too
        raise SettingError(c, "gamma", f"must be in (0, 1), got {cfg.gamma}")
    check_count("seed", cfg.seed, 0, 1999, config=c)
