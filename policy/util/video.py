"""Episode video writer for 2D renders and deployments: mp4v by default, H.264 on request, written atomically.

Frames go to a temp file in the destination folder and are moved onto the final name
with ``os.replace`` only when the video is complete and verified (reopened, every frame decoded
and counted), so an interrupted run or a full disk never leaves a half file under the final
name, never destroys an earlier video, and never reports a broken file as written.
"""

from __future__ import annotations

import glob
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from policy.util.errors import UserError, first_line
from policy.util.io import RUN_TAG, check_output


def check_writable(path) -> Path:
    """Raise UserError (one line) unless a video can be written at ``path``.

    Call it before an episode starts, so a bad path fails in milliseconds, not after the rollout.
    """
    return check_output(path, (".mp4",))


class VideoRecorder:
    """Writes RGB uint8 frames of ``size=(width, height)`` to an .mp4 file.

    ``h264=False``: cv2.VideoWriter with mp4v (fast, plays in VLC/ffplay, not in most browsers).
    ``h264=True``: ffmpeg via imageio-ffmpeg with libx264 + yuv420p (browser-playable, slower).

    Use as a context manager; on an exception inside the block the temp file is deleted and
    the final path is left as it was.
    """

    def __init__(self, path, fps: float, size: tuple[int, int], h264: bool = False):
        self.path = check_writable(path)
        if not fps > 0:
            raise ValueError(f"VideoRecorder.fps must be > 0, got {fps!r}")
        width, height = (int(v) for v in size)
        if width <= 0 or height <= 0:
            raise ValueError(f"VideoRecorder.size must be positive (width, height), got {size!r}")
        if h264 and (width % 2 or height % 2):
            raise ValueError(f"VideoRecorder.size must be even for h264 (yuv420p), got {size!r}")
        self.fps = float(fps)
        self.size = (width, height)
        self.h264 = h264
        self.frames = 0
        # Same folder as the target, so os.replace is an atomic rename on one filesystem. The name
        # keeps the .mp4 suffix because cv2 picks the container from the extension, and carries this
        # run's tag, so that another run's clean-up of the same path (`discard_temp_videos`) skips it.
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=_temp_prefix(self.path), suffix=".tmp.mp4")
        os.close(fd)
        self._tmp = Path(tmp)
        self._writer = None  # cv2.VideoWriter
        self._gen = None  # imageio-ffmpeg generator
        try:
            self._open()
        except BaseException as e:
            self._tmp.unlink(missing_ok=True)
            if isinstance(e, (OSError, RuntimeError)):  # no encoder, no ffmpeg, a full disk
                raise UserError(f"{self.path}: cannot write a video here ({first_line(e, 160)})") from None
            raise

    def _open(self):
        if self.h264:
            import imageio_ffmpeg  # only needed on this path

            self._gen = imageio_ffmpeg.write_frames(
                str(self._tmp),
                self.size,
                fps=self.fps,
                codec="libx264",
                pix_fmt_in="rgb24",
                pix_fmt_out="yuv420p",
                macro_block_size=2,  # yuv420p only needs even sizes; the default 16 silently rescales others
                ffmpeg_log_level="error",
                output_params=["-movflags", "+faststart"],  # moov atom first: browsers start playing at once
            )
            self._gen.send(None)  # start ffmpeg now, so a missing binary fails here
        else:
            self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self.size)
            if not self._writer.isOpened():
                raise RuntimeError(f"cv2.VideoWriter could not open {str(self._tmp)!r} with mp4v")

    def add(self, frame_rgb: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        if self._writer is None and self._gen is None:
            raise RuntimeError(f"VideoRecorder for {str(self.path)!r} is closed")
        width, height = self.size
        if frame_rgb.shape != (height, width, 3) or frame_rgb.dtype != np.uint8:
            raise ValueError(f"frame must be ({height}, {width}, 3) uint8 RGB, got {frame_rgb.shape} {frame_rgb.dtype}")
        try:
            if self._gen is not None:
                self._gen.send(np.ascontiguousarray(frame_rgb))
            else:
                self._writer.write(cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR))
        except (OSError, RuntimeError) as e:  # ffmpeg died: a closed pipe, a full disk
            self.abort()
            raise UserError(
                f"{self.path}: video writing failed ({first_line(e, 160)}); the previous file is untouched"
            ) from None
        self.frames += 1

    def _release(self):
        if self._gen is not None:
            self._gen.close()  # flushes and waits for ffmpeg
            self._gen = None
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def close(self) -> Path:
        """Finish the file and move it onto ``path``. Returns ``path``."""
        if self._writer is None and self._gen is None:
            return self.path  # already closed or aborted
        try:
            self._release()
            if self.frames == 0:
                # An mp4 with no frames is not a video; keep whatever was at path before.
                raise RuntimeError(f"no frames were added; {str(self.path)!r} was not written")
            # cv2's writer reports nothing when the disk fills: only reading the file back shows it.
            decoded = _decodable_frames(self._tmp) or 0
            if decoded != self.frames:
                raise UserError(
                    f"{self.path}: the video did not verify ({decoded} of {self.frames} frames decode; "
                    "is the disk full?); the previous file is untouched"
                )
        except BaseException as e:
            self._tmp.unlink(missing_ok=True)
            if isinstance(e, OSError):
                raise UserError(
                    f"{self.path}: video writing failed ({first_line(e, 160)}); the previous file is untouched"
                ) from None
            raise
        os.chmod(self._tmp, 0o644)  # mkstemp makes 0600; a video should be readable like any output
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial video; ``path`` is left untouched."""
        try:
            self._release()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self):
        # Garbage-collected while open (e.g. no `with`): never leave the temp file behind.
        if getattr(self, "_writer", None) is not None or getattr(self, "_gen", None) is not None:
            try:
                self.abort()
            except Exception:
                pass


def _temp_prefix(path: Path) -> str:
    return f".{path.stem}.{RUN_TAG}."


def discard_temp_videos(path, since: float) -> None:
    """Remove the temp files of `path` that this run's killed writers (its worker processes) left
    since `since`; another run's, writing the same path, are its own and stay."""
    path = Path(path)
    for tmp in path.parent.glob(f"{glob.escape(_temp_prefix(path))}*.tmp.mp4"):
        try:
            if tmp.stat().st_mtime >= since - 1:
                tmp.unlink()
        except OSError:
            pass


def _decodable_frames(path) -> int | None:
    """Frames cv2 decodes from ``path``; None if it does not open (no moov atom, truncated)."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        count = 0
        while cap.grab():
            count += 1
        return count
    finally:
        cap.release()


def read_frame_count(path) -> int:
    """Number of frames decoded from ``path`` (decodes every frame; exact, unlike CAP_PROP_FRAME_COUNT)."""
    count = _decodable_frames(path)
    if count is None:
        raise ValueError(f"cannot open video {str(path)!r} with cv2.VideoCapture")
    return count
