import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from policy.perception.centres import DetectorConfig, detect
from policy.perception.tracker import Tracker, TrackerConfig, tracking_errors

DT = 0.25
RADIUS = 0.3
ROBOT = np.zeros(2)
GOAL = np.array([5.0, 0.0])
WARMUP = 12  # steps (3 s): confirmation plus velocity convergence

# Five pedestrians at ~1 m/s whose paths cross; closest approaches 0.2-0.7 m.
START = np.array([[-5.0, 0.0], [0.0, -5.5], [5.0, 0.5], [7.2, -1.6], [2.0, -4.0]])
VEL = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [-0.8, 0.6], [0.0, 1.0]])


def truth(steps=60):
    """(steps, N, 4) rows [px, py, vx, vy] for constant-velocity pedestrians."""
    t = np.arange(steps)[:, None, None] * DT
    pos = START[None] + t * VEL[None]
    return np.concatenate([pos, np.broadcast_to(VEL, pos.shape)], axis=2)


def run(tracker_cfg=TrackerConfig(), det_cfg=DetectorConfig(), seed=0, steps=60, num_slots=5):
    """Track the crossing scenario; returns per-step outputs, ids, live masks, detections."""
    rng = np.random.default_rng(seed)
    trk = Tracker(num_slots, RADIUS, tracker_cfg)
    outs, ids, live, dets = [], [], [], []
    for state in truth(steps):
        z = detect(state[:, :2], ROBOT, det_cfg, rng)
        outs.append(trk.update(z, ROBOT, GOAL))
        ids.append(trk.track_ids)
        live.append(trk.live)
        dets.append(z)
    return np.array(outs), np.array(ids), np.array(live), dets


def rmse(outs, live, start=WARMUP):
    pos, vel = [], []
    for k, state in enumerate(truth(len(outs))):
        if k >= start:
            p, v = tracking_errors(outs[k], state, live[k])
            pos.append(p)
            vel.append(v)
    pos, vel = np.concatenate(pos), np.concatenate(vel)
    assert not np.isnan(pos).any(), "false tracks"
    return np.sqrt(np.mean(pos**2)), np.sqrt(np.mean(vel**2))


def slot_to_pedestrian(out, state):
    rows, cols = linear_sum_assignment(np.linalg.norm(out[:, None, :2] - state[None, :, :2], axis=2))
    return dict(zip(rows, cols))


def test_scenario_really_crosses():
    pos = truth()[:, :, :2]
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=3)
    d[:, np.arange(5), np.arange(5)] = np.inf
    assert 0.15 < d.min() < 0.4


# Measured over 30 noise seeds, steps 12-59 (raw detections: sqrt(2)*0.05 =
# 0.071 m; differencing them: 0.4 m/s):
#   process_noise=0.01, matched to the CV truth: pos 0.042-0.051 m, vel 0.055-0.064 m/s
#   default (0.1, leaves room for manoeuvres):    pos 0.052-0.061 m, vel 0.122-0.145 m/s
#   unsmoothed (1e4, trusts every detection):     pos ~0.064 m,      vel ~0.52 m/s
MATCHED = (TrackerConfig(process_noise=0.01), 0.055, 0.09)
DEFAULT = (TrackerConfig(), 0.066, 0.17)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("cfg,pos_bound,vel_bound", [MATCHED, DEFAULT], ids=["matched", "default"])
def test_rmse_after_warmup(cfg, pos_bound, vel_bound, seed):
    outs, ids, live, _ = run(cfg, seed=seed)
    assert live[WARMUP:].all()
    pos, vel = rmse(outs, live)
    assert pos < pos_bound
    assert vel < vel_bound


def test_rmse_bounds_reject_unsmoothed_filter():
    # A filter that trusts every detection (huge process noise) must fail the bounds.
    outs, _, live, _ = run(TrackerConfig(process_noise=1e4))
    pos, vel = rmse(outs, live)
    assert pos > MATCHED[1] and vel > 2 * DEFAULT[2]


def test_slots_stable_under_crossing():
    steps = 60
    outs, ids, live, _ = run(steps=steps)
    states = truth(steps)
    first = ids[3]  # confirm=3 -> every track is confirmed after 3 hits
    assert live[3:].all() and len(set(first)) == 5
    assert (ids[3:] == first).all()
    ref = slot_to_pedestrian(outs[3], states[3])
    for k in range(3, steps):
        assert slot_to_pedestrian(outs[k], states[k]) == ref, f"slot swap at step {k}"


def test_misses_coast_and_keep_slot_ids():
    cfg = TrackerConfig(max_coast=8)
    outs, ids, live, dets = run(cfg, DetectorConfig(miss_prob=0.3), seed=3, steps=60)
    start = 20
    assert live[start:].all()
    assert (ids[start:] == ids[start]).all()
    assert min(len(z) for z in dets[start:]) <= 3  # tracks really coasted
    states = truth(60)
    ref = slot_to_pedestrian(outs[start], states[start])
    for k in range(start, 60):
        assert slot_to_pedestrian(outs[k], states[k]) == ref
    pos, vel = rmse(outs, live, start)
    assert pos < 0.12 and vel < 0.35  # looser: coasting through misses


@pytest.mark.parametrize("hidden_for, kept", [(6, True), (12, False)])
def test_a_hidden_track_coasts_its_occluded_budget_then_its_misses(hidden_for, kept):
    """Occluded for 6 periods: 4 hidden ones plus 2 misses (within max_coast 4) keep it; for 12 it is lost.
    The same walker unoccluded but undetected is lost after max_coast misses either way."""
    walker = lambda t: np.array([[1.0 + 0.25 * t, 2.0]])  # noqa: E731
    for hidden, survives in ((lambda xy: np.ones(len(xy), bool), kept), (None, False)):
        trk = Tracker(1, RADIUS, TrackerConfig(max_coast=4, occluded_coast=4))
        for t in range(5):
            trk.update(walker(t), ROBOT, GOAL, hidden)
        assert trk.live[0]
        first = trk.track_ids[0]
        for _ in range(hidden_for):
            trk.update(np.empty((0, 2)), ROBOT, GOAL, hidden)
        trk.update(walker(5 + hidden_for), ROBOT, GOAL, hidden)
        assert (trk.live[0] and trk.track_ids[0] == first) == survives, (hidden is None, hidden_for)


def test_a_track_that_was_not_hidden_is_missed_as_before():
    """occluded_coast changes nothing where the hidden test says seen (or is not given): same rows, bit for bit."""
    a, b = Tracker(5, RADIUS, TrackerConfig()), Tracker(5, RADIUS, TrackerConfig(occluded_coast=8))
    rng = np.random.default_rng(0)
    for z in truth(40):
        dets = detect(z[:, :2], ROBOT, DetectorConfig(miss_prob=0.3), rng)
        np.testing.assert_array_equal(
            a.update(dets, ROBOT, GOAL), b.update(dets, ROBOT, GOAL, lambda xy: np.zeros(len(xy), bool))
        )


def test_placeholder_rule():
    trk = Tracker(3, RADIUS, TrackerConfig(placeholder_distance=10.0))
    out = trk.update(np.empty((0, 2)), np.array([1.0, 2.0]), np.array([4.0, 6.0]))
    # goal is at (+3, +4)/5 from the robot -> placeholder 10 m the other way
    np.testing.assert_allclose(out, np.tile([-5.0, -6.0, 0.0, 0.0, RADIUS], (3, 1)))
    assert not trk.live.any()
    out = trk.update(np.empty((0, 2)), np.array([1.0, 2.0]), np.array([1.0, 2.0]))
    np.testing.assert_allclose(out[:, :2], np.tile([-9.0, 2.0], (3, 1)))  # at goal: -x


def test_tentative_track_is_placeholder_until_confirmed():
    trk = Tracker(2, RADIUS, TrackerConfig(confirm=3))
    z = np.array([[1.0, 1.0]])
    for hit in range(1, 4):
        out = trk.update(z, ROBOT, GOAL)
        assert trk.track_ids[0] == 0
        assert trk.live[0] == (hit >= 3)
    np.testing.assert_allclose(out[0, :2], z[0], atol=1e-6)
    np.testing.assert_allclose(out[1, :2], [-10.0, 0.0])


def test_leaving_range_is_deleted_then_placeholder():
    cfg = TrackerConfig(max_coast=4)
    det_cfg = DetectorConfig(max_range=3.5)
    trk = Tracker(3, RADIUS, cfg)
    rng = np.random.default_rng(0)
    robot, goal = np.array([0.5, 0.5]), np.array([0.5, 5.5])
    walker = np.array([1.5, 0.5])  # walks away along +x at 1 m/s
    still = np.array([0.5, 2.0])  # stays in range
    last_seen = slot = None
    for k in range(40):
        pos = np.array([walker + [k * DT, 0.0], still])
        out = trk.update(detect(pos, robot, det_cfg, rng), robot, goal)
        if k == 5:
            slot = int(np.argmin(np.linalg.norm(out[:, :2] - pos[0], axis=1)))
            walker_id = trk.track_ids[slot]
            assert trk.live[slot]
        if np.linalg.norm(pos[0] - robot) <= 3.5:
            last_seen = k
        elif slot is not None:
            misses = k - last_seen
            if misses <= cfg.max_coast:  # coasting: same track, predicted state
                assert trk.live[slot] and trk.track_ids[slot] == walker_id
                assert np.linalg.norm(out[slot, :2] - pos[0]) < 0.2
            else:  # deleted: placeholder 10 m behind the robot
                assert not trk.live[slot] and trk.track_ids[slot] == -1
                np.testing.assert_allclose(out[slot], [0.5, -9.5, 0.0, 0.0, RADIUS])
    assert last_seen is not None and 40 - last_seen > cfg.max_coast + 2
    assert trk.live.sum() == 1  # the pedestrian that stayed


def test_more_pedestrians_than_slots():
    outs, ids, live, _ = run(num_slots=3, steps=12)
    assert outs.shape == (12, 3, 5) and live[-1].all()


def test_output_is_fresh_array_and_reset():
    trk = Tracker(2, RADIUS)
    z = np.array([[1.0, 1.0]])
    a = trk.update(z, ROBOT, GOAL)
    b = trk.update(z, ROBOT, GOAL)
    assert a is not b and not np.shares_memory(a, b)
    trk.update(z, ROBOT, GOAL)
    assert trk.live[0]
    trk.reset()
    assert (trk.track_ids == -1).all() and not trk.live.any()
    trk.update(z, ROBOT, GOAL)
    assert trk.track_ids[0] == 0


def test_tracking_errors():
    est = np.array(
        [
            [0.0, 0.0, 1.0, 0.0, RADIUS],
            [5.0, 5.0, 0.0, 0.0, RADIUS],
            [9.0, 9.0, 0.0, 0.0, RADIUS],  # not live
            [-3.0, 0.0, 0.0, 0.0, RADIUS],
        ]
    )  # live, no pedestrian left
    tru = np.array([[5.0, 5.3, 0.0, 0.4], [0.1, 0.0, 1.0, 0.0]])
    pos, vel = tracking_errors(est, tru, np.array([True, True, False, True]))
    np.testing.assert_allclose(pos[:2], [0.1, 0.3])
    np.testing.assert_allclose(vel[:2], [0.0, 0.4])
    assert np.isnan(pos[2]) and np.isnan(vel[2])


def test_detect_noise_range_misses_and_shuffle():
    rng = np.random.default_rng(0)
    xy = np.array([[1.0, 0.0], [0.0, 2.0], [3.0, 3.0], [-4.0, 0.0]])
    exact = detect(xy, ROBOT, DetectorConfig(sigma=0.0, max_range=3.5), rng)
    # (3, 3) is 4.24 m away and (-4, 0) 4 m: both out of range
    assert sorted(map(tuple, exact)) == [(0.0, 2.0), (1.0, 0.0)]
    assert detect(np.empty((0, 2)), ROBOT, DetectorConfig(), rng).shape == (0, 2)

    many = np.column_stack([np.arange(200) * 0.01, np.zeros(200)])
    z = detect(many, ROBOT, DetectorConfig(sigma=0.0), rng)
    assert not np.array_equal(z, many)  # shuffled
    np.testing.assert_array_equal(np.sort(z[:, 0]), many[:, 0])

    counts = [len(detect(many, ROBOT, DetectorConfig(miss_prob=0.3), rng)) for _ in range(20)]
    assert abs(np.mean(counts) / 200 - 0.7) < 0.03
    assert len(detect(many, ROBOT, DetectorConfig(miss_prob=1.0), rng)) == 0

    noisy = detect(np.zeros((4000, 2)), ROBOT, DetectorConfig(sigma=0.05), rng)
    assert np.std(noisy) == pytest.approx(0.05, rel=0.05)


@pytest.mark.parametrize(
    "cls,field,value",
    [
        (DetectorConfig, "sigma", -0.1),
        (DetectorConfig, "miss_prob", 1.5),
        (DetectorConfig, "max_range", 0.0),
        (TrackerConfig, "dt", 0.0),
        (TrackerConfig, "process_noise", -1.0),
        (TrackerConfig, "meas_sigma", float("nan")),
        (TrackerConfig, "gate", 0.0),
        (TrackerConfig, "max_coast", -1),
        (TrackerConfig, "occluded_coast", -2),
        (TrackerConfig, "confirm", 0),
        (TrackerConfig, "confirm", 2.5),
        (TrackerConfig, "placeholder_distance", 0.0),
    ],
)
def test_bad_config_names_field(cls, field, value):
    with pytest.raises(ValueError, match=field):
        cls(**{field: value})


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"num_slots": 0, "radius": RADIUS}, "num_slots"),
        ({"num_slots": 3, "radius": -0.3}, "radius"),
    ],
)
def test_bad_tracker_args(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Tracker(**kwargs)
