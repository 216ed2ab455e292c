"""The tracker perception's sensor: noisy detections of each pedestrian's centre, the stand-in for a
range sensor's people detector (the laser's own is `policy.perception.detector`). Numpy only, so that
the CLI builds its flags from `DetectorConfig` without loading the tracker's filterpy and scipy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policy.util.errors import SettingError, is_number
from policy.util.settings import setting


@dataclass(frozen=True)
class DetectorConfig:
    sigma: float = 0.05  # m, std of Gaussian position noise per axis
    miss_prob: float = setting(0.0, "tracker perception: detection miss probability")
    max_range: float | None = setting(None, "tracker perception: detection range, m (the LDS reaches 3.5)")

    def __post_init__(self):
        for name, ok, allowed in (
            ("sigma", is_number(self.sigma) and self.sigma >= 0, ">= 0"),
            ("miss_prob", is_number(self.miss_prob) and 0 <= self.miss_prob <= 1, "in [0, 1]"),
            ("max_range", self.max_range is None or (is_number(self.max_range) and self.max_range > 0), "None or > 0"),
        ):
            if not ok:
                raise SettingError(DetectorConfig, name, f"must be {allowed}, got {getattr(self, name)!r}")


def detect(true_xy: np.ndarray, robot_xy: np.ndarray, config: DetectorConfig, rng: np.random.Generator) -> np.ndarray:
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
