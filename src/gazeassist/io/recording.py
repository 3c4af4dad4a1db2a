"""The :class:`Recording` record: one vendor recording in canonical types.

Every vendor reader (:mod:`~gazeassist.io.pupil_export`, :mod:`~gazeassist.io.pupil_recording`,
:mod:`~gazeassist.io.neon`, :mod:`~gazeassist.io.tobii`, :mod:`~gazeassist.io.harmonic`)
returns one; the format registry (:mod:`~gazeassist.io.formats`) dispatches to the readers,
summarises and converts. This module imports neither, so readers and registry do not
import each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gazeassist.base.camera import CameraModel
from gazeassist.base.types import Fixations, GazeSamples, JoystickLog, KeypointTracks, RobotLog


@dataclass(frozen=True)
class Recording:
    """One recording read from a vendor format, in canonical types.

    Attributes
    ----------
    source: the file or folder read.
    format: the format name (a key of :data:`READERS`).
    gaze: gaze in world-camera pixels, or ``None`` when the recording has none.
    camera: the world-camera model the pixels refer to, or ``None``.
    camera_source: where ``camera`` came from (a file path, ``"given"``, or the name of a
        documented default); empty when there is no camera.
    fixations: fixations the vendor software detected, or ``None``.
    blinks: table ``start_s, end_s, duration_s`` (+ vendor columns), or ``None``.
    pupil: per-eye pupil table (``timestamp_s, eye_id`` + vendor columns), or ``None``.
    world_timestamps_s: (k,) world-video frame times, seconds, or ``None``.
    joystick, robot: canonical joystick and robot logs (HARMONIC), or ``None``.
    keypoints: scene keypoints in world-camera pixels, or ``None``.
    tables: further named tables (e.g. ``goal_probabilities``, ``world_camera_pose``).
    meta: recording facts (clock, start time, vendor software version, ...).
    """

    source: Path
    format: str
    gaze: GazeSamples | None = None
    camera: CameraModel | None = None
    camera_source: str = ""
    fixations: Fixations | None = None
    blinks: pd.DataFrame | None = None
    pupil: pd.DataFrame | None = None
    world_timestamps_s: np.ndarray | None = None
    joystick: JoystickLog | None = None
    robot: RobotLog | None = None
    keypoints: KeypointTracks | None = None
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
