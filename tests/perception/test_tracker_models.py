"""The tracker's motion models (cv, ca, imm) on scripted walkers that change velocity at once."""

import numpy as np
import pytest

from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.world import CrowdWorld
from policy.perception.centres import DetectorConfig, detect
from policy.perception.tracker import Tracker, TrackerConfig, kinematic, make_filter, tracking_errors

DT = 0.25
RADIUS = 0.3
ROBOT = np.zeros(2)
GOAL = np.array([5.0, 0.0])
WARMUP = 12  # steps: confirmation plus velocity convergence
TARGET = (0.05, 0.15)  # m, m/s: the tracker's target RMSE at sigma 0.05 m

# (start, velocity, step of the change, velocity after): lanes 3 m apart, so association is easy and
# the errors are the filter's. Changes like ORCA's: a 90-degree turn, a turn back, a stop-and-go.
WALKERS = [
    ((-6.0, -6.0), (1.0, 0.0), 25, (0.0, -1.0)),
    ((6.0, -3.0), (-1.0, 0.0), 30, (0.0, -0.8)),
    ((-5.0, 0.0), (0.8, 0.0), 20, (0.3, 0.0)),
    ((-6.0, 3.0), (0.5, 0.0), 35, (1.0, 0.0)),
    ((6.0, 6.0), (-1.0, 0.0), 42, (-0.7, 0.7)),
]


def scripted(steps=60, walkers=WALKERS):
    """(steps, N, 4) [px, py, vx, vy]; as in ORCA, the velocity at step k is the one the walker
    moved with from step k-1 to k, constant within the step."""
    out = np.zeros((steps, len(walkers), 4))
    for i, (p0, v0, k0, v1) in enumerate(walkers):
        vel = np.array([v1 if k >= k0 else v0 for k in range(steps)], dtype=float)
        out[:, i, 2:] = vel
        out[:, i, :2] = np.asarray(p0) + np.cumsum(np.vstack([np.zeros(2), vel[1:] * DT]), axis=0)
    return out


def run(cfg, truth, seed):
    """Tracker outputs and live masks over `truth`, detections at sigma 0.05 m."""
    rng = np.random.default_rng(seed)
    trk = Tracker(truth.shape[1], RADIUS, cfg)
    outs, live = [], []
    for state in truth:
        outs.append(trk.update(detect(state[:, :2], ROBOT, DetectorConfig(), rng), ROBOT, GOAL))
        live.append(trk.live)
    return np.array(outs), np.array(live)


def pooled_rmse(cfg, truth, seeds, start=WARMUP):
    pos, vel = [], []
    for seed in seeds:
        outs, live = run(cfg, truth, seed)
        for k in range(start, len(truth)):
            p, v = tracking_errors(outs[k], truth[k], live[k])
            assert len(p) == truth.shape[1], f"lost a walker at step {k}"
            pos.append(p)
            vel.append(v)
    pos, vel = np.concatenate(pos), np.concatenate(vel)
    assert not np.isnan(pos).any(), "false tracks"
    return np.sqrt(np.mean(pos**2)), np.sqrt(np.mean(vel**2))


def test_scripted_crowd_really_turns_and_keeps_lanes():
    tr = scripted()
    jumps = np.linalg.norm(np.diff(tr[:, :, 2:], axis=0), axis=2)
    assert (jumps > 0.4).sum(axis=0).tolist() == [1] * len(WALKERS)  # one abrupt change each
    assert np.allclose(np.diff(tr[:, :, :2], axis=0), tr[1:, :, 2:] * DT)  # moved with its velocity
    d = np.linalg.norm(tr[:, :, None, :2] - tr[:, None, :, :2], axis=3)
    d[:, np.arange(len(WALKERS)), np.arange(len(WALKERS))] = np.inf
    assert d.min() > 1.0


# Measured (python tests' helpers, steps 12-59, all 5 walkers; each seed alone / seeds 0-4 pooled):
#   imm, TrackerConfig(model="imm"):      pos 0.048-0.055 m, vel 0.091-0.134 m/s / 0.052 m, 0.117 m/s
#   cv q=1, DeployConfig's before imm:    pos 0.059-0.076 m, vel 0.262-0.313 m/s / 0.067 m, 0.297 m/s
# Position: even straight walkers tracked by the matched CV filter give 0.042-0.051 m per seed
# (test_tracker.py), so 0.05 m is the noise floor of sigma = 0.05 m detections, not a filter's bound.
SEEDS = range(5)


def test_imm_meets_velocity_target_on_scripted_crowd():
    pos, vel = pooled_rmse(TrackerConfig(model="imm"), scripted(), SEEDS)
    assert vel < TARGET[1]
    assert pos < 0.055


def test_constant_velocity_filter_misses_target_on_scripted_crowd():
    # The bounds above must be able to fail: the old deploy filter lags every change.
    pos, vel = pooled_rmse(TrackerConfig(process_noise=1.0), scripted(), SEEDS)
    assert vel > 1.5 * TARGET[1] and pos > 0.06


@pytest.mark.parametrize("model", ["imm", "ca"])
def test_model_agrees_with_cv_on_constant_velocity_walkers(model):
    # Straight walkers at constant speed, no change: every model must track them as the CV filter
    # matched to them does (q = 0.01), and its estimates must stay close to that filter's.
    # Measured, seeds 0-4 pooled: matched cv 0.046 m / 0.059 m/s, imm 0.050 / 0.087, ca 0.050 / 0.079;
    # largest gap to cv on seed 0: imm 0.026 m / 0.13 m/s, ca 0.017 m / 0.05 m/s.
    walkers = [(p0, v0, 10**6, v0) for p0, v0, _, _ in WALKERS]
    truth = scripted(walkers=walkers)
    cfg = TrackerConfig(model=model, process_noise=0.01)  # ca: white jerk; imm: its defaults
    matched = TrackerConfig(process_noise=0.01)
    pos, vel = pooled_rmse(cfg, truth, SEEDS)
    pos_cv, vel_cv = pooled_rmse(matched, truth, SEEDS)
    assert pos < 1.15 * pos_cv and vel < 0.10
    a, _ = run(cfg, truth, 0)
    b, _ = run(matched, truth, 0)
    assert np.abs(a[WARMUP:, :, :2] - b[WARMUP:, :, :2]).max() < 0.05
    assert np.linalg.norm(a[WARMUP:, :, 2:4] - b[WARMUP:, :, 2:4], axis=2).max() < 0.25


def test_imm_beats_cv_on_orca_crowd():
    # Two validation cases of the 2D world's ORCA crowd, detections as the harness draws them.
    cfg = CrowdConfig(scenario="complex")
    errs = {}
    for name, tcfg in (("cv", TrackerConfig(process_noise=1.0)), ("imm", TrackerConfig(model="imm"))):
        sq = np.zeros(2)
        n = 0
        for i in range(2):
            seed = case_seed("val", i)
            world = CrowdWorld(cfg)
            world.reset(seed)
            rng = np.random.default_rng([seed, 1])
            trk = Tracker(cfg.human_num, cfg.radius, tcfg)
            for _ in range(40):
                truth = world.crowd.observable()[:, :4]
                est = trk.update(detect(truth[:, :2], ROBOT, DetectorConfig(), rng), ROBOT, GOAL)
                p, v = tracking_errors(est, truth, trk.live)
                sq += [np.nansum(p**2), np.nansum(v**2)]
                n += int((~np.isnan(p)).sum())
                world.crowd.step(world.robot_pos, world.robot_vel)
        errs[name] = np.sqrt(sq / n)
    assert errs["imm"][1] < 0.8 * errs["cv"][1] and errs["imm"][0] < errs["cv"][0]


def test_imm_coasts_through_misses():
    truth = scripted(walkers=[(p0, v0, 10**6, v0) for p0, v0, _, _ in WALKERS])
    rng = np.random.default_rng(3)
    trk = Tracker(len(WALKERS), RADIUS, TrackerConfig(model="imm", max_coast=8))
    ids, sq, n, missed = None, np.zeros(2), 0, 0
    for k, state in enumerate(truth):
        z = detect(state[:, :2], ROBOT, DetectorConfig(miss_prob=0.3), rng)
        out = trk.update(z, ROBOT, GOAL)
        if k == WARMUP:
            ids = trk.track_ids
        if k >= WARMUP:
            assert trk.live.all() and (trk.track_ids == ids).all()
            p, v = tracking_errors(out, state, trk.live)
            sq += [np.sum(p**2), np.sum(v**2)]
            n += len(p)
            missed += len(WALKERS) - len(z)
    pos, vel = np.sqrt(sq / n)
    assert missed > 40 and pos < 0.12 and vel < 0.35  # the CV filter's bounds in test_tracker.py


def test_kinematic_matrices():
    dt, q = 0.25, 2.0
    F, Q = kinematic(1, dt, q)
    i2 = np.eye(2)
    np.testing.assert_allclose(F, np.block([[i2, dt * i2], [0 * i2, i2]]))
    np.testing.assert_allclose(Q, q * np.block([[dt**3 / 3 * i2, dt**2 / 2 * i2], [dt**2 / 2 * i2, dt * i2]]))
    F, Q = kinematic(1, dt, q, "jump")  # the velocity jumps at the start: the position moves dt with it
    np.testing.assert_allclose(Q, q * np.block([[dt**2 * i2, dt * i2], [dt * i2, i2]]))
    F, Q = kinematic(2, dt, q)
    assert F.shape == Q.shape == (6, 6)
    np.testing.assert_allclose(F[0, 4], dt**2 / 2)
    np.testing.assert_allclose(Q[4, 4], q * dt)
    np.testing.assert_allclose(Q[0, 0], q * dt**5 / 20)
    with pytest.raises(ValueError, match="noise"):
        kinematic(1, dt, q, "pink")


@pytest.mark.parametrize("model,dim", [("cv", 4), ("ca", 6), ("imm", 4)])
def test_filters_start_at_rest_on_the_detection(model, dim):
    f = make_filter(TrackerConfig(model=model))
    f.start(np.array([1.0, 2.0]))
    np.testing.assert_allclose(f.x[:, 0], [1.0, 2.0] + [0.0] * (dim - 2))
    assert f.P.shape == (dim, dim)
    assert all(P.shape == (dim, dim) for _, P in f.modes)


@pytest.mark.parametrize(
    "field,value",
    [
        ("model", "kf"),
        ("model", None),
        ("imm_jump_sigma", (0.5, 0.1)),
        ("imm_jump_sigma", (0.0, 0.5)),
        ("imm_jump_sigma", (0.03,)),
        ("imm_jump_sigma", [0.03, 0.5]),
        ("imm_jump_sigma", (0.03, float("inf"))),
        ("imm_manoeuvre_prob", 0.0),
        ("imm_manoeuvre_prob", 1.0),
        ("imm_manoeuvre_prob", True),
    ],
)
def test_bad_model_config_one_line_error(field, value):
    with pytest.raises(ValueError, match=field) as err:
        TrackerConfig(**{field: value})
    assert "\n" not in str(err.value)
