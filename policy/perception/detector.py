"""Scan -> people: a geometric person detector for the LDS-01 scan (`policy.perception.laser`).

What the field does. ROS `leg_detector` (wg-perception/people) clusters points closer than `connected_thresh`
(0.06 m), keeps clusters of >= `min_points_per_group` (5), scores each by a random forest (OpenCV RTrees) on
geometric features, tracks legs with Kalman filters and pairs them into people within `leg_pair_separation` (1.0 m);
Arras, Martinez Mozos and Burgard (ICRA 2007) pick segment features (size, circularity, convexity, compactness) by
AdaBoost; Leigh et al.'s `leg_tracker` (ICRA 2015) joins clusters, forest and joint leg tracking; DR-SPAAM (Jia,
Hermans, Leibe, IROS 2020) learns a CNN on range windows with an attention template over past scans (70.3% AP, DROW).
The learning is there to tell legs from chair and table legs and wall corners. Our laser sees only pedestrians and
every shin is an exact circle of a known radius, so there is nothing to reject: segments, a known-radius fit and
pairing suffice. On a real robot this would fire on every leg-sized clutter, miss trousers, skirts and legs that are
not such circles, and lack the temporal cues (tracked legs, DR-SPAAM's template) that recover a person seen by one beam.

The algorithm, one scan at a time (vectorised over segments; a Python loop only over the few merged segments and
the candidate pairs):
1. Segment at range jumps: consecutive beams (beam B-1 wraps to beam 0) stay together while both return and their
   ranges differ by at most `jump_distance + jump_fraction * range` (the LDS-01's noise grows with range) plus the
   steepest step one circle of the body's radius shows between two beams (near its edge).
2. A segment wider than one body (its lateral chord over `max_leg_chord`) is bodies merged in bearing: split it at
   its most concave corner (where the surface turns away from the sensor: the notch between two circles), again
   until each part fits.
3. Fit each segment's centre as a circle of the known radius, from the start [the arc's middle bearing, its mean
   range + one radius] (the arc's mean would sit on the near surface, up to a radius short of the centre):
   - fit="edges" (default): the bearing from the arc's ends, the depth by least squares on the returns. Which
     beams hit is exact under range noise: a silhouette end (the next beam misses, or returns farther) lies within
     one beam of the circle's edge, so the centre's bearing lies in an interval under a beam wide; an end that
     something nearer cuts off only says the circle covers it. Given the bearing, a return at range r, at angle a
     off it, implies the centre's depth r cos a + sqrt(R^2 - (r sin a)^2) exactly; the depth is their mean (least
     squares). The interval needs the circle's angular half-width, so the depth: from the start's, then again
     from the fitted one (`iterations` times).
   - fit="points": Gauss-Newton on the returns' distances to the centre, free in both directions. Exact on a
     noise-free arc, but it reads the bearing from the ranges too, and the LDS-01's noise (1 cm below 0.5 m, 3.5%
     beyond: 3.5 cm at 1 m against a 4 cm shin) throws it sideways: under noise its median person error is 1.5-1.6
     cm against 0.9 within 1 m, 2.1 against 1.6-1.7 at 1-2 m, the same from 3 m (results/detector_quality.json).
4. Circles closer than a diameter (which two shins cannot be; 1.5 radii for discs, `DISC_FUSE`) are one body cut
   in pieces by noise or by returns lost past the laser's reach: fused. legs: paired greedily, closest first, within
   `max_leg_separation`; a person is a pair's midpoint, or an unpaired leg's centre pushed `lone_leg_offset` away
   from the sensor (the other shin hidden, most often behind it). disc: each circle is a person.
Confidence: a circle's visibility (returns seen / returns a fully visible circle of that radius at that distance
casts, capped at 1); a pair's is the mean of its two legs', a lone leg's is `single_leg_weight` times its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np

from policy.perception.laser import BODIES, LegConfig, beam_angles
from policy.util.errors import UserError, is_number

FITS = ("edges", "points")
# Discs are fused closer than 1.5 radii, not 2: the fit of a half-hidden disc may land up to about a radius off,
# so two humans' fits come closer than a diameter (on the noisy scans of validation cases 0-3 of complex, 2 radii
# fused true neighbours away, 1.5 none, leaving a few pieces of one disc unfused).
DISC_FUSE = 1.5


@dataclass(frozen=True)
class ScanDetectorConfig:
    leg_radius: float = LegConfig().radius  # m, the shin circle that laser.py's bodies are
    body_radius: float = 0.3  # m, body="disc": the humans' disc (CrowdConfig.radius)
    jump_distance: float = 0.03  # m, a range jump over jump_distance + jump_fraction * range + a circle's steepest
    jump_fraction: float = 0.15  # step (`_jump`) starts a segment; 0.15: 3 sigma of the difference of two returns
    # under the spec's 3.5% (laser.py)
    min_points: int = 1  # returns in a segment; at 3.5 m a shin spans under 2 beams of 1 degree
    # m, the lateral width (bearing span x mean range) of one body's arc; None: 2.5 radii (a clean arc shows at
    # most 2; the mean range is noisy)
    max_leg_chord: float | None = None
    # m between the two shin centres of one person: laser.py's gait spreads them up to 0.52 m (its stride clamped
    # to 2 x 0.253 m inside the disc, 0.12 m step width)
    max_leg_separation: float = 0.6
    single_leg_weight: float = 0.5  # a person seen by one leg: half the evidence of a pair
    # m: a lone leg's person is put this far behind it along its beam, as the other shin is most often the one
    # hidden behind it; half the gait's step width (on validation scans the centre is 6-7 cm behind on average)
    lone_leg_offset: float = LegConfig().step_width / 2
    min_confidence: float = 0.0  # people under it are dropped
    fit: str = "edges"  # FITS: how a circle's centre is fitted (the module's docstring, step 3)
    # of the fit; None: 1 for "edges" (a second moves a leg by under a millimetre, and on noisy scans changes no
    # disc's error either), 3 for "points" (it needs 2 or 3 on a clean arc)
    iterations: int | None = None

    def __post_init__(self):
        for name in ("leg_radius", "body_radius", "jump_distance", "max_leg_separation"):
            _check_positive(name, getattr(self, name))
        if self.max_leg_chord is not None:
            _check_positive("max_leg_chord", self.max_leg_chord)
        if not (is_number(self.lone_leg_offset) and 0 <= self.lone_leg_offset <= 1):
            raise UserError(f"lone_leg_offset: must be in [0, 1] m, got {self.lone_leg_offset!r}")
        for name in ("jump_fraction", "single_leg_weight", "min_confidence"):
            value = getattr(self, name)
            if not (is_number(value) and 0 <= value <= 1):
                raise UserError(f"{name}: must be in [0, 1], got {value!r}")
        if self.fit not in FITS:
            raise UserError(f"fit: unknown {self.fit!r}; choose one of {', '.join(FITS)}")
        if self.iterations is None:
            object.__setattr__(self, "iterations", 1 if self.fit == "edges" else 3)
        for name, low in (("min_points", 1), ("iterations", 1)):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and low <= value <= 100):
                raise UserError(f"{name}: must be an integer in {low}..100, got {value!r}")

    def chord(self, radius: float) -> float:
        """The widest arc one circle of `radius` may show before it counts as bodies merged."""
        return 2.5 * radius if self.max_leg_chord is None else self.max_leg_chord

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _check_positive(name: str, value) -> None:
    if not (is_number(value) and value > 0):
        raise UserError(f"{name}: must be a finite number > 0, got {value!r}")


DEFAULT = ScanDetectorConfig()


@lru_cache(maxsize=8)
def _beam_directions(beams: int) -> tuple[np.ndarray, float]:
    """Each beam's unit direction as a complex number, and beam 0's bearing (laser.py's layout:
    counter-clockwise, 2 pi / B apart; the fits count bearings in beams from beam 0)."""
    angles = np.asarray(beam_angles(beams), float)
    if not np.allclose(np.diff(angles), 2 * math.pi / beams):
        raise ValueError("beam_angles: expected counter-clockwise beams 2 pi / B apart")
    return np.exp(1j * angles), float(angles[0])


def segment_scan(ranges: np.ndarray, cfg: ScanDetectorConfig, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The returns of `ranges` (B,) in scan order, rotated to start at a segment: (beam index (N,), start (N,) bool
    marking each segment's first return), for bodies of `radius`. A segment crossing beam B-1 -> 0 stays one."""
    r = np.asarray(ranges, dtype=float)
    idx = np.flatnonzero(np.isfinite(r) & (r > 0))
    if idx.size == 0:
        return idx, np.zeros(0, bool)
    rv = r[idx]
    slope = 2 * radius * (2 * math.pi / len(r))
    start = np.empty(idx.size, bool)
    start[0] = True
    near = np.minimum(rv[1:], rv[:-1])
    start[1:] = (idx[1:] - idx[:-1] != 1) | (np.abs(rv[1:] - rv[:-1]) > _jump(cfg, near, slope))
    wraps = idx[0] == 0 and idx[-1] == len(r) - 1 and abs(rv[0] - rv[-1]) <= _jump(cfg, min(rv[0], rv[-1]), slope)
    cuts = np.flatnonzero(start[1:])
    if not wraps or cuts.size == 0:  # (no cut at all: one unbroken ring around the sensor, from beam 0)
        return idx, start
    first = int(cuts[0]) + 1  # the segment that ends at beam B-1 goes on at beam 0: begin with the next one
    start[0] = False
    return np.concatenate([idx[first:], idx[:first]]), np.concatenate([start[first:], start[:first]])


def _jump(cfg: ScanDetectorConfig, r, slope: float):
    """The largest range step between two beams on one body at range r: the noise's (`jump_fraction` r) and the
    steepest a circle shows near its edge, sqrt(2 radius r beam_step) (`slope` = 2 radius beam_step)."""
    return cfg.jump_distance + cfg.jump_fraction * r + np.sqrt(slope * r)


def _segments(start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first index (S,), count (S,)) of the segments that `start` marks."""
    heads = np.flatnonzero(start)
    counts = np.empty_like(heads)
    counts[:-1] = heads[1:] - heads[:-1]
    counts[-1] = len(start) - heads[-1]
    return heads, counts


def _split_wide(
    points: np.ndarray, ranges: np.ndarray, start: np.ndarray, radius: float, cfg: ScanDetectorConfig, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cut segments wider than one circle at their most concave corner until each fits; their (heads, counts).
    `points` are complex (x + iy), `start` is updated."""
    limit, turn = cfg.chord(radius), None
    for _ in range(16):  # each pass splits every wide segment once: up to 2**16 bodies merged
        heads, counts = _segments(start)
        # the lateral chord: bearing span x mean range (range noise would inflate a chord between two points)
        mean_range = np.add.reduceat(ranges, heads) / counts
        wide = np.flatnonzero((counts >= 2) & (2 * mean_range * np.sin((counts - 1) * (step / 2)) > limit))
        if wide.size == 0:
            return heads, counts
        if turn is None:  # sin of the outline's turn at each return: > 0 where it turns away from the sensor
            back, ahead = points[1:-1] - points[:-2], points[2:] - points[1:-1]
            turn = np.zeros(len(points))
            turn[1:-1] = (back.conjugate() * ahead).imag / (np.abs(back) * np.abs(ahead) + 1e-12)
        for lo, n in zip(heads[wide].tolist(), counts[wide].tolist()):
            if n == 2:
                start[lo + 1] = True
                continue
            k = lo + 1 + int(np.argmax(turn[lo + 1 : lo + n - 1]))
            if turn[k] <= 0:  # no notch (noise, or one body seen from far off): halve it
                start[lo + n // 2] = True
                continue
            # the corner return joins the side whose range it continues
            start[k if abs(ranges[k] - ranges[k + 1]) < abs(ranges[k] - ranges[k - 1]) else k + 1] = True
    return _segments(start)


def _fit_edges(
    ranges: np.ndarray,
    idx: np.ndarray,
    points: np.ndarray,
    heads: np.ndarray,
    counts: np.ndarray,
    radius: float,
    step: float,
    iterations: int,
) -> np.ndarray:
    """fit="edges": (S,) complex centres, bearing from the arcs' ends, depth by least squares on the returns.

    `idx` and `points` (complex) are the returns' beams and positions in segment order (segment s: `counts[s]`
    returns from `heads[s]`); `ranges` is the whole scan (a beam's neighbours tell whether an end is a silhouette
    or cut off by something nearer). Given the bearing, a return at range r, at angle a off it, on the circle
    implies the centre's depth r cos a + sqrt(R^2 - (r sin a)^2) exactly; the depth is their mean, and the
    bearing's interval (which needs the circle's angular half-width, so the depth) is found again from it."""
    beams, rv = len(ranges), ranges[idx]
    first, last = idx[heads], idx[heads + counts - 1]
    low_end = _beam_directions(beams)[1] + first * step  # bearing of each arc's first (clockwise-most) return
    high_end = low_end + (counts - 1) * step  # and of its last, unwrapped across beam 0
    free_low = ~(ranges[(first - 1) % beams] < rv[heads])  # the beam beyond the end returned nearer: cut off
    free_high = ~(ranges[(last + 1) % beams] < rv[heads + counts - 1])
    # a silhouette end lies within one beam of the circle's edge; every return lies on the circle
    low_free, high_free = np.where(free_low, low_end - step, -np.inf), np.where(free_high, high_end + step, np.inf)
    depth = np.add.reduceat(rv, heads) / counts + radius
    for _ in range(iterations):
        half = np.arcsin(np.minimum(radius / depth, 1.0))  # the circle's angular half-width
        low = np.maximum(high_end, low_free + 2 * half) - half
        high = np.minimum(low_end, high_free - 2 * half) + half
        bearing = np.where(low <= high, (low + high) / 2, (low_end + high_end) / 2)
        along = points * np.repeat(np.exp(-1j * bearing), counts)  # (r cos a, r sin a) in the bearing's frame
        implied = along.real + np.sqrt(np.maximum(radius * radius - along.imag * along.imag, 0.0))
        depth = np.add.reduceat(implied, heads) / counts
    return depth * np.exp(1j * bearing)


def _fit_points(
    points: np.ndarray, heads: np.ndarray, counts: np.ndarray, start: np.ndarray, radius: float, iterations: int
) -> np.ndarray:
    """fit="points": (S,) complex centres by Gauss-Newton on the complex points' (N,) distances to the centre, from
    `start` (S,). Each step solves sum(u u^T) delta = sum(u e), u the unit vector from the centre to a point and e
    its distance minus the radius; with u complex, sum(u u^T) is [[n + Re A, Im A], [Im A, n - Re A]] / 2 with
    A = sum(u^2). A fit that runs off by more than a radius (an arc too short under noise to fix the centre
    sideways) falls back to its start."""
    centres = start.copy()
    terms = np.empty((len(points), 2), complex)
    for _ in range(iterations):
        d = points - np.repeat(centres, counts)
        dist = np.maximum(np.abs(d), 1e-12)
        u = d / dist
        np.multiply(u, u, out=terms[:, 0])
        np.multiply(u, dist - radius, out=terms[:, 1])
        a, b = np.add.reduceat(terms, heads, axis=0).T
        # + 1e-6: a one-return arc's system is rank 1 (it stays at its start, on the circle already)
        sxx, syy, sxy = (counts + a.real) / 2 + 1e-6, (counts - a.real) / 2 + 1e-6, a.imag / 2
        det = sxx * syy - sxy * sxy
        centres += ((syy * b.real - sxy * b.imag) + 1j * (sxx * b.imag - sxy * b.real)) / det
    lost = np.abs(centres - start) > radius
    centres[lost] = start[lost]
    return centres


def _scan_circles(ranges, radius: float, cfg: ScanDetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """The circles of `radius` in one scan, sensor frame: (complex centres (S,), visibility (S,) in [0, 1])."""
    r = np.asarray(ranges, dtype=float)
    if r.ndim != 1 or r.shape[0] < 3:
        raise ValueError(f"ranges: expected one scan of shape (B,) with B >= 3, got {r.shape}")
    idx, start = segment_scan(r, cfg, radius)
    if idx.size == 0:
        return np.zeros(0, complex), np.zeros(0)
    unit, angle0 = _beam_directions(r.shape[0])
    step = 2 * math.pi / r.shape[0]
    rv = r[idx]
    points = rv * unit[idx]
    heads, counts = _split_wide(points, rv, start, radius, cfg, step)
    if cfg.fit == "edges":
        centres = _fit_edges(r, idx, points, heads, counts, radius, step, cfg.iterations)
    else:
        middle = angle0 + (idx[heads] + (counts - 1) / 2) * step
        start = (np.add.reduceat(rv, heads) / counts + radius) * np.exp(1j * middle)
        centres = _fit_points(points, heads, counts, start, radius, cfg.iterations)
    distance = np.maximum(np.abs(centres), radius)
    visibility = np.minimum(counts * step / np.maximum(2 * np.arcsin(radius / distance), step), 1.0)
    if cfg.min_points > 1:  # after the fit: reduceat needs every segment's points
        keep = counts >= cfg.min_points
        centres, visibility = centres[keep], visibility[keep]
    return centres, visibility


def fit_scan(ranges, radius: float, cfg: ScanDetectorConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The circles of `radius` one scan shows, in the sensor frame: (centres (S, 2), visibility (S,) in [0, 1]),
    visibility = returns seen / returns a fully visible circle there casts (capped at 1)."""
    centres, visibility = _scan_circles(ranges, radius, cfg or DEFAULT)
    return np.stack([centres.real, centres.imag], axis=1), visibility


@lru_cache(maxsize=32)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n, 1)


def _fuse(centres: np.ndarray, visibility: np.ndarray, within: float) -> tuple[np.ndarray, np.ndarray]:
    """Circles closer than `within` are one body cut in pieces (by noise, or by returns lost past the laser's
    reach): fused closest first, weighted by what each piece saw."""
    n = len(centres)
    if n < 2:
        return centres, visibility
    i, j = _pairs(n)
    d = np.abs(centres[i] - centres[j])
    close = np.flatnonzero(d < within)
    if close.size == 0:
        return centres, visibility
    centres, visibility, alive = centres.copy(), visibility.copy(), np.ones(n, bool)
    close = close[np.argsort(d[close])]
    for a, b in zip(i[close].tolist(), j[close].tolist()):
        if alive[a] and alive[b]:
            va, vb = visibility[a], visibility[b]
            centres[a] = (centres[a] * va + centres[b] * vb) / (va + vb + 1e-12)
            visibility[a], alive[b] = min(1.0, va + vb), False
    return centres[alive], visibility[alive]


def _pair_legs(legs: np.ndarray, visibility: np.ndarray, cfg: ScanDetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """People from complex leg centres (L,): closest pairs first within `max_leg_separation` (midpoint, mean
    visibility), then each unpaired leg alone (`_alone`)."""
    n = len(legs)
    if n < 2:
        return _alone(legs, visibility, cfg)
    i, j = _pairs(n)
    d = np.abs(legs[i] - legs[j])
    near = np.flatnonzero(d <= cfg.max_leg_separation)
    near = near[np.argsort(d[near])]
    free = np.ones(n, bool)
    xy, conf = [], []
    for a, b in zip(i[near].tolist(), j[near].tolist()):
        if free[a] and free[b]:
            free[a] = free[b] = False
            xy.append((legs[a] + legs[b]) / 2)
            conf.append((visibility[a] + visibility[b]) / 2)
    lone_xy, lone_conf = _alone(legs[free], visibility[free], cfg)
    return np.concatenate([np.asarray(xy, complex), lone_xy]), np.concatenate([np.asarray(conf, float), lone_conf])


def _alone(legs: np.ndarray, visibility: np.ndarray, cfg: ScanDetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """People seen by one leg each: `lone_leg_offset` behind the leg along its beam, less confident."""
    return legs * (1 + cfg.lone_leg_offset / np.maximum(np.abs(legs), 1e-9)), cfg.single_leg_weight * visibility


def detect_people(
    ranges, pose, cfg: ScanDetectorConfig | None = None, body: str = "legs"
) -> tuple[np.ndarray, np.ndarray]:
    """People in one scan `ranges` (B,) (np.inf: no return) taken from `pose` (x, y, yaw) in the world:
    (xy (M, 2) world frame, confidence (M,) in [0, 1]). `body` is what the scan cuts: two shins per person
    ("legs") or the 0.3 m disc ("disc")."""
    cfg = cfg or DEFAULT
    if body not in BODIES:
        raise UserError(f"body: unknown {body!r}; choose one of {', '.join(BODIES)}")
    if body == "legs":
        xy, conf = _pair_legs(*_fuse(*_scan_circles(ranges, cfg.leg_radius, cfg), 2 * cfg.leg_radius), cfg)
    else:
        xy, conf = _fuse(*_scan_circles(ranges, cfg.body_radius, cfg), DISC_FUSE * cfg.body_radius)
    if cfg.min_confidence > 0:
        keep = conf >= cfg.min_confidence
        xy, conf = xy[keep], conf[keep]
    x, y, yaw = (float(v) for v in pose)
    world = complex(x, y) + complex(math.cos(yaw), math.sin(yaw)) * xy
    return np.stack([world.real, world.imag], axis=1), conf
