"""PyBullet prints from C straight to file descriptors 1 and 2 (its build time on import, b3Warning and
b3Error lines when it parses a URDF), past Python's sys.stdout. `c_output` catches that text, so a
command's stdout holds only its results and a user mistake stays one line."""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager


@contextmanager
def c_output():
    """Within the block, fds 1 and 2 go to a temp file; yields a list that holds its text afterwards."""
    sys.stdout.flush()
    sys.stderr.flush()
    text: list[str] = []
    with tempfile.TemporaryFile() as sink:
        saved = [os.dup(1), os.dup(2)]
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield text
        finally:
            for fd, copy in zip((1, 2), saved):
                os.dup2(copy, fd)
                os.close(copy)
            sink.seek(0)
            text.append(sink.read().decode(errors="replace"))


def import_pybullet_quietly() -> None:
    with c_output():
        import pybullet  # noqa: F401
