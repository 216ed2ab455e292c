"""Camera rendering: fast checks on a DIRECT client."""

import dataclasses
import math

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from turtlebot_sim.camera import CAMERA_NAMES, Camera, CameraConfig, overlay

RED = [1.0, 0.0, 0.0, 1.0]
BLUE = [0.0, 0.0, 1.0, 1.0]


def _add_body(cid, shape, position, rgba, **size):
    col = p.createCollisionShape(shape, physicsClientId=cid, **size)
    if "height" in size:  # createVisualShape names a cylinder's height "length"
        size["length"] = size.pop("height")
    vis = p.createVisualShape(shape, rgbaColor=rgba, physicsClientId=cid, **size)
    return p.createMultiBody(0.0, col, vis, basePosition=position, physicsClientId=cid)


@pytest.fixture(scope="module")
def scene():
    """Plane, a red 1 m box at the origin, a blue cylinder at (+4, 0), a grey box on +y."""
    cid = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    p.loadURDF("plane.urdf", physicsClientId=cid)
    _add_body(cid, p.GEOM_BOX, [0, 0, 0.5], RED, halfExtents=[0.5, 0.5, 0.5])
    _add_body(cid, p.GEOM_CYLINDER, [4, 0, 0.5], BLUE, radius=0.6, height=1.0)
    _add_body(cid, p.GEOM_BOX, [0, 4, 0.2], [0.5, 0.5, 0.5, 1], halfExtents=[0.2, 0.2, 0.2])
    yield cid
    p.disconnect(physicsClientId=cid)


def _is_red(px):
    r, g, b = (int(v) for v in px)
    return r > 100 and r > 2 * g and r > 2 * b


def _is_blue(px):
    r, g, b = (int(v) for v in px)
    return b > 100 and b > 2 * r and b > 2 * g


@pytest.mark.parametrize("name", CAMERA_NAMES)
def test_render_shape_dtype_not_constant(scene, name):
    cam = Camera(scene, CameraConfig(name=name, width=32, height=24))
    frame = cam.render(robot_pose=(0.0, -4.0, math.pi / 2))
    assert frame.shape == (24, 32, 3)
    assert frame.dtype == np.uint8
    assert frame.flags["C_CONTIGUOUS"]
    assert frame.std() > 1.0  # not a constant image


def test_topdown_places_objects(scene):
    cam = Camera(scene, CameraConfig(name="topdown", width=64, height=48))
    frame = cam.render()
    h, w, _ = frame.shape
    assert _is_red(frame[h // 2, w // 2]), frame[h // 2, w // 2]
    # +x is to the image right: the blue cylinder at (4, 0) is right of centre, nothing blue on the left.
    right = frame[h // 2, w // 2 + 1 :]
    left = frame[h // 2, : w // 2 - 1]
    assert any(_is_blue(px) for px in right)
    assert not any(_is_blue(px) for px in left)


def test_chase_follows_robot(scene):
    cam = Camera(scene, CameraConfig(name="chase", width=64, height=48))
    # Robot at (-2, 0) facing +x: the red box is straight ahead, so the image centre column is red.
    ahead = cam.render(robot_pose=(-2.0, 0.0, 0.0))
    assert any(_is_red(px) for px in ahead[:, 32])
    # Facing away from the box: no red anywhere.
    away = cam.render(robot_pose=(-2.0, 0.0, math.pi))
    assert not any(_is_red(px) for px in away.reshape(-1, 3))
    with pytest.raises(ValueError, match="robot_pose"):
        cam.render()


def test_unknown_camera_name():
    with pytest.raises(ValueError) as info:
        CameraConfig(name="fisheye")
    msg = str(info.value)
    assert "\n" not in msg
    assert "fisheye" in msg and all(n in msg for n in CAMERA_NAMES)


@pytest.mark.parametrize(
    "field, value",
    [
        ("width", 0),
        ("height", -1),
        ("fov", 4.0),
        ("near", 0.0),
        ("topdown_height", 2.0),
        ("topdown_half_extent", 0.0),
        ("chase_distance", 0.0),
    ],
)
def test_config_validation_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        CameraConfig(**{field: value})


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        CameraConfig().width = 10


def test_overlay_draws_without_touching_input():
    frame = np.zeros((240, 320, 3), np.uint8)
    out = overlay(frame, ["t = 1.25 s", "event: collision", "min dist 0.31 m"])
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert out.max() == 255 and frame.max() == 0


def test_project_matches_the_render(scene):
    """project() puts world points where the renderer draws them (used for the overlay marks)."""
    from turtlebot_sim.camera import project

    cam = Camera(scene, CameraConfig(name="topdown", width=64, height=48))
    uv = project(cam, [[0.0, 0.0, 0.0], [4.0, 0.0, 1.0], [0.0, 4.0, 0.0]])
    assert np.allclose(uv[0], (32, 24), atol=0.5)  # the arena centre is the image centre
    assert uv[1][0] > 40 and abs(uv[1][1] - 24) < 1  # +x is image right
    assert uv[2][1] < 12  # +y is image up
    frame = cam.render()
    u, v = np.round(uv[1]).astype(int)
    assert frame[v, u, 2] > 150 and frame[v, u, 0] < 100  # the blue cylinder's top is there
    chase = Camera(scene, CameraConfig(name="chase", width=64, height=48))
    behind = project(chase, [[-5.0, 0.0, 0.1]], robot_pose=(0.0, 0.0, 0.0))
    assert np.isnan(behind).all()  # behind the camera
