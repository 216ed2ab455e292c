"""The command line's signal rule: a signal is never raised inside an import or a finalizer."""

import gc
import signal
import sys
import weakref

from policy.util import interrupt


def test_a_finalizer_and_a_weakref_callback_are_found():
    frames = []

    class Noted:
        def __del__(self):
            frames.append(sys._getframe())

    Noted()
    gc.collect()
    owner = type("Owner", (), {})()
    weakref.finalize(owner, lambda: frames.append(sys._getframe().f_back))  # called from weakref.py
    del owner
    gc.collect()
    assert len(frames) == 2 and all(interrupt._in_finalizer(f) for f in frames)
    assert not interrupt._in_finalizer(sys._getframe())


def test_the_handler_raises_outside_and_defers_inside_a_finalizer():
    with interrupt.signals_as_ctrl_c():
        try:
            interrupt._interrupt_outside_imports(signal.SIGINT, sys._getframe())
        except KeyboardInterrupt:
            pass
        else:
            raise AssertionError("no KeyboardInterrupt outside an import")

        def __del__():  # a frame named as a finalizer's
            return sys._getframe()

        interrupt._interrupt_outside_imports(signal.SIGINT, __del__())  # deferred: no raise
        assert interrupt.signalled()
        signal.setitimer(signal.ITIMER_REAL, 0)  # the retry it armed is not needed here
