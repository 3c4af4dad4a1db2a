"""The detector's calibration thread in a forked child (os.fork: multiprocessing's "fork"
start method, mutation testers, pytest-forked): the child inherits the shared pool object but
not its thread, so a fit submitted there must still run (found by mutation testing: every
forked test run of a gaze loop waited for a calibration that never came)."""

from __future__ import annotations

import os

import pytest

from gazeassist.loop import gaze_pipeline as gp


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs POSIX os.fork")
def test_a_forked_child_runs_its_calibration_fits():
    # the parent's shared thread exists and has run a fit
    assert gp._calibration_thread().submit(int, "3").result(timeout=60) == 3
    pid = os.fork()
    if pid == 0:  # the child: exit 0 only if its fit ran
        code = 1
        try:
            # the timeout only bounds the broken case (a fit queued to a thread that does not exist)
            code = 0 if gp._calibration_thread().submit(int, "7").result(timeout=60) == 7 else 1
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, "the forked child's calibration fit never ran"
    # the parent's pool is untouched by the child's
    assert gp._calibration_thread().submit(int, "5").result(timeout=60) == 5
