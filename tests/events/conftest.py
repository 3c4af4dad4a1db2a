"""Shared fixtures for the events tests: a camera and synthetic gaze with known truth."""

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
