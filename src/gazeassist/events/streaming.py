"""Streaming fixation detection: push one gaze sample at a time, get each fixation once.

:class:`StreamingDetector` wraps a *fitted* detector and runs the same math as its batch
``predict``: the detector's sample-by-sample classifier (velocity and threshold, or
dispersion) feeds :class:`~gazeassist.events.postprocess.PostProcessStream`, the streaming
driver of the shared post-processing rules. For the same fitted detector and input, the
fixations equal the batch ones (tests check this). Streaming is monocular: it uses the
world gaze only (the per-eye vote needs all streams; see ``binocular.py``).

Delay: a fixation is returned by the push of a sample at most about
``max(max_gap_s, max_hole_s) + merge_window_s`` (plus the classifier's own delay: half a
smoothing window + 1 sample, or one I-DT window) after the fixation's last sample; one
longer than ``max_duration_s`` is cut and returned piece by piece while it goes on.

The per-sample path uses plain Python floats (no numpy arrays per sample) so a push costs
microseconds; only distorted cameras call OpenCV per sample to undistort.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.events.detector import Detector, warn_gap_below_period
from gazeassist.events.postprocess import NOISE, PostProcessParams, PostProcessStream


def _fixations(rows: list, first_id: int) -> Fixations:
    """Fixations from the stream's row tuples.

    Built without ``Fixations.__post_init__``: the columns are made here with the right
    dtypes and lengths, and skipping the generic checks halves the cost of the pushes
    that close a fixation (they set the p99 latency).
    """
    if not rows:
        return _EMPTY_FIX
    if len(rows) == 1:
        s, e, ts, te, x, y = rows[0]
        cols = ([s], [e], [ts], [te], [x], [y])
    else:
        cols = tuple(zip(*rows))
    f = np.array
    start_s, end_s = f(cols[2], dtype=np.float64), f(cols[3], dtype=np.float64)
    si, ei = f(cols[0], dtype=np.int64), f(cols[1], dtype=np.int64)
    fix = object.__new__(Fixations)
    object.__setattr__(fix, "start_s", start_s)
    object.__setattr__(fix, "end_s", end_s)
    object.__setattr__(fix, "x_px", f(cols[4], dtype=np.float64))
    object.__setattr__(fix, "y_px", f(cols[5], dtype=np.float64))
    object.__setattr__(fix, "extra", {
        "fixation_id": np.arange(first_id, first_id + len(rows), dtype=np.int64),
        "duration_s": end_s - start_s,
        "n_samples": ei - si,
        "start_index": si,
        "end_index": ei,
    })
    return fix


def _empty_fix() -> Fixations:
    z = np.zeros(0)
    i = np.zeros(0, dtype=np.int64)
    return Fixations(z, z, z, z, {"fixation_id": i, "duration_s": z, "n_samples": i, "start_index": i, "end_index": i})


_EMPTY_FIX = _empty_fix()


class StreamingDetector:
    """Online fixation detection with a fitted detector.

    Parameters
    ----------
    detector : Detector
        A fitted detector from :func:`gazeassist.events.make_detector` (fit it on a
        calibration segment, or load a saved one).
    camera : CameraModel
        The camera the gaze pixels belong to.
    **params
        Overrides of the shared post-processing parameters (``min_confidence``,
        ``max_gap_s``, ``max_hole_s``, ``merge_angle_deg``, ``merge_window_s``,
        ``min_duration_s``, ``max_duration_s``); by default the detector's. Results equal
        the batch ones only with the detector's own values.

    Examples
    --------
    >>> sd = StreamingDetector(detector, camera)                    # doctest: +SKIP
    >>> for t, x, y, c in samples:                                   # doctest: +SKIP
    ...     for_each_closed = sd.push(t, x, y, c)
    >>> last = sd.flush()                                            # doctest: +SKIP
    """

    def __init__(self, detector: Detector, camera: CameraModel, **params) -> None:
        if not isinstance(detector, Detector):
            raise GazeassistError(f"StreamingDetector needs a detector from make_detector(), got {type(detector).__name__}")
        if not detector.is_fitted:
            raise GazeassistError(f"the {detector.name} detector is not fitted: call fit(gaze, camera) on a calibration segment first")
        base = detector.post.to_dict()
        unknown = [k for k in params if k not in base]
        if unknown:
            raise GazeassistError(f"unknown streaming parameter(s) {unknown}; valid: {sorted(base)}", column=unknown[0])
        base.update(params)
        self.params = PostProcessParams(**base)
        if "max_gap_s" in params:
            warn_gap_below_period(self.params.max_gap_s, detector.sample_period_s_, stacklevel=2)
        self.detector = detector
        self.camera = camera
        self._classifier = detector.stream_classifier()
        self._post = PostProcessStream(self.params, detector.sample_period_s_)
        self._min_conf = self.params.min_confidence
        self._pending: deque = deque()  # (t, x, y, rx, ry, rz) of samples awaiting a label
        self._n = 0
        self._n_fix = 0
        self._last_t = -math.inf
        self._last_valid_t = math.inf  # no usable sample yet: no gap to close
        self._gap_done = True
        K = camera.K
        self._pinhole = camera.model == "radial" and (camera.dist.size == 0 or not np.any(camera.dist))
        self._fx, self._fy = float(K[0, 0]), float(K[1, 1])
        self._cx, self._cy = float(K[0, 2]), float(K[1, 2])

    @property
    def n_pushed(self) -> int:
        return self._n

    def _ray(self, x: float, y: float):
        if self._pinhole:
            nx = (x - self._cx) / self._fx
            ny = (y - self._cy) / self._fy
            norm = math.sqrt(nx * nx + ny * ny + 1.0)
            return nx / norm, ny / norm, 1.0 / norm
        r = self.camera.pixels_to_rays(np.array([x, y]))
        return float(r[0]), float(r[1]), float(r[2])

    def push(self, timestamp_s: float, x_px: float, y_px: float, confidence: float) -> Fixations:
        """Add one gaze sample; return the fixations this sample closed (often none).

        ``x_px``/``y_px`` NaN marks a lost sample. Timestamps must increase strictly.
        """
        t = float(timestamp_s)
        if not t > self._last_t:
            raise GazeassistError(
                f"streaming timestamps must increase strictly: {t!r} after {self._last_t!r}", row=self._n + 1, column="timestamp_s"
            )
        self._last_t = t
        x = float(x_px)
        y = float(y_px)
        c = float(confidence)
        valid = x == x and y == y and c >= self._min_conf
        if valid:
            rx, ry, rz = self._ray(x, y)
            valid = math.isfinite(rx)
        row = self._n
        self._n += 1
        if not valid:
            # Unusable rows are skipped, as in batch: they matter only through the time
            # gap they leave before the next usable sample. Once that gap exceeds
            # max_gap_s, the pipeline is finished up to the gap (keeps the delay bounded).
            if not self._gap_done and t - self._last_valid_t > self.params.max_gap_s:
                self._gap_done = True
                fix = self._feed(self._classifier.flush())
                rows = self._post.gap(t)
                if rows:
                    more = _fixations(rows, self._n_fix)
                    self._n_fix += len(rows)
                    fix = more if len(fix) == 0 else _concat(fix, more)
                return fix
            return _EMPTY_FIX
        self._last_valid_t = t
        self._gap_done = False
        self._pending.append((row, t, x, y, rx, ry, rz))
        done = self._classifier.push(t, rx, ry, rz, True)
        if not done:
            return _EMPTY_FIX
        return self._feed(done)

    def _feed(self, done: list) -> Fixations:
        rows: list = []
        post = self._post
        pend = self._pending
        for i, label in done:
            row, t, x, y, rx, ry, rz = pend.popleft()
            if label == NOISE:
                x = y = rx = ry = rz = 0.0
            r = post.push(i, t, label, x, y, rx, ry, rz, row)
            if r:
                rows.extend(r)
        if not rows:
            return _EMPTY_FIX
        out = _fixations(rows, self._n_fix)
        self._n_fix += len(rows)
        return out

    def flush(self) -> Fixations:
        """End of stream: finish the samples still in the pipeline; return the last fixations."""
        fix = self._feed(self._classifier.flush())
        rows = self._post.flush()
        if not rows:
            return fix
        last = _fixations(rows, self._n_fix)
        self._n_fix += len(rows)
        return last if len(fix) == 0 else _concat(fix, last)


def _concat(a: Fixations, b: Fixations) -> Fixations:
    return Fixations(
        np.concatenate([a.start_s, b.start_s]),
        np.concatenate([a.end_s, b.end_s]),
        np.concatenate([a.x_px, b.x_px]),
        np.concatenate([a.y_px, b.y_px]),
        {k: np.concatenate([a.extra[k], b.extra[k]]) for k in a.extra},
    )
