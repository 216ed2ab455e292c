"""The PyBullet deployment harness: TurtleBot3 Waffle, pedestrians, tracker, adapter, episodes."""

import policy  # noqa: F401  (sets OpenCV's log levels before anything here loads cv2)
