"""The CLI's error path, in a real subprocess: bad input -> exit 2, a one-message error, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["COLUMNS"] = "400"  # rich wraps long lines at the terminal width; keep one message on one line
    return subprocess.run([sys.executable, "-m", "gazeassist", *args], capture_output=True, text=True, timeout=120, env=env, cwd=cwd)


def assert_user_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, proc.stderr
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])


def test_bench_lund_missing_folder(tmp_path):
    missing = tmp_path / "nonexistent"
    assert_user_error(run("bench", "lund", str(missing)), str(missing), "not found")


def test_bench_lund_folder_without_files(tmp_path):
    assert_user_error(run("bench", "lund", str(tmp_path)), str(tmp_path), "no Lund 2013 files")


def test_bench_lund_bad_file_names_row_and_column(tmp_path):
    from scipy.io import savemat

    pos = np.column_stack([np.zeros(4), np.ones(4), np.ones(4), np.full(4, 5.0), np.full(4, 6.0), [1, 1, 7, 1]])
    et = {"pos": pos, "screenDim": [0.38, 0.30], "screenRes": [1024, 768], "viewDist": 0.67, "sampFreq": 500}
    path = tmp_path / "AB12_img_x_labelled_MN.mat"
    savemat(path, {"ETdata": et})
    assert_user_error(run("bench", "lund", str(tmp_path)), str(path), "row 3", "label code 7")


def test_bench_lund_unknown_method(tmp_path):
    from scipy.io import savemat

    pos = np.column_stack([np.zeros(40), np.ones(40), np.ones(40), np.linspace(5, 9, 40), np.full(40, 6.0), np.ones(40)])
    et = {"pos": pos, "screenDim": [0.38, 0.30], "screenRes": [1024, 768], "viewDist": 0.67, "sampFreq": 500}
    for coder in ("MN", "RA"):
        savemat(tmp_path / f"AB12_img_x_labelled_{coder}.mat", {"ETdata": et})
    assert_user_error(run("bench", "lund", str(tmp_path), "--method", "nope"), "unknown detector 'nope'", "--method")


def _has_command(name: str) -> bool:
    from gazeassist.cli import app

    return any((c.name or (c.callback.__name__ if c.callback else "")) == name for c in app.registered_commands)


@pytest.mark.skipif(not _has_command("detect"), reason="`gazeassist detect` not there yet")
def test_detect_bad_gaze_file(tmp_path):
    gaze = tmp_path / "gaze.csv"
    gaze.write_text("timestamp_s,x_px,y_px,confidence\n0.0,1,2,1\n0.2,1,2,1\n0.1,1,2,1\n")
    cam = tmp_path / "camera.json"
    cam.write_text('{"width": 1280, "height": 720, "K": [[800, 0, 640], [0, 800, 360], [0, 0, 1]], "dist": [], "model": "radial"}')
    proc = run("detect", str(gaze), "--camera", str(cam), "-o", str(tmp_path / "fix.csv"))
    assert_user_error(proc, str(gaze), "row 3", "timestamp_s")
    assert not (tmp_path / "fix.csv").exists()
