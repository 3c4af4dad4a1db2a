"""Vendor recordings in one shape: the :class:`Recording` record, format detection, summary, convert.

Every vendor reader (:mod:`~gazeassist.io.pupil_export`, :mod:`~gazeassist.io.pupil_recording`,
:mod:`~gazeassist.io.neon`, :mod:`~gazeassist.io.tobii`, :mod:`~gazeassist.io.harmonic`)
returns a :class:`Recording`: canonical gaze in world-camera pixels plus whatever else the
recording holds (camera, fixations, blinks, joystick and robot logs ...). This module
detects which reader a path needs (:func:`detect_format`), reads it (:func:`read_recording`),
summarises it (:func:`summarize`, behind ``gazeassist info``) and writes canonical files
(:func:`convert`, behind ``gazeassist convert``).

Times stay on the recording's own clock (Pupil time, Neon UTC, Tobii data-stream time);
``Recording.meta`` says which. Shared row-level helpers for the readers live here too:
bad rows are skipped, counted and reported in one :class:`DataWarning` naming the file,
first row and field, never dropped silently.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples, JoystickLog, KeypointTracks, RobotLog


# ---------------------------------------------------------------------------- the record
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


# ---------------------------------------------------------------------------- row helpers for readers
def require_columns(df: pd.DataFrame, columns, path: Path) -> None:
    """Raise :class:`GazeassistError` naming the first missing column and those present."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise GazeassistError(
            f"missing required column(s) {missing}; columns present: {list(df.columns)}", file=path, column=missing[0]
        )


def first_column(df: pd.DataFrame, names, path: Path, what: str) -> str:
    """The first of ``names`` that is a column of ``df``; error naming them all if none is."""
    for name in names:
        if name in df.columns:
            return name
    raise GazeassistError(
        f"no {what} column: expected one of {list(names)}; columns present: {list(df.columns)}", file=path, column=names[0]
    )


def to_float(df: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """A column as float64 and a mask of cells that held text which is not a number.

    Empty cells become NaN and are *not* flagged (vendors write empty cells for missing
    values, e.g. the second eye of a monocular Pupil gaze datum).
    """
    raw = df[column]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
    bad_text = np.isnan(values) & raw.notna().to_numpy()
    if raw.dtype == object:
        bad_text &= raw.astype(str).str.strip().ne("").to_numpy()
    return values, bad_text


class RowFilter:
    """Collects rows to skip, with the reason for the first one, and warns once.

    Readers call :meth:`flag` for each check; :meth:`finish` returns the keep mask and
    issues a single :class:`DataWarning` such as ``"file: skipped 3 of 2054 rows (first:
    row 17, column 'confidence': not a number 'abc')"``. Row numbers are 1-based data rows
    (header excluded), matching :class:`GazeassistError`.
    """

    def __init__(self, n_rows: int, path: Path, row_numbers: np.ndarray | None = None) -> None:
        self.n = int(n_rows)
        self.path = Path(path)
        self.rows = np.arange(1, self.n + 1) if row_numbers is None else np.asarray(row_numbers)
        self.skip = np.zeros(self.n, dtype=bool)
        self.reasons: list[tuple[int, str, str]] = []  # (row index, column, reason)

    def flag(self, mask: np.ndarray, column: str, reason: str) -> None:
        mask = np.asarray(mask, dtype=bool) & ~self.skip
        if mask.any():
            i = int(np.flatnonzero(mask)[0])
            self.reasons.append((i, column, reason))
            self.skip |= mask

    def flag_text(self, df: pd.DataFrame, column: str, bad_text: np.ndarray) -> None:
        if bad_text.any():
            i = int(np.flatnonzero(bad_text & ~self.skip)[0]) if (bad_text & ~self.skip).any() else None
            if i is not None:
                self.flag(bad_text, column, f"not a number {df[column].iloc[i]!r}")

    def finish(self, what: str = "rows") -> np.ndarray:
        """The mask of rows kept; warns with the count and the first skipped row's reason."""
        if self.skip.all() and self.n > 0:
            i, column, reason = min(self.reasons)
            raise GazeassistError(f"no usable {what}: all {self.n} rows skipped ({reason})", file=self.path, row=int(self.rows[i]), column=column)
        if self.skip.any():
            i, column, reason = min(self.reasons)
            warnings.warn(
                f"{self.path}: skipped {int(self.skip.sum())} of {self.n} {what} "
                f"(first: row {int(self.rows[i])}, column '{column}': {reason})",
                DataWarning,
                stacklevel=3,
            )
        return ~self.skip


def sort_dedupe(t: np.ndarray, confidence: np.ndarray, path: Path, what: str = "gaze samples") -> np.ndarray:
    """Index that sorts by time and resolves duplicate timestamps (keeping the most confident).

    Vendor streams occasionally hold two data for one instant (e.g. a monocular and a
    binocular Pupil gaze datum); canonical gaze needs strictly increasing times. Every
    dropped duplicate and any reordering is counted in a :class:`DataWarning`.
    """
    t = np.asarray(t, dtype=np.float64)
    n = len(t)
    unsorted = int(np.sum(np.diff(t) < 0)) if n > 1 else 0
    # Sort by time, and among equal times by descending confidence so the first is kept.
    order = np.lexsort((-np.nan_to_num(confidence, nan=-1.0), t))
    ts = t[order]
    keep = np.ones(n, dtype=bool)
    if n > 1:
        keep[1:] = ts[1:] != ts[:-1]
    n_dup = int((~keep).sum())
    if unsorted:
        warnings.warn(f"{path}: {unsorted} {what} were out of time order; sorted by timestamp", DataWarning, stacklevel=3)
    if n_dup:
        warnings.warn(
            f"{path}: {n_dup} {what} repeat an earlier timestamp; kept the most confident one of each",
            DataWarning,
            stacklevel=3,
        )
    return order[keep]


def norm_to_pixels(norm_x: np.ndarray, norm_y: np.ndarray, width: int, height: int, *, origin: str) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates to pixels (origin top-left, y down).

    ``origin="bottom-left"`` is Pupil's ``norm_pos`` (pixels = (x W, (1 - y) H));
    ``origin="top-left"`` is Tobii's ``gp``/``gaze2d`` (pixels = (x W, y H)).
    """
    x = np.asarray(norm_x, dtype=np.float64) * width
    if origin == "bottom-left":
        y = (1.0 - np.asarray(norm_y, dtype=np.float64)) * height
    elif origin == "top-left":
        y = np.asarray(norm_y, dtype=np.float64) * height
    else:
        raise ValueError(f"origin must be 'bottom-left' or 'top-left', got {origin!r}")
    return x, y


def find_data_root(env: str = "GAZEASSIST_DATA") -> Path | None:
    """The shared data folder: ``$GAZEASSIST_DATA`` or ``../shared/data`` beside the repository."""
    import os

    if os.environ.get(env):
        p = Path(os.environ[env])
        return p if p.is_dir() else None
    repo = Path(__file__).resolve().parents[3]
    p = repo.parent / "shared" / "data"
    return p if p.is_dir() else None
