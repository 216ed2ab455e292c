"""A deploy as a ROS 2 bag (rosbag2, MCAP storage), written without ROS by `rosbags` (`pip install 'st2orl[ros]'`).

One bag per run: every case in its own time range, one after the other, in case order. One file is what a
user keeps beside the run's metrics JSON, Foxglove's timeline shows the cases in a row (``/st2orl/case``
marks where each starts), and the bag is the same for any number of workers: each worker records its
cases into a `CaseLog` (plain arrays, returned with the case's `DeployStats`), and the parent writes the
bag from them in case order.

Frames follow REP 105: ``map`` -> ``odom`` is the identity (the simulation's odometry is exact), ``odom``
-> ``base_footprint`` the Waffle's pose, and the URDF's fixed joints (``base_footprint`` -> ``base_link``
-> ``base_scan``) are static. Topics (all at the deploy's simulated seconds, PyBullet time):

    /tf, /tf_static        tf2_msgs/TFMessage; /tf_static latched
    /odom                  nav_msgs/Odometry, the pose and its mean velocity over the last control step
    /cmd_vel               geometry_msgs/Twist, the adapter's (v, omega) at each control step's start
    /goal_pose             geometry_msgs/PoseStamped (latched)
    /humans/true           visualization_msgs/MarkerArray, the pedestrian bodies (discs and 1 s velocity arrows)
    /humans/tracked        visualization_msgs/MarkerArray, what the policy was shown (perception tracker, laser)
    /humans/detected       visualization_msgs/MarkerArray, the scan detector's people (perception laser)
    /scan                  sensor_msgs/LaserScan, when the world's sensor holds a scan (perception laser)
    /camera/image/compressed  sensor_msgs/CompressedImage (JPEG), the video's case when --video is asked
    /st2orl/humans         std_msgs/Float64MultiArray, the policy's humans exactly: (H, 6) [px, py, vx, vy,
                           radius, seen], model units (what `st2orl replay` feeds a policy again)
    /st2orl/robot          std_msgs/Float64MultiArray, the policy's robot row exactly: [px, py, vx, vy, radius,
                           gx, gy, v_pref, yaw], model units (its heading unrounded by a quaternion)
    /st2orl/action         geometry_msgs/Vector3Stamped, the policy's holonomic action (odom frame, model units)
    /st2orl/config         std_msgs/String (latched), the run's config as JSON (also the bag's custom_data)
    /st2orl/case, /st2orl/event  std_msgs/String (latched), each case's metrics row at its start, its event at its end

One message set per control step (the policy's rate: 1.283 s of simulated time in the similarity speed
mode, 0.25 s in the real one). Case i's step n is stamped at offset_i + n x control period, offset_0 =
START_S (a zero stamp means "the latest" to tf2) and each next case GAP_S after the previous one's end,
rounded up to a whole second. Velocities are real (m/s), the model's times k.
"""

from __future__ import annotations

import functools
import json
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from policy.agents.base import Wrapper
from policy.crowd.world import clip_action
from policy.util.errors import UserError
from policy.util.interrupt import uninterrupted
from turtlebot_sim.adapter import AdapterConfig, limit_unicycle, unicycle_command

DISTRO = "ROS2_JAZZY"  # the message definitions (rosbags' typestore) and rosbag2 format 9: Jazzy's
BAG_VERSION = 9
START_S = 1.0
GAP_S = 1.0
JPEG_QUALITY = 90
MAP, ODOM, BASE, SCAN = "map", "odom", "base_footprint", "base_scan"
TOPICS = {  # name: message type
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/odom": "nav_msgs/msg/Odometry",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/goal_pose": "geometry_msgs/msg/PoseStamped",
    "/humans/true": "visualization_msgs/msg/MarkerArray",
    "/humans/tracked": "visualization_msgs/msg/MarkerArray",
    "/humans/detected": "visualization_msgs/msg/MarkerArray",
    "/scan": "sensor_msgs/msg/LaserScan",
    "/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
    "/st2orl/humans": "std_msgs/msg/Float64MultiArray",
    "/st2orl/robot": "std_msgs/msg/Float64MultiArray",
    "/st2orl/action": "geometry_msgs/msg/Vector3Stamped",
    "/st2orl/config": "std_msgs/msg/String",
    "/st2orl/case": "std_msgs/msg/String",
    "/st2orl/event": "std_msgs/msg/String",
}
HUMAN_FIELDS = ("px", "py", "vx", "vy", "radius", "seen")  # /st2orl/humans: one row per slot, model units
ROBOT_FIELDS = ("px", "py", "vx", "vy", "radius", "gx", "gy", "v_pref", "yaw")  # /st2orl/robot: CrowdState.robot
LATCHED = {"/tf_static", "/goal_pose", "/st2orl/config", "/st2orl/case", "/st2orl/event"}
COLORS = {  # RGBA
    "/humans/true": (0.85, 0.45, 0.1, 0.8),
    "/humans/tracked": (0.15, 0.45, 0.95, 0.5),
    "/humans/detected": (0.9, 0.1, 0.6, 0.9),
}


# --- recording, in the process that runs the case ----------------------------------------------------


class BagPolicy(Wrapper):
    """The deploy's policy, noting each action so the recorder can write the command it became. A deploy
    with --bag runs its policy wrapped in this; `turtlebot_sim.episode.run_episode` then records the case."""

    def act(self, state, obs):
        actions = self.inner.act(state, obs)
        self.last_action = np.array(actions, float).reshape(-1, 2)[0]  # deploy runs one world per policy
        return actions


@dataclass
class CaseLog:
    """One case as the bag needs it: per step n = 0..T, the world after n steps (model units but for
    the camera's real seconds). Plain arrays and bytes: a worker sends it back with its results."""

    case: int
    seed: int
    control_period: float  # real seconds per step
    k: float  # real speed per model speed
    goal: tuple[float, float]
    radii: list[float]
    pedestrian_height: float
    camera: str
    event: str = "running"
    pose: list = field(default_factory=list)  # (x, y, yaw) of base_footprint
    action: list = field(default_factory=list)  # (vx, vy), the policy's, model units, world frame (T of them)
    cmd: list = field(default_factory=list)  # (v, omega), real units, at the start of step n (T of them)
    truth: list = field(default_factory=list)  # (H, 4) bodies' [px, py, vx, vy]
    robot: list = field(default_factory=list)  # (9,) the policy's robot row (ROBOT_FIELDS)
    perceived: list = field(default_factory=list)  # (H, 5) the policy's humans (its state's rows)
    seen: list = field(default_factory=list)  # (H,) bool, or None: all real (perception truth)
    tracked: bool = False  # the policy's humans come from a tracker (perception tracker, laser)
    detected: list = field(default_factory=list)  # (M, 2) the scan detector's people, or None
    scans: list = field(default_factory=list)  # (B,) ranges, or None
    laser: dict | None = None  # LaserScan fields of the sensor's laser
    frames: list = field(default_factory=list)  # (real seconds, JPEG bytes)

    @property
    def duration(self) -> float:
        return (len(self.pose) - 1) * self.control_period


class BagObserver:
    """Fills a CaseLog from the world after its reset and after every step (a runner observer)."""

    def __init__(self, policy: BagPolicy):
        self.policy = policy
        self.log: CaseLog | None = None

    def on_reset(self, i, world, ep) -> None:
        d = world.deploy
        self.log = CaseLog(
            ep.case,
            ep.seed,
            world.control_period,
            world.k,
            tuple(world.robot_goal),
            [float(r) for r in world.crowd.radius],
            d.pedestrian_height,
            d.camera.name,
            tracked=d.perception != "truth",
        )
        self._look(world)

    def on_step(self, i, world, ep, res) -> None:
        log, cfg = self.log, world.cfg
        log.action.append(tuple(float(a) for a in self.policy.last_action))
        ax, ay = clip_action(self.policy.last_action, cfg.v_pref)  # what the world carried out
        log.cmd.append(adapter_twist(world.deploy.adapter, ax * world.k, ay * world.k, log.pose[-1][2]))
        for t_model, rgb, _ in world.frames:  # rendered during this step, when a video records the case
            ok, jpeg = cv2.imencode(
                ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
            )
            if not ok:
                raise RuntimeError(f"cv2 could not encode a {rgb.shape} frame as JPEG")
            log.frames.append((t_model / cfg.dt * world.control_period, jpeg.tobytes()))
        self._look(world)
        if res.done:
            log.event = res.event

    def _look(self, world) -> None:
        log, state, sensor = self.log, world.state(), world.sensor
        log.pose.append((*world.robot_pos, world.yaw))
        log.truth.append(world.true_humans())
        log.robot.append(np.array(state.robot, float))
        log.perceived.append(np.array(state.humans, float))
        log.seen.append(None if state.seen is None else np.array(state.seen, bool))
        scan = getattr(sensor, "scan", None)  # (base_scan pose, ranges): perception laser
        people = getattr(sensor, "people", None)  # (xy, confidence): the scan detector's
        log.scans.append(None if scan is None else np.array(scan[1], np.float32))
        log.detected.append(None if people is None else np.array(people[0], float).reshape(-1, 2))
        if scan is not None and log.laser is None:
            laser = sensor.config.laser
            log.laser = {"range_min": laser.range_min, "range_max": laser.range_max, "rate_hz": laser.rate_hz}


def adapter_twist(cfg: AdapterConfig, vx: float, vy: float, yaw: float) -> tuple[float, float]:
    """The adapter's limited (v, omega) for the real holonomic command (vx, vy) at heading `yaw`: what
    `turtlebot_sim.adapter.command` turns into wheel speeds, before the wheels' ramp."""
    v, omega = unicycle_command(cfg, vx, vy, yaw)
    return limit_unicycle(v, omega, cfg.max_v, cfg.max_omega, cfg.max_wheel, cfg.wheel_radius, cfg.separation)


def recorder_for(policy) -> BagObserver | None:
    """The recorder of a case when the deploy asked for a bag (its policy is a BagPolicy)."""
    return BagObserver(policy) if isinstance(policy, BagPolicy) else None


# --- the output path -----------------------------------------------------------------------------------


def check_bag(path, flag: str = "--bag") -> Path:
    """One-line UserError unless a bag can be written at `path` (a rosbag2 folder: OUT/metadata.yaml and
    OUT/OUT.mcap) and rosbags is installed; an earlier bag there is replaced, anything else refused."""
    path = Path(path)
    if path.suffix.lower() in (".mcap", ".db3"):
        raise UserError(f"{flag} {path}: a bag is a folder (OUT/metadata.yaml, OUT/OUT.mcap); drop the {path.suffix}")
    if path.exists() and not (path.is_dir() and (path / "metadata.yaml").is_file()):
        raise UserError(f"{flag} {path}: exists and is not a rosbag2 bag (no metadata.yaml); give a new folder name")
    folder = path.parent
    if not folder.is_dir():
        raise UserError(f"{flag} {path}: folder {folder} does not exist; create it first (mkdir -p {folder})")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: folder {folder} is not writable; pick another path")
    try:
        import rosbags  # noqa: F401  (optional: only the commands that write a bag need it)
    except ImportError:
        raise UserError(f"{flag}: needs the rosbags package; pip install 'st2orl[ros]'") from None
    return path


def case_offsets(logs: list[CaseLog]) -> list[float]:
    """Each case's first stamp (s): START_S, then GAP_S after the previous case's end, in whole seconds."""
    out, t = [], START_S
    for log in logs:
        out.append(t)
        t = math.ceil(t + log.duration + GAP_S)
    return out


# --- writing ----------------------------------------------------------------------------------------


def _ns(t: float) -> int:
    return int(round(t * 1e9))


@functools.cache
def typestore():
    """rosbags' message types of DISTRO. One per process: it compiles each type's (de)serializer on first
    use (about 0.3 s a type), and the types never change."""
    from rosbags.typesys import Stores, get_typestore  # optional: pip install 'st2orl[ros]'

    return get_typestore(getattr(Stores, DISTRO))


class Messages:
    """The standard messages this bag holds, built from plain numbers with rosbags' typestore."""

    def __init__(self):
        self.store = typestore()
        self.T = self.store.types

    def serialize(self, msg, topic: str) -> bytes:
        return self.store.serialize_cdr(msg, TOPICS[topic])

    def header(self, ns: int, frame: str):
        T = self.T
        time = T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return T["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def vec(self, x=0.0, y=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def point(self, x=0.0, y=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def quat(self, q=(0.0, 0.0, 0.0, 1.0)):
        return self.T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def pose(self, x, y, yaw, z=0.0):
        return self.T["geometry_msgs/msg/Pose"](position=self.point(x, y, z), orientation=self.quat(yaw_quat(yaw)))

    def transform(self, ns: int, parent: str, child: str, xyz, q):
        T = self.T
        tf = T["geometry_msgs/msg/Transform"](translation=self.vec(*xyz), rotation=self.quat(q))
        return T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child, transform=tf
        )

    def tf(self, transforms):
        return self.T["tf2_msgs/msg/TFMessage"](transforms=list(transforms))

    def string(self, text: str):
        return self.T["std_msgs/msg/String"](data=text)

    def odometry(self, ns: int, x, y, yaw, v, omega):
        T = self.T
        zero = np.zeros(36)
        pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y, yaw), covariance=zero)
        twist = T["geometry_msgs/msg/Twist"](linear=self.vec(v), angular=self.vec(z=omega))
        return T["nav_msgs/msg/Odometry"](
            header=self.header(ns, ODOM),
            child_frame_id=BASE,
            pose=pose,
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zero),
        )

    def twist(self, v, omega):
        return self.T["geometry_msgs/msg/Twist"](linear=self.vec(v), angular=self.vec(z=omega))

    def pose_stamped(self, ns: int, frame: str, x, y, yaw):
        return self.T["geometry_msgs/msg/PoseStamped"](header=self.header(ns, frame), pose=self.pose(x, y, yaw))

    def marker(self, ns: int, space: str, ident: int, kind: int, action: int = 0, **kw):
        T = self.T
        m = T["visualization_msgs/msg/Marker"]
        defaults = dict(
            pose=self.pose(0.0, 0.0, 0.0),
            scale=self.vec(1.0, 1.0, 1.0),
            color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=1.0, b=1.0, a=1.0),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),  # until replaced
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=self.header(0, ""), format="", data=np.zeros(0, np.uint8)
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )
        return m(header=self.header(ns, ODOM), ns=space, id=ident, type=kind, action=action, **{**defaults, **kw})

    def people(self, ns: int, rows, radii, height: float, rgba, k: float, shown=None, first: bool = False):
        """Discs (cylinders `height` tall) and 1 s velocity arrows of rows (H, >=4) [px, py, vx, vy] in
        model units; rows not `shown` are deleted, so a lost track leaves no stale marker. `first`
        clears what an earlier case left."""
        T = self.T
        M = T["visualization_msgs/msg/Marker"]
        color = T["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        markers = [self.marker(ns, "", 0, M.CUBE, M.DELETEALL)] if first else []
        for h, row in enumerate(rows):
            if shown is not None and not shown[h]:
                markers += [self.marker(ns, space, h, M.CYLINDER, M.DELETE) for space in ("people", "velocity")]
                continue
            x, y, vx, vy = (float(v) for v in row[:4])
            d = 2.0 * float(radii[h])
            markers.append(
                self.marker(
                    ns,
                    "people",
                    h,
                    M.CYLINDER,
                    pose=self.pose(x, y, 0.0, height / 2),
                    scale=self.vec(d, d, height),
                    color=color,
                )
            )
            tip = self.point(x + vx * k, y + vy * k, 0.1)
            markers.append(
                self.marker(
                    ns,
                    "velocity",
                    h,
                    M.ARROW,
                    points=[self.point(x, y, 0.1), tip],
                    scale=self.vec(0.03, 0.08, 0.1),
                    color=color,
                )
            )
        return T["visualization_msgs/msg/MarkerArray"](markers=markers)

    def points(self, ns: int, xy, rgba, first: bool = False):
        """The scan detector's people: one SPHERE_LIST at 0.1 m over the floor."""
        T = self.T
        M = T["visualization_msgs/msg/Marker"]
        color = T["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        pts = [self.point(x, y, 0.1) for x, y in np.asarray(xy, float).reshape(-1, 2)]
        markers = [self.marker(ns, "", 0, M.CUBE, M.DELETEALL)] if first else []
        markers.append(
            self.marker(ns, "detected", 0, M.SPHERE_LIST, points=pts, scale=self.vec(0.15, 0.15, 0.15), color=color)
        )
        return T["visualization_msgs/msg/MarkerArray"](markers=markers)

    def array(self, values, dims: list[tuple[str, int]], fields=()):
        """std_msgs/Float64MultiArray of `values`, C order; `dims` (label, size), the last labelled by `fields`."""
        T = self.T
        data = np.asarray(values, float).reshape(-1)
        stride, out = data.size, []
        for i, (label, size) in enumerate(dims):
            last = i == len(dims) - 1 and fields
            out.append(
                T["std_msgs/msg/MultiArrayDimension"](
                    label=",".join(fields) if last else label, size=size, stride=stride
                )
            )
            stride //= max(size, 1)
        return T["std_msgs/msg/Float64MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](dim=out, data_offset=0), data=data
        )

    def rows(self, rows, seen):
        """The policy's humans exactly, (H, 6) [px, py, vx, vy, radius, seen] in model units (what `st2orl
        replay` feeds the policy again)."""
        rows = np.asarray(rows, float)
        seen = np.ones(len(rows)) if seen is None else np.asarray(seen, float)
        data = np.column_stack([rows[:, :5], seen])
        return self.array(data, [("humans", len(rows)), ("fields", len(HUMAN_FIELDS))], HUMAN_FIELDS)

    def vector_stamped(self, ns: int, frame: str, x, y, z=0.0):
        return self.T["geometry_msgs/msg/Vector3Stamped"](header=self.header(ns, frame), vector=self.vec(x, y, z))

    def image(self, ns: int, frame: str, jpeg: bytes):
        return self.T["sensor_msgs/msg/CompressedImage"](
            header=self.header(ns, frame), format="jpeg", data=np.frombuffer(jpeg, np.uint8)
        )


def scan_message(msgs: Messages, ns: int, ranges, range_min=0.12, range_max=3.5, rate_hz=5.0, frame: str = SCAN):
    """sensor_msgs/LaserScan of (B,) ranges in base_scan, beam 0 straight ahead, counter-clockwise 2*pi/B
    apart (the LDS-01 driver's layout: angle_min 0, angle_increment 2*pi/B); no return is +inf (REP 117),
    an unlimited laser's range_max +inf too."""
    ranges = np.asarray(ranges, np.float32).reshape(-1)
    beams = len(ranges)
    increment = 2.0 * math.pi / beams
    scan_time = 1.0 / rate_hz
    return msgs.T["sensor_msgs/msg/LaserScan"](
        header=msgs.header(ns, frame),
        angle_min=0.0,
        angle_max=(beams - 1) * increment,
        angle_increment=increment,
        time_increment=scan_time / beams,
        scan_time=scan_time,
        range_min=float(range_min),
        range_max=math.inf if range_max is None else float(range_max),
        ranges=ranges,
        intensities=np.zeros(0, np.float32),
    )


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def rpy_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def fixed_joints(urdf) -> list[tuple[str, str, tuple, tuple]]:
    """(parent, child, xyz, quaternion) of every fixed joint of a URDF: what robot_state_publisher puts on
    /tf_static (base_footprint -> base_link -> base_scan for the Waffle)."""
    out = []
    for joint in ET.parse(urdf).getroot().iter("joint"):
        if joint.get("type") != "fixed":
            continue
        origin = joint.find("origin")
        xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
        out.append((joint.find("parent").get("link"), joint.find("child").get("link"), tuple(xyz), rpy_quat(*rpy)))
    return out


def _qos(latched: bool):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime  # optional

    never = QosTime(sec=0, nsec=0)  # rosbag2's "unspecified": the middleware's default
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if latched else 10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=never,
        lifespan=never,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=never,
        avoid_ros_namespace_conventions=False,
    )


def bag_messages(logs: list[CaseLog], config: dict, cases: list[dict], urdf) -> tuple[list, Messages]:
    """Every (stamp ns, topic, message) of the bag, in time order (a stable sort: a step's messages
    keep the order they are listed in), and the typestore that built them."""
    msgs = Messages()
    offsets = case_offsets(logs)
    start = _ns(offsets[0]) if logs else _ns(START_S)
    out = [(start, "/st2orl/config", msgs.string(json.dumps(config)))]
    statics = [msgs.transform(start, MAP, ODOM, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))]
    statics += [msgs.transform(start, parent, child, xyz, q) for parent, child, xyz, q in fixed_joints(urdf)]
    out.append((start, "/tf_static", msgs.tf(statics)))
    for log, offset, row in zip(logs, offsets, cases):
        t0 = _ns(offset)
        out.append((t0, "/st2orl/case", msgs.string(json.dumps(row))))
        gx, gy = log.goal
        x0, y0, _ = log.pose[0]
        out.append((t0, "/goal_pose", msgs.pose_stamped(t0, MAP, gx, gy, math.atan2(gy - y0, gx - x0))))
        for n in range(len(log.pose)):
            ns = _ns(offset + n * log.control_period)
            out += [(ns, topic, msg) for topic, msg in _step_messages(msgs, log, n, ns)]
        for t, jpeg in log.frames:
            ns = _ns(offset + t)
            out.append((ns, "/camera/image/compressed", msgs.image(ns, f"camera_{log.camera}", jpeg)))
        end = _ns(offset + log.duration)
        event = {"case": log.case, "seed": log.seed, "event": log.event, "sim_time_s": round(log.duration, 9)}
        out.append((end, "/st2orl/event", msgs.string(json.dumps(event))))
    out.sort(key=lambda m: m[0])
    return out, msgs


def _step_messages(msgs: Messages, log: CaseLog, n: int, ns: int):
    """(topic, message) of step n of a case: the world after n steps, and the command of step n."""
    x, y, yaw = log.pose[n]
    v = omega = 0.0
    if n:  # the mean velocity over the step just ended, in the robot's frame at its middle
        px, py, pyaw = log.pose[n - 1]
        turn = math.remainder(yaw - pyaw, math.tau)
        mid = pyaw + turn / 2
        v = ((x - px) * math.cos(mid) + (y - py) * math.sin(mid)) / log.control_period
        omega = turn / log.control_period
    yield "/tf", msgs.tf([msgs.transform(ns, ODOM, BASE, (x, y, 0.0), yaw_quat(yaw))])
    yield "/odom", msgs.odometry(ns, x, y, yaw, v, omega)
    yield "/st2orl/robot", msgs.array(log.robot[n], [("robot", len(ROBOT_FIELDS))], ROBOT_FIELDS)
    yield "/st2orl/humans", msgs.rows(log.perceived[n], log.seen[n])
    if n < len(log.cmd):
        yield "/st2orl/action", msgs.vector_stamped(ns, ODOM, *log.action[n])
        yield "/cmd_vel", msgs.twist(*log.cmd[n])
    height, first = log.pedestrian_height, n == 0
    yield "/humans/true", msgs.people(ns, log.truth[n], log.radii, height, COLORS["/humans/true"], log.k, first=first)
    if log.tracked:
        rows, color = log.perceived[n], COLORS["/humans/tracked"]
        yield "/humans/tracked", msgs.people(ns, rows, rows[:, 4], height, color, log.k, log.seen[n], first)
    if log.detected[n] is not None:
        yield "/humans/detected", msgs.points(ns, log.detected[n], COLORS["/humans/detected"], first)
    if log.scans[n] is not None:
        yield "/scan", scan_message(msgs, ns, log.scans[n], **log.laser)


def _swap_in(new: Path, path: Path, aside: Path) -> None:
    """`new` renamed to `path`; an earlier bag there goes `aside` first (a folder cannot be renamed over
    a full one) and comes back if the second rename fails: never a half bag under `path`."""
    with uninterrupted():
        had = path.exists()
        if had:
            os.replace(path, aside)
        try:
            os.replace(new, path)
        except BaseException:
            if had:
                os.replace(aside, path)
            raise


@dataclass(frozen=True)
class Topic:
    """A connection of a bag to write: its name, type, definition (ros2msg text) and type hash, latched or not."""

    name: str
    msgtype: str
    msgdef: str
    digest: str
    latched: bool = False
    qos: tuple = ()  # rosbags Qos profiles as recorded (a copied topic); empty: from `latched`


def topic_of(msgs: Messages, name: str, msgtype: str | None = None) -> Topic:
    """A topic whose messages `msgs` builds (TOPICS gives its type unless `msgtype` does)."""
    msgtype = msgtype or TOPICS[name]
    msgdef, _ = msgs.store.generate_msgdef(msgtype, ros_version=2)
    return Topic(name, msgtype, msgdef, msgs.store.hash_rihs01(msgtype), name in LATCHED)


def write_bag(path, logs: list[CaseLog], config: dict, cases: list[dict], urdf) -> dict:
    """The run's bag at `path` (a rosbag2 folder), atomically (`write_raw`). Returns {topic: message count}."""
    messages, msgs = bag_messages(logs, config, cases, urdf)
    used = {topic for _, topic, _ in messages}
    topics = [topic_of(msgs, name) for name in TOPICS if name in used]
    raw = [(topic, ns, msgs.serialize(msg, topic)) for ns, topic, msg in messages]
    return write_raw(path, topics, raw, {"st2orl.config": json.dumps(config)})


def write_raw(path, topics: list[Topic], messages: list[tuple[str, int, bytes]], custom: dict[str, str]) -> dict:
    """A rosbag2 folder (MCAP storage, zstd chunks) of serialized (topic, stamp ns, CDR bytes) at `path`,
    atomically: written under a temp folder unique to this run beside it, read back and compared (every
    message's topic, stamp and bytes), then renamed into place; an earlier bag at `path` is replaced.
    Returns {topic: message count}. A disk that refuses is one UserError line, and nothing is left behind."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # optional: pip install 'st2orl[ros]'
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode  # the same optional package

    path, tmp = Path(path), None
    counts = {}
    for topic, _, _ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    try:
        with uninterrupted():  # from the temp folder's creation to `tmp`: a Ctrl-C between would leave it
            tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
        inner = tmp / path.name  # rosbags names the .mcap after its folder: OUT/OUT.mcap once renamed
        writer = Writer(inner, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)  # zstd chunks: markers shrink
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        with writer:
            conns = {
                t.name: writer.add_connection(
                    t.name,
                    t.msgtype,
                    msgdef=t.msgdef,
                    rihs01=t.digest,
                    offered_qos_profiles=list(t.qos) or [_qos(t.latched)],
                )
                for t in topics
            }
            for topic, ns, data in messages:
                writer.write(conns[topic], ns, data)
        with Reader(inner) as reader:  # read back: every chunk decompressed, every message compared
            back = [(conn.topic, ns, bytes(data)) for conn, ns, data in reader.messages()]
        if back != [(topic, ns, bytes(data)) for topic, ns, data in messages]:
            raise RuntimeError(
                f"bag {inner}: read back {len(back)} messages that differ from the {len(messages)} written"
            )
        os.chmod(inner, 0o755)
        _swap_in(inner, path, tmp / "previous")
    except BaseException as e:
        if tmp is not None and (tmp / "previous").exists():  # moved aside, and the rename back failed too
            stranded, tmp = tmp / "previous", None  # kept: the only copy of the previous bag
            raise UserError(
                f"{path}: the bag could not be written, nor the previous bag moved back; it is in {stranded}"
            ) from e
        if isinstance(e, OSError) and e.errno is not None:
            raise UserError(
                f"{path}: the bag could not be written ({e.strerror}); the previous bag is untouched"
            ) from e
        raise
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return counts
