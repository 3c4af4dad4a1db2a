"""I-DT: fixations are where gaze stays within a dispersion threshold for a minimum time.

Dispersion (Salvucci & Goldberg 2000) is ``(max - min)`` of horizontal plus ``(max - min)``
of vertical gaze angle over a window, in degrees; the angles are the ray's azimuth
``atan2(x, z)`` and elevation ``atan2(y, z)`` in the camera frame, so the threshold means
the same for any camera or screen geometry.

Windows run over the usable samples (valid position, confidence >= ``min_confidence``)
only, broken where two of them are more than ``max_gap_s`` apart. The window is
``min_duration_s`` long (``round(min_duration_s / sample period) + 1``
samples). Every window of linked samples (valid, no time gap) whose dispersion is at most
``dispersion_threshold_deg`` marks all its samples as fixation; valid samples in no such
window are saccades. This "union of windows" form is Salvucci's I-DT without the
sequential expansion, which makes it vectorisable and lets slow drift and smooth pursuit
stay fixation (they keep one object in view; the post-processing's ``max_duration_s``
splits long ones). The streaming twin decides each sample one window later.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from gazeassist.base.errors import GazeassistError
from gazeassist.events.detector import Detector, register
from gazeassist.events.postprocess import FIX, NOISE, SAC
from gazeassist.events.velocity import link_mask

_RAD2DEG = 180.0 / math.pi


def window_samples(min_duration_s: float, sample_period_s: float) -> int:
    """Samples in a window lasting ``min_duration_s`` (at least 2)."""
    return max(2, int(round(min_duration_s / sample_period_s)) + 1)


def gaze_angles_deg(rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(azimuth, elevation) of rays, degrees (NaN for lost)."""
    return np.arctan2(rays[:, 0], rays[:, 2]) * _RAD2DEG, np.arctan2(rays[:, 1], rays[:, 2]) * _RAD2DEG


def dispersion_labels(rays: np.ndarray, link: np.ndarray, valid: np.ndarray, w: int, threshold_deg: float) -> np.ndarray:
    """Batch I-DT labels (see module doc)."""
    n = len(rays)
    out = np.where(valid, SAC, NOISE).astype(np.int8)
    if n < w:
        return out
    az, el = gaze_angles_deg(rays)
    az = np.where(valid, az, 0.0)
    el = np.where(valid, el, 0.0)
    idx = np.arange(n)
    run_start = np.maximum.accumulate(np.where(~link, idx, 0))
    run_len = idx - run_start + 1
    h = w // 2
    # Filter output at c covers [c - w//2, c - w//2 + w): the window starting at c - h.
    disp = (maximum_filter1d(az, w) - minimum_filter1d(az, w) + maximum_filter1d(el, w) - minimum_filter1d(el, w))[h : n - w + 1 + h]
    ok = (disp <= threshold_deg) & (run_len[w - 1 :] >= w)  # ok[i]: window [i, i + w) passes
    mark = np.zeros(n + 1, dtype=np.int64)
    s = np.flatnonzero(ok)
    np.add.at(mark, s, 1)
    np.add.at(mark, s + w, -1)
    out[(np.cumsum(mark[:-1]) > 0) & valid] = FIX
    return out


class DispersionStreamClassifier:
    """Sample-by-sample I-DT labels: ``push`` -> list of ``(index, label)``, delay ``w - 1``."""

    __slots__ = ("_w", "_thr", "_max_gap", "_buf", "_run_len", "_last_t", "_last_valid", "_n", "_last_pass", "_valid", "_next_out")

    def __init__(self, w: int, threshold_deg: float, max_gap_s: float) -> None:
        self._w = int(w)
        self._thr = float(threshold_deg)
        self._max_gap = float(max_gap_s)
        self._buf: deque = deque(maxlen=self._w)  # (az, el) of the last w samples
        self._valid: deque = deque()  # validity of samples not yet labelled
        self._run_len = 0
        self._last_t = -math.inf
        self._last_valid = False
        self._n = 0
        self._last_pass = -(10**18)  # start index of the latest passing window
        self._next_out = 0  # next index to label (flush may end a segment early)

    def push(self, t: float, rx: float, ry: float, rz: float, valid: bool) -> list:
        link = valid and self._last_valid and (t - self._last_t) <= self._max_gap
        self._last_t = t
        self._last_valid = valid
        self._run_len = self._run_len + 1 if link else (1 if valid else 0)
        w = self._w
        if valid:
            self._buf.append((math.atan2(rx, rz) * _RAD2DEG, math.atan2(ry, rz) * _RAD2DEG))
        else:
            self._buf.append((0.0, 0.0))
        self._valid.append(valid)
        k = self._n
        self._n += 1
        if self._run_len >= w:
            azs = [a for a, _ in self._buf]
            els = [e for _, e in self._buf]
            if max(azs) - min(azs) + max(els) - min(els) <= self._thr:
                self._last_pass = k - w + 1
        s = k - w + 1
        if s < self._next_out:
            return []
        self._next_out = s + 1
        return [(s, self._label(s, self._valid.popleft()))]

    def _label(self, s: int, valid: bool) -> int:
        if not valid:
            return NOISE
        return FIX if self._last_pass >= s - self._w + 1 else SAC

    def flush(self) -> list:
        out = []
        s = self._n - len(self._valid)
        while self._valid:
            out.append((s, self._label(s, self._valid.popleft())))
            s += 1
        self._next_out = self._n
        return out


@register("idt")
class IDTDetector(Detector):
    """I-DT: dispersion below a threshold over a window of ``min_duration_s``.

    Parameters
    ----------
    dispersion_threshold_deg : float, default 1.0
        Largest (horizontal + vertical) extent of gaze within a fixation window, degrees.
    min_duration_s : float, default 0.1
        Window length and shortest fixation, seconds.
    **kwargs
        Shared parameters of :class:`~gazeassist.events.detector.Detector`.
    """

    def __init__(self, *, dispersion_threshold_deg: float = 1.0, min_duration_s: float = 0.1, **kwargs) -> None:
        super().__init__(min_duration_s=min_duration_s, **kwargs)
        if not (math.isfinite(dispersion_threshold_deg) and dispersion_threshold_deg > 0):
            raise GazeassistError(f"dispersion_threshold_deg must be positive, got {dispersion_threshold_deg}", column="dispersion_threshold_deg")
        self.dispersion_threshold_deg = float(dispersion_threshold_deg)

    def _own_params(self) -> dict:
        return {"dispersion_threshold_deg": self.dispersion_threshold_deg}

    @property
    def window(self) -> int:
        """Window length in samples at the fitted sample period."""
        self._require_fitted()
        return window_samples(self.post.min_duration_s, self.sample_period_s_)

    def classify(self, stream, rays, valid, timestamp_s):
        # Windows run over the usable samples only (as the velocity does), broken where
        # consecutive usable samples are more than max_gap_s apart.
        out = np.full(len(rays), NOISE, dtype=np.int8)
        sel = np.flatnonzero(valid)
        if len(sel):
            ones = np.ones(len(sel), dtype=bool)
            link = link_mask(ones, timestamp_s[sel], self.post.max_gap_s)
            out[sel] = dispersion_labels(rays[sel], link, ones, self.window, self.dispersion_threshold_deg)
        return out

    def stream_classifier(self) -> DispersionStreamClassifier:
        return DispersionStreamClassifier(self.window, self.dispersion_threshold_deg, self.post.max_gap_s)
