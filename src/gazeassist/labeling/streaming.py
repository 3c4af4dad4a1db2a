"""Streaming Viterbi: label each fixation as it closes.

:class:`StreamingLabeler` keeps the Viterbi min-sum state and the log forward (filtering)
distribution and advances both by one fixation per :meth:`StreamingLabeler.push_fixation`,
with the same step functions and features as the batch labelers. Guarantees (tested):

- the label returned at fixation t is the last label of the batch Viterbi path over
  fixations 0..t (the end state of the best path so far);
- the probabilities are the filtered marginals p(l_t | fixations 0..t), the last row of the
  batch forward-backward over 0..t;
- :meth:`StreamingLabeler.best_path` equals the batch Viterbi labels of all fixations
  pushed so far;
- with ``lag > 0``, each result also carries the fixed-lag decision for fixation t − lag.

Input record
------------
One :class:`FixationRecord` per closed fixation: its times, the gaze samples inside it
(pixels, lost samples as NaN rows) and the keypoints seen during it, either

- as an ``(f, n, 2)`` array: the f world frames inside the fixation x the labeler's n
  keypoints in its ``keypoint_names`` order, pixels, NaN where a keypoint was not visible
  in a frame (what a live scene tracker produces; the fast path), or
- as a mapping ``name -> (f_i, 2)`` of the frames in which that keypoint was visible
  (a missing name or an empty array = not visible).

:func:`records_from_recording` cuts recorded data into array-form records with the batch
selection rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterator, Mapping

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import NONE_LABEL, Fixations, GazeSamples, KeypointTracks
from gazeassist.labeling.decoding import costs, forward_step, initial_alpha, transfer_matrices, viterbi_step
from gazeassist.labeling.features import position_distance, velocity_distance
from gazeassist.labeling.fixation_rays import _gaze_index_shortcut, keypoint_groups
from gazeassist.labeling.labelers import DEFAULT_GAMMA, DEFAULT_TEMPERATURE, _check_gamma, _check_optional_seconds, _check_positive


@dataclass(frozen=True)
class FixationRecord:
    """One closed fixation with the data seen during it.

    Attributes
    ----------
    start_s, end_s: fixation interval, seconds.
    gaze_xy_px: (k, 2) gaze samples inside the fixation, pixels (NaN rows = lost).
    keypoint_xy_px: (f, n, 2) array, frames x keypoints (labeler order) x pixels, NaN
        where not visible; or a mapping name -> (f_i, 2) pixel positions of that keypoint
        in the frames inside the fixation (missing name or empty array: not visible).
    x_px, y_px: the fixation's own mean gaze, pixels, used when ``gaze_xy_px`` has no
        valid sample (NaN: none).
    """

    start_s: float
    end_s: float
    gaze_xy_px: np.ndarray
    keypoint_xy_px: Mapping[str, np.ndarray] | np.ndarray = field(default_factory=dict)
    x_px: float = float("nan")
    y_px: float = float("nan")


@dataclass(frozen=True)
class StreamingResult:
    """What :meth:`StreamingLabeler.push_fixation` returns.

    Attributes
    ----------
    index: 0-based number of the fixation just pushed.
    label: its label (keypoint name or ``"none"``): end state of the best path so far.
    probabilities: (n,) filtered marginals over the keypoint names (zeros for ``none``).
    settled_index, settled_label: with ``lag > 0``, the fixed-lag decision for fixation
        ``index − lag`` (None until that many fixations have been seen).
    """

    index: int
    label: str
    probabilities: np.ndarray
    settled_index: int | None = None
    settled_label: str | None = None


class StreamingLabeler:
    """Fixation-by-fixation Viterbi labeler (filtering + optional fixed lag).

    Parameters
    ----------
    camera: the world camera.
    keypoint_names: the candidate keypoints, in probability column order.
    gamma: position weight in [0, 1]; default as the batch labelers.
    temperature: softmax temperature, cost units.
    none_threshold: angle in degrees beyond which a fixation far from every keypoint is
        ``none``; default off.
    max_gap_s: a gap longer than this between fixations restarts the chain; default never.
    lag: fixed-lag decisions for fixation t − lag (0: off).
    """

    def __init__(
        self,
        camera: CameraModel,
        keypoint_names,
        *,
        gamma: float | None = None,
        temperature: float | None = None,
        none_threshold: float | None = None,
        max_gap_s: float | None = None,
        lag: int = 0,
    ) -> None:
        self.camera = camera
        self.keypoint_names = tuple(str(n) for n in keypoint_names)
        if not self.keypoint_names:
            raise GazeassistError("StreamingLabeler needs at least one keypoint name", column="name")
        if len(set(self.keypoint_names)) != len(self.keypoint_names):
            raise GazeassistError(f"keypoint names repeat: {list(self.keypoint_names)}", column="name")
        self.gamma = DEFAULT_GAMMA if gamma is None else _check_gamma(gamma)
        self.temperature = DEFAULT_TEMPERATURE if temperature is None else _check_positive(temperature, "temperature")
        self.none_threshold = None if none_threshold is None else _check_positive(none_threshold, "none_threshold")
        self._none_limit = None if self.none_threshold is None else 1.0 - np.cos(np.deg2rad(self.none_threshold))
        self.max_gap_s = _check_optional_seconds(max_gap_s, "max_gap_s")
        if int(lag) != lag or lag < 0:
            raise GazeassistError(f"lag must be a non-negative number of fixations, got {lag!r}", column="lag")
        self.lag = int(lag)
        self._index = {n: i for i, n in enumerate(self.keypoint_names)}
        self._zero = np.zeros((len(self.keypoint_names),) * 2)
        self.reset()

    def reset(self) -> None:
        """Forget all fixations (a new recording)."""
        self._delta = None
        self._alpha = None
        self._prev = None  # (end_s, gaze_ray, keypoint_rays, none)
        self._back: list[np.ndarray] = []
        self._none: list[bool] = []

    # ------------------------------------------------------------------ rays of one record
    def _rays(self, record: FixationRecord) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.keypoint_names)
        gaze = np.asarray(record.gaze_xy_px, dtype=np.float64)
        if gaze.ndim != 2:
            gaze = gaze.reshape(-1, 2)
        kxy = record.keypoint_xy_px
        dense = isinstance(kxy, np.ndarray)
        chunks, owners, counts = [gaze], [], []
        if dense:
            if kxy.ndim != 3 or kxy.shape[1:] != (n, 2):
                raise GazeassistError(
                    f"keypoint_xy_px array must be (frames, {n}, 2) in the order {list(self.keypoint_names)}, got shape {kxy.shape}",
                    column="keypoint_xy_px",
                )
            chunks.append(np.asarray(kxy, dtype=np.float64).reshape(-1, 2))
        else:
            for name, xy in kxy.items():
                k = self._index.get(name)
                if k is None:
                    raise GazeassistError(f"keypoint '{name}' is not one of this labeler's names {list(self.keypoint_names)}", column="name")
                xy = np.asarray(xy, dtype=np.float64)
                if xy.ndim != 2:
                    xy = xy.reshape(-1, 2)
                if len(xy):
                    chunks.append(xy)
                    owners.append(k)
                    counts.append(len(xy))
        # One camera call for the gaze and all keypoints of the fixation.
        rays = self.camera.pixels_to_rays(np.concatenate(chunks)) if sum(map(len, chunks)) else np.zeros((0, 3))
        k_gaze = len(gaze)
        g = np.full(3, np.nan)
        if k_gaze:
            r = rays[:k_gaze]
            sg = np.where(r == r, r, 0.0).sum(axis=0)  # lost samples are NaN rays
            norm = math.sqrt(sg @ sg)
            if norm > 0:
                g = sg / norm
        if not np.isfinite(g[0]) and np.isfinite(record.x_px) and np.isfinite(record.y_px):
            g = self.camera.pixels_to_rays(np.array([record.x_px, record.y_px]))
        if dense:
            # NaN pixels give NaN rays; keypoints never seen sum to 0 and divide to NaN.
            r = rays[k_gaze:].reshape(-1, n, 3)
            sums = np.where(r == r, r, 0.0).sum(axis=0)
            with np.errstate(invalid="ignore"):
                kp = sums / np.sqrt(np.einsum("ij,ij->i", sums, sums))[:, None]
        else:
            kp = np.full((n, 3), np.nan)
        if not dense and owners:
            starts = np.concatenate([[k_gaze], k_gaze + np.cumsum(counts)[:-1]])
            # A NaN row is a frame without that keypoint (as in the dense form and batch).
            sums = np.add.reduceat(np.where(rays == rays, rays, 0.0), starts, axis=0)
            with np.errstate(invalid="ignore"):
                kp[owners] = sums / np.sqrt(np.einsum("ij,ij->i", sums, sums))[:, None]
        return g, kp

    # ------------------------------------------------------------------ one step
    def push_fixation(self, record: FixationRecord) -> StreamingResult:
        """Add one closed fixation; return its label and filtered probabilities."""
        g, kp = self._rays(record)
        position = np.nan_to_num(position_distance(g[None, :], kp), nan=np.inf)
        none = not np.isfinite(g[0]) or not np.isfinite(position.min())
        if not none and self._none_limit is not None:
            none = bool(np.min(position) > self._none_limit)
        prev = self._prev
        linked = prev is not None and not none and not prev[3]
        if linked and self.max_gap_s is not None:
            linked = (record.start_s - prev[0]) <= self.max_gap_s
        if linked:
            v = velocity_distance(prev[1], g, prev[2], kp)
            velocity = np.where(np.isfinite(v), v, 0.0)[None]
        else:
            velocity = self._zero[None]
        unary, pairwise = costs(position[None], velocity, np.array([linked]), self.gamma)
        unary, pairwise = unary[0], pairwise[0]
        if none:
            unary = np.zeros_like(unary)
        transfer = transfer_matrices(unary[None], pairwise[None], np.array([linked]), self.temperature)[0]
        if self._delta is None:
            self._delta = unary.copy()
            self._alpha = forward_step(initial_alpha(len(unary)), transfer)
            back = np.zeros(len(unary), dtype=np.int64)
        elif linked:
            self._delta, back = viterbi_step(self._delta, unary, pairwise)
            self._alpha = forward_step(self._alpha, transfer)
        else:
            best = int(np.argmin(self._delta))
            self._delta, _ = viterbi_step(self._delta, unary, self._zero)
            back = np.full(len(unary), best, dtype=np.int64)
            self._alpha = forward_step(self._alpha, transfer)
        self._back.append(back)
        self._none.append(none)
        self._prev = (record.end_s, g, kp, none)
        t = len(self._back) - 1
        if none:
            label, proba = NONE_LABEL, np.zeros(len(unary))
        else:
            label = self.keypoint_names[int(np.argmin(self._delta))]
            proba = self._alpha.copy()
        settled_index = settled_label = None
        if self.lag > 0 and t >= self.lag:
            s = int(np.argmin(self._delta))
            for k in range(t, t - self.lag, -1):
                s = int(self._back[k][s])
            settled_index = t - self.lag
            settled_label = NONE_LABEL if self._none[settled_index] else self.keypoint_names[s]
        return StreamingResult(t, label, proba, settled_index, settled_label)

    def best_path(self) -> np.ndarray:
        """(t,) str: the Viterbi labels of every fixation pushed so far (equals batch)."""
        m = len(self._back)
        if m == 0:
            return np.zeros(0, dtype=str)
        path = np.zeros(m, dtype=np.int64)
        path[-1] = int(np.argmin(self._delta))
        for t in range(m - 1, 0, -1):
            path[t - 1] = self._back[t][path[t]]
        names = np.asarray(self.keypoint_names + (NONE_LABEL,), dtype=object)
        out = names[path].astype(object)
        out[np.asarray(self._none)] = NONE_LABEL
        return out.astype(str)


def records_from_recording(
    fixations: Fixations,
    gaze: GazeSamples,
    keypoints: KeypointTracks,
    keypoint_names=None,
    *,
    frame_tolerance_s: float | None = None,
) -> Iterator[FixationRecord]:
    """Cut a recording into :class:`FixationRecord` s with the batch selection rules.

    Gaze samples with ``start_s <= t <= end_s`` (or rows ``start_index:end_index``),
    keypoint frames in the same interval, else the nearest frame within
    ``frame_tolerance_s`` of the midpoint (default: the median frame interval).
    """
    present, tracks = keypoint_groups(keypoints)
    # Rows without a position are frames in which that keypoint is not visible (as in batch).
    placed = {name: np.isfinite(xy).all(axis=1) for name, (_, xy) in tracks.items()}
    tracks = {name: (t[placed[name]], xy[placed[name]]) for name, (t, xy) in tracks.items()}
    names = present if keypoint_names is None else [str(n) for n in keypoint_names]
    if frame_tolerance_s is None:
        ut = np.unique(keypoints.timestamp_s)
        frame_tolerance_s = float(np.median(np.diff(ut))) if len(ut) > 1 else 0.0
    shortcut = _gaze_index_shortcut(fixations, gaze)
    gxy = gaze.xy_px
    for i in range(len(fixations)):
        s, e = float(fixations.start_s[i]), float(fixations.end_s[i])
        if shortcut is not None:
            lo, hi = int(shortcut[0][i]), int(shortcut[1][i])
        else:
            lo = int(np.searchsorted(gaze.timestamp_s, s, side="left"))
            hi = int(np.searchsorted(gaze.timestamp_s, e, side="right"))
        mid = 0.5 * (s + e)
        frames = {}  # timestamp -> {keypoint column: (x, y)}
        for k, name in enumerate(names):
            t_k, xy_k = tracks.get(name, (np.zeros(0), np.zeros((0, 2))))
            a = int(np.searchsorted(t_k, s, side="left"))
            b = int(np.searchsorted(t_k, e, side="right"))
            if b <= a and len(t_k):
                j = int(np.argmin(np.abs(t_k - mid)))
                a, b = (j, j + 1) if abs(t_k[j] - mid) <= frame_tolerance_s else (0, 0)
            for j in range(a, b):
                frames.setdefault(float(t_k[j]), {})[k] = xy_k[j]
        kps = np.full((len(frames), len(names), 2), np.nan)
        for row, ts in enumerate(sorted(frames)):
            for k, xy in frames[ts].items():
                kps[row, k] = xy
        yield FixationRecord(s, e, gxy[lo:hi], kps, float(fixations.x_px[i]), float(fixations.y_px[i]))
