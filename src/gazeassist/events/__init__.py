"""Event detection: gaze samples -> fixations (I-VT, I-DT, I-BMM), batch and streaming.

Public API (other layers code against exactly this):

- :func:`detect_fixations` ``(gaze, camera, *, method="ibmm", **params) -> DetectionResult``
- :class:`DetectionResult` with ``.fixations`` (:class:`~gazeassist.base.Fixations`; extra
  ``fixation_id, duration_s, n_samples, start_index, end_index``) and ``.events``
  (:class:`~gazeassist.base.SampleEvents`, one row per input row: ``fixation``,
  ``saccade``, ``noise``, and ``pso`` from the velocity detectors unless
  ``pso_velocity_fraction=None``)
- :func:`make_detector` ``(method, **params)``: ``fit(gaze, camera) -> self``,
  ``predict(gaze, camera) -> DetectionResult``, ``save(path)`` / ``load(path)``
- :class:`StreamingDetector` ``(detector, camera, **params)``: ``push(timestamp_s, x_px,
  y_px, confidence, eyes=None) -> Fixations`` (those closed by this sample; ``eyes``
  ``{"eye0": (nx, ny, nz, confidence), ...}`` for the binocular vote), ``flush() -> Fixations``
- :func:`angular_velocity_deg_s` ``(rays, timestamp_s, *, savgol_window=None)``
- :data:`METHODS` = ``("ibmm", "ivt", "idt")``

Parameters are keyword-only, with units in their names; every method takes the shared
post-processing parameters (:class:`~gazeassist.events.postprocess.PostProcessParams`).
Time is in seconds and angles in degrees, so one setting works at 120 Hz and at 500 Hz.
Smooth pursuit and VOR are reported as fixations: they keep one object in view, which is
what gaze labeling needs.
"""

from __future__ import annotations

import warnings

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning
from gazeassist.base.types import GazeSamples
from gazeassist.events import idt as _idt  # noqa: F401  (registers "idt")
from gazeassist.events import ibmm as _ibmm  # noqa: F401  (registers "ibmm")
from gazeassist.events import ivt as _ivt  # noqa: F401  (registers "ivt")
from gazeassist.events.detector import REGISTRY, DetectionResult, Detector, check_gaze, make_detector, sample_events
from gazeassist.events.postprocess import NOISE, PostProcessParams
from gazeassist.events.streaming import StreamingDetector, _empty_fix
from gazeassist.events.velocity import angular_velocity_deg_s

METHODS = ("ibmm", "ivt", "idt")
assert set(METHODS) == set(REGISTRY)


def detect_fixations(gaze: GazeSamples, camera: CameraModel, *, method: str = "ibmm", **params) -> DetectionResult:
    """Find fixations in a gaze recording (fit the detector on it, then predict).

    Parameters
    ----------
    gaze : GazeSamples
        World-camera gaze; NaN position = lost sample.
    camera : CameraModel
        The camera the pixels belong to (rays come from ``camera.pixels_to_rays``).
    method : {"ibmm", "ivt", "idt"}
        Detector; see :func:`make_detector` and each detector's parameters.
    **params
        Keyword parameters of the detector (``velocity_threshold_deg_s``,
        ``dispersion_threshold_deg``, ``min_duration_s``, ``max_duration_s``,
        ``max_gap_s``, ``min_confidence`` ...).

    Returns
    -------
    DetectionResult
        If no sample is usable, no fixations, every sample noise, and a DataWarning.
    """
    det = make_detector(method, **params)
    check_gaze(gaze)
    usable = ~gaze.lost & (gaze.confidence >= det.post.min_confidence)
    if not usable.any():
        warnings.warn(
            f"all {len(gaze)} gaze samples are lost or below min_confidence={det.post.min_confidence}: no fixations",
            DataWarning,
            stacklevel=2,
        )
        events = sample_events(gaze.timestamp_s, np.full(len(gaze), NOISE, dtype=np.int8))
        return DetectionResult(_empty_fix(), events)
    return det.fit_predict(gaze, camera, checked=True)


def load_detector(path) -> Detector:
    """A detector saved with ``Detector.save`` (any method)."""
    import json
    from pathlib import Path

    from gazeassist.base.errors import GazeassistError

    try:
        method = json.loads(Path(path).read_text()).get("method")
    except FileNotFoundError:
        raise GazeassistError("file not found", file=path) from None
    except (ValueError, AttributeError) as exc:
        raise GazeassistError(f"not a detector file: {exc}", file=path) from None
    return make_detector(str(method)).load(path)


__all__ = [
    "METHODS",
    "DetectionResult",
    "Detector",
    "PostProcessParams",
    "StreamingDetector",
    "angular_velocity_deg_s",
    "detect_fixations",
    "load_detector",
    "make_detector",
]
