"""Multi-target tracking of pedestrians from detections (`policy.perception.centres.detect`'s noisy
centres, or the laser's people from `policy.perception.detector`), in every world.

`Tracker` keeps one filter per track (filterpy; `TrackerConfig.model`, see
`make_filter`: a constant-velocity or constant-acceleration Kalman filter, or
an IMM of a quiet and a manoeuvring constant-velocity model) and associates
detections to tracks with a gated Hungarian assignment on the squared
Mahalanobis distance of the innovation; for an IMM, the smallest over its
models, so that a walker who turns is not gated out by the quiet model.

Velocity semantics: a track's velocity is the one that moved it over the last
period, which is what both worlds report for a human (ORCA sets a new
velocity at each step boundary and moves the human straight in between).
`scripts/bench/bench_tracker.py` compares the models on the 2D world's ORCA crowd.

Track life cycle
  * birth: an unmatched detection starts a *tentative* track in the lowest
    free slot (zero velocity, velocity std `init_vel_sigma`);
  * confirmation: after `confirm` hits (consecutive, since birth); a tentative
    track is deleted on its first miss;
  * coasting: a confirmed track that misses is predicted only; it survives at
    most `max_coast` consecutive misses and is deleted on the next one;
  * occlusion: with a `hidden` test (the laser's: something nearer blocks the
    line of sight to the predicted centre), a miss where the track is hidden
    is no miss: the track coasts up to `occluded_coast` such periods more.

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
import sys
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import IMMEstimator, KalmanFilter
from scipy.optimize import linear_sum_assignment

from policy.util.errors import SettingError, is_number


def _check(cls: type, name: str, value, ok: bool, allowed: str) -> None:
    if not ok:
        raise SettingError(cls, name, f"must be {allowed}, got {value!r}")


def _int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


MODELS = ("cv", "ca", "imm")


@dataclass(frozen=True)
class TrackerConfig:
    dt: float = 0.25  # s, measurement period (one update() call)
    # Motion model of each track (see make_filter): cv = constant velocity, ca = constant
    # acceleration, imm = two constant-velocity models whose velocity jumps once per period.
    model: str = "cv"
    # cv: m^2/s^3, white-acceleration spectral density (ca: white jerk, m^2/s^5).  0.1 is a
    # compromise: 0.01 suits straight walkers best, but 0.02 already loses peds turning at 0.8 rad/s.
    process_noise: float = 0.1
    # imm: m/s per axis, std of the velocity jump in one period, quiet mode then manoeuvre mode,
    # and the prior probability that a period is a manoeuvre (scripts/bench/bench_tracker.py --tune).
    imm_jump_sigma: tuple = (0.01, 0.55)
    imm_manoeuvre_prob: float = 0.1
    meas_sigma: float = 0.05  # m, detection std per axis
    init_vel_sigma: float = 1.0  # m/s, velocity std of a new track
    gate: float = 16.0  # squared Mahalanobis gate (chi2, 2 dof: 16 ~ p=0.9997)
    max_coast: int = 4  # consecutive misses a confirmed track survives
    # periods a confirmed track survives hidden (a scan's nearer return on the line to it); 0: a miss as any
    occluded_coast: int = 0
    confirm: int = 3  # hits before a track is reported
    placeholder_distance: float = 10.0  # m, see module docstring

    def __post_init__(self):
        c = TrackerConfig
        _check(c, "model", self.model, self.model in MODELS, f"one of {', '.join(MODELS)}")
        for name in ("dt", "process_noise", "meas_sigma", "init_vel_sigma", "gate", "placeholder_distance"):
            v = getattr(self, name)
            _check(c, name, v, is_number(v) and v > 0, "> 0")
        js = self.imm_jump_sigma
        _check(
            c,
            "imm_jump_sigma",
            js,
            isinstance(js, tuple) and len(js) == 2 and all(is_number(x) for x in js) and 0 < js[0] < js[1],
            "a tuple (quiet, manoeuvre) with 0 < quiet < manoeuvre",
        )
        p = self.imm_manoeuvre_prob
        _check(c, "imm_manoeuvre_prob", p, is_number(p) and 0 < p < 1, "in (0, 1)")
        _check(c, "max_coast", self.max_coast, _int(self.max_coast) and self.max_coast >= 0, "an int >= 0")
        oc = self.occluded_coast
        _check(c, "occluded_coast", oc, _int(oc) and oc >= 0, "an int >= 0")
        _check(c, "confirm", self.confirm, _int(self.confirm) and self.confirm >= 1, "an int >= 1")


# --- filters ------------------------------------------------------------------------------------
# A track's filter: start(z), predict(), update(z), miss(); x (dim, 1) and P with the state
# [px, py, vx, vy(, ax, ay)]; `modes`, the (x, P) of each model it mixes, for the gate.

_INIT_ACC_SIGMA = 1.0  # m/s^2, acceleration std of a new ca track


def kinematic(order: int, dt: float, q: float, noise: str = "white") -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) for both axes of a kinematic model of `order` (1: constant velocity, 2: constant
    acceleration), state [px, py, vx, vy(, ax, ay)], driven on its highest derivative by

    white: continuous white noise of spectral density q, discretised exactly;
    jump:  one jump of variance q per period, at its start.  This is how ORCA moves a human: a
           new velocity at each step boundary, a straight line in between.
    """
    n = order + 1
    F = np.array([[dt ** (j - i) / math.factorial(j - i) if j >= i else 0.0 for j in range(n)] for i in range(n)])
    if noise == "white":
        Q = np.array(
            [
                [
                    q
                    * dt ** (2 * n - 1 - i - j)
                    / (math.factorial(n - 1 - i) * math.factorial(n - 1 - j) * (2 * n - 1 - i - j))
                    for j in range(n)
                ]
                for i in range(n)
            ]
        )
    elif noise == "jump":
        g = F[:, -1:]  # the jump, carried through the period by F
        Q = q * (g @ g.T)
    else:
        raise ValueError(f"noise must be white or jump, got {noise!r}")
    return np.kron(F, np.eye(2)), np.kron(Q, np.eye(2))


class _KF(KalmanFilter):
    """filterpy's filter with its likelihood computed from the innovation at hand: filterpy's own
    goes through scipy's logpdf, about 80 us per update (4x the update itself)."""

    @property
    def likelihood(self):
        y = self.y[:, 0]
        lik = math.exp(-0.5 * float(y @ self.SI @ y)) / (2 * math.pi * math.sqrt(np.linalg.det(self.S)))
        return max(lik, sys.float_info.min)


class KalmanModel:
    """One Kalman filter on positions; a new track starts at rest with covariance P0."""

    def __init__(self, F: np.ndarray, Q: np.ndarray, P0: np.ndarray, meas_sigma: float):
        dim = len(F)
        self.kf = kf = _KF(dim_x=dim, dim_z=2)
        kf.F, kf.Q, kf.H = F, Q, np.eye(2, dim)
        kf.R = meas_sigma**2 * np.eye(2)
        self.P0 = P0

    @property
    def x(self) -> np.ndarray:
        return self.kf.x

    @property
    def P(self) -> np.ndarray:
        return self.kf.P

    @property
    def modes(self) -> list:
        return [(self.kf.x, self.kf.P)]

    def start(self, z) -> None:
        self.kf.x = np.zeros((self.kf.dim_x, 1))
        self.kf.x[:2, 0] = z
        self.kf.P = self.P0.copy()

    def predict(self) -> None:
        self.kf.predict()

    def update(self, z) -> None:
        self.kf.update(z)

    def miss(self) -> None:
        pass


class IMMModel:
    """filterpy's interacting-multiple-model estimator over KalmanModels with one state layout.

    trans[i, j]: probability of moving from model i to model j in one period; mu0: model
    probabilities of a new track.
    """

    def __init__(self, models: list, trans: np.ndarray, mu0: np.ndarray):
        self.models, self.mu0 = models, np.asarray(mu0, dtype=float)
        self.imm = IMMEstimator([m.kf for m in models], self.mu0, np.asarray(trans, dtype=float))

    @property
    def x(self) -> np.ndarray:
        return self.imm.x

    @property
    def P(self) -> np.ndarray:
        return self.imm.P

    @property
    def modes(self) -> list:
        return [(m.kf.x, m.kf.P) for m in self.models]

    def start(self, z) -> None:
        for m in self.models:
            m.start(z)
        imm = self.imm
        imm.mu = self.mu0.copy()
        imm._compute_mixing_probabilities()
        imm._compute_state_estimate()

    def predict(self) -> None:
        self.imm.predict()

    def update(self, z) -> None:
        self.imm.update(z)

    def miss(self) -> None:
        # No measurement, no likelihood: the model probabilities only go through the Markov chain
        # (filterpy would otherwise mix the next prediction with the last period's weights).
        imm = self.imm
        imm.mu = imm.cbar.copy()
        imm._compute_mixing_probabilities()


def initial_covariance(cfg: TrackerConfig, dim: int) -> np.ndarray:
    sig = [cfg.meas_sigma] * 2 + [cfg.init_vel_sigma] * 2 + [_INIT_ACC_SIGMA] * (dim - 4)
    return np.diag(np.square(sig))


def make_filter(cfg: TrackerConfig):
    """The filter of one track for `cfg.model`.

    cv, ca: one Kalman filter, white noise of density process_noise on velocity (cv) or
    acceleration (ca).  imm: a quiet and a manoeuvring constant-velocity model whose velocity
    jumps once per period with std imm_jump_sigma; each period is a manoeuvre with probability
    imm_manoeuvre_prob, whatever the last one was (ORCA's velocity changes come step by step,
    with no memory of how the last step went).
    """
    if cfg.model == "imm":
        P0 = initial_covariance(cfg, 4)
        models = [KalmanModel(*kinematic(1, cfg.dt, s**2, "jump"), P0, cfg.meas_sigma) for s in cfg.imm_jump_sigma]
        prior = np.array([1 - cfg.imm_manoeuvre_prob, cfg.imm_manoeuvre_prob])
        return IMMModel(models, np.tile(prior, (2, 1)), prior)
    order = 1 if cfg.model == "cv" else 2
    F, Q = kinematic(order, cfg.dt, cfg.process_noise)
    return KalmanModel(F, Q, initial_covariance(cfg, len(F)), cfg.meas_sigma)


_INFEASIBLE = 1e9  # cost of a gated-out pair; keeps Hungarian from using it if avoidable


class Tracker:
    """Gated-Hungarian multi-target tracker with stable output slots."""

    def __init__(self, num_slots: int, radius: float, config: TrackerConfig = TrackerConfig()):
        _check(Tracker, "num_slots", num_slots, _int(num_slots) and num_slots >= 1, "an int >= 1")
        _check(Tracker, "radius", radius, is_number(radius) and radius > 0, "> 0")
        self.num_slots, self.radius, self.config = int(num_slots), float(radius), config
        self._R = config.meas_sigma**2 * np.eye(2)
        # One filter per slot, allocated once and re-initialised on birth.
        self._kfs = [make_filter(config) for _ in range(self.num_slots)]
        self._ids = np.full(self.num_slots, -1, dtype=np.int64)
        self._hits = np.zeros(self.num_slots, dtype=np.int64)
        self._misses = np.zeros(self.num_slots, dtype=np.int64)
        self._hidden = np.zeros(self.num_slots, dtype=np.int64)  # consecutive periods missed while hidden
        self._confirmed = np.zeros(self.num_slots, dtype=bool)
        self._next_id = 0

    def reset(self) -> None:
        """Drop every track and restart ids from 0."""
        self._ids[:] = -1
        self._hits[:] = 0
        self._misses[:] = 0
        self._hidden[:] = 0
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

    def update(
        self, detections: np.ndarray, robot_xy: np.ndarray, robot_goal_xy: np.ndarray, hidden=None
    ) -> np.ndarray:
        """Advance one measurement period; returns (num_slots, 5) [px, py, vx, vy, radius]. `hidden((T, 2)
        predicted centres) -> (T,) bool` says which the sensor could not have seen (see `occluded_coast`)."""
        cfg = self.config
        z = np.asarray(detections, dtype=float).reshape(-1, 2)
        active = np.flatnonzero(self._ids >= 0)
        for i in active:
            self._kfs[i].predict()

        matched_det = np.zeros(len(z), dtype=bool)
        matched_trk = np.zeros(self.num_slots, dtype=bool)
        if len(active) and len(z):
            # Each filter's predicted position per model (one for a KF); a detection's distance to a
            # track is its smallest over the models, so an IMM keeps a walker that manoeuvres.
            modes = [self._kfs[i].modes for i in active]
            mean = np.array([[x[:2, 0] for x, _ in m] for m in modes])  # (T, K, 2)
            S = np.array([[P[:2, :2] for _, P in m] for m in modes]) + self._R  # (T, K, 2, 2)
            diff = z[None, None, :, :] - mean[:, :, None, :]  # (T, K, M, 2)
            d2 = np.einsum("tkmi,tkij,tkmj->tkm", diff, np.linalg.inv(S), diff).min(axis=1)
            rows, cols = linear_sum_assignment(np.where(d2 <= cfg.gate, d2, _INFEASIBLE))
            for r, c in zip(rows, cols):
                if d2[r, c] <= cfg.gate:
                    slot = active[r]
                    self._kfs[slot].update(z[c])
                    self._hits[slot] += 1
                    self._misses[slot] = self._hidden[slot] = 0
                    matched_trk[slot] = matched_det[c] = True
            self._confirmed[active] |= self._hits[active] >= cfg.confirm

        missed = [slot for slot in active if not matched_trk[slot]]
        covered = np.zeros(self.num_slots, dtype=bool)
        if hidden is not None and cfg.occluded_coast and missed:
            covered[missed] = hidden(np.array([self._kfs[slot].x[:2, 0] for slot in missed]))
        for slot in missed:
            self._kfs[slot].miss()
            if covered[slot] and self._confirmed[slot] and self._hidden[slot] < cfg.occluded_coast:
                self._hidden[slot] += 1  # out of sight, not lost: no miss
                continue
            self._misses[slot] += 1
            if not self._confirmed[slot] or self._misses[slot] > cfg.max_coast:
                self._ids[slot] = -1
                self._confirmed[slot] = False

        free = np.flatnonzero(self._ids < 0)
        for slot, j in zip(free, np.flatnonzero(~matched_det)):
            self._kfs[slot].start(z[j])
            self._ids[slot] = self._next_id
            self._next_id += 1
            self._hits[slot], self._misses[slot], self._hidden[slot] = 1, 0, 0
            self._confirmed[slot] = cfg.confirm <= 1

        out = np.empty((self.num_slots, 5))
        out[:, :2] = self.placeholder(robot_xy, robot_goal_xy)
        out[:, 2:4] = 0.0
        out[:, 4] = self.radius
        for slot in np.flatnonzero(self._confirmed):
            out[slot, :4] = self._kfs[slot].x[:4, 0]
        return out


def tracking_errors(estimate: np.ndarray, truth: np.ndarray, live_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
