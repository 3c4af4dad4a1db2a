"""Tests that need the shared data fail (not skip) under CI when it is missing; skip otherwise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TEST = '''
import pytest

@pytest.mark.shared_data("no/such/file.csv")
def test_marked():
    pass

def test_fixture(shared_file):
    shared_file("no/such/other.json")
'''


def _run(tmp_path: Path, ci: str | None) -> subprocess.CompletedProcess:
    (tmp_path / "test_needs_data.py").write_text(TEST)
    conftest = Path(__file__).resolve().parent / "conftest.py"
    (tmp_path / "conftest.py").write_text(conftest.read_text())
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["GAZEASSIST_DATA"] = str(tmp_path / "data")
    (tmp_path / "data").mkdir(exist_ok=True)
    if ci is not None:
        env["CI"] = ci
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=", str(tmp_path)],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)


def test_missing_shared_data_skips_on_a_workstation(tmp_path):
    proc = _run(tmp_path, None)
    assert proc.returncode == 0, proc.stdout
    assert "2 skipped" in proc.stdout


def test_missing_shared_data_fails_under_ci(tmp_path):
    proc = _run(tmp_path, "true")
    assert proc.returncode == 1, proc.stdout
    assert "2 failed" in proc.stdout or ("1 failed" in proc.stdout and "1 error" in proc.stdout), proc.stdout
    assert "CI is set" in proc.stdout
