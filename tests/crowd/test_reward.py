import numpy as np
import pytest

from policy.crowd.reward import (
    COLLISION,
    RUNNING,
    SUCCESS,
    TIMEOUT,
    crowdnav_reward,
    discounted_return,
    paper_reward,
    swept_surface_distance,
)


@pytest.mark.parametrize(
    "d_min, dg_prev, dg, expected",
    [
        (-0.01, 3.0, 2.9, -0.25),  # collision
        (0.0, 3.0, 2.9, -0.25),  # touching counts as collision (d_min <= 0)
        (0.05, 3.0, 2.9, 0.05 - 0.2),  # danger zone
        (0.05, 0.4, 0.2, 0.05 - 0.2),  # danger is checked before the goal (eq. 5's order)
        (0.5, 0.4, 0.3, 1.0),  # goal: d_g <= robot radius
        (0.5, 3.0, 2.75, 0.25),  # progress
        (0.5, 3.0, 3.1, -0.1),  # moving away is penalised
    ],
)
def test_paper_reward_cases(d_min, dg_prev, dg, expected):
    assert paper_reward(d_min, dg_prev, dg, 0.3) == pytest.approx(expected)


def test_crowdnav_discomfort_scale_option():
    assert paper_reward(0.1, 3, 2.9, 0.3, discomfort_scale=0.5 * 0.25) == pytest.approx(-0.1 * 0.125)


def test_crowdnav_reward():
    assert crowdnav_reward(COLLISION, -0.1, 0.25) == -0.25
    assert crowdnav_reward(SUCCESS, 0.5, 0.25) == 1.0
    assert crowdnav_reward(TIMEOUT, 0.05, 0.25) == 0.0
    assert crowdnav_reward(RUNNING, 0.1, 0.25) == pytest.approx(-0.1 * 0.5 * 0.25)
    assert crowdnav_reward(RUNNING, 0.3, 0.25) == 0.0


def test_swept_collision_catches_a_pass_through_that_endpoints_miss():
    # Human 1 m ahead closing at 8 m/s: it ends the step 1 m behind, and passes through mid-step.
    d = swept_surface_distance([(1.0, 0.0)], [(-8.0, 0.0)], 0.25, [0.6])
    assert d[0] == pytest.approx(-0.6)
    # The same test on the two end positions alone (no motion) sees no contact.
    ends = swept_surface_distance([(1.0, 0.0), (1.0 - 8.0 * 0.25, 0.0)], [(0.0, 0.0)] * 2, 0.25, [0.6] * 2)
    assert ends == pytest.approx([0.4, 0.4])


def test_swept_distance_cases():
    d = swept_surface_distance(
        [(2.0, 1.0), (2.0, 0.0), (0.0, 1.0)], [(-4.0, 0.0), (4.0, 0.0), (0.0, 0.0)], 0.25, [0.6, 0.6, 0.6]
    )
    assert d[0] == pytest.approx(np.sqrt(2) - 0.6)  # segment (2,1)->(1,1): its end is closest
    d0 = swept_surface_distance([(2.0, 1.0)], [(-8.0, 0.0)], 0.25, [0.6])[0]
    assert d0 == pytest.approx(1.0 - 0.6)  # segment 2->0 at y=1 passes straight over the robot
    assert d[1] == pytest.approx(2.0 - 0.6)  # moving away: the start is closest
    assert d[2] == pytest.approx(1.0 - 0.6)  # no relative motion


def test_discounted_return():
    assert discounted_return([0.0, 0.0, 1.0], 0.9, 0.25, 1.0) == pytest.approx(0.9**0.5)
    assert discounted_return([], 0.9, 0.25, 1.0) == 0.0


def test_step_event_order():
    from policy.crowd.reward import step_event

    assert step_event(True, 0.1, 0.3, 200, 200) == COLLISION  # a collision at the goal, at the limit
    assert step_event(False, 0.3, 0.3, 200, 200) == SUCCESS  # reaching the goal beats the clock
    assert step_event(False, 0.31, 0.3, 200, 200) == TIMEOUT
    assert step_event(False, 0.31, 0.3, 199, 200) == RUNNING
