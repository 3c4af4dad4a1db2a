"""Streaming labeling: label each fixation as it closes.

By default (``method="hmm"``) :class:`StreamingLabeler` runs the self-fitting HMM of
:mod:`gazeassist.labeling.hmm` through :class:`~gazeassist.labeling.hmm.HMMFilter`:
generic parameters for the first ``calibration_fixations`` fixations, then the EM fit on
the fixations seen so far, refitted on a doubling schedule and then every
``refit_every`` fixations on the last ``window`` (documented there; equal, fixation by
fixation, to :meth:`~gazeassist.labeling.hmm.HMMLabeler.decode_causal` on the batch
features, tested). The rest of this docstring describes the fixed-weight chain
(``method="viterbi"``, chosen when ``gamma`` or ``temperature`` is given).

The fixed-weight :class:`StreamingLabeler` keeps the Viterbi min-sum state and the log forward (filtering)
distribution and advances both by one fixation per :meth:`StreamingLabeler.push_fixation`,
with the same step functions (``viterbi_step``, ``forward_step``) and feature formulas as
the batch labelers. At ~10 keypoints numpy call overhead, not arithmetic, is the cost of
a step (``gazeassist bench labeling`` measures it): one camera call per record, and the
per-fixation costs and transfer matrix written out on a preallocated buffer rather than
through the batch functions' (m, n, n) wrapping. Guarantees (tested):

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
from gazeassist.labeling.decoding import backtrack, initial_log_alpha, log_forward_step, settled_state, viterbi_step
from gazeassist.labeling.features import velocity_distance
from gazeassist.labeling.fixation_rays import _gaze_index_shortcut, keypoint_groups
from gazeassist.labeling.hmm import CALIBRATION_FIXATIONS, KEYPOINT_BIAS_PSEUDO, HMMFilter, camera_field_sr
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
        in the frames inside the fixation (missing name or empty array: not visible); or
        the same packed in one array (:class:`PackedKeypoints`).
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
class PackedKeypoints:
    """The mapping form of :attr:`FixationRecord.keypoint_xy_px` in one array (the live loop's form).

    Attributes
    ----------
    xy_px: (F, 2) pixels: the frames of the first visible keypoint, then of the next, ...
    index: the labeler column (``keypoint_names`` position) of each of those keypoints, in
        that order, no repeats.
    counts: frames of each (>= 1); ``sum(counts) == F``.

    Equal in values and order to the mapping ``{names[i]: xy_px[a:b]}`` and labelled
    identically; built by the caller without an array per keypoint (the per-array numpy
    overhead of ~10 keypoints is most of a fixation's lookup cost).
    """

    xy_px: np.ndarray
    index: tuple[int, ...]
    counts: tuple[int, ...]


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
    """Fixation-by-fixation labeler (filtering + optional fixed lag).

    Parameters
    ----------
    camera: the world camera.
    keypoint_names: the candidate keypoints, in probability column order.
    method: ``"hmm"`` (the default labeler: weights fitted from the recording, see
        :mod:`gazeassist.labeling.hmm`) or ``"viterbi"`` (fixed gamma/temperature). Default:
        ``"viterbi"`` if ``gamma`` or ``temperature`` is given, else ``"hmm"``.
    calibration_fixations, refit_every, window: the HMM's fitting schedule
        (:class:`~gazeassist.labeling.hmm.HMMFilter`); ``"hmm"`` only.
    gamma: position weight in [0, 1]; ``"viterbi"`` only.
    temperature: softmax temperature, cost units; ``"viterbi"`` only.
    none_threshold: angle in degrees beyond which a fixation far from every keypoint is
        ``none``; default off.
    max_gap_s: a gap longer than this between fixations restarts the chain; default never.
    lag: fixed-lag decisions for fixation t − lag (0: off).
    refit_executor: ``"hmm"`` only: run the refits there (a ``concurrent.futures``
        executor) instead of inline (:class:`~gazeassist.labeling.hmm.HMMFilter`).
    keypoint_bias_pseudo: ``"hmm"`` only: shrinkage of the per-keypoint biases in
        pseudo-fixations (:data:`~gazeassist.labeling.hmm.KEYPOINT_BIAS_PSEUDO`); None: no biases.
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
        method: str | None = None,
        calibration_fixations: int = CALIBRATION_FIXATIONS,
        refit_every: int = 100,
        window: int = 400,
        refit_executor=None,
        keypoint_bias_pseudo: float | None = KEYPOINT_BIAS_PSEUDO,
    ) -> None:
        if method is None:
            method = "viterbi" if (gamma is not None or temperature is not None) else "hmm"
        if method not in ("hmm", "viterbi"):
            raise GazeassistError(f"StreamingLabeler method must be 'hmm' or 'viterbi', got {method!r}", column="method")
        if method == "hmm" and (gamma is not None or temperature is not None):
            raise GazeassistError("the 'hmm' streaming labeler sets its own weights; gamma and temperature are for method='viterbi'", column="gamma")
        self.method = method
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
        n = len(self.keypoint_names)
        self._zero = np.zeros((n, n))
        # Per-fixation constants and scratch buffers: at n ~ 10 the cost of a step is numpy
        # call overhead and allocation, not arithmetic (issue 3's latency target).
        self._neg_inv_tau = -1.0 / float(self.temperature)
        self._one_minus_gamma = 1.0 - self.gamma
        self._uniform = initial_log_alpha(n)
        self._logw = np.empty((n, n))
        self._hmm = None
        if method == "hmm":
            self._hmm = HMMFilter(self.keypoint_names, field_sr=camera_field_sr(camera), calibration_fixations=calibration_fixations,
                                  refit_every=refit_every, window=window, max_gap_s=self.max_gap_s,
                                  none_threshold_deg=self.none_threshold, lag=self.lag, refit_executor=refit_executor,
                                  keypoint_bias_pseudo=keypoint_bias_pseudo)
        self.reset()

    @property
    def params(self):
        """The HMM parameters in force (``"hmm"`` only; None for ``"viterbi"``)."""
        return None if self._hmm is None else self._hmm.params

    def reset(self) -> None:
        """Forget all fixations (a new recording)."""
        if self._hmm is not None:
            self._hmm.reset()
        self._delta = None
        self._alpha = None
        self._prev = None  # (end_s, gaze_ray, keypoint_rays, none)
        self._back: list[np.ndarray] = []
        self._none: list[bool] = []

    # ------------------------------------------------------------------ rays of one record
    def _rays(self, record: FixationRecord) -> tuple[np.ndarray, np.ndarray]:
        """Mean gaze ray (3,) and mean keypoint rays (n, 3) of one record (NaN: none)."""
        n = len(self.keypoint_names)
        gaze = record.gaze_xy_px
        if not isinstance(gaze, np.ndarray) or gaze.dtype != np.float64:
            gaze = np.asarray(gaze, dtype=np.float64)
        if gaze.ndim != 2:
            gaze = gaze.reshape(-1, 2)
        k_gaze = len(gaze)
        kxy = record.keypoint_xy_px
        dense = isinstance(kxy, np.ndarray)
        owners, counts = [], []
        if dense:
            if kxy.ndim != 3 or kxy.shape[1:] != (n, 2):
                raise GazeassistError(
                    f"keypoint_xy_px array must be (frames, {n}, 2) in the order {list(self.keypoint_names)}, got shape {kxy.shape}",
                    column="keypoint_xy_px",
                )
            chunks = (gaze, kxy.reshape(-1, 2))
            total = k_gaze + kxy.shape[0] * n
        elif isinstance(kxy, PackedKeypoints):
            owners, counts = list(kxy.index), list(kxy.counts)
            if len(owners) != len(counts) or sum(counts) != len(kxy.xy_px) or any(c < 1 for c in counts):
                raise GazeassistError(f"PackedKeypoints: {len(kxy.xy_px)} rows but counts {counts} for columns {owners}",
                                      column="keypoint_xy_px")
            chunks = (gaze, kxy.xy_px)
            total = k_gaze + len(kxy.xy_px)
        else:
            chunks = [gaze]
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
            total = k_gaze + sum(counts)
        # One camera call for the gaze and all keypoints of the fixation. NaN pixels give
        # NaN rays: lost gaze samples, frames without that keypoint; they count as zero
        # in the sums (as in batch).
        if total:
            rays = self.camera.pixels_to_rays(np.concatenate(chunks, dtype=np.float64))
            rays[rays != rays] = 0.0
        else:
            rays = np.zeros((0, 3))
        g = None
        if k_gaze:
            sg = rays[:k_gaze].sum(axis=0)
            norm = math.sqrt(sg @ sg)
            if norm > 0:
                g = sg / norm
        if g is None:
            if math.isfinite(record.x_px) and math.isfinite(record.y_px):
                g = self.camera.pixels_to_rays(np.array([record.x_px, record.y_px]))
            else:
                g = np.full(3, np.nan)
        if dense:
            sums = rays[k_gaze:].reshape(-1, n, 3).sum(axis=0)
        elif owners:
            starts = np.concatenate([[k_gaze], k_gaze + np.cumsum(counts)[:-1]])
            sums = np.add.reduceat(rays, starts, axis=0)
        else:
            return g, np.full((n, 3), np.nan)
        # Keypoints never seen sum to 0 and divide to NaN (not visible), without the
        # 0 / 0 warning.
        norms = np.sqrt(np.einsum("ij,ij->i", sums, sums))
        norms[norms == 0.0] = np.nan
        kp = sums / norms[:, None]
        if not dense:
            full = np.full((n, 3), np.nan)
            full[owners] = kp
            kp = full
        return g, kp

    # ------------------------------------------------------------------ one step
    def push_fixation(self, record: FixationRecord) -> StreamingResult:
        """Add one closed fixation; return its label and filtered probabilities.

        The recursions are the shared :func:`~gazeassist.labeling.decoding.viterbi_step`
        and :func:`~gazeassist.labeling.decoding.forward_step`. Their inputs,
        :func:`~gazeassist.labeling.decoding.costs` and
        :func:`~gazeassist.labeling.decoding.transfer_matrices` for one fixation, are
        written out on a preallocated (n, n) buffer with the same operations in the same
        order (the batch functions' (m, n, n) wrapping costs tens of microseconds per
        fixation at n ~ 10), so the results equal the batch decoders' (tested).
        """
        g, kp = self._rays(record)
        return self.push_rays(record.start_s, record.end_s, g, kp)

    def rays(self, record: FixationRecord) -> tuple[np.ndarray, np.ndarray]:
        """The record's mean gaze ray (3,) and mean keypoint rays (n, 3) (NaN: none), the first
        half of :meth:`push_fixation` (the live loop runs the halves in successive steps)."""
        return self._rays(record)

    def push_rays(self, start_s: float, end_s: float, g: np.ndarray, kp: np.ndarray) -> StreamingResult:
        """The second half of :meth:`push_fixation`: one fixation given by its :meth:`rays`."""
        if self._hmm is not None:
            t, label, proba, settled_index, settled_label = self._hmm.push(start_s, end_s, g, kp)
            return StreamingResult(t, label, proba, settled_index, settled_label)
        # Position feature (features.position_distance on one gaze ray), +inf where not visible.
        d = kp - g
        position = np.einsum("ij,ij->i", d, d)
        position *= 0.5
        position[position != position] = np.inf
        best_position = float(position.min())
        none = not math.isfinite(g[0]) or not math.isfinite(best_position)
        if not none and self._none_limit is not None:
            none = best_position > self._none_limit
        prev = self._prev
        linked = prev is not None and not none and not prev[3]
        if linked and self.max_gap_s is not None:
            linked = (start_s - prev[0]) <= self.max_gap_s
        # costs(): unary = gamma · position (+inf stays +inf, also at gamma = 0), pairwise =
        # (1 − gamma) · velocity on linked steps, 0 otherwise; a ``none`` fixation has no
        # cost for any state.
        if none:
            unary = np.zeros(len(position))
            possible = None
        else:
            unary = position
            if self.gamma == 0.0:
                unary = np.where(position == np.inf, np.inf, 0.0)
            else:
                unary *= self.gamma
            # Only fixations with an invisible keypoint need the mask.
            possible = unary != np.inf if unary.max() == np.inf else None
        if linked:
            pairwise = velocity_distance(prev[1], g, prev[2], kp)
            # Not visible at t-1 or t: NaN (the feature is never infinite), no velocity term.
            pairwise[pairwise != pairwise] = 0.0
            pairwise *= self._one_minus_gamma
        else:
            pairwise = self._zero
        # log_transfer() for one matrix: −(pairwise + unary_j) / tau, −inf where impossible;
        # the forward step sums in log space (log-sum-exp), so nothing under- or overflows.
        logw = self._logw
        u = unary if possible is None else np.where(possible, unary, 0.0)
        np.add(pairwise, u, out=logw)
        logw *= self._neg_inv_tau
        if possible is not None:
            logw[:, ~possible] = -np.inf
        # The recursions themselves are the shared single-step functions.
        if self._delta is None:
            self._delta = unary.copy()
            alpha, _ = log_forward_step(self._uniform, logw)
            back = np.zeros(len(unary), dtype=np.int64)
        elif linked:
            self._delta, back = viterbi_step(self._delta, unary, pairwise)
            alpha, _ = log_forward_step(self._alpha, logw)
        else:
            # A new chain: the best previous end state is free to be anything (as batch).
            best = int(self._delta.argmin())
            self._delta, _ = viterbi_step(self._delta, unary, self._zero)
            back = np.full(len(unary), best, dtype=np.int64)
            alpha, _ = log_forward_step(self._alpha, logw)
        self._alpha = alpha
        self._back.append(back)
        self._none.append(none)
        self._prev = (end_s, g, kp, none)
        t = len(self._back) - 1
        end = int(self._delta.argmin())
        if none:
            label, proba = NONE_LABEL, np.zeros(len(unary))
        else:
            label = self.keypoint_names[end]
            proba = np.exp(alpha)
        settled_index = settled_label = None
        if self.lag > 0 and t >= self.lag:
            s = settled_state(self._back, t, end, self.lag)
            settled_index = t - self.lag
            settled_label = NONE_LABEL if self._none[settled_index] else self.keypoint_names[s]
        return StreamingResult(t, label, proba, settled_index, settled_label)

    def best_path(self) -> np.ndarray:
        """(t,) str: the Viterbi labels of every fixation pushed so far (equals batch)."""
        if self._hmm is not None:
            return self._hmm.best_path()
        if not self._back:
            return np.zeros(0, dtype=str)
        path = backtrack(self._back, int(np.argmin(self._delta)))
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
