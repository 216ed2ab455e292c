"""Camera rendering and video recording: fast checks on a DIRECT client."""

import math
import os

import cv2
import numpy as np
import pybullet as p
import pybullet_data
import pytest

from turtlebot_sim.camera import CAMERA_NAMES, Camera, CameraConfig, overlay
from turtlebot_sim.recorder import VideoRecorder, check_writable, read_frame_count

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
    [("width", 0), ("height", -1), ("fov", 4.0), ("near", 0.0), ("topdown_height", 100.0), ("chase_distance", 0.0)],
)
def test_config_validation_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        CameraConfig(**{field: value})


def test_config_is_frozen():
    with pytest.raises(Exception):
        CameraConfig().width = 10


def test_overlay_draws_without_touching_input():
    frame = np.zeros((240, 320, 3), np.uint8)
    out = overlay(frame, ["t = 1.25 s", "event: collision", "min dist 0.31 m"])
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert out.max() == 255 and frame.max() == 0


def _frames(n, w, h):
    # Moving bright square on a colour ramp, so every frame differs and decodes non-trivially.
    out = []
    for i in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[..., 0] = np.linspace(0, 255, w, dtype=np.uint8)
        f[4:12, 2 + 4 * i : 10 + 4 * i] = 255
        out.append(f)
    return out


def _video_size(path):
    cap = cv2.VideoCapture(str(path))
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    ok, first = cap.read()
    cap.release()
    assert ok
    return size, first.shape


def _h264_available():
    try:
        import imageio_ffmpeg

        return os.path.exists(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:
        return False


@pytest.mark.parametrize(
    "h264",
    [False, pytest.param(True, marks=pytest.mark.skipif(not _h264_available(), reason="no ffmpeg binary"))],
)
def test_video_roundtrip(tmp_path, h264):
    path = tmp_path / "ep.mp4"
    with VideoRecorder(path, fps=10, size=(64, 48), h264=h264) as rec:
        for f in _frames(12, 64, 48):
            rec.add(f)
    assert read_frame_count(path) == 12
    assert _video_size(path) == ((64, 48), (48, 64, 3))
    assert sorted(os.listdir(tmp_path)) == ["ep.mp4"]  # temp file renamed away


def test_recorder_rejects_wrong_frame(tmp_path):
    with VideoRecorder(tmp_path / "ep.mp4", fps=10, size=(64, 48)) as rec:
        with pytest.raises(ValueError, match="64, 3"):
            rec.add(np.zeros((64, 48, 3), np.uint8))
        rec.add(np.zeros((48, 64, 3), np.uint8))


def test_check_writable_missing_folder(tmp_path):
    path = tmp_path / "nope" / "ep.mp4"
    with pytest.raises(ValueError, match="does not exist") as info:
        check_writable(path)
    assert str(path.parent) in str(info.value) and "\n" not in str(info.value)


def test_check_writable_wrong_extension(tmp_path):
    with pytest.raises(ValueError, match=r"\.mp4"):
        check_writable(tmp_path / "ep.avi")
    with pytest.raises(ValueError, match=r"\.mp4"):
        VideoRecorder(tmp_path / "ep", fps=10, size=(64, 48))


def test_check_writable_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("running as root: a 0555 folder is still writable")
        with pytest.raises(ValueError, match="not writable"):
            check_writable(folder / "ep.mp4")
    finally:
        folder.chmod(0o755)


def test_check_writable_accepts_good_path(tmp_path):
    assert check_writable(tmp_path / "ep.MP4") == tmp_path / "ep.MP4"


def test_exception_leaves_no_file(tmp_path):
    path = tmp_path / "ep.mp4"
    with pytest.raises(KeyboardInterrupt):
        with VideoRecorder(path, fps=10, size=(64, 48)) as rec:
            rec.add(_frames(1, 64, 48)[0])
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_exception_keeps_existing_file(tmp_path):
    path = tmp_path / "ep.mp4"
    with VideoRecorder(path, fps=10, size=(64, 48)) as rec:
        for f in _frames(3, 64, 48):
            rec.add(f)
    before = path.read_bytes()
    with pytest.raises(RuntimeError):
        with VideoRecorder(path, fps=10, size=(64, 48)) as rec:
            for f in _frames(5, 64, 48):
                rec.add(f)
            raise RuntimeError("episode crashed")
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["ep.mp4"]
    # A completed write does replace it.
    with VideoRecorder(path, fps=10, size=(64, 48)) as rec:
        for f in _frames(5, 64, 48):
            rec.add(f)
    assert read_frame_count(path) == 5


def test_no_frames_writes_nothing(tmp_path):
    with pytest.raises(RuntimeError, match="no frames"):
        with VideoRecorder(tmp_path / "ep.mp4", fps=10, size=(64, 48)):
            pass
    assert os.listdir(tmp_path) == []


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
