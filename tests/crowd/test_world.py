import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from policy.agents.orca import OrcaPolicy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.crowd import CIRCLE, SQUARE
from policy.crowd.env import CrowdNavEnv
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import run_episode


def test_check_env_passes():
    check_env(CrowdNavEnv(CrowdConfig()), skip_render_check=True)


def test_observation_shapes_and_info():
    env = CrowdNavEnv(CrowdConfig(scenario="complex"))
    obs, info = env.reset(options={"phase": "test", "case": 0})
    assert obs.shape == (3, 9, 13) and info["episode_seed"] == 1000
    obs2, r, term, trunc, info = env.step(np.array([0.0, 1.0]))
    assert obs2.shape == (3, 9, 13) and np.array_equal(obs2[0], obs[0]) and np.array_equal(obs2[1], obs[0])
    assert info["state"].humans.shape == (9, 5)


def test_same_seed_same_episode_whatever_ran_before():
    cfg = CrowdConfig(scenario="complex")
    world = CrowdWorld(cfg)
    first = run_episode(world, OrcaPolicy(cfg), case=7, record=True)
    run_episode(world, OrcaPolicy(cfg), case=3)
    again = run_episode(CrowdWorld(cfg), OrcaPolicy(cfg), case=7, record=True)
    assert first.robot_xy == again.robot_xy and first.rewards == again.rewards
    assert np.array_equal(np.asarray(first.humans_xy), np.asarray(again.humans_xy))


def test_seed_ranges_are_disjoint():
    assert case_seed("val", 999) < case_seed("test", 0) == 1000
    assert case_seed("test", 999) < case_seed("train", 0) == 2000
    for phase in ("val", "test"):
        with pytest.raises(ValueError, match="case index"):
            case_seed(phase, 1000)


def test_simple_spawn_rule():
    cfg = CrowdConfig()
    world = CrowdWorld(cfg)
    for seed in range(20):
        world.reset(seed)
        pos, goal = np.asarray(world.crowd.pos), np.asarray(world.crowd.goal)
        assert all(k == CIRCLE for k in world.crowd.kind)
        np.testing.assert_allclose(goal, -pos, atol=1e-6)  # antipode (pos is float32)
        assert np.all(np.abs(np.hypot(*pos.T) - 4.0) <= np.sqrt(2) * 0.5 + 1e-6)  # +-v_pref/2 noise
        pts = np.vstack([pos, [[0, -4]]])
        d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
        assert d[np.triu_indices(len(pts), 1)].min() >= 0.8 - 1e-6


def test_complex_mixes_circle_and_square_crossers():
    world = CrowdWorld(CrowdConfig(scenario="complex"))
    kinds = []
    for seed in range(20):
        world.reset(seed)
        kinds += world.crowd.kind
        for p, g, k in zip(world.crowd.pos, world.crowd.goal, world.crowd.kind):
            if k == SQUARE:
                assert abs(p[0]) <= 5 and abs(p[1]) <= 5 and p[0] * g[0] <= 0  # opposite halves
    assert len(world.crowd.kind) == 9 and 0.3 < kinds.count(SQUARE) / len(kinds) < 0.7


def test_humans_never_stop():
    cfg = CrowdConfig(time_limit=200.0)
    world = CrowdWorld(cfg)
    world.reset(5)
    goals0 = list(world.crowd.goal)
    for _ in range(400):  # park the robot out of the way; humans keep crossing
        world.robot_pos = (0.0, -20.0)
        world.step((0.0, 0.0))
    speeds = np.hypot(*np.asarray(world.crowd.vel).T)
    assert world.crowd.goal != goals0 and speeds.mean() > 0.5


def test_events_and_truncation():
    env = CrowdNavEnv(CrowdConfig(time_limit=2.0))
    env.reset(seed=3)
    world = env.world
    for _ in range(8):
        world.robot_pos = (0.0, -30.0)  # far from everyone: the clock runs out
        obs, r, term, trunc, info = env.step((0.0, 0.0))
    assert trunc and not term and info["event"] == "timeout"


def test_robot_visibility_changes_the_crowd():
    a = run_episode(CrowdWorld(CrowdConfig()), OrcaPolicy(CrowdConfig()), 0, record=True)
    b = run_episode(CrowdWorld(CrowdConfig(robot_visible=True)), OrcaPolicy(CrowdConfig()), 0, record=True)
    assert not np.array_equal(np.asarray(a.humans_xy[:10]), np.asarray(b.humans_xy[:10]))


@pytest.mark.parametrize(
    "field, value",
    [
        ("scenario", "crowded"),
        ("radius", 0.0),
        ("radius", -1.0),
        ("dt", 0.0),
        ("human_num", 0),
        ("time_limit", float("nan")),
    ],
)
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        CrowdConfig(**{field: value})


@pytest.mark.parametrize("action", [(np.nan, 0.0), (0.0, np.inf), (1.0,), "ab"])
def test_bad_action_raises(action):
    world = CrowdWorld()
    world.reset(0)
    with pytest.raises(ValueError, match="action"):
        world.step(action)


def test_action_norm_is_clipped():
    world = CrowdWorld()
    world.reset(0)
    world.step((3.0, 4.0))
    assert np.hypot(*world.robot_vel) == pytest.approx(1.0)


def test_a_crowd_denser_than_the_papers_spawns_without_overlaps():
    """18 humans on simple's 4 m circle leave the spawn rule's 0.8 m clearance out of reach in some
    cases; the clearest draw keeps the bodies (0.3 m discs) apart all the same."""
    cfg = CrowdConfig(scenario="simple", human_num=18)
    world = CrowdWorld(cfg)
    for i in range(40):
        p = world.reset(case_seed("test", i)).humans[:, :2]
        gaps = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p)) * 9
        assert gaps.min() > 2 * cfg.radius


@pytest.mark.parametrize("scenario, n", [("simple", 18), ("complex", 18), ("complex", 60)])
def test_the_array_clearance_spawns_what_the_loop_does(scenario, n, monkeypatch):
    """Past _NUMPY_FROM points the spawn's clearance is one numpy op a draw: the same draws and the same
    IEEE sums, so a crowd of any size spawns bit for bit as the plain loop spawns it."""
    import policy.crowd.crowd as crowd

    def spawns(threshold):
        monkeypatch.setattr(crowd, "_NUMPY_FROM", threshold)
        w = CrowdWorld(CrowdConfig(scenario=scenario, human_num=n))
        out = []
        for seed in range(4):
            w.reset(seed)
            out.append((w.crowd.pos, w.crowd.goal))
        return out

    assert spawns(0) == spawns(10**9)


def test_a_stop_is_taken_between_the_spawns_of_a_dense_crowd():
    asked = []
    with pytest.raises(KeyboardInterrupt, match="stopped"):
        CrowdWorld(CrowdConfig(scenario="complex", human_num=50)).reset(
            0, stop=lambda: asked.append(1) or len(asked) > 3
        )
    assert len(asked) == 4  # the fourth human was not drawn
