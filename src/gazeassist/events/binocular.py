"""Gaze streams of one recording (world gaze and, when present, each eye) and vote fusion.

Per-eye column convention (extra columns of the gaze file, all optional; eye ``e`` is 0 or 1)
-------------------------------------------------------------------------------------------
``gaze_normal{e}_x, gaze_normal{e}_y, gaze_normal{e}_z``
    Eye ``e``'s gaze direction in the world-camera frame (x right, y down, z forward); not
    necessarily unit. These are the column names of Pupil Player's ``gaze_positions.csv``.
``eye{e}_x_px, eye{e}_y_px``
    Eye ``e``'s own gaze point in world-camera pixels (used when the normals are absent).
``eye{e}_confidence``
    Confidence of eye ``e``'s data in [0, 1]; without it the row's ``confidence`` is used.

Every stream is classified on the world gaze rows, sample by sample, with the same
detector. The labels are then fused by vote onto the world gaze timestamps (as ibmmpy
does): among the streams that have a fixation or saccade label for a row, the majority
wins; a tie goes to the world stream. A row whose world gaze is unusable is noise (its
position is needed for the fixation mean). One eye's glitch is thus outvoted by the other
eye and the world stream, and does not break a fixation. :func:`fuse_vote` is the same
rule for one row (the streaming detector's binocular mode); a test checks they agree.
"""

from __future__ import annotations

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import GazeSamples
from gazeassist.events.head import compensate_rays
from gazeassist.events.postprocess import FIX, NOISE, SAC

WORLD = "world"
EYES = ("eye0", "eye1")


def _column(gaze: GazeSamples, name: str) -> np.ndarray:
    try:
        return np.asarray(gaze.extra[name], dtype=np.float64)
    except (TypeError, ValueError):
        raise GazeassistError("per-eye column must be numeric", column=name) from None


def _valid(rays: np.ndarray, conf: np.ndarray, min_confidence: float) -> np.ndarray:
    # A non-finite component makes the row sum non-finite: one pass instead of an axis reduce.
    with np.errstate(invalid="ignore"):
        return np.isfinite(rays[:, 0] + rays[:, 1] + rays[:, 2]) & (conf >= min_confidence)


def pixels_to_rays(camera: CameraModel, x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
    """(n, 3) rays of two pixel columns: :meth:`CameraModel.pixel_columns_to_rays`."""
    return camera.pixel_columns_to_rays(x_px, y_px)


def world_stream(gaze: GazeSamples, camera: CameraModel, min_confidence: float, head: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rays (n, 3), valid (n,)) of the world gaze: valid = has a position and confidence.

    ``head``: (n, 4) head quaternions (:mod:`gazeassist.events.head`); the rays are then
    rotated into the scene-fixed frame (head-motion compensation).
    """
    rays = pixels_to_rays(camera, gaze.x_px, gaze.y_px)
    if head is not None:
        rays = compensate_rays(rays, head, stacklevel=5)
    return rays, _valid(rays, gaze.confidence, min_confidence)


def eye_streams(gaze: GazeSamples, camera: CameraModel, min_confidence: float, head: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per-eye (rays, valid) found by the column convention above; empty if monocular.

    ``head`` as in :func:`world_stream` (the world stream's warning covers the eyes too).
    """
    out = {}
    for e, name in enumerate(EYES):
        normal = [f"gaze_normal{e}_{c}" for c in "xyz"]
        pixels = [f"eye{e}_x_px", f"eye{e}_y_px"]
        if all(c in gaze.extra for c in normal):
            v = np.column_stack([_column(gaze, c) for c in normal])
            with np.errstate(invalid="ignore", divide="ignore"):
                rays = v / np.linalg.norm(v, axis=1, keepdims=True)
        elif all(c in gaze.extra for c in pixels):
            rays = pixels_to_rays(camera, _column(gaze, pixels[0]), _column(gaze, pixels[1]))
        else:
            continue
        if head is not None:
            rays = compensate_rays(rays, head, warn=False)
        conf_col = f"eye{e}_confidence"
        conf = _column(gaze, conf_col) if conf_col in gaze.extra else gaze.confidence
        out[name] = (rays, _valid(rays, conf, min_confidence))
    return out


def fuse_vote(world: int, others: list[int]) -> int:
    """The vote of :func:`fuse_votes` for one row (streaming; same rule, plain ints)."""
    if world == NOISE or not others:
        return world
    n_fix = (world == FIX) + sum(1 for a in others if a == FIX)
    n_sac = (world == SAC) + sum(1 for a in others if a == SAC)
    return FIX if n_fix > n_sac else SAC if n_sac > n_fix else world


def fuse_votes(world: np.ndarray, others: list[np.ndarray]) -> np.ndarray:
    """Fuse per-stream labels by majority onto the world rows (ties: the world label).

    Parameters
    ----------
    world : (n,) int labels of the world stream (``FIX``, ``SAC``, ``NOISE``).
    others : per-eye label arrays of the same length.

    Returns
    -------
    (n,) int8 fused labels; ``NOISE`` wherever the world label is noise.
    """
    if not others:
        return np.asarray(world, dtype=np.int8)
    allv = [world] + list(others)
    n_fix = sum((a == FIX).astype(np.int8) for a in allv)
    n_sac = sum((a == SAC).astype(np.int8) for a in allv)
    out = np.where(n_fix > n_sac, FIX, np.where(n_sac > n_fix, SAC, world)).astype(np.int8)
    out[world == NOISE] = NOISE
    return out
