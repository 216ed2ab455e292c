"""The command line's signal rule: a signal is never raised inside an import or a finalizer."""

import gc
import os
import signal
import sys
import time
import weakref

import pytest

from policy.util import interrupt, io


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


def test_the_handler_defers_inside_h5py_whose_callbacks_would_turn_it_into_a_system_error(tmp_path):
    """h5py iterates attributes in C and calls back into Python: a KeyboardInterrupt raised in the callback
    came out as `SystemError: ... returned a result with an exception set` (a traceback, exit 1)."""
    h5py = pytest.importorskip("h5py")
    with h5py.File(tmp_path / "a.h5", "w") as f:
        f.attrs["x"] = 1
    frames = []
    with h5py.File(tmp_path / "a.h5") as f:
        real = h5py._hl.attrs.AttributeManager.__iter__

        def spy(self):
            frames.append(sys._getframe(1))  # the caller: h5py's own view of the attributes
            return real(self)

        h5py._hl.attrs.AttributeManager.__iter__ = spy
        try:
            list(f.attrs.items())
        finally:
            h5py._hl.attrs.AttributeManager.__iter__ = real
    assert frames and interrupt._in_import_or_h5py(frames[0]) and not interrupt._in_import_or_h5py(sys._getframe())
    with interrupt.signals_as_ctrl_c():
        interrupt._interrupt_outside_imports(signal.SIGINT, frames[0])  # deferred: no raise
        assert interrupt.signalled()
        signal.setitimer(signal.ITIMER_REAL, 0)


def _ctrl_c_now():
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.05)  # the handler runs at the next bytecode of this sleep's caller


def test_an_uninterrupted_block_takes_the_signal_after_it():
    reached = []
    with interrupt.signals_as_ctrl_c(), pytest.raises(KeyboardInterrupt):
        with interrupt.uninterrupted():
            _ctrl_c_now()
            reached.append("the block's end")
        time.sleep(2)
        reached.append("past the retry")
    assert reached == ["the block's end"]


def test_a_ctrl_c_block_takes_over_a_pending_retry():
    """A signal deferred by the command line, then read by a `CtrlC`, is not raised a second time
    after the `CtrlC` ends (there the command is cleaning up: its lock, its temp files)."""
    with interrupt.signals_as_ctrl_c():

        def __del__():
            return sys._getframe()

        interrupt._interrupt_outside_imports(signal.SIGINT, __del__())  # deferred, retry armed
        with interrupt.CtrlC() as ctrl_c:
            assert ctrl_c.hit
        try:
            time.sleep(0.1)
        except KeyboardInterrupt:
            pytest.fail("the retry raised a second KeyboardInterrupt after the CtrlC block")


def test_code_deep_in_a_ctrl_c_block_sees_its_signal():
    """A world's reset or an episode's step reads `signalled()`, not the loop's CtrlC (collect's single
    worker among 400 humans spawned on for minutes after a Ctrl-C); the block's signal ends with it."""
    with interrupt.CtrlC() as outer:
        with interrupt.CtrlC():
            assert not interrupt.signalled()
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert interrupt.signalled()
        assert not interrupt.signalled() and not outer.hit  # the inner block took it
    assert not interrupt.signalled()


def test_ctrl_c_while_a_lock_is_taken_leaves_no_lock(tmp_path, monkeypatch):
    real_pwrite = os.pwrite

    def pwrite_then_ctrl_c(*args, **kwargs):  # the signal lands between the lock's creation and its `try`
        _ctrl_c_now()
        return real_pwrite(*args, **kwargs)

    monkeypatch.setattr(io.os, "pwrite", pwrite_then_ctrl_c)
    with interrupt.signals_as_ctrl_c(), pytest.raises(KeyboardInterrupt):
        with io.output_lock(tmp_path / "out.h5"):
            time.sleep(2)
    assert not (tmp_path / "out.h5.lock").exists()
