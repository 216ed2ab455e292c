"""Ctrl-C taken at a point of the loop's choosing.

Python raises KeyboardInterrupt wherever the main thread happens to be; inside a finalizer (h5py
and torch run many) it is printed as "Exception ignored" and lost, and the run goes on. Long
loops therefore hold `CtrlC`, whose handler only records the signal, and call `check()` where
stopping leaves whole work behind.
"""
from __future__ import annotations

import signal


class CtrlC:
    def __init__(self):
        self.hit = False

    def __enter__(self) -> "CtrlC":
        self._previous = signal.signal(signal.SIGINT, self._on_signal)
        return self

    def _on_signal(self, *_):
        self.hit = True

    def __exit__(self, *exc) -> None:
        signal.signal(signal.SIGINT, self._previous)

    def check(self, message: str = "") -> None:
        if self.hit:
            raise KeyboardInterrupt(message)
