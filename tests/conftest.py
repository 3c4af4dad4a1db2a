"""Shared fixtures: where the real (read-only, not vendored) data lives."""

from __future__ import annotations

from pathlib import Path

import pytest

from gazeassist.io.lund import shared_data_dir


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared data folder (``$GAZEASSIST_DATA`` or ``../shared/data``); skips if absent."""
    path = shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"shared data folder {path} not present")
    return path


@pytest.fixture(scope="session")
def lund_dir(shared_data: Path) -> Path:
    """The Lund 2013 folder; skips if absent."""
    path = shared_data / "lund2013"
    if not path.is_dir():
        pytest.skip(f"Lund 2013 data {path} not present")
    return path
