"""Ctrl-C (and SIGTERM, the signal `kill` and job schedulers send) taken at a point of the loop's choosing.

Python raises KeyboardInterrupt wherever the main thread happens to be; inside a finalizer (h5py
and torch run many) it is printed as "Exception ignored" and lost, and the run goes on. Long
loops therefore hold `CtrlC`, whose handler only records the signal, and call `check()` where
stopping leaves whole work behind. SIGTERM is taken the same way, so that a stopped training saves
as it does on Ctrl-C. Worker processes forked inside it restore both signals' defaults.
"""

from __future__ import annotations

import signal

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class CtrlC:
    def __init__(self):
        self.hit = False

    def __enter__(self) -> CtrlC:
        self._previous = [signal.signal(s, self._on_signal) for s in SIGNALS]
        return self

    def _on_signal(self, *_):
        self.hit = True

    def __exit__(self, *exc) -> None:
        for s, previous in zip(SIGNALS, self._previous):
            signal.signal(s, previous)

    def check(self, message: str = "") -> None:
        if self.hit:
            raise KeyboardInterrupt(message)
