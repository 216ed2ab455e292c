"""The harness's named choices, in a module without pybullet so the CLI can list them cheaply."""

PERCEPTIONS = ("truth", "tracker")     # true pedestrian states, or noisy detections through the Kalman tracker
SPEED_MODES = ("similarity", "real")   # crowd slowed by k = 0.26 / v_pref (dynamic similarity), or 1 m/s humans
CAMERA_NAMES = ("topdown", "chase")
