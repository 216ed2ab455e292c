"""CrowdNavEnv's seeding: `seed` picks training episodes only; cases are reached by options."""

import numpy as np
import pytest

from policy.crowd.config import SEED_OFFSETS, CrowdConfig, case_seed
from policy.crowd.env import CrowdNavEnv


@pytest.fixture(scope="module")
def env():
    return CrowdNavEnv(CrowdConfig())


def test_same_seed_same_training_episode(env):
    obs, info = env.reset(seed=1)
    env.reset(seed=2)
    obs2, info2 = env.reset(seed=1)
    assert info["episode_seed"] == info2["episode_seed"] and np.array_equal(obs, obs2)
    assert env.reset(seed=2)[1]["episode_seed"] != info["episode_seed"]


def test_seeds_never_reach_validation_or_test_cases(env):
    # CleanRL-style seeds 0, 1, ... once played validation episodes and 1000+ played test cases.
    seeds = [env.reset(seed=s)[1]["episode_seed"] for s in [*range(20), *range(1000, 1020)]]
    seeds += [env.reset()[1]["episode_seed"] for _ in range(20)]  # unseeded resets go on drawing
    assert min(seeds) >= SEED_OFFSETS["train"] and len(set(seeds)) == len(seeds)


@pytest.mark.parametrize("phase, case", [("val", 0), ("val", 99), ("test", 0), ("test", 499)])
def test_options_reach_cases(env, phase, case):
    obs, info = env.reset(seed=5, options={"phase": phase, "case": case})  # the case wins over the seed
    assert info["episode_seed"] == case_seed(phase, case)
    start = env.world.reset(case_seed(phase, case))
    assert np.array_equal(info["state"].humans, start.humans)


def test_case_defaults_to_test_and_phase_needs_a_case(env):
    assert env.reset(options={"case": 3})[1]["episode_seed"] == case_seed("test", 3)
    with pytest.raises(ValueError, match="needs a case"):
        env.reset(options={"phase": "val"})
    with pytest.raises(ValueError, match="case index"):
        env.reset(options={"phase": "val", "case": 1000})
