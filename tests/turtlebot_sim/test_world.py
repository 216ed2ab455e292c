"""The PyBullet deployment world: timing, crowd replay, determinism, perception, contacts."""

import math

import numpy as np
import pytest
import yourdfpy

from policy.agents.base import Policy
from policy.agents.lookahead import ValuePolicy
from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.crowd import Crowd
from policy.crowd.reward import COLLISION, swept_surface_distance
from policy.crowd.world import CrowdWorld
from policy.nets.value import VALUE_NETS
from policy.runner.rollout import batch_states
from policy.util.errors import UserError
from turtlebot_sim import bodies
from turtlebot_sim.episode import run_episode
from turtlebot_sim.kinematic import UnicycleWorld
from turtlebot_sim.world import ROBOT_REACH, BulletWorld, DeployConfig, control_timing, swept_distance

SHORT = CrowdConfig(scenario="simple", time_limit=2.0)  # 8 model steps


@pytest.fixture(scope="module")
def orca():
    return make_policy("orca", SHORT)


# --- timing (pure) ------------------------------------------------------------------------------


def test_similarity_timing_is_whole_physics_steps():
    n, k = control_timing(0.25, 1.0, 0.26, "similarity", 240)
    assert n == 231  # 0.25 / 0.26 s = 230.8 steps, rounded up
    assert k == pytest.approx(0.25 * 240 / 231) and k <= 0.26
    assert n / 240 * k == pytest.approx(0.25, abs=1e-15)  # a model step's displacement is replayed exactly


def test_real_timing_is_dt():
    assert control_timing(0.25, 1.0, 0.26, "real", 240) == (60, 1.0)


def test_explicit_control_steps():
    assert control_timing(0.25, 1.0, 0.26, "similarity", 240, control_steps=300) == (300, 0.2)
    with pytest.raises(ValueError, match="control_steps"):
        control_timing(0.25, 1.0, 0.26, "similarity", 240, control_steps=200)  # k = 0.3 > 0.26
    with pytest.raises(ValueError, match="control_steps"):
        control_timing(0.25, 1.0, 0.26, "real", 240, control_steps=61)


def test_real_mode_needs_whole_steps():
    with pytest.raises(ValueError, match="CrowdConfig.dt"):
        control_timing(0.2501, 1.0, 0.26, "real", 240)
    with pytest.raises(ValueError, match="CrowdConfig.dt"):
        BulletWorld(CrowdConfig(dt=0.2501), DeployConfig(speed_mode="real"))


@pytest.mark.parametrize(
    "field,value",
    [
        ("speed_mode", "fast"),
        ("physics_hz", 0),
        ("adapter_steps", 0),
        ("control_steps", 2.5),
        ("frames_per_step", 0),
        ("pedestrian_height", -1.0),
        ("camera", "topdown"),
    ],
)
def test_deploy_config_validation_names_field(field, value):
    with pytest.raises(ValueError, match=f"DeployConfig.{field}"):
        DeployConfig(**{field: value})


def test_deploy_config_checks_its_sensor():
    with pytest.raises(ValueError, match="perception: unknown 'lidar'"):
        DeployConfig(perception="lidar")
    with pytest.raises(ValueError, match="warm-up must be None or an int >= 0, got -1"):
        DeployConfig(tracker_warmup=-1)


def test_world_rejects_bad_control_steps_and_urdf(tmp_path):
    with pytest.raises(ValueError, match="control_steps"):
        BulletWorld(SHORT, DeployConfig(control_steps=100))
    with pytest.raises(bodies.UrdfError, match="not found"):
        BulletWorld(SHORT, DeployConfig(urdf_path=str(tmp_path / "nope.urdf")))


def test_robot_reach_covers_the_waffle():
    """The contact gate assumes every collision shape lies within ROBOT_REACH of base_footprint."""
    urdf = yourdfpy.URDF.load(str(bodies.WAFFLE_URDF), build_scene_graph=True, load_meshes=False)
    far = 0.0
    for name, link in urdf.link_map.items():
        to_link = urdf.get_transform(name, "base_footprint")
        for col in link.collisions:
            g, origin = col.geometry, to_link @ (col.origin if col.origin is not None else np.eye(4))
            if g.box is not None:
                half = np.array(g.box.size) / 2
                pts = np.array([[sx, sy, sz, 1] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * np.append(
                    half, 1
                )
                pts[:, 3] = 1
                xy = (origin @ pts.T)[:2].T
                far = max(far, np.hypot(*xy.T).max())
            else:
                r = g.cylinder.radius if g.cylinder is not None else g.sphere.radius
                far = max(far, math.hypot(*origin[:2, 3]) + r)
    assert 0.2 < far < ROBOT_REACH


# --- analytic distances (pure) ------------------------------------------------------------------


def test_swept_distance_single_segment_is_the_2d_formula():
    start, disp, radii = [(1.0, 2.0), (-1.5, 0.5)], [(0.1, -0.3), (0.2, 0.0)], [0.6, 0.6]
    samples = [(0.0, 0.0, 0.0), (1.0, 0.05, 0.2)]
    rel_pos = [(sx, sy) for sx, sy in start]
    rel_disp = [(dx - 0.05, dy - 0.2) for dx, dy in disp]
    assert swept_distance(start, disp, samples, radii) == pytest.approx(
        min(swept_surface_distance(rel_pos, rel_disp, 1.0, radii))
    )
    # Splitting a straight robot path into pieces changes nothing.
    split = [(0.0, 0.0, 0.0), (0.5, 0.025, 0.1), (1.0, 0.05, 0.2)]
    assert swept_distance(start, disp, split, radii) == pytest.approx(swept_distance(start, disp, samples, radii))


def test_score_step_follows_contact():
    from policy.crowd.world import score_step

    cfg = CrowdConfig()
    hit = score_step(cfg, 0.05, 3.0, 2.9, 1, contact=True)  # contact is a collision whatever the discs say
    assert (hit.event, hit.reward, hit.reward_crowdnav) == ("collision", -0.25, -0.25)
    overlap = score_step(cfg, -0.1, 3.0, 2.9, 1, contact=False)  # overlap without contact: deepest discomfort
    assert overlap.event == "running" and overlap.reward == pytest.approx(-0.2)
    assert score_step(cfg, -0.1, 3.0, 2.9, 1).event == "collision"  # 2D: the discs are the bodies
    clear = score_step(cfg, 0.4, 3.0, 2.9, 1, contact=False)
    assert clear.event == "running" and clear.reward == pytest.approx(0.1)


# --- the world ----------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["similarity", "real"])
def test_pedestrians_replay_the_2d_crowd(orca, mode):
    """Case i's crowd in PyBullet is case i's crowd in 2D, at every control step, within 2 mm."""
    cfg = SHORT.replace(time_limit=3.0)
    seed = case_seed("test", 3)
    crowd = Crowd(cfg)
    with BulletWorld(cfg, DeployConfig(speed_mode=mode)) as world:
        state = world.reset(seed)
        crowd.reset(np.random.default_rng(seed), world.robot_pos, world.robot_goal)
        assert np.allclose(world.true_humans()[:, :2], crowd.pos, atol=1e-6)
        for _ in range(cfg.max_steps):
            robot_pos, robot_vel = world.robot_pos, world.robot_vel
            res = world.step(orca.act(batch_states([state]), None)[0])
            crowd.step(robot_pos, robot_vel)
            truth = world.true_humans()
            assert np.abs(truth[:, :2] - np.asarray(crowd.pos)).max() < 2e-3
            assert np.abs(truth[:, 2:] - np.asarray(crowd.vel)).max() < 1e-3  # model units in both modes
            if res.done:
                break
            state = world.state()
        assert world.real_time == pytest.approx(world.steps * cfg.dt / world.k)


def _trajectory(world, policy, case=0):
    ep, _ = run_episode(world, policy, case)
    return np.array(ep.robot_xy), np.array(ep.d_min), ep.event


@pytest.mark.parametrize("perception", ["truth", "tracker"])
def test_seeded_episode_is_bitwise_deterministic(orca, perception):
    deploy = DeployConfig(perception=perception)
    with BulletWorld(SHORT, deploy) as a:
        first = _trajectory(a, orca)
        again = _trajectory(a, orca)  # same world, after resetSimulation
    with BulletWorld(SHORT, deploy) as b:
        fresh = _trajectory(b, orca)
    for other in (again, fresh):
        assert np.array_equal(first[0], other[0]) and np.array_equal(first[1], other[1])
        assert first[2] == other[2]
    assert len(first[0]) > 2 and np.ptp(first[0][:, 1]) > 0.5  # the robot really drove


def test_truth_and_tracker_perception(orca):
    with BulletWorld(SHORT, DeployConfig(perception="truth")) as world:
        s0 = world.reset(case_seed("test", 0))
        assert s0.humans.shape == (SHORT.human_num, 5) and s0.robot.shape == (9,)
        assert np.array_equal(s0.humans[:, :4], world.true_humans())
    with BulletWorld(SHORT, DeployConfig(perception="tracker")) as world:
        state = world.reset(case_seed("test", 0))
        assert state.humans.shape == (SHORT.human_num, 5)
        assert world.sensor.tracker.live.all()  # the warm-up confirmed every track before t = 0
        for _ in range(4):
            world.step(orca.act(batch_states([state]), None)[0])
            state = world.state()
        assert world.sensor.tracker.live.all()
        truth = world.true_humans()
        assert not np.array_equal(state.humans[:, :2], truth[:, :2])  # noisy, and slots unordered
        nearest = np.linalg.norm(state.humans[:, None, :2] - truth[None, :, :2], axis=2).min(axis=1)
        assert nearest.max() < 0.25
        assert world.sensor.track_sq[2] > 0
    # Without the warm-up a track needs `confirm` hits: placeholders first, behind the robot.
    with BulletWorld(SHORT, DeployConfig(perception="tracker", tracker_warmup=0)) as world:
        state = world.reset(case_seed("test", 0))
        assert not world.sensor.tracker.live.any()
        assert np.all(state.humans[:, 1] < world.robot_pos[1] - 9.0)


class Chaser(Policy):
    """Drives at v_pref straight at the nearest human: the invisible robot runs into someone."""

    name, uses_obs = "chaser", False

    def act(self, state, obs):
        d = state.humans[:, :, :2] - state.robot[:, None, :2]
        near = d[np.arange(len(d)), np.argmin(np.hypot(d[..., 0], d[..., 1]), axis=1)]
        return near / np.hypot(near[:, 0], near[:, 1])[:, None]


def test_contact_ends_episode_with_collision():
    cfg = CrowdConfig(scenario="simple", time_limit=8.0)
    with BulletWorld(cfg) as world:
        ep, _ = run_episode(world, Chaser(), 0)
        assert ep.event == COLLISION and world.contact
        assert ep.d_min[-1] <= 0  # the model disc (0.3 m) holds the Waffle: contact implies overlap
        assert ep.rewards[-1] == -0.25
        # The contact gate misses nothing: querying every pedestrian at every step agrees.
        world._reach = [1e9] * cfg.human_num
        ungated, _ = run_episode(world, Chaser(), 0)
        assert ungated.steps == ep.steps and ungated.robot_xy == ep.robot_xy


def test_every_world_takes_the_one_step():
    """The 2D world, the unicycle rungs and PyBullet differ only in the robot's body."""
    assert UnicycleWorld.step is CrowdWorld.step and BulletWorld.step is CrowdWorld.step
    assert BulletWorld.reset is not CrowdWorld.reset  # its own physics set-up, then CrowdWorld.reset


def test_a_deployed_robot_cannot_query_the_crowd():
    policy = ValuePolicy(VALUE_NETS["cadrl"](), CrowdConfig(), "query_env")
    with BulletWorld(CrowdConfig()) as world, pytest.raises(UserError, match="lookahead cv"):
        policy.attach([world])
