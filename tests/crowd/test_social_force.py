"""Social-force humans (`--human-model sfm`) and humans who see the robot (`--robot-visible`)."""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from policy.cli.args import scenario_config
from policy.cli.main import build_parser, main
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.social_force import DEFAULTS, HumanSFM, social_force
from policy.crowd.world import CrowdWorld
from policy.util.errors import UserError


def walk_straight(cfg: CrowdConfig, case: int, steps: int = 32):
    """The robot drives straight at its goal at v_pref, through any collision (the world steps on);
    the humans' positions and the robot's closest approach to them."""
    world = CrowdWorld(cfg)
    world.reset(case_seed("test", case))
    path, d_min = [world.crowd.pos], np.inf
    for _ in range(steps):
        res = world.step((0.0, cfg.v_pref))
        path.append(world.crowd.pos)
        d_min = min(d_min, res.d_min)
    return np.asarray(path), d_min


@pytest.mark.parametrize("scenario", ["simple", "complex"])
def test_case_i_starts_identically_under_both_models(scenario):
    orca, sfm = (CrowdWorld(CrowdConfig(scenario=scenario, human_model=m)) for m in ("orca", "sfm"))
    for case in range(20):
        a, b = orca.reset(case_seed("test", case)), sfm.reset(case_seed("test", case))
        assert np.array_equal(a.robot, b.robot) and np.array_equal(a.humans, b.humans)  # bit for bit
        assert orca.crowd.goal == sfm.crowd.goal and orca.crowd.kind == sfm.crowd.kind
    assert not np.array_equal(walk_straight(orca.cfg, 0)[0], walk_straight(sfm.cfg, 0)[0])  # then they differ


@pytest.mark.parametrize("model", ["orca", "sfm"])
def test_a_visible_robot_changes_the_humans_paths(model):
    """A robot that ignores everyone runs into blind humans; humans who see it make room."""
    closest = []
    for case in range(6):
        blind_path, blind_d = walk_straight(CrowdConfig(human_model=model), case)
        seen_path, seen_d = walk_straight(CrowdConfig(human_model=model, robot_visible=True), case)
        assert not np.allclose(blind_path, seen_path)
        closest.append((blind_d, seen_d))
    blind, seen = np.array(closest).T
    assert np.all(blind < 0) and np.all(seen > blind) and np.mean(seen - blind) > 0.2


def test_sfm_humans_reach_and_renew_their_goals():
    world = CrowdWorld(CrowdConfig(human_model="sfm"))
    world.reset(case_seed("test", 0))
    renewals, speeds = np.zeros(world.cfg.human_num, int), []
    for _ in range(80):  # 20 s: a crossing of the 8 m circle takes about 9 s at 1 m/s
        goals = list(world.crowd.goal)
        was_at = np.asarray(world.crowd.pos)
        world.crowd.step((0.0, -30.0), (0.0, 0.0))  # the robot far away and invisible anyway
        renewed = np.array([g != h for g, h in zip(world.crowd.goal, goals)])
        # a renewal only where the human ended the step within its radius of the old goal
        at = np.asarray(world.crowd.pos)
        old = np.asarray(goals)
        assert np.all(np.hypot(*(at - old).T)[renewed] < world.cfg.radius)
        assert np.all(np.hypot(*(at - old).T)[~renewed] >= world.cfg.radius)
        renewals += renewed
        speeds.append(np.hypot(*(at - was_at).T) / world.cfg.dt)
    assert np.all(renewals >= 1)  # every human arrived and walked on: never stopped short of its goal
    speeds = np.asarray(speeds)
    assert speeds.max() <= DEFAULTS.max_speed_multiplier * world.cfg.v_pref + 1e-9
    assert 0.7 < speeds.mean() <= 1.0 + 1e-9  # they walk at about v_pref, slowing only near a goal


def test_sfm_peek_is_the_next_step_and_changes_nothing():
    world = CrowdWorld(CrowdConfig(scenario="complex", human_model="sfm", robot_visible=True))
    world.reset(case_seed("test", 3))
    for _ in range(5):
        world.step((0.3, 0.8))
    before = world.crowd.pos, world.crowd.vel
    peeked = world.peek_humans()
    assert (world.crowd.pos, world.crowd.vel) == before
    world.step((0.3, 0.8))
    # the step renews goals but moves the humans exactly as peeked
    assert np.array_equal(peeked, np.hstack([world.crowd.pos, world.crowd.vel]))


def test_social_force_turns_with_the_scene_and_grows_with_the_radius():
    """The force is the same physics in every direction (PySocialForce's raw theta is not) and it
    acts on the gap between the discs, not between their centres."""
    rng = np.random.default_rng(0)
    pos, vel = rng.uniform(-3, 3, (7, 2)), rng.uniform(-1, 1, (7, 2))
    radii = np.full(7, 0.3)
    for angle in (0.7, 2.0, np.pi):
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        turned = social_force(pos @ rot.T, vel @ rot.T, radii, 7)
        np.testing.assert_allclose(turned, social_force(pos, vel, radii, 7) @ rot.T, atol=1e-9)
    assert np.all(
        np.linalg.norm(social_force(pos, vel, radii, 7), axis=1)
        > np.linalg.norm(social_force(pos, vel, np.zeros(7), 7), axis=1)
    )


def test_a_visible_robot_repels_but_never_moves():
    cfg = CrowdConfig(human_model="sfm")
    blind, seeing = HumanSFM(cfg, [0.3], [1.0]), HumanSFM(cfg, [0.3], [1.0], robot_radius=0.3)
    for model in (blind, seeing):
        model.reset([(0.0, 0.0)], [(0.0, 1.0)])
    robot_pos, robot_vel = (0.0, 1.0), (0.0, -1.0)  # head-on, 1 m ahead
    (p_blind,), (v_blind,) = blind.step([(0.0, 1.0)], robot_pos, robot_vel)
    (p_seen,), (v_seen,) = seeing.step([(0.0, 1.0)], robot_pos, robot_vel)
    assert v_blind == (0.0, 1.0) and v_seen[1] < 0.5  # brakes for the robot
    assert len(seeing.positions()) == 1


def test_old_configs_read_as_orca_and_stay_unchanged():
    old = CrowdConfig().to_dict()
    assert "human_model" not in old  # datasets, checkpoints and run identities written before the field
    assert CrowdConfig.from_dict(old) == CrowdConfig() and CrowdConfig().human_model == "orca"
    sfm = CrowdConfig(human_model="sfm")
    assert CrowdConfig.from_dict(json.loads(sfm.to_json())) == sfm


def test_unknown_model_refused_in_one_line(capsys):
    with pytest.raises(UserError, match="human_model: unknown 'helbing'; choose one of orca, sfm"):
        CrowdConfig(human_model="helbing")
    with pytest.raises(SystemExit) as e:
        main(["evaluate", "--human-model", "helbing"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "--human-model" in err and err.count("\n") == 1


@pytest.mark.parametrize("command", ["evaluate", "render", "deploy", "sim2sim"])
def test_the_flags_reach_the_world_of_every_command(command):
    args = build_parser().parse_args([command, "--human-model", "sfm", "--robot-visible"])
    cfg = scenario_config(args)
    assert cfg.human_model == "sfm" and cfg.robot_visible
    assert CrowdWorld(cfg).crowd.model.robot_visible  # the crowd's agent list holds the robot


def test_collect_records_the_human_model(tmp_path):
    out = tmp_path / "c.h5"
    argv = ["collect", "--out", str(out), "--transitions", "60", "--workers", "1", "--human-model", "sfm"]
    assert main([*argv, "--robot-visible"]) == 0
    from policy.data.dataset import load_dataset

    world = load_dataset(out).env_config
    assert world["human_model"] == "sfm" and world["robot_visible"] is True


PARITY = textwrap.dedent(
    """
    import numpy as np, pysocialforce
    from pysocialforce import forces
    from pysocialforce.utils import stateutils
    from policy.crowd.social_force import social_force
    rng, checked = np.random.default_rng(0), 0
    for _ in range(100):
        n = int(rng.integers(2, 10))
        pos, vel, goal = rng.uniform(-4, 4, (n, 2)), rng.uniform(-1, 1, (n, 2)), rng.uniform(-4, 4, (n, 2))
        sim = pysocialforce.Simulator(np.hstack([pos, vel, goal]))
        e, _ = stateutils.normalize(stateutils.each_diff(pos))
        t, _ = stateutils.normalize(-2.0 * stateutils.each_diff(vel) + e)
        raw_theta = (stateutils.vector_angles(t) - stateutils.vector_angles(e)).reshape(n, n - 1)
        rows = ~np.any(np.abs(raw_theta) > np.pi, axis=1)  # not a row with a pair the library gets wrong
        ref = next(f for f in sim.forces if type(f) is forces.SocialForce).get_force()
        ours = social_force(pos, vel, np.zeros(n), n)
        np.testing.assert_allclose(ours[rows], ref[rows], rtol=1e-9, atol=1e-12)
        checked += rows.sum()
    assert checked > 100, checked
    from policy.crowd.social_force import DEFAULTS as ours
    c = pysocialforce.utils.DefaultConfig()
    social, desired, scene = (c.sub_config(k) for k in ("social_force", "desired_force", "scene"))
    assert (ours.social_factor, ours.lambda_importance, ours.gamma, ours.n, ours.n_prime) == tuple(
        social(k) for k in ("factor", "lambda_importance", "gamma", "n", "n_prime")
    )
    assert (ours.relaxation_time, ours.desired_factor) == (desired("relaxation_time"), desired("factor"))
    assert ours.max_speed_multiplier == scene("max_speed_multiplier")
    """
)


def test_forces_equal_pysocialforce_where_the_models_coincide(tmp_path):
    """Our interaction force is the library's (no radius, no wrapped angle), and so are its parameters."""
    if importlib.util.find_spec("pysocialforce") is None:  # not imported here: it would write ./file.log
        pytest.skip("the sfm extra (pip install 'st2orl[sfm]') holds the reference")
    # Without JIT: numba would compile for ~9 s. In tmp_path: importing the library creates ./file.log.
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONPATH": os.getcwd()}
    proc = subprocess.run([sys.executable, "-c", PARITY], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


def test_pybullet_bodies_follow_the_sfm_crowd():
    """The deployment world's pedestrian bodies replay whichever model moves the crowd."""
    from turtlebot_sim.world import BulletWorld

    with BulletWorld(CrowdConfig(human_model="sfm", robot_visible=True)) as world:
        world.reset(case_seed("test", 0))
        assert type(world.crowd.model) is HumanSFM
        for _ in range(6):
            world.step((0.0, 0.5))
            np.testing.assert_allclose(world.true_humans()[:, :2], world.crowd.pos, atol=1e-9)


def test_the_crowd_steps_with_the_forces_the_parity_test_checks():
    """HumanSFM's batched pair matrices give `social_force` (the function checked against PySocialForce),
    robot included, so the crowd that runs is the library's model."""
    from policy.crowd.social_force import DEFAULTS, HumanSFM

    rng = np.random.default_rng(4)
    cfg = CrowdConfig(scenario="complex", human_model="sfm", robot_visible=True)
    n = cfg.human_num
    pos, vel = rng.uniform(-3, 3, (n, 2)), rng.normal(0, 0.7, (n, 2))
    robot_pos, robot_vel = (0.2, -0.5), (0.1, 0.6)
    sim = HumanSFM(cfg, [0.3] * n, [1.0] * n, robot_radius=0.3)
    sim.reset(pos.tolist(), vel.tolist())
    pref = [(0.0, 0.0)] * n  # no drive: the step is relaxation to rest plus the kick
    _, new_vel = sim.step(pref, robot_pos, robot_vel)
    relax = cfg.dt * DEFAULTS.desired_factor / DEFAULTS.relaxation_time
    every = np.vstack([pos, robot_pos]), np.vstack([vel, robot_vel])
    kick = cfg.dt * social_force(*every, np.full(n + 1, 0.3), n)
    expected = vel * (1 - relax) + kick
    speed = np.linalg.norm(expected, axis=1, keepdims=True)
    cap = DEFAULTS.max_speed_multiplier  # times v_pref, 1 m/s
    expected = np.where(speed > cap, expected * cap / speed, expected)
    np.testing.assert_allclose(np.array(new_vel), expected, atol=1e-12)


def test_a_social_force_crowd_too_large_for_its_matrices_is_refused_in_one_line():
    with pytest.raises(UserError, match="CrowdConfig.human_num: the social-force crowd takes at most 200"):
        CrowdConfig(human_model="sfm", human_num=1000)
    CrowdConfig(human_model="orca", human_num=1000)  # ORCA's crowd has no such matrices
