"""The LDS-01's 2D twin (policy.perception.laser): exact ranges, occlusion, the spec's cuts and noise, the gait."""

import math

import numpy as np
import pytest

from policy.perception.laser import (
    FAR_SIGMA_FRACTION,
    NEAR_SIGMA,
    Gait,
    LaserConfig,
    LegConfig,
    beam_angles,
    cast,
    cast_dense,
    circles,
    measure,
    scan_pose,
)
from policy.util.errors import UserError

DEG = math.pi / 180.0
EXACT = LaserConfig(noise=False)


def _one(origin, yaw, centres, radii, beams=360):
    return cast(np.asarray(origin, float), yaw, np.asarray(centres, float), np.asarray(radii, float), beams)


# --- beams and ranges -----------------------------------------------------------------------------


def test_beam_angles_start_ahead_and_turn_counter_clockwise():
    a = beam_angles(360)
    assert a.shape == (360,) and a[0] == 0.0
    assert a[90] == pytest.approx(math.pi / 2) and a[270] == pytest.approx(3 * math.pi / 2)
    assert np.allclose(np.diff(a), 2 * math.pi / 360) and a[-1] < 2 * math.pi
    # Beam 90 looks left (+y of the sensor): a body on the left is seen there, not at beam 270.
    r = _one((0, 0), 0.0, [(0.0, 2.0)], [0.1])
    assert r[90] == pytest.approx(1.9) and np.isinf(r[270])


def test_exact_ranges_on_a_hand_computed_scene():
    centres = [(2.0, 0.0), (0.0, 3.0), (2.0, 2.0)]
    r = _one((0, 0), 0.0, centres, [0.5, 0.5, 0.1])
    assert r[0] == pytest.approx(1.5, abs=1e-12)  # straight at the first circle's centre
    assert r[90] == pytest.approx(2.5, abs=1e-12)
    assert r[45] == pytest.approx(2 * math.sqrt(2) - 0.1, abs=1e-12)
    # Beam 10 meets the first circle off-centre: t = 2 cos 10deg, half chord sqrt(r^2 - (2 sin 10deg)^2).
    t, perp = 2 * math.cos(10 * DEG), 2 * math.sin(10 * DEG)
    assert r[10] == pytest.approx(t - math.sqrt(0.25 - perp**2), abs=1e-12)
    # The first circle's half-width is asin(0.25) = 14.48 deg: beams -14..14 return, 15 does not.
    assert np.isfinite(r[[346, 14]]).all() and np.isinf(r[[345, 15]]).all()
    assert np.isfinite(r).sum() == 29 + 19 + 5  # 2 x floor(asin(r/d)/1deg) + 1 per circle
    assert np.isinf(r[180])  # nothing behind


def test_yaw_and_origin_move_the_scan():
    # Facing +y from (1, 1): the circle at (1, 3) is straight ahead (beam 0), not at beam 90.
    r = _one((1.0, 1.0), math.pi / 2, [(1.0, 3.0)], [0.5])
    assert r[0] == pytest.approx(1.5, abs=1e-12) and np.isinf(r[90])
    turned, ahead = _one((0, 0), 30 * DEG, [(2.0, 0.0)], [0.5]), _one((0, 0), 0.0, [(2.0, 0.0)], [0.5])
    assert np.allclose(turned, np.roll(ahead, -30), rtol=0, atol=1e-12)  # the body at beam 330 now


def test_a_person_behind_another_is_not_seen():
    front, behind = (1.0, 0.0), (2.0, 0.0)
    both = _one((0, 0), 0.0, [front, behind], [0.2, 0.2])
    assert np.array_equal(both, _one((0, 0), 0.0, [front], [0.2]))  # fully in the shadow
    assert both[0] == pytest.approx(0.8)
    # A wider body behind shows only its edges outside the front one's shadow (11.5 deg half-width).
    part = _one((0, 0), 0.0, [front, (2.0, 0.0)], [0.2, 0.6])
    assert part[0] == pytest.approx(0.8) and part[11] < 1.0
    t, perp = 2 * math.cos(14 * DEG), 2 * math.sin(14 * DEG)
    assert part[14] == pytest.approx(t - math.sqrt(0.36 - perp**2), abs=1e-12)


def test_an_origin_inside_a_body_is_blinded():
    r = _one((0, 0), 0.0, [(0.02, 0.0), (2.0, 0.0)], [0.04, 0.3])
    assert np.array_equal(r, np.zeros(360))
    assert np.isinf(measure(r, EXACT, np.random.default_rng(0))).all()  # below range_min: no return


def test_batched_worlds_equal_one_world_at_a_time_and_the_dense_formula():
    rng = np.random.default_rng(3)
    w, c = 7, 12
    origin, yaw = rng.uniform(-1, 1, (w, 2)), rng.uniform(-4, 4, w)
    centres, radii = rng.uniform(-4, 4, (w, c, 2)), rng.uniform(0.03, 0.4, (w, c))
    batched = cast(origin, yaw, centres, radii, 360)
    single = np.stack([cast(origin[i], yaw[i], centres[i], radii[i], 360) for i in range(w)])
    assert np.array_equal(batched, single)
    dense = cast_dense(origin, yaw, centres, radii, 360)
    assert np.array_equal(np.isinf(batched), np.isinf(dense)) and np.isfinite(batched).sum() > 100
    assert np.allclose(batched, dense, rtol=0, atol=1e-9, equal_nan=False)
    # (C,) radii broadcast over the worlds; a (2, 3) batch of worlds keeps its shape.
    shared = cast(origin, yaw, centres, radii[0], 90)
    assert np.allclose(shared, cast_dense(origin, yaw, centres, radii[0], 90), atol=1e-9)
    grid = cast(origin[:6].reshape(2, 3, 2), yaw[:6].reshape(2, 3), centres[:6].reshape(2, 3, c, 2), radii[0], 90)
    assert grid.shape == (2, 3, 90) and np.array_equal(grid.reshape(6, 90), shared[:6])


def test_scan_pose_is_the_lidar_behind_the_axle():
    assert np.allclose(scan_pose(1.0, 2.0, 0.0), (1.0 - 0.064, 2.0, 0.0))
    assert np.allclose(scan_pose(1.0, 2.0, math.pi / 2), (1.0, 2.0 - 0.064, math.pi / 2))


# --- what the LDS reports -------------------------------------------------------------------------


def test_no_return_beyond_range_or_below_012_m():
    ranges = np.array([0.05, 0.1199, 0.12, 0.5, 3.5, 3.5001, 7.0, np.inf])
    got = measure(ranges, EXACT, np.random.default_rng(0))
    assert np.array_equal(got, [np.inf, np.inf, 0.12, 0.5, 3.5, np.inf, np.inf, np.inf])
    ideal = measure(ranges, LaserConfig(noise=False, range_max=None), np.random.default_rng(0))
    assert np.array_equal(ideal, [np.inf, np.inf, 0.12, 0.5, 3.5, 3.5001, 7.0, np.inf])


@pytest.mark.parametrize(
    ("true_range", "sigma"), [(0.3, NEAR_SIGMA), (0.49, NEAR_SIGMA), (2.0, 2.0 * FAR_SIGMA_FRACTION)]
)
def test_noise_has_the_specs_sigma_in_each_band(true_range, sigma):
    got = measure(np.full(40_000, true_range), LaserConfig(), np.random.default_rng(7))
    assert np.isfinite(got).all()
    assert got.mean() == pytest.approx(true_range, abs=4 * sigma / 200)  # 4 standard errors
    assert got.std() == pytest.approx(sigma, rel=0.03)  # the std's standard error is 0.35 %


def test_noise_can_carry_a_return_across_the_range_limits():
    near = measure(np.full(10_000, 0.125), LaserConfig(), np.random.default_rng(1))
    far = measure(np.full(10_000, 3.45), LaserConfig(), np.random.default_rng(1))
    assert 0.2 < np.isinf(near).mean() < 0.4  # P(z < -0.5) = 0.31
    assert 0.25 < np.isinf(far).mean() < 0.4  # P(z > 0.41) = 0.34


def test_the_same_draws_whatever_the_ranges_and_the_config():
    a, b = np.random.default_rng(11), np.random.default_rng(11)
    measure(np.array([[0.5, 1.0, 2.0], [3.0, 0.3, 1.5]]), LaserConfig(), a)
    measure(np.array([[np.inf, 0.0, 9.0], [np.inf, np.inf, 1.5]]), LaserConfig(noise=False, range_max=None), b)
    assert a.random() == b.random()


# --- the legs -------------------------------------------------------------------------------------


def _walk(gait, humans, steps, dt=0.05):
    out = [gait.reset(humans)]
    for _ in range(steps):
        humans = humans.copy()
        humans[..., :2] += humans[..., 2:4] * dt
        out.append(gait.step(humans, dt))
    return np.stack(out), humans


def _row(x, y, vx, vy, radius=0.3):
    return np.array([[x, y, vx, vy, radius]])


def test_legs_stay_inside_the_body_disc_at_any_speed():
    speeds = np.array([0.0, 0.1, 0.5, 0.71, 1.0, 1.4, 2.5])
    humans = np.column_stack([np.zeros(7), np.zeros(7), speeds, np.zeros(7), np.full(7, 0.3)])
    legs, end = _walk(Gait(7), humans, 300, dt=0.01)
    # Centre of each human at each step: the legs' distance + the leg radius never leave the 0.3 m disc.
    centres = np.stack([humans[:, :2] + humans[:, 2:4] * 0.01 * k for k in range(301)])
    reach = np.linalg.norm(legs - centres[:, :, None, :], axis=-1) + LegConfig().radius
    assert reach.max() <= 0.3 + 1e-12
    assert reach[:, 4:].max(axis=0).min() > 0.295  # the clamp holds the faster ones at the rim (sampled)


def test_a_still_human_stands_with_both_legs_side_by_side():
    gait = Gait(1)
    legs = gait.reset(_row(1.0, 2.0, 0.0, 0.0))[0]
    assert np.allclose(legs, [(1.0, 2.06), (1.0, 1.94)])  # heading +x: left leg at +y
    # After walking north-east and stopping, it stands side by side across the kept heading.
    walked, end = _walk(gait, _row(0.0, 0.0, 0.5, 0.5), 37)
    end[:, 2:4] = 0.0
    legs = gait.step(end, 0.25)[0]
    across = legs[0] - legs[1]
    assert np.linalg.norm(across) == pytest.approx(0.12)
    assert np.dot(across, (1.0, 1.0)) == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(legs.mean(axis=0), end[0, :2])


def test_stride_and_cadence_grow_with_speed():
    cfg = LegConfig()
    strides, cycles = [], []
    for v in (0.2, 0.4, 0.6):  # below the clamp (0.71 m/s)
        gait = Gait(1)
        legs, _ = _walk(gait, _row(0.0, 0.0, v, 0.0), 400, dt=0.01)  # 4 s
        gap = legs[1:, 0, 0, 0] - legs[1:, 0, 1, 0]  # left minus right, along the heading
        strides.append(gap.max() - gap.min())  # 2 x step length
        cycles.append(np.sum(np.diff(np.sign(gap)) != 0))  # leg crossings: one per step
    # Sampled every 0.01 s, the turning points are missed by < 1 %.
    assert strides == pytest.approx([2 * cfg.step_length(v) for v in (0.2, 0.4, 0.6)], rel=1e-2)
    assert strides[0] < strides[1] < strides[2]
    assert cycles[0] < cycles[1] < cycles[2]
    assert cycles[2] == pytest.approx(4 * cfg.cadence(0.6) / 60, abs=1)  # steps in 4 s
    assert cfg.step_length(1.0) == pytest.approx(0.6) and cfg.cadence(1.0) == pytest.approx(100.0)


def test_the_stance_foot_stays_on_the_floor_below_the_clamp():
    legs, _ = _walk(Gait(1), _row(0.0, 0.0, 0.5, 0.0), 200, dt=0.01)
    moved = np.linalg.norm(np.diff(legs[:, 0], axis=0), axis=-1)  # (steps, 2 legs) per 0.01 s
    still, swing = moved.min(axis=1), moved.max(axis=1)  # one leg stands while the other swings
    assert np.mean(still < 1e-12) > 0.9  # all but the samples that straddle a heel strike
    assert np.median(swing) == pytest.approx(2 * 0.5 * 0.01, rel=1e-9)  # the swing leg at twice the speed


def test_the_gait_is_deterministic_and_batches_over_worlds():
    rng = np.random.default_rng(5)
    humans = np.concatenate([rng.uniform(-3, 3, (4, 6, 2)), rng.uniform(-1, 1, (4, 6, 2)), np.full((4, 6, 1), 0.3)], -1)
    a, _ = _walk(Gait(6), humans, 30)
    b, _ = _walk(Gait(6), humans, 30)
    assert np.array_equal(a, b)
    one, _ = _walk(Gait(6), humans[2], 30)
    assert np.allclose(a[:, 2], one, atol=1e-12)
    gait = Gait(6)
    gait.reset(humans)
    assert np.array_equal(gait.reset(humans[2]), one[0])  # a new episode may batch other worlds
    with pytest.raises(ValueError, match="differs from reset"):
        gait.step(humans, 0.25)
    gait = Gait(6)
    gait.reset(humans[0])
    assert len(np.unique(gait.phase)) == 6  # humans do not walk in step


def test_circles_are_two_legs_per_human_or_the_disc():
    humans = np.array([[0.0, 0.0, 1.0, 0.0, 0.3], [2.0, 0.0, 0.0, 0.0, 0.25]])
    legs = Gait(2).reset(humans)
    centres, radii = circles(humans, legs, LaserConfig())
    assert centres.shape == (4, 2) and np.array_equal(centres[2:], legs[1]) and np.all(radii == 0.04)
    centres, radii = circles(humans, None, LaserConfig(body="disc"))
    assert np.array_equal(centres, humans[:, :2]) and np.array_equal(radii, [0.3, 0.25])
    with pytest.raises(ValueError, match="needs the legs"):
        circles(humans, None, LaserConfig())


# --- bad configs ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"beams": 7}, "LaserConfig.beams"),
        ({"beams": 3601}, "LaserConfig.beams"),
        ({"beams": 360.0}, "LaserConfig.beams"),
        ({"beams": True}, "LaserConfig.beams"),
        ({"rate_hz": 0.0}, "LaserConfig.rate_hz"),
        ({"rate_hz": math.inf}, "LaserConfig.rate_hz"),
        ({"range_max": 0.1}, "LaserConfig.range_max"),
        ({"range_max": math.nan}, "LaserConfig.range_max"),
        ({"body": "torso"}, "LaserConfig.body"),
        ({"range_min": -0.1}, "range_min"),
        ({"noise": "yes"}, "noise"),
        ({"height": 0.0}, "height"),
    ],
)
def test_bad_laser_configs_are_refused_in_one_line_naming_the_field(kwargs, field):
    """The config names its field; the CLI says a field that has a flag as the flag (tests/cli/test_cli.py)."""
    with pytest.raises(UserError) as err:
        LaserConfig(**kwargs)
    assert field in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(("kwargs", "field"), [({"radius": 0.0}, "radius"), ({"step_width": 0.05}, "step_width")])
def test_bad_leg_configs_are_refused(kwargs, field):
    with pytest.raises(UserError, match=f"LegConfig.{field}"):
        LegConfig(**kwargs)


def test_a_point_behind_a_nearer_return_is_shadowed_and_one_before_it_is_not():
    from policy.perception.laser import cast, shadowed

    pose = (0.0, 0.0, 0.5)  # a turned sensor: bearings are taken in its frame
    ranges = cast(np.array(pose[:2]), pose[2], np.array([[2.0, 0.0]]), np.array([0.1]), 360)  # one leg, 1.9 m
    # behind the leg, before it, aside, just off its line (still on its beam), beside it (another beam)
    points = np.array([[4.0, 0.0], [1.2, 0.0], [0.0, 4.0], [4.0, 0.1], [4.0, 0.4]])
    assert shadowed(pose, ranges, points, 0.3).tolist() == [True, False, False, True, False]
