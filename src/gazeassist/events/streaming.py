"""Streaming fixation detection: push one gaze sample at a time, get each fixation once.

:class:`StreamingDetector` wraps a *fitted* detector and runs the same math as its batch
``predict``: the detector's sample-by-sample classifier (velocity and threshold, or
dispersion) feeds :class:`~gazeassist.events.postprocess.PostProcessStream`, the streaming
driver of the shared post-processing rules. For the same fitted detector and input, the
fixations equal the batch ones (tests check this).

Binocular mode: give each push the per-eye gaze directions too (``eyes=``). Each eye is
then a stream of its own, classified sample by sample with the same detector (its own
I-BMM mixture), and each usable world sample waits until every eye that was usable at
that row has labelled it; the labels are fused with the batch vote rule
(:func:`~gazeassist.events.binocular.fuse_vote`) and fed to the same post-processing.
This adds at most the eye classifiers' own delay (one sample, or one I-DT window) and
gives the batch result with ``binocular=True`` on the same data.

Delay: a fixation is returned by the push of a sample at most about
``max(max_gap_s, max_hole_s) + merge_window_s`` (plus the classifier's own delay: half a
smoothing window + 1 sample, or one I-DT window; and for the velocity detectors' main-
sequence rule, which must see a candidate saccade end before it can call it a saccade or
pursuit, up to ``max_saccade_s`` + 1 sample more) after the fixation's last sample; one
longer than ``max_duration_s`` is cut and returned piece by piece while it goes on. With
the defaults at 120 Hz: at most ~0.35 s (the largest delay measured on head-free synthetic
gaze, ``gazeassist bench headfree``, is ~0.23 s, against ~0.13 s without the rule).

Open fixation: :attr:`StreamingDetector.open_fixation` is the fixation in progress (its
start, its last sample so far, the dwell so far and the mean position), known before it
closes: a consumer can act on a long look while it lasts (the obstacle concern does).
It is the post-processing's current candidate, so once it closes the closed fixation has
the same start; it can still grow by a merge, be cut at ``max_duration_s``, or, shorter
than ``min_duration_s``, never be returned (it is not exposed until it is that long).

The per-sample path uses plain Python floats (no numpy arrays per sample) so a push costs
microseconds, with distorted cameras too (:class:`~gazeassist.base.camera.PixelRays`: a
precomputed undistortion map refined by Newton steps on the same distortion formula).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.events.binocular import EYES, fuse_vote
from gazeassist.events.detector import Detector, warn_gap_below_period
from gazeassist.events.head import compensate_ray
from gazeassist.events.postprocess import NOISE, PostProcessParams, PostProcessStream, long_enough


@dataclass(frozen=True)
class OpenFixation:
    """The fixation in progress (:attr:`StreamingDetector.open_fixation`).

    Attributes
    ----------
    start_s: its first sample, s (the closed fixation's ``start_s``).
    end_s: its last sample so far, s (labelled by the classifier: a little behind the newest push).
    dwell_s: ``end_s - start_s``, s.
    x_px, y_px: mean gaze of its samples so far, pixels.
    n_samples: its fixation samples so far.
    """

    start_s: float
    end_s: float
    dwell_s: float
    x_px: float
    y_px: float
    n_samples: int


def _open_candidate(post: PostProcessStream) -> OpenFixation | None:
    """The post-processing's open candidate C = [c0, c1) as an :class:`OpenFixation`, if it is
    already long enough to be returned (the same means :meth:`PostProcessStream._emit` takes)."""
    if not post.has_c:
        return None
    s, e = post.c0, post.c1
    ts, te = post._t(s), post._t(e - 1)
    m = post._c(post.CN, e) - post._c(post.CN, s)
    if m == 0 or not long_enough(te - ts, post.p):
        return None
    return OpenFixation(ts, te, te - ts, (post._c(post.CX, e) - post._c(post.CX, s)) / m,
                        (post._c(post.CY, e) - post._c(post.CY, s)) / m, int(m))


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
        self._head = detector.head_compensation
        self._pending: deque = deque()  # (t, x, y, rx, ry, rz) of samples awaiting a label
        self._n = 0
        self._n_fix = 0
        self._last_t = -math.inf
        self._last_valid_t = math.inf  # no usable sample yet: no gap to close
        self._gap_done = True
        # Binocular mode (set up by the first push with ``eyes``): per-eye state, the usable
        # world rows awaiting labels in row order, and those awaiting the world label.
        self._eyes: dict | None = None
        self._votes: deque = deque()
        self._await_world: deque = deque()
        self._by_row: dict = {}
        self._n_world = 0
        self._gap_pending = False
        # Pixel -> ray per sample: the camera's own float path (a map for distorted cameras).
        self._ray = camera.ray_function()

    @property
    def n_pushed(self) -> int:
        return self._n

    @property
    def open_fixation(self) -> OpenFixation | None:
        """The fixation in progress (module docstring), or None (a saccade, a loss, one too short yet)."""
        return _open_candidate(self._post)

    def push(self, timestamp_s: float, x_px: float, y_px: float, confidence: float, eyes=None, head=None) -> Fixations:
        """Add one gaze sample; return the fixations this sample closed (often none).

        Parameters
        ----------
        timestamp_s : float
            Seconds; must increase strictly.
        x_px, y_px : float
            World gaze, pixels; NaN marks a lost sample.
        confidence : float
            In [0, 1]; below ``min_confidence`` the sample is unusable.
        eyes : mapping, optional
            Binocular mode (detectors with ``binocular=True``): ``{"eye0": (nx, ny, nz,
            confidence), "eye1": ...}``, each eye's gaze direction in the world-camera frame
            (x right, y down, z forward; any length; NaN = lost), as Pupil's
            ``gaze_normal{e}_*`` columns; confidence None = the row's. The eyes given at the
            first push are the streams; give ``eyes`` with every push from then on (an eye
            missing from a later push is lost in that row).
        head : sequence of 4 floats, optional
            The head (world camera) orientation as a quaternion (x, y, z, w), as the
            ``head_qx .. head_qw`` columns (:mod:`gazeassist.events.head`): gaze is then
            classified relative to the scene (detectors with ``head_compensation=True``).
            Give it with every push (a push without it is classified uncompensated).
        """
        t = float(timestamp_s)
        if not t > self._last_t:
            raise GazeassistError(
                f"streaming timestamps must increase strictly: {t!r} after {self._last_t!r}", row=self._n + 1, column="timestamp_s"
            )
        if head is not None and not self._head:
            head = None
        if (eyes is not None or self._eyes is not None) and self.detector.binocular:
            return self._push_binocular(t, x_px, y_px, confidence, eyes, head)
        self._last_t = t
        x, y, rx, ry, rz, valid = self._world_sample(x_px, y_px, confidence, head)
        row = self._n
        self._n += 1
        if not valid:
            # Unusable rows are skipped, as in batch: they matter only through the time
            # gap they leave before the next usable sample. Once that gap exceeds
            # max_gap_s, the pipeline is finished up to the gap (keeps the delay bounded).
            if self._world_gap(t):
                return self._emit(self._feed(self._classifier.flush()) + self._post.gap(t))
            return _EMPTY_FIX
        self._last_valid_t = t
        self._gap_done = False
        self._pending.append((row, t, x, y, rx, ry, rz))
        done = self._classifier.push(t, rx, ry, rz, True)
        if not done:
            return _EMPTY_FIX
        return self._emit(self._feed(done))

    def _world_sample(self, x_px, y_px, confidence, head=None) -> tuple:
        """(x, y, rx, ry, rz, usable) of one world gaze sample, plain floats."""
        x, y = float(x_px), float(y_px)
        if x == x and y == y and float(confidence) >= self._min_conf:
            rx, ry, rz = self._ray(x, y)
            if head is not None:
                rx, ry, rz = compensate_ray(head, rx, ry, rz)
            return x, y, rx, ry, rz, math.isfinite(rx)
        return x, y, 0.0, 0.0, 0.0, False

    def _world_gap(self, t: float) -> bool:
        """True once (per loss) an unusable stretch exceeds max_gap_s: flush up to it now."""
        if not self._gap_done and t - self._last_valid_t > self.params.max_gap_s:
            self._gap_done = True
            return True
        return False

    def _feed(self, done: list) -> list:
        """Post-process the world labels ``done`` (monocular mode); the rows they close."""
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
        return rows

    def flush(self) -> Fixations:
        """End of stream: finish the samples still in the pipeline; return the last fixations."""
        if self._eyes is not None:
            self._label_world(self._classifier.flush())
            for eye in self._eyes.values():
                self._label_eye(eye, eye["classifier"].flush())
            return self._emit(self._vote() + self._post.flush())
        return self._emit(self._feed(self._classifier.flush()) + self._post.flush())

    # ------------------------------------------------------------------ binocular mode
    def _emit(self, rows: list) -> Fixations:
        if not rows:
            return _EMPTY_FIX
        out = _fixations(rows, self._n_fix)
        self._n_fix += len(rows)
        return out

    def _start_binocular(self, eyes) -> None:
        if self._n:
            raise GazeassistError("binocular streaming needs eyes= from the first push on", row=self._n + 1, column="eyes")
        unknown = [k for k in eyes if k not in EYES]
        if unknown:
            raise GazeassistError(f"unknown eye(s) {unknown}; use {list(EYES)}", column="eyes")
        # An eye the detector cannot classify (I-BMM fitted without it) abstains, as in batch.
        self._eyes = {
            name: {"classifier": self.detector.stream_classifier(name), "rows": deque(), "last_t": math.inf, "gap_done": True}
            for name in EYES
            if name in eyes and self.detector.votes(name)
        }

    def _push_binocular(self, t: float, x_px, y_px, confidence, eyes, head=None) -> Fixations:
        if self._eyes is None:
            self._start_binocular(eyes or {})
        self._last_t = t
        x, y, rx, ry, rz, valid = self._world_sample(x_px, y_px, confidence, head)
        c = float(confidence)
        max_gap = self.params.max_gap_s
        min_conf = self._min_conf
        row = self._n
        self._n += 1
        entry = None
        if valid:
            self._last_valid_t = t
            self._gap_done = False
            self._gap_pending = False  # the time step to this sample closes the runs anyway
            # [row, t, x, y, rx, ry, rz, world label, eye labels still due, eye labels]
            entry = [row, t, x, y, rx, ry, rz, None, 0, []]
            self._votes.append(entry)
            self._await_world.append(entry)
            self._by_row[row] = entry
        elif self._world_gap(t):
            # As in monocular mode; the post-processing hears of the gap once the rows
            # before it are voted on.
            self._label_world(self._classifier.flush())
            self._gap_pending = True
        for name, eye in self._eyes.items():
            e = eyes.get(name) if eyes else None
            ok = False
            if e is not None:
                nx, ny, nz, ec = float(e[0]), float(e[1]), float(e[2]), e[3]
                ec = c if ec is None else float(ec)
                if head is not None:
                    nx, ny, nz = compensate_ray(head, nx, ny, nz)
                norm = math.sqrt(nx * nx + ny * ny + nz * nz)
                ok = math.isfinite(norm) and norm > 0 and ec >= min_conf
            if not ok:
                if not eye["gap_done"] and t - eye["last_t"] > max_gap:
                    eye["gap_done"] = True
                    self._label_eye(eye, eye["classifier"].flush())
                continue
            eye["last_t"] = t
            eye["gap_done"] = False
            if entry is not None:
                entry[8] += 1
            eye["rows"].append(row)
            self._label_eye(eye, eye["classifier"].push(t, nx / norm, ny / norm, nz / norm, True))
        if entry is not None:
            self._label_world(self._classifier.push(t, rx, ry, rz, True))
        return self._emit(self._vote(t))

    def _label_world(self, done: list) -> None:
        for _, label in done:
            self._await_world.popleft()[7] = label

    def _label_eye(self, eye: dict, done: list) -> None:
        rows, by_row = eye["rows"], self._by_row
        for _, label in done:
            entry = by_row.get(rows.popleft())
            if entry is not None:  # rows without usable world gaze are noise whatever the eyes say
                entry[9].append(label)
                entry[8] -= 1

    def _vote(self, t: float | None = None) -> list:
        """Fuse and post-process every leading row whose labels are all in."""
        out: list = []
        votes, post = self._votes, self._post
        while votes and votes[0][7] is not None and votes[0][8] == 0:
            row, ts, x, y, rx, ry, rz, world, _, others = votes.popleft()
            del self._by_row[row]
            label = fuse_vote(world, others)
            if label == NOISE:
                x = y = rx = ry = rz = 0.0
            out.extend(post.push(self._n_world, ts, label, x, y, rx, ry, rz, row))
            self._n_world += 1
        if self._gap_pending and not votes and t is not None:
            self._gap_pending = False
            out.extend(post.gap(t))
        return out
