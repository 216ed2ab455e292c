"""What a learned policy sees: the (3, H, 13) stack, normalised, with the shortcuts removed.

The dataset's robot velocity in each frame is exactly its previous executed action, and the
differences of the human rows between frames carry it too (the rows are robot-relative). A policy
that can read it copies it (causal confusion) and never reacts. `ObsSpec` says which inputs the
networks get:
- `frames`: how many of the 3 frames (1 = the current one);
- `robot_velocity`: whether the robot's own (vx, vy) columns are kept;
- `ego_history`: past frames re-expressed relative to the *current* robot position and goal axes,
  so frame differences show how the humans moved, not how the robot did;
- `sort_humans`: rows ordered by current distance, nearest first (an MLP has one input slot per
  human: unsorted, each slot must learn every role; sorted, slot 0 is always the nearest).
- `mask_unseen`: the human-radius column, a constant otherwise dropped, becomes the mask of rows a
  sensor does not see: 0 on a real human, 1 on a placeholder (`joint_state` gives it radius 0).
  The ST2 encoder then ignores those rows (`ST2Encoder(mask_col=...)`); an MLP reads the flag.
Dropped columns and constants are zero after normalisation, so every row stays 13-d.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from policy.crowd.state import DIST_COL, FRAMES, HUMAN_RADIUS_COL, JOINT_DIM, POS, ROBOT_DIM, goal_axes
from policy.util.errors import DatasetError
from policy.util.settings import setting

ROBOT_VEL_COLS = (4, 5)
# The goal frame's lateral columns (robot vy, human py, human vy). A scene mirrored about the robot->goal
# axis negates them in every frame, ego or not, and leaves the rest (distances, the sort order) unchanged.
LATERAL_COLS = (5, 7, 9)
CONSTANT_COLS = (1, 2, 3, 10, 12)  # v_pref, theta, robot radius, human radius, radius sum


@dataclass(frozen=True)
class ObsSpec:
    frames: int = setting(1, "frames of the stack the policy sees", choices=(1, 2, 3))
    robot_velocity: bool = setting(
        False, "let the policy see the robot's own velocity (then it copies its previous action; learning_notes.md)"
    )
    ego_history: bool = setting(
        True,
        "past frames relative to the past robot positions (the paper's stack) instead of the current one",
        flag="--raw-history",
        negate=True,
    )
    sort_humans: bool = True
    mask_unseen: bool = setting(
        False,
        "learn from what the dataset's sensor showed (a dataset from `collect --perception tracker` or laser), "
        "ignore the humans it did not see, and validate through that sensor",
        flag="--perceived",
    )

    @classmethod
    def from_dict(cls, d: dict) -> ObsSpec:
        """A checkpoint's spec; fields added since it was saved take their defaults."""
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})

    def __post_init__(self):
        if self.frames not in (1, 2, 3):
            raise ValueError(f"ObsSpec.frames: 1, 2 or 3, got {self.frames!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def dropped(self) -> tuple[int, ...]:
        cols = CONSTANT_COLS + (() if self.robot_velocity else ROBOT_VEL_COLS)
        return tuple(c for c in cols if not (self.mask_unseen and c == HUMAN_RADIUS_COL))


def ego_frames(obs: np.ndarray, robot_hist: np.ndarray) -> np.ndarray:
    """Human columns of every frame re-expressed in the current frame's robot-centred goal axes.

    obs (N, 3, H, 13) in each frame's own axes; robot_hist (N, 3, 9) the robot's full state at
    the same frames. The current frame is unchanged; every frame gets the current robot columns.
    """
    out = obs.astype(np.float32, copy=True)
    c, s = goal_axes(robot_hist)  # (N, 3) each frame's goal axes
    cn, sn = c[:, -1:, None], s[:, -1:, None]  # the current frame's
    c, s = c[..., None], s[..., None]
    # frame axes -> world -> current axes; positions also shift by the robot's move since that frame
    px, py, vx, vy = (obs[..., k] for k in (6, 7, 8, 9))
    wx, wy = px * c - py * s, px * s + py * c
    wvx, wvy = vx * c - vy * s, vx * s + vy * c
    shift = robot_hist[:, :, None, POS] - robot_hist[:, -1:, None, POS]  # (N, 3, 1, 2)
    wx, wy = wx + shift[..., 0], wy + shift[..., 1]
    out[..., 6] = wx * cn + wy * sn
    out[..., 7] = wy * cn - wx * sn
    out[..., 8] = wvx * cn + wvy * sn
    out[..., 9] = wvy * cn - wvx * sn
    out[..., DIST_COL] = np.hypot(wx, wy)
    out[..., :6] = obs[:, -1:, :, :6]  # the robot's own past (its progress in d_g) would leak too
    return out


def dataset_robot_history(
    robot: np.ndarray, step: np.ndarray, episode: np.ndarray, actions: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 9) robot states at the frames of each row's observation and next observation.

    Frames follow eq. 14's padding (steps max(s-2, 0), max(s-1, 0), s). The state after a
    row's step is the next row's when the episode goes on, else it is integrated from the
    executed action (the episode's last row).
    """
    n = len(robot)
    t = np.arange(n)
    start = t - step
    if not (np.all(start >= 0) and np.all(episode[start] == episode) and np.all(step[start] == 0)):
        raise DatasetError(
            "dataset rows are not whole episodes in order (infos/episode_id, infos/step); "
            "re-collect it with `st2orl collect`"
        )
    hist = np.stack([robot[start + np.maximum(step - 2 + k, 0)] for k in range(FRAMES)], axis=1)
    after = robot.copy()
    after[:, 0:2] += actions * dt
    after[:, 2:4] = actions
    goes_on = np.zeros(n, bool)
    goes_on[:-1] = episode[1:] == episode[:-1]
    after[goes_on] = robot[1:][goes_on[:-1]]
    nxt = np.concatenate([hist[:, 1:], after[:, None]], axis=1)
    return hist, nxt


def mirrored(x, mean, scale):
    """Normalised stacks (..., 13) of the mirrored scenes: each lateral column x = (c - m) * s becomes
    (-c - m) * s = -x - 2 m s. Works on numpy arrays and torch tensors alike (a copy)."""
    out = x.clone() if hasattr(x, "clone") else np.array(x, copy=True)
    for c in LATERAL_COLS:
        out[..., c] = -x[..., c] - 2 * mean[c] * scale[c]
    return out


def robot_part(x):
    """The current frame's robot columns (equal in every row): the vector the heads get as well."""
    return x[:, -1, 0, :ROBOT_DIM]


def select(obs: np.ndarray, robot_hist: np.ndarray | None, spec: ObsSpec) -> np.ndarray:
    """(N, frames, H, 13) raw inputs as the spec wants them (before normalisation)."""
    if spec.ego_history and spec.frames > 1:
        obs = ego_frames(obs, robot_hist)
    obs = obs[:, FRAMES - spec.frames :]
    if spec.sort_humans:
        order = np.argsort(obs[:, -1, :, DIST_COL], axis=1, kind="stable")  # nearest first
        obs = np.take_along_axis(obs, order[:, None, :, None], axis=2)
    return np.ascontiguousarray(obs, dtype=np.float32)


def norm_stats(x: np.ndarray, spec: ObsSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per-column mean and 1/std over all rows and frames; dropped columns get scale 0.

    With `spec.mask_unseen` the human-radius column maps the humans' radius to exactly 0 and a
    row not seen (radius 0) to exactly 1: (r - r_h) * (-1 / r_h)."""
    flat = x.reshape(-1, JOINT_DIM).astype(np.float64)
    mean, std = flat.mean(0), flat.std(0)
    scale = np.where(std > 1e-6, 1.0 / np.maximum(std, 1e-6), 0.0)
    scale[list(spec.dropped)] = 0.0
    mean, scale = mean.astype(np.float32), scale.astype(np.float32)
    if spec.mask_unseen:
        radii = np.unique(flat[:, HUMAN_RADIUS_COL][flat[:, HUMAN_RADIUS_COL] > 0])
        if len(radii) != 1:
            raise DatasetError(f"mask_unseen needs one human radius in the data, found {radii.tolist()[:5]}")
        r = np.float32(radii[0])
        mean[HUMAN_RADIUS_COL], scale[HUMAN_RADIUS_COL] = r, np.float32(-1.0) / r
    return mean, scale
