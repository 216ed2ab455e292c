"""Headless RGB cameras for the PyBullet crowd scene.

Two views: ``topdown`` (fixed, looks straight down on the whole arena, +x right and
+y up in the image) and ``chase`` (follows the robot from behind). Rendering uses
PyBullet's CPU TinyRenderer, so it works without a display or GPU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p

from policy.util.errors import SettingError, UserError
from policy.util.settings import setting
from turtlebot_sim.options import CAMERA_NAMES


@dataclass(frozen=True)
class CameraConfig:
    """Camera intrinsics and placement. Lengths in metres, angles in radians."""

    name: str = "topdown"
    width: int = setting(320, flag="--width")  # pixels; its flag is deploy's, written there (the video's)
    height: int = setting(240, flag="--height")  # pixels
    fov: float = math.radians(60.0)  # vertical field of view
    near: float = 0.05
    far: float = 30.0
    # Topdown: nearly orthographic, so a pedestrian is a disc anywhere in the frame (PyBullet's
    # TinyRenderer draws nothing with an orthographic matrix): 80 m above the arena centre with the
    # fov that sees +-topdown_half_extent m vertically (13 m x 17.3 m at 4:3, the 10 m crowd square
    # and both goals with a margin); near/far hug the scene's 0-2 m.
    topdown_centre: tuple[float, float] = (0.0, 0.0)
    topdown_height: float = 80.0
    topdown_half_extent: float = 6.5
    # Chase: eye this far behind and above the robot, looking at a point ahead of it.
    chase_distance: float = 1.5
    chase_height: float = 1.0
    chase_lookahead: float = 1.0  # the look-at point is this far in front of the robot
    chase_target_height: float = 0.1

    def __post_init__(self):
        if self.name not in CAMERA_NAMES:
            raise SettingError(
                CameraConfig, "name", f"unknown camera {self.name!r}; valid names: {', '.join(CAMERA_NAMES)}"
            )
        for field in ("width", "height"):
            value = getattr(self, field)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, np.integer))
                or not 16 <= value <= 4096
                or value % 2
            ):  # video encoders need even sizes; past 4096 an offscreen frame is a GiB
                raise SettingError(CameraConfig, field, f"must be an even number of pixels in 16..4096, got {value!r}")
        if not 0.0 < self.fov < math.pi:
            raise SettingError(CameraConfig, "fov", f"must be in (0, pi) radians, got {self.fov!r}")
        if not 0.0 < self.near < self.far:
            raise UserError(
                f"CameraConfig.near/far must satisfy 0 < near < far, got near={self.near!r} far={self.far!r}"
            )
        if len(self.topdown_centre) != 2:
            raise SettingError(CameraConfig, "topdown_centre", f"must be (x, y), got {self.topdown_centre!r}")
        if not 5.0 <= self.topdown_height <= 1000.0:
            raise SettingError(CameraConfig, "topdown_height", f"must be in 5..1000 m, got {self.topdown_height!r}")
        if not 0.5 <= self.topdown_half_extent <= 100.0:
            raise SettingError(
                CameraConfig, "topdown_half_extent", f"must be in 0.5..100 m, got {self.topdown_half_extent!r}"
            )
        if self.chase_distance <= 0.0:
            raise SettingError(CameraConfig, "chase_distance", f"must be > 0, got {self.chase_distance!r}")
        if self.chase_height <= 0.0:
            raise SettingError(CameraConfig, "chase_height", f"must be > 0, got {self.chase_height!r}")
        if self.chase_lookahead < 0.0:
            raise SettingError(CameraConfig, "chase_lookahead", f"must be >= 0, got {self.chase_lookahead!r}")


class Camera:
    """Renders one view of the scene held by ``client_id``."""

    def __init__(self, client_id: int, config: CameraConfig = CameraConfig()):
        self.client_id = client_id
        self.config = c = config
        # Matrices are plain math; computing them once keeps render() to one PyBullet call.
        top = c.name == "topdown"
        self._proj = p.computeProjectionMatrixFOV(
            fov=math.degrees(2 * math.atan(c.topdown_half_extent / c.topdown_height) if top else c.fov),
            aspect=c.width / c.height,
            nearVal=c.topdown_height - 5.0 if top else c.near,
            farVal=c.topdown_height + 5.0 if top else c.far,
            physicsClientId=client_id,
        )
        self._topdown_view = None
        if c.name == "topdown":
            cx, cy = c.topdown_centre
            # Up vector +y: looking down -z, this puts world +x to the image right and +y to the top.
            self._topdown_view = p.computeViewMatrix(
                cameraEyePosition=[cx, cy, c.topdown_height],
                cameraTargetPosition=[cx, cy, 0.0],
                cameraUpVector=[0.0, 1.0, 0.0],
                physicsClientId=client_id,
            )

    def view_matrix(self, robot_pose=None):
        """The 16-float view matrix; ``robot_pose`` (x, y, yaw) is needed for ``chase``."""
        if self._topdown_view is not None:
            return self._topdown_view
        if robot_pose is None:
            raise ValueError("Camera 'chase' needs robot_pose=(x, y, yaw) in render()")  # a caller bug
        c = self.config
        x, y, yaw = (float(v) for v in robot_pose)
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        return p.computeViewMatrix(
            cameraEyePosition=[x - c.chase_distance * cos_yaw, y - c.chase_distance * sin_yaw, c.chase_height],
            cameraTargetPosition=[
                x + c.chase_lookahead * cos_yaw,
                y + c.chase_lookahead * sin_yaw,
                c.chase_target_height,
            ],
            cameraUpVector=[0.0, 0.0, 1.0],
            physicsClientId=self.client_id,
        )

    def render(self, robot_pose=None) -> np.ndarray:
        """One RGB frame, shape (height, width, 3), dtype uint8."""
        c = self.config
        _, _, rgba, _, _ = p.getCameraImage(
            c.width,
            c.height,
            viewMatrix=self.view_matrix(robot_pose),
            projectionMatrix=self._proj,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client_id,
        )
        # rgba is a flat list or an (H, W, 4) array depending on the PyBullet build; both reshape.
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)
        return np.ascontiguousarray(rgba[:, :, :3])  # contiguous so cv2 can draw on it


def overlay(
    frame: np.ndarray,
    lines: list[str],
    highlight: tuple[int, tuple] | None = None,
    legend: list[tuple[str, tuple, str]] = (),
) -> np.ndarray:
    """A copy of ``frame`` with ``lines`` top-left on a dark panel, line ``highlight[0]`` in colour
    ``highlight[1]`` (the episode's outcome), and a ``legend`` panel bottom-left: (label, RGB, mark) rows,
    mark one of "ring", "cross", "line". Sizes follow the frame's height, so it reads at any size."""
    out = np.array(frame, dtype=np.uint8, copy=True, order="C")
    height, width = out.shape[:2]
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.5 * height / 480.0 * 1.4  # 0.7 at 480 px
    thickness = max(1, round(height / 300.0))
    margin = max(4, round(height / 60.0))

    def panel(rows: list[str], top: int, indent: int = 0, scale: float = scale) -> tuple[int, int, int]:
        sizes = [cv2.getTextSize(t, font, scale, thickness)[0] for t in rows]
        line_h = max((h for _, h in sizes), default=0) + margin
        x1 = min(width, 2 * margin + indent + max((w for w, _ in sizes), default=0))
        y0, y1 = max(0, top), min(height, top + margin + line_h * len(rows))
        out[y0:y1, :x1] = (out[y0:y1, :x1] * 0.45).astype(np.uint8)  # darken: white text reads on any floor
        return line_h, y0, x1

    if lines:
        line_h, _, _ = panel(lines, 0)
        for i, text in enumerate(lines):
            colour = highlight[1] if highlight and highlight[0] == i else (255, 255, 255)
            cv2.putText(out, text, (margin, line_h * (i + 1)), font, scale, colour, thickness, cv2.LINE_AA)
    if legend:
        labels, small = [label for label, _, _ in legend], 0.7 * scale  # smaller: it must not hide the start
        key = 2 * margin  # the width of a row's sample mark
        probe = cv2.getTextSize("Ag", font, small, thickness)[0][1] + margin
        line_h, y0, _ = panel(labels, height - margin - probe * len(labels), key + margin, small)
        for i, (label, colour, mark) in enumerate(legend):
            y = y0 + line_h * (i + 1)
            cx, cy, r = margin + key // 2, y - line_h // 3, key // 2
            if mark == "ring":
                cv2.circle(out, (cx, cy), r, colour, thickness + 1, cv2.LINE_AA)
            elif mark == "cross":
                cv2.line(out, (cx - r, cy), (cx + r, cy), colour, thickness + 1, cv2.LINE_AA)
                cv2.line(out, (cx, cy - r), (cx, cy + r), colour, thickness + 1, cv2.LINE_AA)
            else:
                cv2.line(out, (cx - r, cy), (cx + r, cy), colour, thickness + 1, cv2.LINE_AA)
            cv2.putText(out, label, (2 * margin + key, y), font, small, (255, 255, 255), thickness, cv2.LINE_AA)
    return out


def project(camera: Camera, points_xyz, robot_pose=None) -> np.ndarray:
    """Pixel coordinates (N, 2) [u right, v down] of world points (N, 3) in ``camera``'s image.

    Points behind the camera get NaN. Used to draw marks (the robot's disc, its goal) on frames.
    """
    c = camera.config
    # PyBullet matrices are flat column-major 4x4 (OpenGL): reshape then transpose.
    view = np.asarray(camera.view_matrix(robot_pose), dtype=float).reshape(4, 4).T
    proj = np.asarray(camera._proj, dtype=float).reshape(4, 4).T
    pts = np.asarray(points_xyz, dtype=float).reshape(-1, 3)
    clip = np.hstack([pts, np.ones((len(pts), 1))]) @ (proj @ view).T
    w = clip[:, 3:4]
    ndc = np.where(w > 1e-9, clip[:, :2] / np.where(w > 1e-9, w, 1.0), np.nan)
    return np.column_stack([(ndc[:, 0] + 1.0) * 0.5 * c.width, (1.0 - ndc[:, 1]) * 0.5 * c.height])
