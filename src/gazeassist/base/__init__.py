"""The small base every layer may import: shared data types, the camera model, errors."""

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError, DataWarning
from gazeassist.base.types import Fixations, GazeSamples, JoystickLog, KeypointTracks, RobotLog, SampleEvents

__all__ = [
    "CameraModel",
    "DataWarning",
    "Fixations",
    "GazeSamples",
    "GazeassistError",
    "JoystickLog",
    "KeypointTracks",
    "RobotLog",
    "SampleEvents",
]
