"""st2orl: offline-RL crowd navigation (ST2-ORL) and its baselines."""

import os

__version__ = "0.1.0"

# Video failures are reported in one line by policy.util.video's checks; OpenCV's and libav's own logs
# would add a line per frame. Both are read when cv2 loads, so they are set before any import of it.
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
