"""The small base every layer may import: shared data types, the camera model, errors.

The names are loaded on first use (PEP 562 ``__getattr__``): importing
``gazeassist.base.errors`` (as the CLI does for ``--help``) then does not pull in numpy
and the camera model, and ``from gazeassist.base import CameraModel`` works as before.
"""

from __future__ import annotations

import importlib

#: Public name -> the submodule that defines it.
_WHERE = {
    "CameraModel": "camera",
    "DataWarning": "errors",
    "GazeassistError": "errors",
    "Fixations": "types",
    "GazeSamples": "types",
    "JoystickLog": "types",
    "KeypointTracks": "types",
    "RobotLog": "types",
    "SampleEvents": "types",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'gazeassist.base' has no attribute '{name}'")
    value = getattr(importlib.import_module(f"gazeassist.base.{mod}"), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
