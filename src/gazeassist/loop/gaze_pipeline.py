"""The loop's gaze half: samples -> streaming detector -> streaming labeler -> gaze goal stream.

:class:`GazePipeline` holds the gaze samples that have arrived (tracker clock), the
keypoint detections (:class:`KeypointStore`), the streaming fixation detector (fitted on
the first ``calibration_s`` of gaze, which is then replayed through it), the streaming
labeler and the gaze goal model's stream. :meth:`GazePipeline.advance` processes every
sample older than a limit and returns the labeled fixations it closed.

Fits and the control step
-------------------------
Two fits happen while a session runs: the detector's calibration fit and the HMM
labeler's refits. ``fits`` chooses where they run:

- ``"inline"`` — in the step that needs them, exactly when the schedule says (the result
  is a pure function of the inputs: the study's closed loop and replays are reproducible
  and equal step for step);
- ``"background"`` — in a worker process (``"thread"``: a worker thread), submitted when
  due; the pipeline keeps going with the state in force (the generic labeler parameters,
  or buffering gaze until the detector is fitted) and swaps the fitted state in, whole,
  at the first step after the fit is done. The step never waits for a fit. After the
  detector's calibration, the buffered samples are replayed at most ``catch_up_samples``
  per step so that the catch-up does not become a long step either.

Labeling a closed fixation, and the control step
------------------------------------------------
Labeling one fixation is three stages: (1) its record (the gaze samples and keypoint
frames inside it) and their rays, (2) the labeler's filter step, (3) the gaze goal
stream. Inline, all three run in the step in which the detector closes the fixation, so
replays stay exact. With background or thread fits (``stage_fixations`` default) stage 1
runs in that step (it reads gaze and frames about to be pruned) and stages 2 and 3 in
the next two steps, one stage per step: a closing step costs about a third of the
labeling instead of all of it (it set the loop's p99). What changes, and only that: a
labeled fixation (its label, probabilities, gaze belief, and what the fusion and the
concerns receive) is returned by :meth:`GazePipeline.advance` two control steps after the
step in which it closed (one, when more than two fixations wait: a burst is caught up
in the next step); its values are those the inline pipeline computes (tested), and every
fixation still goes through the labeler and the gaze stream in time order. At 40 Hz
control that is 50 ms more gaze latency, at 100 Hz 20 ms, beside the detector's own
delay of up to ~0.35 s.
"""

from __future__ import annotations

import bisect
import concurrent.futures as cf
import math
import os
import warnings
from array import array
from collections import deque
from typing import Sequence

import numpy as np

from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples

#: Where fits run (module docstring).
FITS = ("inline", "background", "thread")
#: Keypoint frames kept behind the newest closed fixation, s (fixations last at most ~1 s;
#: the detector may close one a few hundred ms after its end).
KEYPOINT_MEMORY_S = 10.0


class KeypointStore:
    """Keypoint detections arriving in time order; the frames inside a fixation, by name.

    Per name, the times and the interleaved (x, y) pixels are flat ``array('d')`` buffers:
    a fixation's lookup bisects the times and touches only the frames inside it, so its
    cost does not grow with the :data:`KEYPOINT_MEMORY_S` of frames held (rebuilding whole
    arrays per lookup cost ~0.5 ms per name at 30 Hz x 10 s), and pruning is a memmove
    that frees no Python objects.
    """

    def __init__(self, names: Sequence[str], frame_tolerance_s: float = 1.0 / 30.0) -> None:
        self.names = list(names)
        self._t: dict[str, array] = {n: array("d") for n in self.names}
        self._xy: dict[str, array] = {n: array("d") for n in self.names}  # x0, y0, x1, y1, ...
        self.tolerance_s = float(frame_tolerance_s)
        self.n_rejected = 0  # rows out of time order or not finite
        self._pruned_s = -math.inf

    def add(self, t: Sequence[float], name: Sequence[str], x: Sequence[float], y: Sequence[float]) -> None:
        for ti, ni, xi, yi in zip(t, name, x, y):
            ni = str(ni)
            if ni in self._t and xi == xi and yi == yi:
                ti = float(ti)
                ts = self._t[ni]
                if not (ti == ti and abs(ti) < 1e12 and abs(xi) < 1e9 and abs(yi) < 1e9) or (ts and ti < ts[-1]):
                    self.n_rejected += 1
                    continue
                ts.append(ti)
                xy = self._xy[ni]
                xy.append(float(xi))
                xy.append(float(yi))

    def prune(self, before_s: float) -> None:
        """Forget frames older than ``before_s`` (a session runs for hours: the store stays small).

        Runs once ``before_s`` has moved a second past the last prune (frames kept a little
        longer change no lookup: they are far older than any fixation still to close).
        """
        if before_s < self._pruned_s + 1.0:
            return
        self._pruned_s = before_s
        for n in self.names:
            ts = self._t[n]
            k = bisect.bisect_left(ts, before_s)
            if k:
                del ts[:k]
                del self._xy[n][:2 * k]

    def _frames(self, n: str, start_s: float, end_s: float, mid: float, now_s: float) -> tuple[int, int]:
        """Rows [a, b) of ``n``'s frames for a fixation: those in [start, end], else the
        first of least ``|t - middle|`` (what ``argmin`` over all frames picks) if within
        tolerance and not after ``now_s``; (0, 0) for none."""
        t = self._t[n]
        if not t:
            return 0, 0
        a = bisect.bisect_left(t, start_s)
        b = bisect.bisect_right(t, end_s)
        if b > a:
            return a, b
        j = _nearest(t, mid)
        if abs(t[j] - mid) <= self.tolerance_s and t[j] <= now_s:
            return j, j + 1
        return 0, 0

    def during(self, start_s: float, end_s: float, now_s: float) -> dict[str, np.ndarray]:
        """name -> (f, 2) pixels of the frames in [start, end] (else the nearest within tolerance of the middle)."""
        out = {}
        mid = 0.5 * (start_s + end_s)
        for n in self.names:
            a, b = self._frames(n, start_s, end_s, mid, now_s)
            if b > a:
                out[n] = np.frombuffer(self._xy[n][2 * a:2 * b], dtype=np.float64).reshape(-1, 2)
        return out

    def during_packed(self, start_s: float, end_s: float, now_s: float):
        """:meth:`during` as one :class:`~gazeassist.labeling.PackedKeypoints` (same frames, same order)."""
        from gazeassist.labeling import PackedKeypoints

        rows = array("d")
        index: list[int] = []
        counts: list[int] = []
        mid = 0.5 * (start_s + end_s)
        for i, n in enumerate(self.names):
            a, b = self._frames(n, start_s, end_s, mid, now_s)
            if b > a:
                rows.extend(self._xy[n][2 * a:2 * b])
                index.append(i)
                counts.append(b - a)
        return PackedKeypoints(np.frombuffer(rows, dtype=np.float64).reshape(-1, 2), tuple(index), tuple(counts))


def _nearest(t: list[float], mid: float) -> int:
    """Index of the first element of least ``abs(t[i] - mid)`` in the sorted list ``t`` (``np.argmin`` semantics)."""
    k = bisect.bisect_left(t, mid)  # t[:k] < mid <= t[k:]: |t - mid| falls up to k - 1, rises from k
    if k == 0:
        return 0
    left = k - 1
    d = abs(t[left] - mid)
    # equal distances further left (repeated times, or rounding of t - mid): argmin takes the first
    while left > 0 and abs(t[left - 1] - mid) == d:
        left -= 1
    if k < len(t) and abs(t[k] - mid) < d:
        return k
    return left


def _fit_detector(name: str, b: np.ndarray, camera):
    """The detector's calibration fit (module level: picklable for a worker process)."""
    from gazeassist.events import make_detector

    gaze = GazeSamples(b[:, 0], b[:, 1], b[:, 2], b[:, 3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        return make_detector(name).fit(gaze, camera)


#: Niceness of the background fit worker process. The refits need not be quick (the
#: parameters in force stay until they are done), the control step must be: at 19 the
#: scheduler gives a core to the control process (and to anything else) before the worker,
#: so on a busy machine a refit slows down instead of preempting the loop. On the loaded
#: 2-core machine of ``bench loop`` this took the loop's wall p99 from 4.4 to 1.5-1.8 ms,
#: but refits then no longer kept up with the bench's unpaced (~70x real time) simulation,
#: which therefore runs its worker at 0 (the worst case for the loop).
WORKER_NICE = 19


def make_executor(fits: str, *, worker_nice: int | None = None):
    """The worker of ``fits`` (None for inline): one process (spawned; niceness ``worker_nice``,
    default :data:`WORKER_NICE`) or one thread."""
    if fits not in FITS:
        raise GazeassistError(f"fits must be one of {', '.join(FITS)}, got {fits!r}", column="fits")
    if fits == "inline":
        return None
    if fits == "thread":
        return cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="gazeassist-fit")
    import multiprocessing as mp

    nice = WORKER_NICE if worker_nice is None else int(worker_nice)
    ex = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"), initializer=_warm_up, initargs=(nice,))
    # Start the worker now: a spawned interpreter that re-imports the main module and the
    # fitting stack (scikit-learn, scipy) takes seconds, more on a loaded machine (11 s
    # seen under load 12 in `live --robot sim`, which then closed its first fixation at
    # the end of a 13 s trial). Started with the loop, it is ready by the first fit.
    ex.submit(_ready)
    return ex


_CALIBRATION_POOL: cf.ThreadPoolExecutor | None = None


def _calibration_thread() -> cf.ThreadPoolExecutor:
    """One shared thread for the detectors' calibration fits (created on first use)."""
    global _CALIBRATION_POOL
    if _CALIBRATION_POOL is None:
        _CALIBRATION_POOL = cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="gazeassist-calibration")
    return _CALIBRATION_POOL


def _forget_calibration_thread() -> None:
    """In a forked child: drop the inherited pool. The child has the pool object but not its
    thread (fork copies only the forking thread), so a fit submitted to it would never run and
    the detector would never calibrate; the child starts its own thread on first use."""
    global _CALIBRATION_POOL
    _CALIBRATION_POOL = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_calibration_thread)


def _warm_up(nice: int = 0) -> None:
    """Worker initializer: lower its CPU priority by ``nice``, and import what the fits need, once,
    before the first fit arrives."""
    if nice:
        import os

        try:
            os.nice(int(nice))
        except (AttributeError, OSError):  # no nice (Windows) or not permitted: run as is
            pass
    import gazeassist.events  # noqa: F401
    import gazeassist.labeling  # noqa: F401


def _ready() -> bool:
    return True


class GazePipeline:
    """Gaze samples -> fixations -> labels -> gaze goal belief (module docstring).

    Parameters
    ----------
    goals, camera, keypoint_names: the scene.
    gaze_model: a fitted gaze goal model (``stream(goals)``).
    detector: streaming detector method name (``gazeassist.events``).
    calibration_s: seconds of the first gaze the detector is fitted on.
    labeler_params: keyword arguments of :class:`~gazeassist.labeling.StreamingLabeler`.
    executor: where fits run (``None``: inline); see :func:`make_executor`.
    catch_up_samples: background mode: buffered samples replayed per step after calibration.
    stage_fixations: spread each closed fixation's labeling over three steps (module
        docstring); default: with an executor (background and thread fits), not inline.
    """

    def __init__(self, goals, camera, keypoint_names: Sequence[str], gaze_model, *, detector: str = "ibmm",
                 calibration_s: float = 1.5, labeler_params: dict | None = None, executor=None,
                 catch_up_samples: int = 48, stage_fixations: bool | None = None) -> None:
        from gazeassist.labeling import StreamingLabeler

        self.camera = camera
        self.keypoint_names = [str(k) for k in keypoint_names]
        self.gaze_model = gaze_model
        self.stream = gaze_model.stream(goals)
        self.executor = executor
        params = dict(labeler_params or {})
        if executor is not None:
            params["refit_executor"] = executor
        self.labeler = StreamingLabeler(camera, self.keypoint_names, **params)
        self.keypoints = KeypointStore(self.keypoint_names)
        self.detector_name = detector
        self.calibration_s = float(calibration_s)
        self.catch_up_samples = int(catch_up_samples)
        self._g_t: list[np.ndarray] = []
        self._g_x: list[np.ndarray] = []
        self._g_y: list[np.ndarray] = []
        self._g_c: list[np.ndarray] = []
        self._chunk = 0
        self._pos = 0
        self._sd = None
        self._calib: list[tuple[float, float, float, float]] = []
        self._replay: deque = deque()  # background mode: calibration samples still to push
        self._fit_future = None
        # the gaze of the last ~2 fixations: times (for bisection) and (x, y) pixels
        self._recent_t = array("d")
        self._recent_xy = array("d")  # x0, y0, x1, y1, ...
        self.n_calibration_failures = 0
        # staged: a closed fixation's labeling is spread over this step and the next two
        # (module docstring); inline: all of it in the step in which the detector closed it
        self.staged = (executor is not None) if stage_fixations is None else bool(stage_fixations)
        self._pending: deque = deque()  # staged mode: fixations' stage generators, oldest first
        self.n_fixation_stages = 0  # stages run so far (the bench's "fixation work" steps)
        self.last_sample_t_s: float | None = None  # tracker clock, newest sample received
        self.n_rejected_samples = 0
        self._open_cache: tuple | None = None  # ((start_s, newest frame rows), label) of the open fixation
        self._open_ray = None  # the camera's per-pixel ray function, made at first use

    # ------------------------------------------------------------------ inputs
    def add_gaze(self, t_s, x_px, y_px, confidence) -> None:
        """Samples as they arrive (tracker clock). Samples out of time order are dropped (counted)."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        x = np.asarray(x_px, dtype=float).reshape(-1)
        y = np.asarray(y_px, dtype=float).reshape(-1)
        c = np.asarray(confidence, dtype=float).reshape(-1)
        if not len(t):
            return
        last = self.last_sample_t_s
        ok = np.isfinite(t) & (np.abs(t) < 1e12)
        # a sample at or before the previous one (a clock jump backwards, a resent packet)
        # cannot be pushed through a streaming detector: dropped
        if last is not None or not np.all(np.diff(t[ok]) > 0):
            # the newest time before each sample: the last one pushed before this call included
            # (a late sample after an earlier late one in the same call is still late)
            start = last if last is not None else -np.inf
            prev = np.maximum.accumulate(np.concatenate([[start], np.where(ok, t, -np.inf)]))[:-1]
            ok &= t > prev
        # absurd pixels become lost samples rather than poisoning velocities
        bad_xy = ~(np.abs(x) < 1e7) | ~(np.abs(y) < 1e7)
        if bad_xy.any():
            x = np.where(bad_xy, np.nan, x)
            y = np.where(bad_xy, np.nan, y)
        c = np.where(np.isfinite(c), np.clip(c, 0.0, 1.0), 0.0)
        if not ok.all():
            self.n_rejected_samples += int((~ok).sum())
            t, x, y, c = t[ok], x[ok], y[ok], c[ok]
        if not len(t):
            return
        self.last_sample_t_s = float(t[-1])
        self._g_t.append(t)
        self._g_x.append(x)
        self._g_y.append(y)
        self._g_c.append(c)

    # ------------------------------------------------------------------ fixations
    def _fixations_closed(self, t: float, x: float, y: float, c: float) -> Fixations | None:
        if self._sd is None:
            self._calib.append((t, x, y, c))
            if self._fit_future is not None or t - self._calib[0][0] < self.calibration_s:
                return None
            return self._calibrate()
        return self._sd.push(t, x, y, c)

    def _calibrate(self) -> Fixations | None:
        b = np.array(self._calib, dtype=float)
        if self.executor is not None:
            # The detector's one calibration fit (a mixture over ~1.5 s of gaze, tens of ms)
            # runs on a thread, not in the worker process: a spawned worker can still be
            # starting (seconds under load), and all gaze would wait for it.
            self._fit_future = _calibration_thread().submit(_fit_detector, self.detector_name, b, self.camera)
            return None
        try:
            det = _fit_detector(self.detector_name, b, self.camera)
        except GazeassistError:
            self._calibration_failed()
            return None
        return self._start_detector(det)

    def _calibration_failed(self) -> None:
        # too little usable gaze yet: keep buffering and try again a second later
        self.n_calibration_failures += 1
        self.calibration_s += 1.0

    def _start_detector(self, det) -> Fixations | None:
        from gazeassist.events import StreamingDetector

        self._sd = StreamingDetector(det, self.camera)
        if self.executor is not None:
            self._replay.extend(self._calib)
            self._calib = []
            return None
        closed = [self._sd.push(*row) for row in self._calib]
        self._calib = []
        return _concat([f for f in closed if len(f)])

    def _collect_fit(self) -> None:
        """Background mode: swap the fitted detector in once its fit is done (never waits)."""
        fut = self._fit_future
        if fut is None or not fut.done():
            return
        self._fit_future = None
        try:
            det = fut.result()
        except Exception:  # noqa: BLE001 - too little usable gaze, or the worker failed: try again later
            self._calibration_failed()
            return
        self._start_detector(det)

    @property
    def calibrated(self) -> bool:
        return self._sd is not None

    @property
    def fit_pending(self) -> bool:
        """A fit (detector calibration or labeler refit) is running in the background."""
        lab = getattr(self.labeler, "_hmm", None)
        return self._fit_future is not None or bool(lab is not None and getattr(lab, "refit_pending", False))

    def _label_stages(self, s: float, e: float, x: float, y: float, now_s: float):
        """One closed fixation through the labeler and the gaze goal stream, in three stages.

        A generator: stage 1 (the record: its gaze samples and keypoint frames, and their
        rays) runs at the first ``next``; stage 2 (the labeler's filter step) at the
        second; stage 3 (the gaze goal stream) at the third, which returns (StopIteration)
        the labeled fixation's dict. Stage 1 must run before the store and the recent gaze
        are pruned; the others need only what stage 1 kept.
        """
        from gazeassist.labeling import FixationRecord

        rt = self._recent_t
        # the samples with s <= t <= e (times increase strictly)
        a, b = bisect.bisect_left(rt, s), bisect.bisect_right(rt, e)
        gaze = np.frombuffer(self._recent_xy[2 * a:2 * b], dtype=np.float64).reshape(-1, 2)
        rec = FixationRecord(s, e, gaze, self.keypoints.during_packed(s, e, now_s), x, y)
        g, kp = self.labeler.rays(rec)
        self.n_fixation_stages += 1
        yield
        res = self.labeler.push_rays(s, e, g, kp)
        self.n_fixation_stages += 1
        yield
        probs = {n: float(p) for n, p in zip(self.keypoint_names, res.probabilities)}
        belief = self.stream.push(s, e, res.label, probs)
        self.n_fixation_stages += 1
        return {"start_s": s, "end_s": e, "x_px": x, "y_px": y, "label": res.label, "p": probs, "belief": belief}

    @staticmethod
    def _next_stage(gen) -> dict | None:
        """Run a fixation's next stage; its dict once the last stage has run, else None."""
        try:
            next(gen)
        except StopIteration as done:
            return done.value
        return None

    def _closed(self, fix: Fixations | None, t: float, out: list) -> None:
        if fix is not None and len(fix):
            for i in range(len(fix)):
                gen = self._label_stages(float(fix.start_s[i]), float(fix.end_s[i]), float(fix.x_px[i]), float(fix.y_px[i]), t)
                self._next_stage(gen)  # stage 1 now: it reads the gaze and frames pruned below
                if self.staged:
                    self._pending.append(gen)
                else:
                    while (f := self._next_stage(gen)) is None:
                        pass
                    out.append(f)
            # keypoint frames older than the longest fixation plus the frame tolerance can
            # serve no fixation still to close (samples arrive in time order)
            self.keypoints.prune(float(fix.end_s[-1]) - KEYPOINT_MEMORY_S)
            # keep the gaze of the last ~2 fixations' worth (max fixation 1 s, cut pieces)
            k = bisect.bisect_left(self._recent_t, float(fix.end_s[-1]) - 0.05)
            del self._recent_t[:k]
            del self._recent_xy[:2 * k]

    def _run_pending(self, out: list) -> None:
        """Staged mode: the pending fixations' next stage, one per step (all of them when
        more than two fixations wait: never a growing backlog); finished ones to ``out``."""
        budget = 1 if len(self._pending) <= 2 else 2 * len(self._pending)
        while self._pending and budget > 0:
            budget -= 1
            f = self._next_stage(self._pending[0])
            if f is not None:
                self._pending.popleft()
                out.append(f)

    def open_fixation(self) -> dict | None:
        """The fixation in progress (the detector's :attr:`~gazeassist.events.StreamingDetector.open_fixation`)
        with a provisional label, or None.

        A dict ``start_s, end_s`` (its last sample so far), ``dwell_s, x_px, y_px, label, p``.
        The label is position-only: the keypoint nearest in angle (1 − cos) to its mean gaze
        (the detector's mean pixel) in each keypoint's newest frame inside it (``none`` if
        none is visible). The labeler itself is not asked: its filter step would take the
        fixation into its history before it has closed. Once the fixation closes, its
        labeled dict from :meth:`advance` replaces this. The label is computed on one ray
        per keypoint, and only again when a new keypoint frame falls inside the fixation (the full record's rays at every step cost a third of a simulated
        trial's time).
        """
        if self._sd is None or self._replay:
            return None
        o = self._sd.open_fixation
        if o is None:
            return None
        store = self.keypoints
        mid = 0.5 * (o.start_s + o.end_s)
        frames = [store._frames(n, o.start_s, o.end_s, mid, o.end_s) for n in self.keypoint_names]
        key = (o.start_s, tuple(f[1] for f in frames))
        cached = self._open_cache
        if cached is not None and cached[0] == key:
            label = cached[1]  # no new keypoint frame since: the label stands (the mean moves little in a fixation)
        else:
            label = self._nearest_keypoint(o.x_px, o.y_px, frames)
            self._open_cache = (key, label)
        return {"start_s": o.start_s, "end_s": o.end_s, "dwell_s": o.dwell_s, "x_px": o.x_px, "y_px": o.y_px,
                "label": label, "p": {n: float(n == label) for n in self.keypoint_names}}

    def _nearest_keypoint(self, x_px: float, y_px: float, frames: list[tuple[int, int]]) -> str:
        """The keypoint whose newest frame in ``frames`` (rows per name) is nearest in angle to the pixel."""
        if self._open_ray is None:
            self._open_ray = self.camera.ray_function()  # plain floats, as the detector's per-sample path
        ray = self._open_ray
        gx, gy, gz = ray(x_px, y_px)
        label, best = "none", -math.inf
        for n, (a, b) in zip(self.keypoint_names, frames):
            if b > a:
                xy = self.keypoints._xy[n]
                kx, ky, kz = ray(xy[2 * b - 2], xy[2 * b - 1])
                c = gx * kx + gy * ky + gz * kz  # unit rays: the largest cosine is the smallest 1 - cos
                if c > best:  # NaN (a ray outside the calibrated field) never wins
                    label, best = n, c
        return label

    @property
    def n_pending_fixations(self) -> int:
        """Staged mode: closed fixations whose labeling has not finished yet."""
        return len(self._pending)

    def advance(self, limit_s: float) -> list[dict]:
        """Process every sample older than ``limit_s`` (tracker clock); the labeled fixations closed.

        Each fixation is a dict: ``start_s, end_s, x_px, y_px, label, p`` (keypoint ->
        probability) and ``belief`` (the gaze goal stream's belief after it).
        """
        out: list[dict] = []
        if self._pending:
            self._run_pending(out)
        if self.executor is not None:
            self._collect_fit()
            budget = self.catch_up_samples
            while self._replay and budget > 0:
                row = self._replay.popleft()
                budget -= 1
                self._closed(self._sd.push(*row), row[0], out)
            if self._replay:
                # still catching up: new samples wait (time order through the detector)
                return out
        while self._chunk < len(self._g_t):
            ts = self._g_t[self._chunk]
            xs, ys, cs = self._g_x[self._chunk], self._g_y[self._chunk], self._g_c[self._chunk]
            while self._pos < len(ts):
                t = float(ts[self._pos])
                if not t < limit_s:
                    return out
                x, y, c = float(xs[self._pos]), float(ys[self._pos]), float(cs[self._pos])
                self._pos += 1
                self._recent_t.append(t)
                self._recent_xy.append(x)
                self._recent_xy.append(y)
                self._closed(self._fixations_closed(t, x, y, c), t, out)
                if self._replay:
                    return out
            # drop what has been processed (a live session runs for hours)
            self._g_t[self._chunk] = self._g_x[self._chunk] = self._g_y[self._chunk] = self._g_c[self._chunk] = None
            self._chunk += 1
            self._pos = 0
        return out


def _concat(closed: list[Fixations]) -> Fixations | None:
    if not closed:
        return None
    if len(closed) == 1:
        return closed[0]
    return Fixations(np.concatenate([f.start_s for f in closed]), np.concatenate([f.end_s for f in closed]),
                     np.concatenate([f.x_px for f in closed]), np.concatenate([f.y_px for f in closed]))
