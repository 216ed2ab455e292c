"""Pedestrian perception and multi-target tracking for the TurtleBot harness.

`detect` turns true pedestrian positions into what a range sensor plus leg
detector would give: noisy positions, some missed, none beyond `max_range`,
in random order (so the tracker has to associate, not index).

`Tracker` keeps one constant-velocity Kalman filter (filterpy, state
[px, py, vx, vy]) per track and associates detections to tracks with a gated
Hungarian assignment on the squared Mahalanobis distance of the innovation.

Track life cycle
  * birth: an unmatched detection starts a *tentative* track in the lowest
    free slot (zero velocity, velocity std `init_vel_sigma`);
  * confirmation: after `confirm` hits (consecutive, since birth); a tentative
    track is deleted on its first miss;
  * coasting: a confirmed track that misses is predicted only; it survives at
    most `max_coast` consecutive misses and is deleted on the next one.

Stable slots: tracks live in slots 0..num_slots-1 and a slot keeps its track
until that track is deleted, because the policy stacks frames per slot and
attends over time per slot.  When all slots are taken, extra detections are
ignored.

Placeholder rule (slots without a confirmed track): the row is a stationary
pedestrian `placeholder_distance` metres from the robot, directly away from
the robot's goal (i.e. behind the robot), with zero velocity:

    p = robot_xy + placeholder_distance * (robot_xy - goal_xy) / |robot_xy - goal_xy|

If the robot is exactly at its goal the direction is taken as -x (world).

Output rows are [px, py, vx, vy, radius] in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from policy.errors import UserError


def _check(cls: str, name: str, value, ok: bool, allowed: str) -> None:
    if not ok:
        raise UserError(f"{cls}.{name} must be {allowed}, got {value!r}")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


@dataclass(frozen=True)
class DetectorConfig:
    sigma: float = 0.05                # m, std of Gaussian position noise per axis
    miss_prob: float = 0.0             # probability a pedestrian is not detected
    max_range: float | None = None     # m; the LDS reaches 3.5 m; None = unlimited

    def __post_init__(self):
        c = "DetectorConfig"
        _check(c, "sigma", self.sigma, _finite(self.sigma) and self.sigma >= 0, ">= 0")
        _check(c, "miss_prob", self.miss_prob,
               _finite(self.miss_prob) and 0 <= self.miss_prob <= 1, "in [0, 1]")
        _check(c, "max_range", self.max_range,
               self.max_range is None or (_finite(self.max_range) and self.max_range > 0),
               "None or > 0")


def detect(true_xy: np.ndarray, robot_xy: np.ndarray, config: DetectorConfig,
           rng: np.random.Generator) -> np.ndarray:
    """Noisy detections (M, 2) of the pedestrians at `true_xy` (N, 2), shuffled.

    Range is judged on the true position.  The rng draws the same amount for
    any config, so changing miss_prob or range does not reshuffle the noise.
    """
    true_xy = np.asarray(true_xy, dtype=float).reshape(-1, 2)
    n = len(true_xy)
    noisy = true_xy + rng.normal(0.0, config.sigma, size=(n, 2))
    keep = rng.random(n) >= config.miss_prob
    if config.max_range is not None:
        dist = np.linalg.norm(true_xy - np.asarray(robot_xy, dtype=float), axis=1)
        keep &= dist <= config.max_range
    out = noisy[keep]
    return out[rng.permutation(len(out))]


@dataclass(frozen=True)
class TrackerConfig:
    dt: float = 0.25                   # s, measurement period (one update() call)
    # m^2/s^3, white-acceleration spectral density.  0.1 is a compromise: 0.01
    # suits straight walkers best, but 0.02 already loses peds turning at 0.8 rad/s.
    process_noise: float = 0.1
    meas_sigma: float = 0.05           # m, detection std per axis
    init_vel_sigma: float = 1.0        # m/s, velocity std of a new track
    gate: float = 16.0                 # squared Mahalanobis gate (chi2, 2 dof: 16 ~ p=0.9997)
    max_coast: int = 4                 # consecutive misses a confirmed track survives
    confirm: int = 3                   # hits before a track is reported
    placeholder_distance: float = 10.0  # m, see module docstring

    def __post_init__(self):
        c = "TrackerConfig"
        for name in ("dt", "process_noise", "meas_sigma", "init_vel_sigma", "gate",
                     "placeholder_distance"):
            v = getattr(self, name)
            _check(c, name, v, _finite(v) and v > 0, "> 0")
        _check(c, "max_coast", self.max_coast, _int(self.max_coast) and self.max_coast >= 0,
               "an int >= 0")
        _check(c, "confirm", self.confirm, _int(self.confirm) and self.confirm >= 1,
               "an int >= 1")


_INFEASIBLE = 1e9  # cost of a gated-out pair; keeps Hungarian from using it if avoidable


class Tracker:
    """Gated-Hungarian multi-target tracker with stable output slots."""

    def __init__(self, num_slots: int, radius: float, config: TrackerConfig = TrackerConfig()):
        _check("Tracker", "num_slots", num_slots, _int(num_slots) and num_slots >= 1,
               "an int >= 1")
        _check("Tracker", "radius", radius, _finite(radius) and radius > 0, "> 0")
        self.num_slots, self.radius, self.config = int(num_slots), float(radius), config
        dt, q = config.dt, config.process_noise
        i2 = np.eye(2)
        F = np.block([[i2, dt * i2], [0 * i2, i2]])
        # Continuous white-noise acceleration, discretised exactly.
        Q = q * np.block([[dt**3 / 3 * i2, dt**2 / 2 * i2], [dt**2 / 2 * i2, dt * i2]])
        H = np.hstack([i2, 0 * i2])
        self._R = config.meas_sigma**2 * i2
        self._P0 = np.diag([config.meas_sigma**2] * 2 + [config.init_vel_sigma**2] * 2)
        # One filter per slot, allocated once and re-initialised on birth.
        self._kfs = []
        for _ in range(self.num_slots):
            kf = KalmanFilter(dim_x=4, dim_z=2)
            kf.F, kf.Q, kf.H, kf.R = F, Q, H, self._R
            self._kfs.append(kf)
        self._ids = np.full(self.num_slots, -1, dtype=np.int64)
        self._hits = np.zeros(self.num_slots, dtype=np.int64)
        self._misses = np.zeros(self.num_slots, dtype=np.int64)
        self._confirmed = np.zeros(self.num_slots, dtype=bool)
        self._next_id = 0

    def reset(self) -> None:
        """Drop every track and restart ids from 0."""
        self._ids[:] = -1
        self._hits[:] = 0
        self._misses[:] = 0
        self._confirmed[:] = False
        self._next_id = 0

    @property
    def track_ids(self) -> np.ndarray:
        """(num_slots,) id of the track in each slot (tentative too), -1 if empty."""
        return self._ids.copy()

    @property
    def live(self) -> np.ndarray:
        """(num_slots,) True where the slot holds a confirmed track (not a placeholder)."""
        return self._confirmed.copy()

    def placeholder(self, robot_xy: np.ndarray, robot_goal_xy: np.ndarray) -> np.ndarray:
        """Position of the placeholder pedestrian (see module docstring)."""
        robot = np.asarray(robot_xy, dtype=float)
        away = robot - np.asarray(robot_goal_xy, dtype=float)
        norm = math.hypot(away[0], away[1])
        away = away / norm if norm > 1e-9 else np.array([-1.0, 0.0])
        return robot + self.config.placeholder_distance * away

    def update(self, detections: np.ndarray, robot_xy: np.ndarray,
               robot_goal_xy: np.ndarray) -> np.ndarray:
        """Advance one measurement period; returns (num_slots, 5) [px, py, vx, vy, radius]."""
        cfg = self.config
        z = np.asarray(detections, dtype=float).reshape(-1, 2)
        active = np.flatnonzero(self._ids >= 0)
        for i in active:
            self._kfs[i].predict()

        matched_det = np.zeros(len(z), dtype=bool)
        matched_trk = np.zeros(self.num_slots, dtype=bool)
        if len(active) and len(z):
            mean = np.array([self._kfs[i].x[:2, 0] for i in active])          # (T, 2)
            S = np.array([self._kfs[i].P[:2, :2] for i in active]) + self._R   # (T, 2, 2)
            diff = z[None, :, :] - mean[:, None, :]                            # (T, M, 2)
            d2 = np.einsum("tmi,tij,tmj->tm", diff, np.linalg.inv(S), diff)
            rows, cols = linear_sum_assignment(np.where(d2 <= cfg.gate, d2, _INFEASIBLE))
            for r, c in zip(rows, cols):
                if d2[r, c] <= cfg.gate:
                    slot = active[r]
                    self._kfs[slot].update(z[c])
                    self._hits[slot] += 1
                    self._misses[slot] = 0
                    matched_trk[slot] = matched_det[c] = True
            self._confirmed[active] |= self._hits[active] >= cfg.confirm

        for slot in active:
            if matched_trk[slot]:
                continue
            self._misses[slot] += 1
            if not self._confirmed[slot] or self._misses[slot] > cfg.max_coast:
                self._ids[slot] = -1
                self._confirmed[slot] = False

        free = np.flatnonzero(self._ids < 0)
        for slot, j in zip(free, np.flatnonzero(~matched_det)):
            kf = self._kfs[slot]
            kf.x[:, 0] = (z[j, 0], z[j, 1], 0.0, 0.0)
            kf.P[:] = self._P0
            self._ids[slot] = self._next_id
            self._next_id += 1
            self._hits[slot], self._misses[slot] = 1, 0
            self._confirmed[slot] = cfg.confirm <= 1

        out = np.empty((self.num_slots, 5))
        out[:, :2] = self.placeholder(robot_xy, robot_goal_xy)
        out[:, 2:4] = 0.0
        out[:, 4] = self.radius
        for slot in np.flatnonzero(self._confirmed):
            out[slot, :4] = self._kfs[slot].x[:, 0]
        return out


def tracking_errors(estimate: np.ndarray, truth: np.ndarray,
                    live_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per live slot, position and velocity error against the matched pedestrian.

    estimate: (K, 5) tracker output; truth: (N, 4) rows [px, py, vx, vy];
    live_mask: (K,) bool.  Live slots are matched to pedestrians by Hungarian
    assignment on position distance.  Returns two (n_live,) arrays in live-slot
    order; a live slot left without a pedestrian (a false track) gets NaN.
    """
    est = np.asarray(estimate, dtype=float)[np.asarray(live_mask, dtype=bool)]
    truth = np.asarray(truth, dtype=float).reshape(-1, 4)
    pos_err = np.full(len(est), np.nan)
    vel_err = np.full(len(est), np.nan)
    if len(est) and len(truth):
        cost = np.linalg.norm(est[:, None, :2] - truth[None, :, :2], axis=2)
        rows, cols = linear_sum_assignment(cost)
        pos_err[rows] = cost[rows, cols]
        vel_err[rows] = np.linalg.norm(est[rows, 2:4] - truth[cols, 2:4], axis=1)
    return pos_err, vel_err
