"""Ctrl-C, SIGTERM (what `kill` and job schedulers send) and SIGHUP (a closed terminal, a dropped ssh)
taken at a point of the loop's choosing.

Python raises KeyboardInterrupt wherever the main thread happens to be; inside a finalizer or an
at-fork callback (h5py, torch and logging run many) it is printed as "Exception ignored" and lost,
and the run goes on. Long loops therefore hold `CtrlC`, whose handler only records the signal, and
call `check()` where stopping leaves whole work behind. SIGTERM and SIGHUP are taken the same way, so
that a stopped training saves as it does on Ctrl-C; a SIGHUP that the command was started ignoring
(`nohup`) stays ignored, as `nohup` promises. Worker processes forked inside it restore SIGTERM's
default and ignore SIGINT and SIGHUP, which reach the whole process group: the parent stops them.

The command line itself (`signals_as_ctrl_c`) raises KeyboardInterrupt at once, outside
imports, and also records the signal, so that a KeyboardInterrupt lost in a finalizer still stops
the command at its next check: `CtrlC.hit` and the runner read `signalled()`.
"""

from __future__ import annotations

import os
import signal
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_signalled = [False]
_held = [0]  # how many `uninterrupted()` blocks the main thread is in
_open: list[CtrlC] = []  # the `CtrlC` blocks the main thread is in, innermost last


def signalled() -> bool:
    """SIGINT, SIGTERM or SIGHUP has reached the command line's handler or an open `CtrlC`: code deep in
    a loop (a world's reset, an episode's step) stops without being handed the loop's CtrlC."""
    return _signalled[0] or any(c._hit for c in _open)


def taken() -> tuple[signal.Signals, ...]:
    """The signals a command stops on: SIGNALS, less a SIGHUP ignored since the start (`nohup`)."""
    return tuple(s for s in SIGNALS if not (s == signal.SIGHUP and signal.getsignal(s) == signal.SIG_IGN))


class CtrlC:
    def __init__(self):
        self._hit = False

    @property
    def hit(self) -> bool:
        return self._hit or _signalled[0]

    def __enter__(self) -> CtrlC:
        self._previous = {s: signal.signal(s, self._on_signal) for s in taken()}
        _open.append(self)
        if _signalled[0]:  # the command line's retry is ours now (`hit` reads the signal); left armed,
            signal.setitimer(signal.ITIMER_REAL, 0)  # it would raise again after this block, mid clean-up
        return self

    def _on_signal(self, *_):
        self._hit = True

    def __exit__(self, *exc) -> None:
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        _open.remove(self)

    def check(self, message: str = "") -> None:
        if self.hit:
            raise KeyboardInterrupt(message)


def _interrupt_outside_imports(signum, frame) -> None:
    """The command line's SIGINT / SIGTERM / SIGHUP handler: KeyboardInterrupt, but never inside an import,
    where it would leave a module half-imported (the next import of it fails with an unrelated
    error) or PyBullet's C-output capture open, never inside a finalizer, where it would be lost, and
    never inside an `uninterrupted()` block; there the signal is taken again 20 ms later (SIGALRM),
    unless a `CtrlC` has taken over meanwhile, whose next check then stops."""
    _signalled[0] = True
    if signum == signal.SIGALRM and signal.getsignal(signal.SIGINT) is not _interrupt_outside_imports:
        return
    if _held[0] or _in_finalizer(frame) or _in_import_or_h5py(frame):
        signal.setitimer(signal.ITIMER_REAL, 0.02)
        return
    raise KeyboardInterrupt


def _in_import_or_h5py(frame) -> bool:
    """Inside an import, or inside h5py, whose C iterations call back into Python: an exception raised in
    such a callback comes out as h5py's SystemError, not as the KeyboardInterrupt it was."""
    while frame is not None:
        name = frame.f_code.co_filename
        if name.startswith("<frozen importlib") or f"{os.sep}h5py{os.sep}" in name:
            return True
        frame = frame.f_back
    return False


def _in_finalizer(frame) -> bool:
    """A `__del__` or a weakref callback, which the garbage collector runs wherever the main thread
    is: an exception raised there is printed as "Exception ignored" and lost."""
    code = frame.f_code if frame is not None else None
    return code is not None and (
        code.co_name == "__del__" or code.co_filename.endswith(("weakref.py", "_weakrefset.py"))
    )


@contextmanager
def uninterrupted():
    """The command line's KeyboardInterrupt waits until the block ends: for the few lines that must not
    be cut in two, such as a lock file created but not yet inside the `try` that removes it."""
    _held[0] += 1
    try:
        yield
    finally:
        _held[0] -= 1


@contextmanager
def signals_as_ctrl_c():
    """Within it, SIGINT, SIGTERM and SIGHUP raise KeyboardInterrupt, from a command's first line on. A
    shell starts background jobs with SIGINT ignored (Python then never raises KeyboardInterrupt), and
    SIGTERM and SIGHUP would otherwise end the process without its clean-up: temp files, locks,
    workers, a training's last updates. A SIGHUP ignored from the start (`nohup`) stays ignored. The
    previous handlers come back after it (a test that calls the CLI in-process keeps its own)."""
    _signalled[0] = False
    previous = {s: signal.signal(s, _interrupt_outside_imports) for s in (*taken(), signal.SIGALRM)}
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        for s, handler in previous.items():
            signal.signal(s, handler)
        _signalled[0] = False
