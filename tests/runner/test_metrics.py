"""policy.runner.metrics.summarize on hand-made episodes, every number worked out by hand."""

import pytest

from policy.crowd.config import CrowdConfig
from policy.runner.metrics import Episode, summarize

CFG = CrowdConfig()  # dt 0.25 s, v_pref 1 m/s, discomfort distance 0.2 m


def line(n, step):
    return [(0.0, step * i) for i in range(n + 1)]


EPISODES = [
    # success in 4 steps (1 s), one discomfort step; path 1 + 1 + 5 + 0 = 7 m
    Episode(
        0,
        1000,
        "success",
        rewards=[0.25, 0.25, -0.1, 1.0],
        rewards_crowdnav=[0.0, 0.0, -0.0125, 1.0],
        d_min=[0.5, 0.5, 0.1, 0.4],
        robot_xy=[(0, 0), (0, 1), (0, 2), (3, 6), (3, 6)],
    ),
    # collision after 2 steps; its 2 m path and 0.5 s do not count
    Episode(
        1,
        1001,
        "collision",
        rewards=[0.5, -0.25],
        rewards_crowdnav=[0.0, -0.25],
        d_min=[0.3, -0.1],
        robot_xy=line(2, 1.0),
    ),
    # success in 8 steps (2 s); path 8 x 0.5 = 4 m
    Episode(
        2,
        1002,
        "success",
        rewards=[0.5] * 7 + [1.0],
        rewards_crowdnav=[0.0] * 7 + [1.0],
        d_min=[1.0] * 8,
        robot_xy=line(8, 0.5),
    ),
    # timeout after 3 steps, one discomfort step
    Episode(
        3,
        1003,
        "timeout",
        rewards=[-0.05, 0.0, 0.0],
        rewards_crowdnav=[-0.00625, 0.0, 0.0],
        d_min=[0.15, 1.0, 1.0],
        robot_xy=line(3, 0.0),
    ),
]


def test_rates_time_and_path_over_the_right_episodes():
    m = summarize(EPISODES, CFG, "hand", extra_config={"safety_space": 0.2})
    assert (m["episodes"], m["success_rate"], m["collision_rate"], m["timeout_rate"]) == (4, 0.5, 0.25, 0.25)
    assert m["nav_time_s"] == pytest.approx((1.0 + 2.0) / 2)  # successes only; over all it would be 1.0625
    assert m["path_length_m"] == pytest.approx((7.0 + 4.0) / 2)  # successes only
    assert m["min_separation_m"] == pytest.approx((0.1 - 0.1 + 1.0 + 0.15) / 4)  # mean of per-episode minima
    assert m["discomfort_frequency"] == pytest.approx(3 / 17)  # 0.1, -0.1 and 0.15 of 17 steps
    assert m["config"]["safety_space"] == 0.2 and m["config"]["dt"] == 0.25
    assert [(c["case"], c["seed"], c["event"], c["time_s"]) for c in m["cases"]] == [
        (0, 1000, "success", 1.0),
        (1, 1001, "collision", 0.5),
        (2, 1002, "success", 2.0),
        (3, 1003, "timeout", 0.75),
    ]


@pytest.mark.parametrize("g", [0.9, 0.99])
def test_crowdnav_discounted_reward(g):
    # CrowdNav's return: the reward of step t discounted by g ** (t * dt * v_pref), t from 0.
    crowdnav = [-0.0125 * g**0.5 + g**0.75, -0.25 * g**0.25, g**1.75, -0.00625]
    assert summarize(EPISODES, CFG, "hand")[f"reward_crowdnav_g{g}"] == pytest.approx(sum(crowdnav) / 4)


def test_paper_reward_and_efficiency():
    g = 0.99  # eq. 5 rewards at gamma 0.99; efficiency is the Reward per 1e5 training transitions
    paper = [
        0.25 + 0.25 * g**0.25 - 0.1 * g**0.5 + g**0.75,
        0.5 - 0.25 * g**0.25,
        sum(0.5 * g ** (0.25 * t) for t in range(7)) + g**1.75,
        -0.05,
    ]
    m = summarize(EPISODES, CFG, "hand", train_transitions=200_000)
    assert m["reward_paper"] == pytest.approx(sum(paper) / 4)
    assert m["efficiency"] == pytest.approx(m["reward_crowdnav_g0.99"] / 2) and m["train_transitions"] == 200_000


def test_no_success_means_no_time_or_path():
    m = summarize(EPISODES[1:2], CFG, "hand")
    assert m["success_rate"] == 0.0 and m["nav_time_s"] is None and m["path_length_m"] is None
    assert m["efficiency"] is None
