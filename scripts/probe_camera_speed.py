"""Frames/s of Camera.render and of the video writers, on a plane + robot box + 9 pedestrians.

python scripts/probe_camera_speed.py [--frames 60]
"""

import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np
import pybullet as p
import pybullet_data

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # run from anywhere
from policy.util.video import VideoRecorder, read_frame_count  # noqa: E402
from turtlebot_sim.camera import Camera, CameraConfig  # noqa: E402


def build_scene() -> int:
    cid = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    p.loadURDF("plane.urdf", physicsClientId=cid)

    def body(shape, pos, rgba, **size):
        col = p.createCollisionShape(shape, physicsClientId=cid, **size)
        if "height" in size:  # createVisualShape calls a cylinder's height "length"
            size["length"] = size.pop("height")
        vis = p.createVisualShape(shape, rgbaColor=rgba, physicsClientId=cid, **size)
        p.createMultiBody(0.0, col, vis, basePosition=pos, physicsClientId=cid)

    # Robot-sized box (TurtleBot3 Waffle outer size 0.281 x 0.306 x 0.141 m) at the start.
    body(p.GEOM_BOX, [0, -4, 0.0705], [0.2, 0.2, 0.8, 1], halfExtents=[0.1405, 0.153, 0.0705])
    for i in range(9):  # pedestrians: r 0.25 m, 1.7 m tall, on a 3 m ring
        a = 2 * math.pi * i / 9
        body(p.GEOM_CYLINDER, [3 * math.cos(a), 3 * math.sin(a), 0.85], [0.8, 0.6, 0.2, 1], radius=0.25, height=1.7)
    return cid


def fps(fn, n: int) -> float:
    fn(0)  # warm-up: first call allocates buffers
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per measurement")
    args = ap.parse_args()
    n = args.frames

    cid = build_scene()
    print(f"render fps (ER_TINY_RENDERER, {n} frames each)")
    for w, h in [(320, 240), (640, 480)]:
        for name in ("topdown", "chase"):
            cam = Camera(cid, CameraConfig(name=name, width=w, height=h))
            # The chase camera moves with the robot, as it would in an episode.
            rate = fps(lambda i: cam.render(robot_pose=(0.0, -4.0 + 0.01 * i, math.pi / 2)), n)
            print(f"  {name:8s} {w}x{h}: {rate:7.1f}")

    print(f"video write fps ({3 * n} frames each)")
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in [(320, 240), (640, 480)]:
            # A rendered frame with a little noise, so the encoder cannot skip work on identical frames.
            base = Camera(cid, CameraConfig(name="topdown", width=w, height=h)).render()
            noise = [rng.integers(0, 8, base.shape, dtype=np.uint8) for _ in range(4)]
            frames = [base + noise[i % 4] for i in range(3 * n)]
            for h264 in (False, True):
                path = os.path.join(tmp, "probe.mp4")
                t0 = time.perf_counter()
                with VideoRecorder(path, fps=30, size=(w, h), h264=h264) as rec:
                    for f in frames:
                        rec.add(f)
                rate = len(frames) / (time.perf_counter() - t0)  # includes open and finalise
                assert read_frame_count(path) == len(frames)
                print(f"  {'h264' if h264 else 'mp4v':8s} {w}x{h}: {rate:7.1f}")
    p.disconnect(physicsClientId=cid)


if __name__ == "__main__":
    main()
