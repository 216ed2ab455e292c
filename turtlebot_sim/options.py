"""The harness's named choices and control defaults, in a module without pybullet (`DeployConfig` and
`AdapterConfig` read them; their flags are generated from those configs' fields)."""

SPEED_MODES = ("similarity", "real")  # crowd slowed by k = 0.26 / v_pref (dynamic similarity), or 1 m/s humans
CAMERA_NAMES = ("topdown", "chase")
ROBOT_VELOCITIES = ("measured", "commanded")  # the robot's own velocity in the state: odometry's mean over the last
# step, or the holonomic command (what the 2D world and its data hold)

# Control defaults of the harness, chosen by measurement: docs/deviations.md.
DEFAULT_PHYSICS_HZ = 120
DEFAULT_SOLVER_ITERATIONS = 20  # PyBullet's own default is 50
DEFAULT_ROBOT_VELOCITY = "commanded"
DEFAULT_SPEED_FRACTION = 0.75  # k = 0.1948 (at 1.0, 0.2597: no room for the wheels to turn at speed)
DEFAULT_OFFSET = 0.05  # m
DEFAULT_TURN_FIRST = None  # rad; None: never turn in place first
