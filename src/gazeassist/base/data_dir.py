"""Where the shared, read-only data (Lund 2013, Pupil files, the AprilTag sheet) lives.

Not vendored: the data sits beside the checkout (``../shared/data``) or wherever
``$GAZEASSIST_DATA`` points. Looked up at call time, not import time, so a test or a
user can set the variable after import.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that names the shared data folder.
DATA_ENV = "GAZEASSIST_DATA"


def _source_tree_candidate() -> Path | None:
    """``../shared/data`` beside the source checkout this package runs from, if it is one.

    ``src/gazeassist/base/data_dir.py`` -> repository root three levels up; only a
    checkout (a pyproject.toml there) counts: in an installed package that root is inside
    site-packages and must not be guessed at.
    """
    root = Path(__file__).resolve().parents[3]
    return (root / ".." / "shared" / "data").resolve() if (root / "pyproject.toml").is_file() else None


def shared_data_dir() -> Path:
    """The shared data folder (may not exist).

    In order: ``$GAZEASSIST_DATA`` if set; else the working directory's
    ``../shared/data`` if it exists (run from a checkout beside ``shared/``, installed or
    not); else ``../shared/data`` beside the source tree when running from a checkout;
    else the working directory's ``../shared/data`` (absent: callers say where they looked).
    """
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser()
    cwd_candidate = (Path.cwd() / ".." / "shared" / "data").resolve()
    if cwd_candidate.is_dir():
        return cwd_candidate
    src = _source_tree_candidate()
    if src is not None and src.is_dir():
        return src
    return cwd_candidate
