"""`--nearest K`: the wrapped policy perceives exactly the K humans nearest the robot, in every input."""

import json

import numpy as np
import pytest

from policy.agents.base import Policy
from policy.agents.make import make_policy
from policy.agents.nearest import NearestHumans, nearest_rows
from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.crowd.state import CrowdState, FrameStack, joint_state
from policy.util.errors import UserError


def crowd(n_rows=2, humans=12, seed=0) -> CrowdState:
    rng = np.random.default_rng(seed)
    robot = np.zeros((n_rows, 9))
    robot[:, 0:2] = rng.uniform(-2, 2, (n_rows, 2))
    robot[:, 4], robot[:, 5:7], robot[:, 7] = 0.3, [0.0, 4.0], 1.0
    h = np.zeros((n_rows, humans, 5))
    h[..., 0:4] = rng.uniform(-4, 4, (n_rows, humans, 4))
    h[..., 4] = 0.3
    return CrowdState(robot, h, rng.random((n_rows, humans)) < 0.8)


class Recorder(Policy):
    """Keeps what it was given; acts 0."""

    def act(self, state, obs):
        self.state, self.obs = state, obs
        return np.zeros((len(state.robot), 2))


def test_nearest_rows_are_the_k_closest_in_slot_order():
    state = crowd()
    rows = nearest_rows(state, 5)
    for i in range(2):
        d = np.hypot(*(state.humans[i, :, a] - state.robot[i, a] for a in (0, 1)))
        assert set(rows[i]) == set(np.argsort(d)[:5]) and list(rows[i]) == sorted(rows[i])


def test_every_input_holds_the_same_k_humans():
    """The state's rows, their seen flags and every frame of the stack: one set, the nearest now."""
    state = crowd()
    obs = FrameStack().reset(joint_state(state))
    obs[:, 0] += 1.0  # older frames differ, so a frame taken from the wrong rows shows
    inner = Recorder()
    NearestHumans(inner, 5).act(state, obs)
    rows = nearest_rows(state, 5)
    for i in range(2):
        np.testing.assert_array_equal(inner.state.humans[i], state.humans[i, rows[i]])
        np.testing.assert_array_equal(inner.state.seen[i], state.seen[i, rows[i]])
        np.testing.assert_array_equal(inner.obs[i], obs[i][:, rows[i]])
    assert inner.obs.shape == (2, 3, 5, 13)


def test_a_crowd_no_larger_than_k_passes_unchanged():
    state, inner = crowd(humans=5), Recorder()
    obs = FrameStack().reset(joint_state(state))
    NearestHumans(inner, 5).act(state, obs)
    assert inner.state is state and inner.obs is obs


def test_st2orl_reads_its_nearest_first_rows_as_among_them_all():
    """The shipped ST2-ORL sorts its rows by distance: shown the 6 nearest of 12, its input is the
    first 6 rows of its input among all 12."""
    cfg = CrowdConfig(scenario="simple", human_num=12)
    full, near = make_policy("st2orl", cfg), make_policy("st2orl", cfg, nearest=6)
    state = crowd()
    frames = FrameStack()
    frames.reset(joint_state(CrowdState(state.robot, state.humans)))
    obs = frames.push(joint_state(CrowdState(state.robot, state.humans + 0.1)))
    rows = nearest_rows(state, 6)
    robot = np.repeat(state.robot[:, None], 3, axis=1)
    x_all = full.inputs(obs, robot).numpy()
    x_near = near.inner.inputs(np.take_along_axis(obs, rows[:, None, :, None], axis=2), robot).numpy()
    np.testing.assert_array_equal(x_near, x_all[:, :, :6])


@pytest.mark.parametrize("name", ["dsrnn"])
def test_a_policy_that_remembers_rows_is_refused(name):
    with pytest.raises(UserError, match="remembers each human's row"):
        make_policy(name, CrowdConfig(scenario="simple", human_num=12), nearest=6)


def test_the_mlp_runs_among_more_humans_when_shown_its_count(tmp_path, capsys):
    out = tmp_path / "m.json"
    argv = ["evaluate", "--policy", "iql", "--humans", "12", "--nearest", "6", "--episodes", "2", "--json", str(out)]
    assert main(argv) == 0
    config = json.loads(out.read_text())["config"]
    assert (config["human_num"], config["nearest"], config["trained_humans"]) == (12, 6, 6)
    assert "--nearest 6 shows it" not in capsys.readouterr().err  # the hint only when it is not given


def test_orca_sees_only_the_nearest():
    """ORCA shown the 6 nearest of 12 acts as ORCA among those 6 alone."""
    cfg = CrowdConfig(scenario="simple", human_num=12)
    state = crowd()._replace(seen=None)
    rows = nearest_rows(state, 6)
    six = CrowdState(state.robot, np.take_along_axis(state.humans, rows[..., None], axis=1))
    a = make_policy("orca", cfg, nearest=6).act(state, None)
    np.testing.assert_array_equal(a, make_policy("orca", cfg.replace(human_num=6)).act(six, None))
    assert not np.array_equal(a, make_policy("orca", cfg).act(state, None))  # the far six did count before


def test_deploy_shows_the_robot_its_nearest(tmp_path):
    """The wrapper is the policy's, so the PyBullet world (and its forked workers) runs it as the 2D one."""
    out = tmp_path / "d.json"
    argv = ["deploy", "--policy", "st2orl", "--humans", "8", "--nearest", "6", "--episodes", "2", "--workers", "2"]
    assert main([*argv, "--time-limit", "6", "--json", str(out)]) == 0
    config = json.loads(out.read_text())["config"]
    assert (config["human_num"], config["nearest"]) == (8, 6)
