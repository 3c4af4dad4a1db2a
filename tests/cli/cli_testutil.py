"""Running ``gazeassist`` in a real subprocess for the CLI tests, and checking its user errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def run_gazeassist(*args: str, cwd: Path | None = None, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """``python -m gazeassist ARGS`` with captured output; a wide console keeps each message on one line."""
    env = dict(os.environ, COLUMNS="400")  # rich wraps long lines at the terminal width
    return subprocess.run([sys.executable, "-m", "gazeassist", *args], capture_output=True, text=True,
                          timeout=timeout_s, env=env, cwd=cwd)


def assert_user_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 2, no traceback, exactly one ``error:`` line holding every needle."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, proc.stderr
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])
