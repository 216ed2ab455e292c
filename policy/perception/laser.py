"""The TurtleBot3 Waffle's LDS-01 laser in 2D: exact ray-circle ranges against the humans' legs (or discs).

* `cast`: the true range of every beam, vectorised over lock-step worlds, circles and beams.
* `measure`: the spec's range noise and the no-return cuts, from the sensor's own seeded stream.
* `Gait`: each human's two leg centres at scan height, from its true rows.
* `circles`: what the laser sees of the humans (two legs each, or the 0.3 m disc).

Frames and conventions (those of the LDS-01's ROS driver, `hls_lfcd_lds_driver`): beam i points at
angle i * 2*pi / B in the sensor frame, beam 0 straight ahead (+x of base_scan), counter-clockwise
(the driver writes the clockwise device's reading k to ranges[359 - k] and publishes angle_min 0,
angle_increment 2*pi/360). A beam with no return is np.inf (REP 117; the driver itself writes 0,
which a LaserScan reader also drops as below range_min). turtlebot_sim.laser casts the same rays in
PyBullet; the two agree beam for beam (tests/turtlebot_sim/test_laser_bullet.py).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from policy.util.errors import SettingError, UserError, is_number
from policy.util.settings import setting

BODIES = ("legs", "disc")  # what of a human the laser sees: two shins at scan height, or the 0.3 m body disc
# Beam count bounds: at 8 (45 deg apart) a 0.3 m body within 0.78 m still always spans a beam, fewer
# is no scan of a crowd; 3600 (0.1 deg) is finer than any 2D lidar the Waffle carries (LDS-01/02:
# 1 deg) and within PyBullet's rayTestBatch limit of 16384 rays per call (measured, pybullet 3.2.7).
MIN_BEAMS, MAX_BEAMS = 8, 3600
# base_scan in base_footprint (URDF: scan_joint at (-0.064, 0, 0.122) in base_link, base_link 0.010 up).
SCAN_OFFSET = (-0.064, 0.0)  # m, x forward / y left of base_footprint
SCAN_HEIGHT = 0.132  # m over the floor
# LDS-01 range precision (ROBOTIS e-Manual): +-10 mm from 120 to 499 mm, +-3.5 % from 500 to 3500 mm.
# Read as one standard deviation: ROBOTIS's own Gazebo model of this laser (turtlebot3_description,
# turtlebot3_waffle.gazebo.xacro) draws Gaussian noise of stddev 0.01 m, so their "+-10 mm" is 1 sigma;
# it is also the pessimistic reading (a bound would be 2-3 sigma), the safer one to train against.
NEAR_SIGMA = 0.010  # m, below NEAR_BAND
FAR_SIGMA_FRACTION = 0.035  # of the range, from NEAR_BAND on
NEAR_BAND = 0.5  # m


@dataclass(frozen=True)
class LaserConfig:
    beams: int = setting(360, "beams per scan (the LDS-01: one per degree)", flag="--laser-beams")
    rate_hz: float = 5.0  # 300 rpm; recorded here, when to scan is the world's choice
    range_min: float = 0.12  # m, no return below
    range_max: float | None = setting(
        3.5, "m, no return beyond; none: an unlimited (ideal) laser", flag="--laser-range"
    )
    noise: bool = setting(  # the spec's range precision (NEAR_SIGMA, FAR_SIGMA_FRACTION)
        True, "exact ranges (no range noise)", flag="--no-laser-noise", negate=True
    )
    body: str = setting(
        "legs",
        "what of a person the scan cuts: two shins at 0.132 m, or the 0.3 m body disc",
        flag="--laser-body",
        choices=BODIES,
    )
    height: float = SCAN_HEIGHT  # m over the floor, base_scan's

    def __post_init__(self):
        b = self.beams
        if not (isinstance(b, (int, np.integer)) and not isinstance(b, bool) and MIN_BEAMS <= b <= MAX_BEAMS):
            raise SettingError(
                LaserConfig, "beams", f"must be an integer in {MIN_BEAMS}..{MAX_BEAMS} (45 to 0.1 deg apart), got {b!r}"
            )
        if not (is_number(self.rate_hz) and self.rate_hz > 0):
            raise SettingError(LaserConfig, "rate_hz", f"must be a finite number of scans/s > 0, got {self.rate_hz!r}")
        if not (is_number(self.range_min) and self.range_min >= 0):
            raise SettingError(LaserConfig, "range_min", f"must be a finite number >= 0 (m), got {self.range_min!r}")
        rmax = self.range_max
        if rmax is not None and not (is_number(rmax) and rmax > self.range_min):
            raise SettingError(
                LaserConfig,
                "range_max",
                f"must be a finite number > the minimum range {self.range_min} m, "
                f"or none for an unlimited laser, got {rmax!r}",
            )
        if not isinstance(self.noise, (bool, np.bool_)):
            raise SettingError(LaserConfig, "noise", f"must be true or false, got {self.noise!r}")
        if self.body not in BODIES:
            raise SettingError(LaserConfig, "body", f"unknown {self.body!r}; choose one of {', '.join(BODIES)}")
        if not (is_number(self.height) and self.height > 0):
            raise SettingError(LaserConfig, "height", f"must be a finite number > 0 (m), got {self.height!r}")

    def to_dict(self) -> dict:
        return asdict(self)


# --- the scan -------------------------------------------------------------------------------------


def beam_angles(beams: int) -> np.ndarray:
    """(B,) sensor-frame beam angles: beam 0 straight ahead, counter-clockwise, 2*pi/B apart, in [0, 2*pi)."""
    return np.arange(beams) * (2.0 * math.pi / beams)


def shadowed(pose, ranges: np.ndarray, xy: np.ndarray, radius: float) -> np.ndarray:
    """(N,) True where the beam nearest the bearing of each point xy (N, 2) returned nearer than the front of
    a disc of `radius` around it: something stands on the line of sight (a point the scan could not see)."""
    x, y, yaw = pose
    rel = np.asarray(xy, float).reshape(-1, 2) - (x, y)
    beams = len(ranges)
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - yaw
    beam = np.rint(bearing / (2.0 * math.pi / beams)).astype(int) % beams
    return np.asarray(ranges, float)[beam] < np.hypot(rel[:, 0], rel[:, 1]) - radius


def scan_points(pose, ranges: np.ndarray) -> np.ndarray:
    """(K, 2) world xy of a scan's returns (finite ranges) taken from `pose` (x, y, yaw)."""
    x, y, yaw = pose
    ranges = np.asarray(ranges, float)
    hit = np.isfinite(ranges)
    a = yaw + beam_angles(len(ranges))[hit]
    return np.column_stack([x + ranges[hit] * np.cos(a), y + ranges[hit] * np.sin(a)])


def scan_pose(x, y, yaw):
    """base_scan's (x, y, yaw) from base_footprint's (arrays broadcast); the 2D world's robot position is
    base_footprint's, as in PyBullet (turtlebot_sim.laser.base_scan_pose reads the URDF link instead)."""
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = SCAN_OFFSET
    return x + c * dx - s * dy, y + s * dx + c * dy, yaw


def cast(origin, yaw, centres, radii, beams: int) -> np.ndarray:
    """Exact ranges of B beams against circles: the nearest hit along each beam (occlusion), np.inf on none.

    origin (..., 2) and yaw (...) of the sensor, centres (..., C, 2) and radii (C,) or (..., C) of the
    circles (> 0), world frame; the leading dims (lock-step worlds) broadcast. Returns (..., B).

    An origin inside a circle (a leg against the lens) gives range 0 on every beam: the solid circle
    blocks the beam at once. `measure` turns that into no return (below range_min), as a blinded LDS.

    Sparse: only the beams within each circle's angular extent (one beam of slack either side, against
    rounding) are tested, so the cost is that of the (circle, beam) pairs that can hit, not B x C.
    """
    origin, yaw = np.asarray(origin, float), np.asarray(yaw, float)
    centres, radii = np.asarray(centres, float), np.asarray(radii, float)
    num_circles, batch = centres.shape[-2], yaw.shape
    if origin.shape[:-1] != batch or centres.shape[:-2] != batch or radii.shape[:-1] not in ((), batch):
        batch = np.broadcast_shapes(origin.shape[:-1], batch, centres.shape[:-2], radii.shape[:-1])
        origin, yaw = np.broadcast_to(origin, (*batch, 2)), np.broadcast_to(yaw, batch)
        centres = np.broadcast_to(centres, (*batch, num_circles, 2))
    # Few, whole-array numpy calls: at one world a call's fixed cost, not its size, is the price.
    rel = centres - origin[..., None, :]
    rx, ry = rel[..., 0], rel[..., 1]
    rho2 = rx * rx + ry * ry
    r2 = radii * radii
    gap = rho2 - r2  # < 0: the origin is inside the circle
    bearing = np.arctan2(ry, rx) - yaw[..., None]  # sensor frame, not wrapped (the beam index is)
    # The circle's angular half-width; pi/2 when the origin is inside (that world is blinded below), so
    # a window never exceeds B/2 + 3 beams.
    half = np.arcsin(np.sqrt(r2 / np.maximum(rho2, r2)))
    per_beam = beams / (2.0 * math.pi)
    lo = np.floor((bearing - half) * per_beam)
    count = (np.ceil((bearing + half) * per_beam) - lo).astype(np.int64).ravel() + 1
    lo, gap, bearing = lo.astype(np.int64).ravel(), gap.ravel(), bearing.ravel()
    # One row per (circle, candidate beam): the circle's window, one beam of slack each side.
    pair = np.repeat(np.arange(count.size), count)
    first = np.cumsum(count) - count
    beam = (np.repeat(lo - first, count) + np.arange(pair.size)) % beams
    # Along the beam to the foot of the centre's perpendicular.
    t = np.sqrt(rho2.ravel()[pair]) * np.cos(beam * (2.0 * math.pi / beams) - bearing[pair])
    g = gap[pair]
    disc = t * t - g  # (half chord)^2
    hit = (disc >= 0.0) & (t > 0.0)
    g, t, disc = g[hit], t[hit], disc[hit]
    out = np.full(math.prod(batch) * beams, np.inf)
    # (rho^2 - r^2) / (t + sqrt(disc)) = t - sqrt(disc), without the cancellation of a grazing circle.
    np.minimum.at(out, (pair[hit] // num_circles) * beams + beam[hit], g / (t + np.sqrt(disc)))
    out = out.reshape(*batch, beams)
    blind = (gap < 0.0).reshape(*batch, -1).any(axis=-1)
    if blind.any():
        out[blind] = 0.0
    return out


def cast_dense(origin, yaw, centres, radii, beams: int) -> np.ndarray:
    """`cast` by the plain formula on every (beam, circle) pair, O(B x C): its reference in the tests and
    the baseline of scripts/bench/bench_laser.py. Same conventions and result (to rounding)."""
    origin, yaw, centres = np.asarray(origin, float), np.asarray(yaw, float), np.asarray(centres, float)
    angle = yaw[..., None] + beam_angles(beams)  # (..., B) world-frame beam angles
    rel = centres - origin[..., None, :]  # (..., C, 2)
    t = np.cos(angle)[..., :, None] * rel[..., None, :, 0] + np.sin(angle)[..., :, None] * rel[..., None, :, 1]
    gap = np.sum(rel * rel, axis=-1) - np.asarray(radii, float) ** 2  # (..., C)
    disc = t * t - gap[..., None, :]
    hit = (disc >= 0.0) & (t > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rng = np.where(hit, gap[..., None, :] / (t + np.sqrt(np.where(hit, disc, 0.0))), np.inf).min(axis=-1)
    return np.where((gap < 0.0).any(axis=-1)[..., None], 0.0, rng)


def measure(ranges: np.ndarray, cfg: LaserConfig, rng: np.random.Generator) -> np.ndarray:
    """What the LDS-01 reports for true ranges (..., B): Gaussian range noise of 1 sigma = NEAR_SIGMA below
    NEAR_BAND and FAR_SIGMA_FRACTION x range above (by the true range), then np.inf outside
    [range_min, range_max] (after the noise, as the device cuts what it measured).

    Always draws exactly ranges.size standard normals, with or without noise and whatever the ranges
    (no return included), so the stream stays aligned when a config or the scene changes.
    """
    ranges = np.asarray(ranges, float)
    z = rng.standard_normal(ranges.shape)
    out = ranges
    if cfg.noise:
        z *= np.where(ranges < NEAR_BAND, NEAR_SIGMA, FAR_SIGMA_FRACTION * ranges)
        with np.errstate(invalid="ignore"):  # no return: inf + (-inf) = nan, dropped below as inf
            z += ranges
        out = z
    kept = out >= cfg.range_min  # False for nan
    if cfg.range_max is not None:
        kept &= out <= cfg.range_max
    return np.where(kept, out, np.inf)


# --- the legs -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LegConfig:
    """Two shins per person at scan height (0.132 m, just above the ankle), walking a gait whose step
    length and cadence follow the person's speed.

    radius: the minimum ankle girth of adults, just above the malleoli, is about 22-23 cm (the ANSUR II
      survey's ankle circumference, Gordon et al. 2014, NATICK/TR-15/007), a 3.6 cm radius; trousers and
      socks add a few mm: 4 cm.
    step_width: the lateral distance between the feet's centres, preferred at 0.13 x leg length
      (Donelan, Kram & Kuo 2001, Proc. R. Soc. B 268:1985), about 0.12 m for a 0.9 m leg; used standing too.
    walk_ratio: step length / cadence, about 0.006 m per (step/min) and nearly constant over walking
      speeds (Sekiya's walk ratio; Murakami & Otaka 2017, J. Phys. Ther. Sci., PMC5430280). Speed =
      step length x cadence then gives step length sqrt(60 x ratio x v) and cadence sqrt(60 v / ratio):
      0.60 m and 100 steps/min at 1 m/s, 0.71 m and 118 steps/min at 1.4 m/s (the constancy breaks
      below about 1 m/s, where people take longer, slower steps; taken as is there).
    still_speed: below it a human is standing: its heading is kept (its legs keep their direction).
    """

    radius: float = 0.04  # m
    step_width: float = 0.12  # m
    walk_ratio: float = 0.006  # m per (step/min)
    still_speed: float = 1e-3  # m/s

    def __post_init__(self):
        for name in ("radius", "walk_ratio"):
            v = getattr(self, name)
            if not (is_number(v) and v > 0):
                raise UserError(f"LegConfig.{name}: must be a finite number > 0, got {v!r}")
        if not (is_number(self.step_width) and self.step_width >= 2 * self.radius):
            raise UserError(
                f"LegConfig.step_width: must be >= 2 x radius ({2 * self.radius} m: standing legs do not overlap), "
                f"got {self.step_width!r}"
            )
        if not (is_number(self.still_speed) and self.still_speed >= 0):
            raise UserError(f"LegConfig.still_speed: must be a finite number >= 0, got {self.still_speed!r}")

    def step_length(self, speed):
        """m between the two feet at heel strike, at walking speed `speed` (m/s)."""
        return np.sqrt(60.0 * self.walk_ratio * np.asarray(speed, float))

    def cadence(self, speed):
        """steps/min at walking speed `speed` (m/s)."""
        return np.sqrt(60.0 * np.asarray(speed, float) / self.walk_ratio)


# Golden-ratio phase offsets: humans do not walk in step, without drawing random numbers.
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


class Gait:
    """Each human's two leg centres from its true rows; phase and stride follow the human's speed, deterministic.

    In the body frame (x along the heading, y to the left), the left leg is at (A u, +w/2) and the right
    at (-A u, -w/2): w the step width, u = tri(phase) a triangle wave in [-1, 1] and A half the step
    length. With A = L/2 the stance foot stays still on the floor while the body passes over it (it
    moves back at the walking speed, a whole step per half cycle), the swing foot moves forward at
    twice the speed. The phase advances by pi per step: pi x cadence / 60 per second.

    The legs stay inside the body disc that the events and the reward use: A is clamped to
    sqrt((R - r)^2 - (w/2)^2) (0.253 m for R 0.3, r 0.04, w 0.12; so from 0.71 m/s on, and at the
    crowd's 1 m/s, where L/2 = 0.30 m, the stride is 16 % short of a real one) and w/2 to R - r.

    A still human stands with both legs side by side (A = 0); the heading is the velocity's direction,
    kept when the human stops (0, world +x, for one still from the start unless reset is told one).
    Rows are (..., H, 5) [px, py, vx, vy, radius] (leading dims: lock-step worlds); legs (..., H, 2, 2)
    world xy, leg 0 the left one.
    """

    def __init__(self, num_humans: int, cfg: LegConfig = LegConfig()):
        self.num_humans = int(num_humans)
        self.cfg = cfg
        self.phase: np.ndarray | None = None
        self.heading: np.ndarray | None = None

    def reset(self, humans: np.ndarray, heading=None) -> np.ndarray:
        """Start the gait on the rows at t = 0 (heading (..., H) optional: that of still humans)."""
        self.phase = None  # a new episode may have another batch of worlds
        humans = self._rows(humans)
        batch = humans.shape[:-2]
        offsets = 2.0 * math.pi * ((np.arange(self.num_humans) * _GOLDEN) % 1.0)
        self.phase = np.broadcast_to(offsets, (*batch, self.num_humans)).copy()
        start = np.zeros(humans.shape[:-1]) if heading is None else np.broadcast_to(heading, humans.shape[:-1])
        self.heading = np.array(start, dtype=float)
        self._turn(humans)
        return self.legs(humans)

    def step(self, humans: np.ndarray, dt: float) -> np.ndarray:
        """Advance by what each human walked in dt at its row's speed; the legs at the new rows."""
        if self.phase is None:
            raise RuntimeError("Gait.step before Gait.reset")
        humans = self._rows(humans)
        speed = np.hypot(humans[..., 2], humans[..., 3])
        self.phase = (self.phase + math.pi * dt * self.cfg.cadence(speed) / 60.0) % (2.0 * math.pi)
        self._turn(humans)
        return self.legs(humans)

    def legs(self, humans: np.ndarray) -> np.ndarray:
        """(..., H, 2, 2) leg centres for the current phase and heading at these rows."""
        humans = self._rows(humans)
        cfg = self.cfg
        speed = np.hypot(humans[..., 2], humans[..., 3])
        room = np.maximum(humans[..., 4] - cfg.radius, 0.0)  # how far a leg centre may be from the body's
        half_width = np.minimum(cfg.step_width / 2.0, room)
        reach = np.sqrt(np.maximum(room * room - half_width * half_width, 0.0))
        swing = np.minimum(cfg.step_length(speed) / 2.0, reach) * (2.0 / math.pi) * np.arcsin(np.sin(self.phase))
        c, s = np.cos(self.heading), np.sin(self.heading)
        side = np.array([1.0, -1.0])  # left, right
        fwd = swing[..., None] * side  # (..., H, 2): +A u for the left leg, -A u for the right
        lat = half_width[..., None] * side
        x = humans[..., 0, None] + c[..., None] * fwd - s[..., None] * lat
        y = humans[..., 1, None] + s[..., None] * fwd + c[..., None] * lat
        return np.stack([x, y], axis=-1)

    def _turn(self, humans: np.ndarray) -> None:
        vx, vy = humans[..., 2], humans[..., 3]
        moving = np.hypot(vx, vy) > self.cfg.still_speed
        self.heading = np.where(moving, np.arctan2(vy, vx), self.heading)

    def _rows(self, humans) -> np.ndarray:
        humans = np.asarray(humans, float)
        if humans.shape[-2:] != (self.num_humans, 5):
            raise ValueError(f"Gait: rows must be (..., {self.num_humans}, 5), got {humans.shape}")
        if self.phase is not None and humans.shape[:-2] != self.phase.shape[:-1]:
            raise ValueError(f"Gait: batch {humans.shape[:-2]} differs from reset's {self.phase.shape[:-1]}")
        return humans


def circles(humans: np.ndarray, legs: np.ndarray | None, cfg: LaserConfig, leg_cfg: LegConfig = LegConfig()):
    """What the laser sees of the humans: (centres (..., C, 2), radii (C,) or (..., C)) for `cast`.

    body "legs": the 2H leg circles of leg_cfg.radius (legs (..., H, 2, 2) from `Gait`), human h's
    legs at 2h, 2h + 1; body "disc": the H body discs of the rows' radius (legs unused).
    """
    humans = np.asarray(humans, float)
    if cfg.body == "disc":
        return humans[..., :2], humans[..., 4]
    if legs is None:
        raise ValueError("circles: body 'legs' needs the legs (from Gait)")
    legs = np.asarray(legs, float)
    centres = legs.reshape(*legs.shape[:-3], 2 * legs.shape[-3], 2)
    return centres, np.full(centres.shape[-2], leg_cfg.radius)
