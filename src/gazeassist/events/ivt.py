"""I-VT: a sample is a saccade when its angular velocity reaches a threshold.

:class:`VelocityThresholdDetector` holds what I-VT and I-BMM share: the velocity
(:mod:`gazeassist.events.velocity`, optional Savitzky-Golay smoothing given in seconds so
that one setting means the same at 120 Hz and 500 Hz) and the one comparison
``velocity >= threshold`` that both the batch and the streaming path make.
"""

from __future__ import annotations

import math

import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.events.detector import Detector, register
from gazeassist.events.postprocess import FIX, NOISE, SAC, label_pso
from gazeassist.events.velocity import (
    VelocityStream,
    _check_window,
    link_mask,
    savgol_window_samples,
    smooth_rays,
    velocity_from_links,
)


def labels_from_velocity(v: np.ndarray, threshold_deg_s: float) -> np.ndarray:
    """Batch rule: NaN velocity -> noise, ``v >= threshold`` -> saccade, else fixation."""
    out = np.where(v >= threshold_deg_s, SAC, FIX).astype(np.int8)
    out[np.isnan(v)] = NOISE
    return out


def label_from_velocity(v: float, threshold_deg_s: float) -> int:
    """Streaming rule, the same as :func:`labels_from_velocity` on one float."""
    if v != v:  # NaN
        return NOISE
    return SAC if v >= threshold_deg_s else FIX


class VelocityStreamClassifier:
    """Velocity stream plus the threshold rule: ``push`` -> list of ``(index, label)``."""

    __slots__ = ("_vs", "_thr")

    def __init__(self, savgol_window: int | None, max_gap_s: float, threshold_deg_s: float) -> None:
        self._vs = VelocityStream(savgol_window, max_gap_s)
        self._thr = float(threshold_deg_s)

    def push(self, t: float, rx: float, ry: float, rz: float, valid: bool) -> list:
        r = self._vs.push(t, rx, ry, rz, valid)
        if not r:
            return r
        thr = self._thr
        return [(i, label_from_velocity(v, thr)) for i, v in r]

    def flush(self) -> list:
        thr = self._thr
        return [(i, label_from_velocity(v, thr)) for i, v in self._vs.flush()]


class VelocityThresholdDetector(Detector):
    """Shared base of I-VT and I-BMM (velocity, then one threshold per stream).

    Parameters
    ----------
    savgol_window_s : float or None, default None
        Savitzky-Golay smoothing window for the gaze rays, seconds (rounded to an odd
        number of samples; no smoothing under 5 samples). None: no smoothing.
    pso_velocity_fraction : float or None, default 0.3
        Per-sample events only: a saccade ends at the first velocity minimum after its
        peak below this fraction of the peak; the rest is labelled ``pso``
        (post-saccadic oscillation). None: no PSO labels. Fixations are unaffected.
    **kwargs
        Shared parameters of :class:`~gazeassist.events.detector.Detector`.
    """

    def __init__(self, *, savgol_window_s: float | None = None, pso_velocity_fraction: float | None = 0.3, **kwargs) -> None:
        super().__init__(**kwargs)
        if pso_velocity_fraction is not None and not (0.0 < pso_velocity_fraction < 1.0):
            raise GazeassistError(f"pso_velocity_fraction must be in (0, 1) or None, got {pso_velocity_fraction}", column="pso_velocity_fraction")
        self.pso_velocity_fraction = None if pso_velocity_fraction is None else float(pso_velocity_fraction)
        if savgol_window_s is not None and not (math.isfinite(savgol_window_s) and savgol_window_s >= 0):
            raise GazeassistError(f"savgol_window_s must be a non-negative number of seconds, got {savgol_window_s}", column="savgol_window_s")
        self.savgol_window_s = None if savgol_window_s is None else float(savgol_window_s)

    def _own_params(self) -> dict:
        return {"savgol_window_s": self.savgol_window_s, "pso_velocity_fraction": self.pso_velocity_fraction}

    def _finish_events(self, codes, sel, gaze, streams):
        if self.pso_velocity_fraction is None:
            return codes
        rays, valid = streams["world"]
        v = self.velocity(rays, valid, gaze.timestamp_s)
        v = v if len(sel) == len(v) else v[sel]
        return label_pso(codes, v, self.pso_velocity_fraction)

    @property
    def savgol_window(self) -> int | None:
        """The smoothing window in samples at the fitted sample period."""
        if self.sample_period_s_ is None:
            self._require_fitted()
        return savgol_window_samples(self.savgol_window_s, self.sample_period_s_)

    def threshold_deg_s(self, stream: str = "world") -> float:
        raise NotImplementedError

    def velocity(self, rays: np.ndarray, valid: np.ndarray, timestamp_s: np.ndarray) -> np.ndarray:
        """Angular velocity (deg/s) of one stream, as the detector sees it."""
        return self._memo("velocity", (rays, valid, timestamp_s), lambda: self._velocity(rays, valid, timestamp_s))

    def _velocity(self, rays: np.ndarray, valid: np.ndarray, timestamp_s: np.ndarray) -> np.ndarray:
        v = np.full(len(rays), np.nan)
        sel = np.flatnonzero(valid)
        if len(sel):
            # Computed over the usable samples only: an isolated lost or low-confidence row
            # (common in Pupil's interleaved binocular gaze) does not break the velocity;
            # gaps longer than max_gap_s do.
            rs, ts = (rays, timestamp_s) if len(sel) == len(rays) else (self._compressed_rays(rays, valid, sel), timestamp_s[sel])
            link = link_mask(np.ones(len(sel), dtype=bool), ts, self.post.max_gap_s)
            coeffs = _check_window(self.savgol_window)
            v[sel] = velocity_from_links(smooth_rays(rs, link, coeffs), ts, link)
        return v

    def classify(self, stream, rays, valid, timestamp_s):
        return labels_from_velocity(self.velocity(rays, valid, timestamp_s), self.threshold_deg_s(stream))

    def stream_classifier(self, stream: str = "world") -> VelocityStreamClassifier:
        self._require_fitted()
        return VelocityStreamClassifier(self.savgol_window, self.post.max_gap_s, self.threshold_deg_s(stream))


@register("ivt")
class IVTDetector(VelocityThresholdDetector):
    """I-VT (Salvucci & Goldberg 2000): saccade where velocity >= a fixed threshold.

    Parameters
    ----------
    velocity_threshold_deg_s : float, default 45.0
        Saccade threshold, degrees per second (45 deg/s is the IVT of Andersson et al. 2017).
    savgol_window_s : float or None, default None
        Smoothing window, seconds (see :class:`VelocityThresholdDetector`).
    **kwargs
        Shared parameters of :class:`~gazeassist.events.detector.Detector`.

    Examples
    --------
    >>> from gazeassist.events import make_detector
    >>> make_detector("ivt", velocity_threshold_deg_s=30.0).threshold_deg_s()
    30.0
    """

    def __init__(
        self,
        *,
        velocity_threshold_deg_s: float = 45.0,
        savgol_window_s: float | None = None,
        pso_velocity_fraction: float | None = 0.3,
        **kwargs,
    ) -> None:
        super().__init__(savgol_window_s=savgol_window_s, pso_velocity_fraction=pso_velocity_fraction, **kwargs)
        if not (math.isfinite(velocity_threshold_deg_s) and velocity_threshold_deg_s > 0):
            raise GazeassistError(f"velocity_threshold_deg_s must be positive, got {velocity_threshold_deg_s}", column="velocity_threshold_deg_s")
        self.velocity_threshold_deg_s = float(velocity_threshold_deg_s)

    def _own_params(self) -> dict:
        return {**super()._own_params(), "velocity_threshold_deg_s": self.velocity_threshold_deg_s}

    def threshold_deg_s(self, stream: str = "world") -> float:
        return self.velocity_threshold_deg_s
