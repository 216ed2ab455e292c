"""The TurtleBot3 Waffle's kinematics and limits, the one place they are written down.

Pure numbers (no PyBullet), so the adapter and anything else that plans for the robot can read
them without a physics engine. Values are ROBOTIS's published ones, as used by the robot's own
software; the URDF places the wheels to match.
"""

WHEEL_RADIUS = 0.033  # m
WHEEL_SEPARATION = 0.287  # m, wheel track
MAX_LINEAR = 0.26  # m/s
MAX_ANGULAR = 1.82  # rad/s
MAX_WHEEL_SPEED = 8.06  # rad/s per wheel (77 rpm)
