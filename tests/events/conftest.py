"""Shared fixtures for the events tests: a camera and synthetic gaze with known truth."""

import numpy as np
import pytest

from gazeassist.base import CameraModel
from gazeassist.events.synthetic import synthetic_gaze


@pytest.fixture(scope="session")
def camera():
    return CameraModel.pinhole(1280, 720, 900.0)


@pytest.fixture(scope="session")
def gaze120(camera):
    return synthetic_gaze(60.0, 120.0, camera, seed=3, blink_rate_hz=0.15)


@pytest.fixture(scope="session")
def gaze500(camera):
    return synthetic_gaze(30.0, 500.0, camera, seed=4, noise_deg=0.03, blink_rate_hz=0.15)


def boundary_errors(fix, truth) -> np.ndarray:
    """Per true fixation: max |start/end error| (s) of the best-overlapping detection (NaN: missed)."""
    errs = []
    for s, e in zip(truth.fixation_start_s, truth.fixation_end_s):
        ov = np.minimum(fix.end_s, e) - np.maximum(fix.start_s, s)
        if len(fix) == 0 or ov.max() <= 0:
            errs.append(np.nan)
            continue
        j = int(np.argmax(ov))
        errs.append(max(abs(fix.start_s[j] - s), abs(fix.end_s[j] - e)))
    return np.array(errs)


def intervals(fix):
    return list(zip(fix.extra["start_index"].tolist(), fix.extra["end_index"].tolist()))
