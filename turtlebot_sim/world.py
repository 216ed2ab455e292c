"""The PyBullet deployment world: a TurtleBot3 Waffle among the 2D world's crowd.

One PyBullet DIRECT client per world; every call passes its ``physicsClientId``. `BulletWorld` is a
`policy.crowd.world.CrowdWorld` with the Waffle as its robot body: the same crowd, reset and step, so
test case i here is test case i in 2D (same spawns, same goals, same ORCA steps). The pedestrian
bodies only replay that model; the robot is the only thing PyBullet really simulates.

One control step is one model step (dt = 0.25 s of model time): the policy acts once, the crowd
model advances once, and the physics runs `steps_per_control` steps at `physics_hz` (120 Hz and 20
solver iterations by default, chosen against 240 Hz and 50 on validation cases: docs/deviations.md),
updating the adapter every `adapter_steps` of them (ADAPTER_HZ, 30 Hz, at any rate).

Speed modes
-----------
The policy was trained at v_pref = 1 m/s among 1 m/s humans; the Waffle tops out at 0.26 m/s.

* ``similarity`` (default): dynamic similarity. k = speed_fraction x robot max speed / v_pref.
  The crowd model runs unchanged in model time; PyBullet plays it back with every velocity scaled
  by k, so one model step lasts dt / k real seconds. That period is rounded up to an integer
  number of physics steps and k is recomputed from it (default speed_fraction 0.75: k = 0.1948 at
  120 Hz, 154 steps = 1.283 s; at speed_fraction 1 and 240 Hz, k = 0.2597, 231 steps). Observed
  velocities are divided by k before the policy sees them and its action is multiplied by k before
  the adapter, so the geometry, and every state the policy sees, is as in training (up to the
  unicycle's own motion). A speed_fraction below 1 leaves the wheels headroom to turn while
  driving at v_pref: at 0.26 m/s the Waffle's 8.06 rad/s wheels cannot turn at all. Times in the
  metrics are model time, comparable with 2D; real time is model time / k.
* ``real``: humans at their real 1 m/s, control period dt = 0.25 s, and the policy's action goes
  through the robot's limits (0.26 m/s, 1.82 rad/s, 8.06 rad/s per wheel). This shows the gap.
  speed_fraction does not apply.

Either way the frame stack holds states one model step (the training dt) apart.

Perception is `policy.perception.sensor`'s, as in the 2D world: the truth, or the detector and the
tracker once per model step, in model time (positions are geometry-identical, so the tracker's
velocities come out in model units), after watching the still crowd `tracker_warmup` times.

The robot's position is base_footprint (the axle midpoint, what odometry reports). Its velocity in
the state is, by `robot_velocity`, the commanded holonomic velocity (default: what the 2D world,
and so every dataset, holds) or its measured mean velocity over the last step, in model units.
Distances for the reward and the metrics are the 2D world's swept surface distances with the model
radius (0.3 m) for robot and humans, evaluated piecewise between the adapter updates on the
robot's true positions. Collision is PyBullet contact between the robot's and a pedestrian's
bodies (ground truth). The model disc covers the Waffle (its covering radius about the axle
midpoint is 0.238 m), so a contact always has d_min <= 0, but d_min <= 0 without contact is
possible; such a step is rewarded as the deepest discomfort, not as a collision (see
`policy.crowd.world.score_step`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import pybullet as p

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import swept_surface_distance
from policy.crowd.state import CrowdState
from policy.crowd.world import CrowdWorld
from policy.perception.centres import DetectorConfig
from policy.perception.laser import LaserConfig
from policy.perception.sensor import Sensor, SensorConfig
from policy.perception.tracker import TrackerConfig
from policy.util.errors import SettingError, UserError
from policy.util.settings import setting
from turtlebot_sim import adapter, bodies
from turtlebot_sim.adapter import AdapterConfig
from turtlebot_sim.camera import Camera, CameraConfig
from turtlebot_sim.laser import BulletLaser
from turtlebot_sim.options import (
    DEFAULT_PHYSICS_HZ,
    DEFAULT_ROBOT_VELOCITY,
    DEFAULT_SOLVER_ITERATIONS,
    DEFAULT_SPEED_FRACTION,
    ROBOT_VELOCITIES,
    SPEED_MODES,
)

TIMERS = ("physics", "crowd", "laser", "tracking", "policy", "rendering")  # laser: the ray cast alone
# Radius about base_footprint that holds the whole Waffle (its box corner is 0.238 m away), plus
# 12 mm: a pedestrian centre farther than radius + this cannot touch the robot, so contact is only
# queried when one is nearer.
ROBOT_REACH = 0.25
ADAPTER_HZ = 30  # adapter updates per real second (8 physics steps at 240 Hz)


def _positive_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool) and x >= 1


@dataclass(frozen=True)
class DeployConfig:
    """How the PyBullet world runs a policy; the scenario itself is a `CrowdConfig`."""

    perception: str = "truth"  # PERCEPTIONS: truth | tracker | laser
    speed_mode: str = setting(
        "similarity",
        "similarity: crowd slowed by k = speed fraction x 0.26 / v_pref; real: 1 m/s humans",
        choices=SPEED_MODES,
    )
    physics_hz: int = setting(DEFAULT_PHYSICS_HZ, "PyBullet steps per real second")
    solver_iterations: int = setting(DEFAULT_SOLVER_ITERATIONS, "PyBullet constraint-solver iterations per step")
    control_steps: int | None = None  # physics steps per model step; None: from the speed mode
    adapter_steps: int | None = None  # physics steps between adapter updates; None: ADAPTER_HZ at any rate
    robot_velocity: str = setting(
        DEFAULT_ROBOT_VELOCITY,
        "the robot's own velocity in the policy's state: odometry's mean over the last step, or the holonomic "
        "command (as in the 2D world)",
        choices=ROBOT_VELOCITIES,
    )
    speed_fraction: float = setting(
        DEFAULT_SPEED_FRACTION,
        "similarity: v_pref maps to this share of the Waffle's 0.26 m/s, leaving the wheels headroom to turn at speed",
    )
    wheel_ramp: bool = True  # limit wheel acceleration so the tyres do not slip
    adapter: AdapterConfig = AdapterConfig()
    detector: DetectorConfig = DetectorConfig()
    tracker: TrackerConfig = SensorConfig.tracker  # process noise 1 (policy.perception.sensor says why)
    laser: LaserConfig = LaserConfig()  # perception laser: the LDS-01 (ray cast against the leg bodies)
    camera: CameraConfig = CameraConfig()
    frames_per_step: int = setting(3, flag="--frames-per-step")  # video frames per model step (12 fps at dt 0.25)
    overlay: bool = True  # time, event and min distance on video frames
    tracker_warmup: int | None = None  # tracker updates on the still crowd before t = 0; None: confirm - 1
    urdf_path: str | None = None  # None: bodies.WAFFLE_URDF
    pedestrian_height: float = 1.7  # m

    def __post_init__(self):
        if self.speed_mode not in SPEED_MODES:
            raise SettingError(
                DeployConfig, "speed_mode", f"unknown {self.speed_mode!r}; choose one of {', '.join(SPEED_MODES)}"
            )
        for name in ("physics_hz", "solver_iterations", "frames_per_step"):
            if not _positive_int(getattr(self, name)):
                raise SettingError(DeployConfig, name, f"must be an int >= 1, got {getattr(self, name)!r}")
        if self.adapter_steps is not None and not _positive_int(self.adapter_steps):
            raise SettingError(
                DeployConfig, "adapter_steps", f"must be None or an int >= 1, got {self.adapter_steps!r}"
            )
        if self.robot_velocity not in ROBOT_VELOCITIES:
            raise SettingError(
                DeployConfig,
                "robot_velocity",
                f"unknown {self.robot_velocity!r}; choose one of {', '.join(ROBOT_VELOCITIES)}",
            )
        if self.control_steps is not None and not _positive_int(self.control_steps):
            raise SettingError(
                DeployConfig, "control_steps", f"must be None or an int >= 1, got {self.control_steps!r}"
            )
        self.sensor  # noqa: B018  (SensorConfig checks perception, detector, tracker and warm-up)
        for name, cls in (("adapter", AdapterConfig), ("camera", CameraConfig)):
            if not isinstance(getattr(self, name), cls):
                raise SettingError(DeployConfig, name, f"must be a {cls.__name__}, got {getattr(self, name)!r}")
        f = self.speed_fraction
        if not (isinstance(f, (int, float)) and not isinstance(f, bool) and 0 < f <= 1):
            raise SettingError(DeployConfig, "speed_fraction", f"must be in (0, 1], got {f!r}")
        h = self.pedestrian_height
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise SettingError(DeployConfig, "pedestrian_height", f"must be a finite number > 0, got {h!r}")

    @property
    def sensor(self) -> SensorConfig:
        return SensorConfig(self.perception, self.detector, self.tracker, self.tracker_warmup, self.laser)

    def timing(self, cfg: CrowdConfig) -> tuple[int, float]:
        """(physics steps per model step, speed scale k) of this deployment in world `cfg`."""
        return control_timing(
            cfg.dt,
            cfg.v_pref,
            self.adapter.max_v * self.speed_fraction,
            self.speed_mode,
            self.physics_hz,
            self.control_steps,
        )

    @property
    def adapter_steps_at_rate(self) -> int:
        """Physics steps between adapter updates: adapter_steps, or ADAPTER_HZ at this physics rate."""
        return self.adapter_steps or max(1, round(self.physics_hz / ADAPTER_HZ))

    def to_dict(self) -> dict:
        return asdict(self)

    def replace(self, **changes) -> DeployConfig:
        return dataclasses.replace(self, **changes)


def adapter_blocks(n: int, m: int) -> list[int]:
    """Physics steps of each adapter update in a control period of n steps, one every m steps."""
    return [min(m, n - j0) for j0 in range(0, n, m)]


def control_timing(
    dt: float, v_pref: float, max_speed: float, speed_mode: str, physics_hz: int, control_steps: int | None = None
) -> tuple[int, float]:
    """(physics steps per model step, speed scale k) for a model step of dt seconds.

    similarity: k = max_speed / v_pref, period dt / k rounded up to whole physics steps, then k
    recomputed as dt / period so that k <= max_speed / v_pref. real: k = 1, period dt, which must
    be a whole number of physics steps. An explicit `control_steps` must satisfy the same rules.
    """
    exact = dt * physics_hz
    if speed_mode == "real":
        n = round(exact)
        if abs(exact - n) > 1e-9 or n < 1:
            raise UserError(
                f"CrowdConfig.dt ({dt} s) must be a whole number of physics steps at "
                f"DeployConfig.physics_hz={physics_hz} in real speed mode"
            )
        if control_steps is not None and control_steps != n:
            raise UserError(
                f"DeployConfig.control_steps must be {n} (dt * physics_hz) in real speed mode, got {control_steps}"
            )
        return n, 1.0
    if speed_mode != "similarity":
        raise UserError(f"speed_mode: unknown {speed_mode!r}; choose one of {', '.join(SPEED_MODES)}")
    k_max = max_speed / v_pref
    if control_steps is None:
        n = math.ceil(exact / min(k_max, 1.0) - 1e-9)  # k <= 1: never play the crowd faster than real
    else:
        n = int(control_steps)
        if exact / n > k_max + 1e-12:
            raise UserError(
                f"DeployConfig.control_steps={n} makes k = {exact / n:.4f} > robot max speed / "
                f"v_pref = {k_max:.4f}; use at least {math.ceil(exact / k_max - 1e-9)}"
            )
    return n, exact / n


class BulletWorld(CrowdWorld):
    """The Waffle and kinematic pedestrians in one PyBullet client: a `CrowdWorld` (the same crowd,
    reset and step) whose robot is a physics body (`place_robot`, `move_robot`), whose sensor reads
    the pedestrian bodies (`sensed`) and whose collision is their contact.

    reset(seed) -> CrowdState; step(action) -> StepResult; state() -> CrowdState as perceived
    (truth or tracker), in model units. Use as a context manager, or call close().
    """

    peek_humans = None  # a deployed robot cannot ask the crowd for its next step (--lookahead cv only)

    def __init__(self, cfg: CrowdConfig | None = None, deploy: DeployConfig | None = None):
        super().__init__(cfg)
        cfg = self.cfg
        self.deploy = deploy = deploy or DeployConfig()
        self.steps_per_control, self.k = deploy.timing(cfg)
        self.urdf = bodies.check_urdf(bodies.WAFFLE_URDF if deploy.urdf_path is None else deploy.urdf_path)
        # Always a sensor, the truth included: it reads the bodies, whose velocities are PyBullet's.
        self.sensor = Sensor(deploy.sensor, cfg.human_num, cfg.radius, cfg.dt)
        self.laser = None  # made with the client: the laser casts PyBullet's rays at the bodies
        self._reach = [r + ROBOT_REACH for r in self.crowd.radius]
        self.client = p.connect(p.DIRECT)
        if deploy.perception == "laser":
            self.laser = BulletLaser(deploy.laser, cfg.human_num, self.sensor.gait.cfg, cfg.radius)
            self.sensor.scanner = self.cast_rays
        self.camera: Camera | None = None  # made on the first render: frames only when asked for
        self.timers = dict.fromkeys(TIMERS, 0.0)
        self.robot = None
        self.capture = False  # render frames during steps (set by a video observer)

    # --- lifecycle ------------------------------------------------------------------------------
    def close(self) -> None:
        if self.laser is not None:
            self.laser.close()
        if self.client is not None:
            p.disconnect(physicsClientId=self.client)
            self.client = None

    def __enter__(self) -> BulletWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    @property
    def physics_dt(self) -> float:
        return 1.0 / self.deploy.physics_hz

    @property
    def control_period(self) -> float:
        """Real seconds per model step (dt / k)."""
        return self.steps_per_control * self.physics_dt

    @property
    def real_time(self) -> float:
        """Simulated PyBullet seconds since reset."""
        return self.steps * self.control_period

    def reset(self, seed: int, stop=None) -> CrowdState:
        """Episode `seed`: the 2D world's case with that seed, rebuilt from a fresh simulation."""
        c = self.client
        self.timers = dict.fromkeys(TIMERS, 0.0)
        t0 = time.perf_counter()
        p.resetSimulation(physicsClientId=c)  # then the same set-up each episode
        self.plane = bodies.ground_scene(c, self.deploy.physics_hz, self.deploy.solver_iterations)
        self.timers["physics"] += time.perf_counter() - t0
        return super().reset(seed, stop)

    def place_robot(self) -> None:
        """The Waffle facing the goal and a body per human, at the crowd's spawn."""
        t0, c = time.perf_counter(), self.client
        self.yaw = self.goal_heading()
        self.robot = bodies.load_waffle(c, self.robot_pos, self.yaw, urdf_path=self.urdf)
        self.peds = [
            bodies.add_pedestrian(c, xy, radius=r, height=self.deploy.pedestrian_height)
            for xy, r in zip(self.crowd.pos, self.crowd.radius)
        ]
        self.contact = False
        self.frames: list[tuple] = []  # (model time, RGB, robot pose) rendered during the last step
        self.timers["physics"] += time.perf_counter() - t0

    # --- perception -----------------------------------------------------------------------------
    def true_humans(self) -> np.ndarray:
        """(H, 4) [px, py, vx, vy] of the pedestrian bodies, velocities in model units."""
        c, inv_k = self.client, 1.0 / self.k
        out = np.empty((len(self.peds), 4))
        for i, b in enumerate(self.peds):
            pos = p.getBasePositionAndOrientation(b, physicsClientId=c)[0]
            vel = p.getBaseVelocity(b, physicsClientId=c)[0]
            out[i] = pos[0], pos[1], vel[0] * inv_k, vel[1] * inv_k
        return out

    def sensed(self) -> np.ndarray:
        return np.hstack([self.true_humans(), np.asarray(self.crowd.radius)[:, None]])

    def perceive(self, reset: bool = False) -> None:
        t0, laser = time.perf_counter(), self.timers["laser"]
        super().perceive(reset)
        self.timers["tracking"] += time.perf_counter() - t0 - (self.timers["laser"] - laser)

    def laser_heading(self) -> float:
        return self.yaw  # the Waffle's own

    def cast_rays(self, pose, truth: np.ndarray, legs: np.ndarray | None) -> np.ndarray:
        """The sensor's scanner: what the laser sees of each pedestrian body (the gait's legs, or its disc)
        placed in the laser's own client, then the LDS-01's rays from base_scan (`pose`, from the Waffle's
        pose). The bodies the robot touches stay in the world's client (turtlebot_sim.laser says why)."""
        t0 = time.perf_counter()
        self.laser.place(truth[:, :2] if legs is None or self.deploy.laser.body == "disc" else legs)
        ranges = self.laser.scan(pose)
        self.timers["laser"] += time.perf_counter() - t0
        return ranges

    # --- rendering ------------------------------------------------------------------------------
    def render(self) -> tuple[np.ndarray, tuple[float, float, float]]:
        """One RGB frame of the deploy camera, (height, width, 3) uint8, and the robot's pose in it."""
        t0 = time.perf_counter()
        if self.camera is None:
            self.camera = Camera(self.client, self.deploy.camera)
        pose = self.robot.pose()
        frame = self.camera.render(pose)
        self.timers["rendering"] += time.perf_counter() - t0
        return frame, pose

    # --- dynamics -------------------------------------------------------------------------------
    def move_crowd(self) -> list:
        t0 = time.perf_counter()
        human_vel = super().move_crowd()
        self.timers["crowd"] += time.perf_counter() - t0
        return human_vel

    def move_robot(self, ax: float, ay: float, start: list, human_vel: list) -> float:
        """The Waffle's body in `CrowdWorld.step`: the pedestrian bodies replay the crowd's step while
        the physics drives the robot through the adapter. With `self.capture`, `self.frames` gets
        deploy.frames_per_step frames."""
        cfg, c, k = self.cfg, self.client, self.k
        cmd_x, cmd_y = ax * k, ay * k  # real m/s; the adapter applies the robot's limits
        t1 = time.perf_counter()
        for b, xy, (vx, vy) in zip(self.peds, start, human_vel):
            bodies.set_pedestrian_velocity(c, b, xy, (vx * k, vy * k))
        disp = [(vx * cfg.dt, vy * cfg.dt) for vx, vy in human_vel]  # model-step displacement
        n, m, acfg = self.steps_per_control, self.deploy.adapter_steps_at_rate, self.deploy.adapter
        ramp_dt = m * self.physics_dt if self.deploy.wheel_ramp else None
        render_at = (
            {round(n * (i + 1) / self.deploy.frames_per_step) for i in range(self.deploy.frames_per_step)}
            if self.capture
            else set()
        )
        self.frames = []
        robot, rid = self.robot, self.robot.body_id
        x0, y0 = self.robot_pos
        samples = [(0.0, x0, y0)]  # (fraction of the step, robot x, y) at each adapter update
        yaw = self.yaw
        render_s = 0.0
        # Slack for the contact gate: how far robot and pedestrian can close in during one block.
        closing = (acfg.max_v * 1.5 + max(math.hypot(*v) for v in human_vel) * k) * m * self.physics_dt
        for j0 in range(0, n, m):
            if j0:
                x, y, yaw = robot.pose()
                samples.append((j0 / n, x, y))
            else:
                x, y = x0, y0
            robot.set_wheel_speeds(*adapter.command(acfg, cmd_x, cmd_y, yaw), dt=ramp_dt)
            # Only pedestrians that can reach the robot within this block get a contact query.
            f = j0 / n
            near = [
                b
                for b, (sx, sy), (dx, dy), reach in zip(self.peds, start, disp, self._reach)
                if math.hypot(sx + f * dx - x, sy + f * dy - y) <= reach + closing
            ]
            for j in range(j0, min(j0 + m, n)):
                p.stepSimulation(physicsClientId=c)
                if near and not self.contact:
                    self.contact = any(bodies.in_contact(c, rid, b) for b in near)
                if j + 1 in render_at:
                    tr = time.perf_counter()
                    self.frames.append((self.time + (j + 1) / n * cfg.dt, *self.render()))
                    render_s += time.perf_counter() - tr
        x, y, yaw = robot.pose()
        samples.append((1.0, x, y))
        self.timers["physics"] += time.perf_counter() - t1 - render_s

        self.robot_pos, self.yaw = (x, y), yaw
        self.robot_vel = (
            (ax, ay) if self.deploy.robot_velocity == "commanded" else ((x - x0) / cfg.dt, (y - y0) / cfg.dt)
        )  # mean velocity, model units
        return swept_distance(start, disp, samples, self._radii_sum)


def swept_distance(start, disp, samples, radii_sum) -> float:
    """Closest robot-human surface distance over the step, as the 2D world measures it.

    Humans move on straight lines start -> start + disp (as their bodies do); the robot is taken
    straight between its true positions at `samples` (fraction of the step, x, y).
    """
    best = math.inf
    for (f0, x0, y0), (f1, x1, y1) in zip(samples, samples[1:]):
        rel_pos = [(sx + f0 * dx - x0, sy + f0 * dy - y0) for (sx, sy), (dx, dy) in zip(start, disp)]
        rel_disp = [((f1 - f0) * dx - (x1 - x0), (f1 - f0) * dy - (y1 - y0)) for dx, dy in disp]
        best = min(best, min(swept_surface_distance(rel_pos, rel_disp, 1.0, radii_sum)))
    return best
