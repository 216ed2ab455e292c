"""The settings both online learners (value RL, PPO) check the same way."""

from __future__ import annotations

from policy.crowd.config import SEED_CAPACITY
from policy.util.errors import UserError, check_count


def check_online(eval_cases: int, gamma: float, seed: int) -> None:
    check_count("eval_cases", eval_cases, 1, SEED_CAPACITY["val"])
    if not 0 < gamma < 1:  # NaN fails too
        raise UserError(f"gamma: must be in (0, 1), got {gamma}")
    check_count("seed", seed, 0, 1999)
