"""What the robot perceives of the humans, the same in every world (2D, the unicycle rungs, PyBullet).

* ``truth``: the humans' true rows.
* ``tracker``: a range sensor's detections (`detect`: Gaussian noise, missed detections, nothing
  beyond its range) through the Kalman tracker (`Tracker`), once per model step. A slot without a
  confirmed track is the tracker's placeholder row (10 m behind the robot, still; see
  `policy.perception.tracker`). Before t = 0 the tracker watches the still crowd `warmup` times, as a
  robot's tracker runs before it is sent off, so that the humans in range are confirmed at the start.
* ``laser``: the LDS-01's scan of the humans' legs (`policy.perception.laser`: occlusion, range, the
  spec's noise) through the scan detector (`policy.perception.detector`) into the same tracker. The
  scan is cast analytically here; a world with bodies (PyBullet) gives its own ray cast (`scanner`).
  One scan per model step, the tracker's rate (docs/deviations.md, "The laser's rate").

The detector's draws come from their own stream, seeded by (case seed, PERCEPTION_STREAM): a case
perceives the same noise and misses in every world and for every policy, and the crowd's own draws
are untouched by the sensor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from policy.crowd.config import PERCEPTIONS
from policy.crowd.state import GOAL, POS, VEL, facing
from policy.perception.centres import DetectorConfig, detect
from policy.perception.detector import ScanDetectorConfig, detect_people
from policy.perception.laser import Gait, LaserConfig, LegConfig, cast, circles, measure, scan_pose, shadowed
from policy.perception.tracker import Tracker, TrackerConfig, tracking_errors
from policy.util.errors import UserError

PERCEPTION_STREAM = 1


@dataclass(frozen=True)
class SensorConfig:
    perception: str = "truth"  # PERCEPTIONS
    detector: DetectorConfig = DetectorConfig()
    # ORCA humans change velocity at once every model step; TrackerConfig's 0.1 (tuned on smooth
    # synthetic walkers) lags them. ORCA robot, test cases 0-29, success truth / q 0.1 / 0.3 / 1 / 3:
    # simple 0.93 / - / 0.87 / 0.97 / 0.93, complex 0.87 / 0.63 / 0.73 / 0.77 / 0.70.
    # model="imm" nearly halves the velocity RMSE (0.163 vs 0.295 m/s) but costs ORCA 9-13 points
    # of success on validation cases 0-99 (docs/deviations.md, Tracker): q = 1 stays.
    tracker: TrackerConfig = TrackerConfig(process_noise=1.0)
    warmup: int | None = None  # tracker updates on the still crowd before t = 0; None: confirm - 1
    laser: LaserConfig = LaserConfig()  # perception "laser": the LDS-01 and what of a human it sees
    scan_detector: ScanDetectorConfig = ScanDetectorConfig()  # perception "laser": scan -> people

    def __post_init__(self):
        if self.perception not in PERCEPTIONS:
            raise UserError(f"perception: unknown {self.perception!r}; choose one of {', '.join(PERCEPTIONS)}")
        w = self.warmup
        if w is not None and not (isinstance(w, (int, np.integer)) and not isinstance(w, bool) and w >= 0):
            raise UserError(f"tracker warm-up must be None or an int >= 0, got {w!r}")
        parts = (
            ("detector", DetectorConfig),
            ("tracker", TrackerConfig),
            ("laser", LaserConfig),
            ("scan_detector", ScanDetectorConfig),
        )
        for name, cls in parts:
            if not isinstance(getattr(self, name), cls):
                raise UserError(f"SensorConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SensorConfig:
        """The inverse of `to_dict` (JSON turns the tracker's tuple into a list); a config saved before the
        laser existed gets its defaults."""
        try:
            tracker = {**d["tracker"], "imm_jump_sigma": tuple(d["tracker"]["imm_jump_sigma"])}
            return cls(
                d["perception"],
                DetectorConfig(**d["detector"]),
                TrackerConfig(**tracker),
                d["warmup"],
                LaserConfig(**d.get("laser", {})),
                ScanDetectorConfig(**d.get("scan_detector", {})),
            )
        except (KeyError, TypeError) as e:
            raise UserError(f"not a sensor config ({type(e).__name__}: {e})") from None

    def build(self, human_num: int, radius: float, dt: float) -> Sensor | None:
        """The world's sensor (None for the truth): the world calls this, so it never imports perception."""
        return None if self.perception == "truth" else Sensor(self, human_num, radius, dt)

    @property
    def warmup_steps(self) -> int:
        return self.tracker.confirm - 1 if self.warmup is None else self.warmup


class Sensor:
    """One world's perception: `reset` at t = 0, then `observe` after every step.

    Both take the true rows (H, 5) [px, py, vx, vy, radius] and the robot's heading, and return the
    perceived rows, the same shape; `seen` is then the (H,) mask of rows that hold a confirmed track
    (None: the truth, all real). `track_sq` and `false_tracks` accumulate the tracker's errors over the
    episode. With the laser, `legs` (H, 2, 2), `scan` (pose, ranges) and `people` (xy, confidence) hold
    the last look, for a video or a bag to draw.

    `scanner(pose, truth, legs) -> (B,)` gives the true ranges from the sensor pose (x, y, yaw): by
    default the exact 2D cast; the PyBullet world sets its ray cast against the leg bodies.
    """

    def __init__(self, config: SensorConfig, num_humans: int, radius: float, dt: float):
        self.config, self.dt = config, dt
        self.tracker = self.gait = None
        self.scanner = self.cast
        self.scan = self.people = self.legs = None
        if config.perception != "truth":
            if not math.isclose(config.tracker.dt, dt):
                # The tracker runs in model time: positions are geometry-identical to training, so
                # its velocity estimates come out in model units without rescaling.
                raise UserError(
                    f"the tracker's dt ({config.tracker.dt}) must equal the world's dt ({dt}): "
                    "the tracker runs once per model step"
                )
            self.tracker = Tracker(num_humans, radius, config.tracker)
        if config.perception == "laser":
            self.gait = Gait(num_humans, LegConfig())  # the world's legs; the detector has its own prior
        self.seen = None

    def reset(self, seed: int, truth: np.ndarray, robot_xy, goal_xy, yaw: float = 0.0) -> np.ndarray:
        self.track_sq = [0.0, 0.0, 0]  # sums of squared position / velocity errors, matched tracks
        self.false_tracks = 0
        if self.tracker is not None:
            self.rng = np.random.default_rng([int(seed), PERCEPTION_STREAM])
            self.tracker.reset()
            if self.gait is not None:
                self.legs = self.gait.reset(truth)
            for _ in range(self.config.warmup_steps):
                self._look(truth, robot_xy, goal_xy, yaw)
        return self._track(truth, robot_xy, goal_xy, yaw)

    def observe(self, truth: np.ndarray, robot_xy, goal_xy, yaw: float = 0.0) -> np.ndarray:
        if self.gait is not None:
            self.legs = self.gait.step(truth, self.dt)
        return self._track(truth, robot_xy, goal_xy, yaw)

    def detections(self, truth: np.ndarray, robot_xy, yaw: float) -> np.ndarray:
        """(M, 2) world-frame detections of one look: the range sensor's, or the laser scan's people."""
        if self.gait is None:
            return detect(truth[:, :2], robot_xy, self.config.detector, self.rng)
        pose = scan_pose(float(robot_xy[0]), float(robot_xy[1]), float(yaw))
        ranges = measure(self.scanner(pose, truth, self.legs), self.config.laser, self.rng)
        self.scan = pose, ranges
        self.people = detect_people(ranges, pose, self.config.scan_detector, self.config.laser.body)
        return self.people[0]

    def _look(self, truth: np.ndarray, robot_xy, goal_xy, yaw: float) -> np.ndarray:
        """One detection and tracker update; a laser's tracker is told which tracks its scan could not see."""
        hidden = self._hidden if self.gait is not None else None
        return self.tracker.update(self.detections(truth, robot_xy, yaw), robot_xy, goal_xy, hidden)

    def _hidden(self, xy: np.ndarray) -> np.ndarray:
        """Which of these predicted centres the last scan could not have seen (a nearer return before them)."""
        return shadowed(*self.scan, xy, self.tracker.radius)

    def cast(self, pose, truth: np.ndarray, legs: np.ndarray | None) -> np.ndarray:
        """The exact 2D scan of the humans' legs (or discs) from `pose`."""
        centres, radii = circles(truth, legs, self.config.laser, self.gait.cfg)
        return cast(np.array(pose[:2]), pose[2], centres, radii, self.config.laser.beams)

    def _track(self, truth: np.ndarray, robot_xy, goal_xy, yaw: float) -> np.ndarray:
        if self.tracker is None:
            return np.array(truth, dtype=float)
        rows = self._look(truth, robot_xy, goal_xy, yaw)
        self.seen = self.tracker.live
        pos_err, vel_err = tracking_errors(rows, truth[:, :4], self.tracker.live)
        ok = ~np.isnan(pos_err)
        self.track_sq[0] += float(np.sum(pos_err[ok] ** 2))
        self.track_sq[1] += float(np.sum(vel_err[ok] ** 2))
        self.track_sq[2] += int(ok.sum())
        self.false_tracks += int((~ok).sum())
        return rows


def perceive(config: SensorConfig, seed: int, robot: np.ndarray, humans: np.ndarray, radius: float, dt: float):
    """What a world with this sensor would have shown along a recorded episode: robot (T+1, 9) and
    true humans (T+1, H, 5) -> perceived humans (T+1, H, 5) and seen (T+1, H).

    The detector draws from the case's own stream, so this equals the online perception of the same
    episode step for step (the behaviour policy acted on the truth, so the trajectory is the same).
    """
    sensor, goal = Sensor(config, humans.shape[1], radius, dt), robot[0, GOAL]
    heading = math.atan2(goal[1] - robot[0, 1], goal[0] - robot[0, 0])  # the 2D world's laser_heading
    rows = [sensor.reset(seed, humans[0], robot[0, POS], goal, heading)]
    seen = [sensor.seen]
    for t in range(1, len(robot)):
        heading = facing(heading, *robot[t, VEL])
        rows.append(sensor.observe(humans[t], robot[t, POS], goal, heading))
        seen.append(sensor.seen)
    return np.stack(rows), np.stack(seen)
