"""Fuse runs of adjacent fixations with the same label into glances."""

from __future__ import annotations

import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations


def fuse_glances(labeled: Fixations) -> Fixations:
    """One row per run of consecutive fixations sharing a label.

    Parameters
    ----------
    labeled: fixations with ``extra["label"]`` (and optionally ``p_<name>`` columns).

    Returns
    -------
    Fixations: ``start_s`` of the first and ``end_s`` of the last fixation in the run;
    ``x_px, y_px`` and every ``p_<name>`` the duration-weighted mean over the run (plain
    mean when all durations are zero); extras ``label``, ``n_fixations``, ``duration_s``
    (end − start, seconds, including the saccades inside the glance) and
    ``first_fixation`` (0-based row of the run's first fixation). Other extra columns are
    per-fixation and are not carried over.
    """
    if "label" not in labeled.extra:
        raise GazeassistError("fusing glances needs labeled fixations (a 'label' column)", column="label")
    labels = np.asarray(labeled.extra["label"]).astype(str)
    m = len(labeled)
    if m == 0:
        return Fixations(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), {"label": np.zeros(0, dtype=str), "n_fixations": np.zeros(0, int), "duration_s": np.zeros(0), "first_fixation": np.zeros(0, int)})
    starts = np.flatnonzero(np.concatenate([[True], labels[1:] != labels[:-1]]))
    ends = np.concatenate([starts[1:], [m]])
    w = labeled.duration_s
    w = np.where(w > 0, w, 0.0)

    def wmean(values: np.ndarray) -> np.ndarray:
        vs = np.add.reduceat(values * w, starts)
        ws = np.add.reduceat(w, starts)
        plain = np.add.reduceat(values, starts) / (ends - starts)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(ws > 0, vs / np.where(ws > 0, ws, 1.0), plain)

    start_s = labeled.start_s[starts]
    end_s = labeled.end_s[ends - 1]
    extra = {
        "label": labels[starts],
        "n_fixations": (ends - starts).astype(np.int64),
        "duration_s": end_s - start_s,
        "first_fixation": starts.astype(np.int64),
    }
    for key, col in labeled.extra.items():
        if key.startswith("p_"):
            extra[key] = wmean(np.asarray(col, dtype=np.float64))
    return Fixations(start_s, end_s, wmean(labeled.x_px), wmean(labeled.y_px), extra)
