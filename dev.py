#!/usr/bin/env python3
"""Set up the project's virtual environment and run the main job or the tests.

    python3 dev.py demo [ARGS...]   # gazeassist demo on the embedded simulated default
    python3 dev.py test [ARGS...]   # the test suite (pytest); ARGS go to pytest
    python3 dev.py run ARGS...      # any gazeassist command inside the environment

Needs only Python 3 (>= 3.10) on the machine. The environment lives in ``.venv``;
it is (re)installed whenever ``pyproject.toml`` changes.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".gazeassist-install-stamp"


def _venv_python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _ensure_env() -> Path:
    """Create .venv and install the project (editable, with test extras) if stale."""
    if sys.version_info < (3, 10):
        sys.exit(f"gazeassist needs Python >= 3.10, this is {sys.version.split()[0]}")
    if not _venv_python().exists():
        print("creating virtual environment in .venv", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    want = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if not STAMP.exists() or STAMP.read_text().strip() != want:
        py = str(_venv_python())
        print("installing gazeassist and its dependencies into .venv", flush=True)
        subprocess.run([py, "-m", "pip", "install", "-q", "--upgrade", "pip"], check=True)
        subprocess.run([py, "-m", "pip", "install", "-q", "-e", f"{ROOT}[test]"], check=True)
        STAMP.write_text(want)
    return _venv_python()


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in {"demo", "test", "run"}:
        print(__doc__)
        return 2
    py = str(_ensure_env())
    cmd, rest = argv[0], argv[1:]
    if cmd == "test":
        return subprocess.call([py, "-m", "pytest", *rest], cwd=ROOT)
    if cmd == "demo":
        return subprocess.call([py, "-m", "gazeassist", "demo", *rest], cwd=ROOT)
    return subprocess.call([py, "-m", "gazeassist", *rest], cwd=ROOT)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
