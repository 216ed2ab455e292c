"""The Waffle and pedestrian bodies: URDF content, PyBullet driving behaviour, kinematic pedestrians."""

import math

import numpy as np
import pybullet as p
import pybullet_data
import pytest
import yourdfpy

from turtlebot_sim import bodies

DT = 1.0 / 240.0
WAFFLE_LINKS = {
    "base_footprint",
    "base_link",
    "wheel_left_link",
    "wheel_right_link",
    "caster_back_left_link",
    "caster_back_right_link",
    "base_scan",
}
WAFFLE_JOINTS = {
    "base_joint": "fixed",
    "wheel_left_joint": "continuous",
    "wheel_right_joint": "continuous",
    "caster_back_left_joint": "fixed",
    "caster_back_right_joint": "fixed",
    "scan_joint": "fixed",
}


@pytest.fixture(scope="module")
def urdf():
    return yourdfpy.URDF.load(str(bodies.WAFFLE_URDF), build_scene_graph=False, load_meshes=False)


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
    p.setTimeStep(DT, physicsClientId=cid)
    p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=cid)
    p.loadURDF(f"{pybullet_data.getDataPath()}/plane.urdf", physicsClientId=cid)
    yield cid
    p.disconnect(cid)


def step(cid, n, robot=None, wheels=(0.0, 0.0)):
    for _ in range(n):
        if robot is not None:
            robot.set_wheel_speeds(*wheels)
        p.stepSimulation(physicsClientId=cid)


# --- URDF content -------------------------------------------------------------------------------


def test_links_and_joints(urdf):
    assert set(urdf.link_map) == WAFFLE_LINKS
    assert {name: j.type for name, j in urdf.joint_map.items()} == WAFFLE_JOINTS


def _wheel_cylinder(urdf, link):
    geom = urdf.link_map[link].collisions[0].geometry
    assert geom.cylinder is not None
    return geom.cylinder


def test_wheel_geometry_matches_constants(urdf):
    for link in ("wheel_left_link", "wheel_right_link"):
        assert _wheel_cylinder(urdf, link).radius == pytest.approx(bodies.WHEEL_RADIUS)
    y_left = urdf.joint_map["wheel_left_joint"].origin[1, 3]
    y_right = urdf.joint_map["wheel_right_joint"].origin[1, 3]
    assert y_left - y_right == pytest.approx(bodies.WHEEL_SEPARATION)
    assert y_left == pytest.approx(-y_right)


def test_wheels_and_casters_touch_the_floor(urdf):
    base_z = urdf.joint_map["base_joint"].origin[2, 3]
    wheel_z = urdf.joint_map["wheel_left_joint"].origin[2, 3]
    assert base_z + wheel_z == pytest.approx(bodies.WHEEL_RADIUS)
    for side in ("left", "right"):
        caster_z = urdf.joint_map[f"caster_back_{side}_joint"].origin[2, 3]
        radius = urdf.link_map[f"caster_back_{side}_link"].collisions[0].geometry.sphere.radius
        assert base_z + caster_z - radius == pytest.approx(0.0, abs=1e-9)


def test_total_mass_plausible(urdf):
    total = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)
    assert 1.5 <= total <= 2.5
    # PyBullet gives a link without <inertial> 1 kg; none may be missing.
    assert all(link.inertial is not None for link in urdf.robot.links)


@pytest.mark.parametrize("joint", ["wheel_left_joint", "wheel_right_joint"])
def test_positive_wheel_speed_drives_forward(urdf, joint):
    j = urdf.joint_map[joint]
    axis = j.origin[:3, :3] @ np.asarray(j.axis, dtype=float)  # in base_link
    # Rolling without slip: the contact point is at rest, so v_centre = -(ω × r_contact).
    v_centre = -np.cross(axis, [0.0, 0.0, -bodies.WHEEL_RADIUS])
    assert v_centre / np.linalg.norm(v_centre) == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)


def test_pedestrian_urdf():
    ped = yourdfpy.URDF.load(str(bodies.PEDESTRIAN_URDF), build_scene_graph=False, load_meshes=False)
    (link,) = ped.robot.links
    cyl = link.collisions[0].geometry.cylinder
    assert (cyl.radius, cyl.length) == pytest.approx((0.3, 1.7))
    assert link.inertial.mass == 0.0


# --- PyBullet driving ----------------------------------------------------------------------------


def _along_and_lateral(start, end, yaw):
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    d = np.array(end[:2]) - np.array(start[:2])
    return d @ heading, heading[0] * d[1] - heading[1] * d[0]


@pytest.mark.parametrize("xy, yaw", [((0.0, 0.0), 0.0), ((1.0, -2.0), 2.0)])
def test_drives_straight_at_commanded_speed(client, xy, yaw):
    robot = bodies.load_waffle(client, xy=xy, yaw=yaw)
    w = bodies.MAX_LINEAR / bodies.WHEEL_RADIUS
    # 0.25 s settle. A step command slips the tyres for ~80 ms; at headings off the world axes
    # PyBullet's friction then turns the robot by up to ~0.015 rad, hence the loose bound here.
    step(client, 60, robot, (w, w))
    start = robot.pose()
    assert abs(start[2] - yaw) < 0.02
    seconds = 2.0
    step(client, int(seconds / DT), robot, (w, w))
    end = robot.pose()
    along, lateral = _along_and_lateral(start, end, start[2])
    assert along / seconds == pytest.approx(bodies.MAX_LINEAR, rel=0.01)
    assert abs(lateral) < 1e-3
    assert abs(end[2] - start[2]) < 1e-3
    vx, vy, omega = robot.velocity()
    assert (vx, vy) == pytest.approx(
        (bodies.MAX_LINEAR * math.cos(end[2]), bodies.MAX_LINEAR * math.sin(end[2])), abs=2e-3
    )
    assert abs(omega) < 5e-3


def test_ramped_start_keeps_heading(client):
    yaw = 2.0  # off the world axes, where an unramped step command turns the robot most
    robot = bodies.load_waffle(client, yaw=yaw)
    w = bodies.MAX_LINEAR / bodies.WHEEL_RADIUS
    for _ in range(int(2.0 / DT)):
        robot.set_wheel_speeds(w, w, dt=DT)
        p.stepSimulation(physicsClientId=client)
    assert robot.wheel_targets == pytest.approx((w, w))
    end = robot.pose()
    _, lateral = _along_and_lateral((0.0, 0.0), end, yaw)
    assert abs(end[2] - yaw) < 1e-3
    assert abs(lateral) < 1e-3


def test_rotates_in_place_at_expected_rate(client):
    robot = bodies.load_waffle(client)
    omega = 1.0
    w = omega * bodies.WHEEL_SEPARATION / (2.0 * bodies.WHEEL_RADIUS)
    step(client, 60, robot, (-w, w))
    yaws = [robot.pose()[2]]
    for _ in range(240):
        step(client, 1, robot, (-w, w))
        yaws.append(robot.pose()[2])
    measured = (np.unwrap(yaws)[-1] - yaws[0]) / (240 * DT)
    assert measured == pytest.approx(omega, rel=0.05)
    x, y, _ = robot.pose()
    assert math.hypot(x, y) < 0.01


def test_wheel_speed_is_clamped_per_wheel(client):
    robot = bodies.load_waffle(client)
    step(client, 60, robot, (100.0, 100.0))
    x0 = robot.pose()[0]
    step(client, 240, robot, (100.0, 100.0))
    assert (robot.pose()[0] - x0) / (240 * DT) == pytest.approx(bodies.MAX_WHEEL_SPEED * bodies.WHEEL_RADIUS, rel=0.01)


# --- Kinematic pedestrians -----------------------------------------------------------------------


def test_mass0_body_moves_kinematically_under_reset_velocity(client):
    # Undocumented PyBullet behaviour the crowd relies on: exact integration, no gravity.
    ped = bodies.add_pedestrian(client, (0.0, 3.0))
    (x0, y0, z0), _ = p.getBasePositionAndOrientation(ped, physicsClientId=client)
    assert p.getDynamicsInfo(ped, -1, physicsClientId=client)[0] == 0.0
    p.resetBaseVelocity(ped, linearVelocity=(1.0, 0.0, 0.0), physicsClientId=client)
    step(client, 240)
    (x1, y1, z1), _ = p.getBasePositionAndOrientation(ped, physicsClientId=client)
    assert x1 - x0 == pytest.approx(1.0, abs=1e-3)
    assert y1 == pytest.approx(y0, abs=1e-9)
    assert z1 == pytest.approx(z0, abs=1e-9) and z0 == pytest.approx(0.85)


def test_set_pedestrian_velocity_resyncs_and_moves(client):
    ped = bodies.add_pedestrian(client, (0.0, 3.0))
    v = (0.6, -0.8)
    for k in range(240):
        t = k * DT
        bodies.set_pedestrian_velocity(client, ped, (v[0] * t, 3.0 + v[1] * t), v)
        p.stepSimulation(physicsClientId=client)
    (x, y, z), _ = p.getBasePositionAndOrientation(ped, physicsClientId=client)
    assert (x, y, z) == pytest.approx((0.6, 2.2, 0.85), abs=1e-3)


def test_pedestrian_driven_into_robot_reports_contact(client):
    robot = bodies.load_waffle(client)
    ped = bodies.add_pedestrian(client, (1.0, 0.0))
    step(client, 1, robot)
    assert not bodies.in_contact(client, robot.body_id, ped)
    touched = False
    for _ in range(240):
        p.resetBaseVelocity(ped, linearVelocity=(-1.0, 0.0, 0.0), physicsClientId=client)
        step(client, 1, robot)
        if bodies.in_contact(client, robot.body_id, ped):
            touched = True
            break
    assert touched
    # First contact at the front face (x = 0.069) plus the 0.3 m radius.
    ped_x = p.getBasePositionAndOrientation(ped, physicsClientId=client)[0][0]
    assert ped_x == pytest.approx(0.069 + 0.3, abs=0.01)


# --- URDF errors ---------------------------------------------------------------------------------


def test_missing_urdf_raises_one_line_error(client, tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(bodies.UrdfError) as err:
        bodies.load_waffle(client, urdf_path=missing)
    assert str(missing) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("text", ["not xml <<<", "", "<robot><link/></robot>", "<foo/>"])
def test_garbage_urdf_raises_one_line_error(client, tmp_path, text):
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    with pytest.raises(bodies.UrdfError) as err:
        bodies.load_waffle(client, urdf_path=bad)
    assert str(bad) in str(err.value) and "\n" not in str(err.value)
    assert p.getNumBodies(physicsClientId=client) == 1  # PyBullet never saw it


def test_a_urdf_pybullet_cannot_load_is_one_line_and_prints_nothing(client, tmp_path, capfd):
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="x"><link name="a"><visual><geometry><mesh filename="nope.stl"/></geometry>'
        "</visual></link></robot>"
    )
    with pytest.raises(bodies.UrdfError, match=r"cannot find 'nope.stl'.*leave out --urdf") as e:
        bodies.load_waffle(client, urdf_path=bad)
    assert "\n" not in str(e.value) and "b3" not in str(e.value)
    out, err = capfd.readouterr()
    assert "b3Warning" not in out + err and "b3Error" not in out + err  # PyBullet's C-level lines are caught
