"""PyBullet bodies: the TurtleBot3 Waffle and kinematic pedestrians.

Every call passes ``physicsClientId`` so several simulations can run in one process.
The Waffle's kinematics and limits are in turtlebot_sim.waffle.
"""

from __future__ import annotations

import math
from pathlib import Path

import pybullet as p
import pybullet_data
import yourdfpy
from lxml import etree

from policy.util.errors import UserError
from turtlebot_sim.quiet import c_output

# The robot spec lives in waffle; MAX_ANGULAR, MAX_LINEAR and WHEEL_SEPARATION are re-exported.
from turtlebot_sim.waffle import MAX_ANGULAR, MAX_LINEAR, MAX_WHEEL_SPEED, WHEEL_RADIUS, WHEEL_SEPARATION  # noqa: F401

# Package data (pyproject), so an installed wheel finds them too; the top-level urdf/ links here.
URDF_DIR = Path(__file__).resolve().parent / "urdf"
WAFFLE_URDF = URDF_DIR / "turtlebot3_waffle.urdf"
PEDESTRIAN_URDF = URDF_DIR / "pedestrian.urdf"

WHEEL_TORQUE_CAP = 3.0  # N·m; overrides each joint's default braking motor and tracks the target at once
# Rim acceleration for the optional ramp in set_wheel_speeds; the tyres transmit about 5 m/s² before
# they slip, and a slipping step command yaws the robot by up to 0.015 rad depending on its heading.
WHEEL_ACCEL_LIMIT = 2.0  # m/s²

WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")
CASTER_LINKS = ("caster_back_left_link", "caster_back_right_link")
# Compliant caster contact: on four rigid contacts the solver loads one diagonal, the lighter wheel
# slips more while accelerating and the robot yaws ~0.016 rad per step command (see the URDF).
CASTER_CONTACT_STIFFNESS = 3.0e4  # N/m
CASTER_CONTACT_DAMPING = 200.0  # N·s/m, about critical for the rear corner's share of the mass

PEDESTRIAN_RGBA = (0.95, 0.45, 0.1, 1.0)
GRAVITY = 9.81  # m/s²


def ground_scene(client_id: int, physics_hz: float, solver_iterations: int) -> int:
    """Gravity, the time step, the solver and the ground plane of an empty simulation; the plane's id.
    The same set-up on every reset gives bitwise-identical rollouts (deterministicOverlappingPairs
    fixes the pair order)."""
    c = client_id
    p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=c)
    p.setTimeStep(1.0 / physics_hz, physicsClientId=c)
    p.setPhysicsEngineParameter(
        deterministicOverlappingPairs=1, numSolverIterations=solver_iterations, physicsClientId=c
    )
    return p.loadURDF(f"{pybullet_data.getDataPath()}/plane.urdf", physicsClientId=c)


class UrdfError(UserError):
    """A URDF is missing or does not parse (the CLI prints it on one line, as any user mistake)."""


def check_urdf(path: str | Path) -> Path:
    """Fail with a clear one-line message before PyBullet prints its own unhelpful one."""
    path = Path(path)
    if not path.is_file():
        raise UrdfError(
            f"URDF not found: {path}; give --urdf an existing file, or leave it out for the shipped Waffle ({URDF_DIR})"
        )
    # lxml first: yourdfpy turns XML syntax errors into vague messages.
    try:
        root = etree.parse(str(path), etree.XMLParser(resolve_entities=False)).getroot()
    except (OSError, etree.XMLSyntaxError) as exc:
        raise UrdfError(
            f"URDF {path} is not valid XML ({_one_line(exc)}); fix the file or leave out --urdf for the shipped Waffle"
        ) from None
    if root.tag != "robot":
        raise UrdfError(
            f"URDF {path} has root <{root.tag}>, not <robot>; fix the file or leave out --urdf for the shipped Waffle"
        )
    try:
        robot = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # yourdfpy raises whatever its parser hit (KeyError, ValueError, ...)
        raise UrdfError(
            f"URDF {path} is not a valid robot ({type(exc).__name__}: {_one_line(exc)}); "
            f"fix the file or leave out --urdf for the shipped Waffle"
        ) from None
    if not robot.robot.links:
        raise UrdfError(f"URDF {path} defines no links; fix the file or leave out --urdf for the shipped Waffle")
    return path


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _yaw_from_quat(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class Waffle:
    """A loaded TurtleBot3 Waffle; the base pose is that of base_footprint."""

    def __init__(self, client_id: int, body_id: int, left_wheel: int, right_wheel: int):
        self.client_id = client_id
        self.body_id = body_id
        self.left_wheel = left_wheel
        self.right_wheel = right_wheel
        self.wheel_targets = (0.0, 0.0)

    def set_wheel_speeds(self, left: float, right: float, dt: float | None = None) -> None:
        """Wheel angular speeds in rad/s, each clamped on its own as the firmware does.

        Call every control step: each revolute joint's default motor brakes to zero otherwise.
        With ``dt`` (seconds since the last call; pass the physics step), each target moves toward
        the command at no more than WHEEL_ACCEL_LIMIT, so the wheels do not slip.
        """
        speeds = [max(-MAX_WHEEL_SPEED, min(MAX_WHEEL_SPEED, float(w))) for w in (left, right)]
        if dt is not None:
            dw = WHEEL_ACCEL_LIMIT / WHEEL_RADIUS * dt
            speeds = [prev + max(-dw, min(dw, w - prev)) for w, prev in zip(speeds, self.wheel_targets)]
        self.wheel_targets = (speeds[0], speeds[1])
        p.setJointMotorControlArray(
            self.body_id,
            [self.left_wheel, self.right_wheel],
            p.VELOCITY_CONTROL,
            targetVelocities=speeds,
            forces=[WHEEL_TORQUE_CAP] * 2,
            physicsClientId=self.client_id,
        )

    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of base_footprint in the world frame."""
        pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client_id)
        return pos[0], pos[1], _yaw_from_quat(quat)

    def velocity(self) -> tuple[float, float, float]:
        """(vx, vy, omega) in the world frame."""
        lin, ang = p.getBaseVelocity(self.body_id, physicsClientId=self.client_id)
        return lin[0], lin[1], ang[2]


def load_waffle(client_id: int, xy=(0.0, 0.0), yaw: float = 0.0, urdf_path=None) -> Waffle:
    """Load the Waffle with base_footprint on the floor at ``xy`` facing ``yaw``."""
    path = check_urdf(WAFFLE_URDF if urdf_path is None else urdf_path)
    # Implicit cylinders roll at exactly r·ω; inertia from file keeps the measured tensors
    # instead of ones recomputed from the collision boxes.
    flags = p.URDF_USE_IMPLICIT_CYLINDER | p.URDF_USE_INERTIA_FROM_FILE
    try:
        with c_output() as said:  # PyBullet's parser prints its complaints from C
            body = p.loadURDF(
                str(path),
                basePosition=(xy[0], xy[1], 0.0),
                baseOrientation=_quat_from_yaw(yaw),
                flags=flags,
                physicsClientId=client_id,
            )
    except p.error:
        raise UrdfError(
            f"URDF {path}: PyBullet cannot load it ({_first_complaint(said[0])}); fix the file or "
            "leave out --urdf for the shipped Waffle"
        ) from None
    joints = _joint_indices(client_id, body)
    links = _link_indices(client_id, body)
    missing = [n for n in WHEEL_JOINTS if n not in joints] + [n for n in CASTER_LINKS if n not in links]
    if missing:
        raise UrdfError(f"URDF {path} lacks {', '.join(missing)}; use a Waffle URDF with these names")
    for name in CASTER_LINKS:
        p.changeDynamics(
            body,
            links[name],
            lateralFriction=0.0,
            spinningFriction=0.0,
            rollingFriction=0.0,
            contactStiffness=CASTER_CONTACT_STIFFNESS,
            contactDamping=CASTER_CONTACT_DAMPING,
            physicsClientId=client_id,
        )
    robot = Waffle(client_id, body, joints[WHEEL_JOINTS[0]], joints[WHEEL_JOINTS[1]])
    robot.set_wheel_speeds(0.0, 0.0)
    return robot


def _first_complaint(text: str) -> str:
    """The most telling line of PyBullet's URDF parser output (a missing mesh, a bad element)."""
    lines = [x.strip() for x in text.replace("b3Warning", "\nb3Warning").replace("b3Error", "\nb3Error").splitlines()]
    lines = [x for x in lines if x and not x.startswith(("b3Warning[", "b3Error["))]
    told = [x for x in lines if "cannot find" in x or "failed" in x or "Could not" in x]
    return (told or lines or ["no reason given"])[0][:160]


def _joint_indices(client_id: int, body: int) -> dict[str, int]:
    n = p.getNumJoints(body, physicsClientId=client_id)
    return {p.getJointInfo(body, j, physicsClientId=client_id)[1].decode(): j for j in range(n)}


def _link_indices(client_id: int, body: int) -> dict[str, int]:
    # A link's index is that of the joint that attaches it.
    n = p.getNumJoints(body, physicsClientId=client_id)
    return {p.getJointInfo(body, j, physicsClientId=client_id)[12].decode(): j for j in range(n)}


def add_pedestrian(client_id: int, xy, radius: float = 0.3, height: float = 1.7, rgba=PEDESTRIAN_RGBA) -> int:
    """A mass-0 upright cylinder standing on the floor; move it with set_pedestrian_velocity.

    Built with createMultiBody rather than from pedestrian.urdf: it skips the file parse and is faster.
    """
    col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height, physicsClientId=client_id)
    vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=rgba, physicsClientId=client_id)
    return p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=(xy[0], xy[1], height / 2.0),
        physicsClientId=client_id,
    )


def set_pedestrian_velocity(client_id: int, body: int, xy, vxy) -> None:
    """Re-sync a pedestrian to the crowd model's position and give it the model's velocity.

    A mass-0 body is integrated kinematically under resetBaseVelocity, so it pushes the robot with
    ~2 mm penetration; teleporting alone would penetrate up to ~50 mm per step.
    """
    z = p.getBasePositionAndOrientation(body, physicsClientId=client_id)[0][2]
    p.resetBasePositionAndOrientation(body, (xy[0], xy[1], z), (0.0, 0.0, 0.0, 1.0), physicsClientId=client_id)
    p.resetBaseVelocity(
        body, linearVelocity=(vxy[0], vxy[1], 0.0), angularVelocity=(0.0, 0.0, 0.0), physicsClientId=client_id
    )


def in_contact(client_id: int, a: int, b: int) -> bool:
    """Whether bodies a and b touched in the last stepSimulation (or performCollisionDetection)."""
    return len(p.getContactPoints(bodyA=a, bodyB=b, physicsClientId=client_id)) > 0
