"""The detector contract, the registry of detectors by name, and the detection result.

A detector is configured in ``__init__`` (keyword-only parameters, units in names),
learns in :meth:`Detector.fit` (the nominal sample period, and for I-BMM the mixture),
and answers in :meth:`Detector.predict`. Subclasses supply only the per-sample
classification, in two forms that implement the same rule: ``classify`` over arrays
(batch) and ``stream_classifier`` sample by sample (see :mod:`gazeassist.events.streaming`).
Everything after the classification is :mod:`gazeassist.events.postprocess`.
"""

from __future__ import annotations

import inspect
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, ClassVar

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples, SampleEvents
from gazeassist.events.binocular import WORLD, eye_streams, fuse_votes, world_stream
from gazeassist.events.head import head_quaternions
from gazeassist.events.postprocess import EVENT_NAMES, FIX, NOISE, PURSUIT, BatchFixations, PostProcessParams, postprocess
from gazeassist.events.pursuit import PURSUIT_SPEED_DEG_S, PURSUIT_WINDOW_S, split_pursuit

#: Detectors by name, filled by :func:`register`.
REGISTRY: dict[str, type["Detector"]] = {}
#: Format tag of saved detector files.
FORMAT = "gazeassist-detector/1"


def register(name: str) -> Callable[[type], type]:
    """Class decorator: make a detector available to ``make_detector(name)``."""

    def deco(cls: type) -> type:
        cls.name = name
        REGISTRY[name] = cls
        return cls

    return deco


@dataclass(frozen=True)
class DetectionResult:
    """What a detector found in one gaze recording.

    Attributes
    ----------
    fixations : Fixations
        In time order; ``extra`` holds ``fixation_id`` (int), ``duration_s``,
        ``n_samples`` (rows spanned, int), ``start_index`` and ``end_index`` (int, rows of
        the input gaze, end exclusive).
    events : SampleEvents
        One row per input gaze row, same order: ``fixation``, ``saccade`` or ``noise``;
        velocity detectors also label post-saccadic oscillations ``pso`` (DESIGN.md allows
        it; ``pso_velocity_fraction=None`` turns it off).
    """

    fixations: Fixations
    events: SampleEvents


def sample_period_s(timestamp_s: np.ndarray) -> float:
    """Nominal sample period: the median time step, seconds (0.01 for fewer than 2 samples)."""
    if len(timestamp_s) < 2:
        return 0.01
    return float(np.median(np.diff(timestamp_s)))


def warn_gap_below_period(max_gap_s: float, sample_period_s: float, *, stacklevel: int = 2) -> None:
    """DataWarning when ``max_gap_s`` is not longer than the sample period (seconds).

    Consecutive samples further apart than ``max_gap_s`` are not linked: with a gap at or
    below the period (most) steps break the link, so velocity, I-DT windows and fixations
    are lost and (nearly) every sample becomes noise. Not an error: a recording with a
    long median step may still be meant that way, and the result stays well defined.
    """
    if max_gap_s <= sample_period_s:
        warnings.warn(
            f"max_gap_s={max_gap_s:g} s is not longer than the sample period ({sample_period_s:g} s, the median "
            "time step): consecutive samples are not linked, so (nearly) every sample becomes noise; "
            f"use max_gap_s > {sample_period_s:g} s (default 0.075)",
            DataWarning,
            stacklevel=stacklevel,
        )


def check_gaze(gaze: GazeSamples) -> None:
    """Reject gaze a detector cannot use: bad timestamps or confidence (names the row)."""
    t = gaze.timestamp_s
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GazeassistError(f"timestamp is not finite ({int(bad.sum())} such rows)", row=i + 1, column="timestamp_s")
    if len(t) > 1:
        d = np.diff(t)
        if (d <= 0).any():
            i = int(np.flatnonzero(d <= 0)[0])
            raise GazeassistError(
                f"timestamps must be strictly increasing: {float(t[i + 1])!r} after {float(t[i])!r}", row=i + 2, column="timestamp_s"
            )
    c = gaze.confidence
    bad = ~(np.isfinite(c) & (c >= 0) & (c <= 1))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GazeassistError(f"confidence must be in [0, 1], got {float(c[i])!r}", row=i + 1, column="confidence")
    inf = np.isinf(gaze.x_px) | np.isinf(gaze.y_px)
    if inf.any():
        i = int(np.flatnonzero(inf)[0])
        raise GazeassistError("gaze position is infinite (use NaN for a lost sample)", row=i + 1, column="x_px")


#: Gaze farther outside the image than this fraction of its size is implausible.
OUTSIDE_MARGIN = 0.5
#: More than this fraction of implausible samples means the camera does not fit the gaze.
OUTSIDE_FRACTION = 0.05


def check_camera_matches(gaze: GazeSamples, camera: CameraModel, *, min_confidence: float = 0.6) -> int:
    """Reject a camera whose image the gaze does not fit (wrong resolution or camera).

    Only the samples a detector uses are checked: lost samples and those below
    ``min_confidence`` (the detector's noise rule, default 0.6) are left out, because a
    tracker's low-confidence guesses land anywhere (a real Capture recording had 648 of
    5125 far outside, all below 0.6, median 0).

    Raises :class:`GazeassistError` when more than 5 % of the checked gaze positions lie
    beyond half an image width/height outside the image, naming the counts, ranges and
    how many samples were left out. (A little outside is normal: gaze near the edge,
    calibration extrapolation.) Returns the number of samples left out (lost or below
    ``min_confidence``).
    """
    conf = np.nan_to_num(np.asarray(gaze.confidence, dtype=float), nan=0.0)
    lost = gaze.lost
    low = ~lost & (conf < min_confidence)
    ok = ~lost & ~low
    n_out = int((~ok).sum())
    if not ok.any():
        return n_out
    x, y = gaze.x_px[ok], gaze.y_px[ok]
    mx, my = OUTSIDE_MARGIN * camera.width, OUTSIDE_MARGIN * camera.height
    far = (x < -mx) | (x > camera.width + mx) | (y < -my) | (y > camera.height + my)
    if far.mean() > OUTSIDE_FRACTION:
        first = int(np.flatnonzero(ok)[np.flatnonzero(far)[0]])
        raise GazeassistError(
            f"camera ({camera.width}x{camera.height} px) does not match the gaze: {int(far.sum())} of {int(ok.sum())} "
            f"gaze positions lie far outside the image (x {np.min(x):.0f}..{np.max(x):.0f}, y {np.min(y):.0f}..{np.max(y):.0f} px); "
            f"first at gaze row {first + 1}; left out of the check: {int(lost.sum())} lost and {int(low.sum())} "
            f"low-confidence (< {min_confidence:g}) samples. Is it the camera of this recording, at this resolution?"
        )
    return n_out


def _fixations(fb, n_rows: int) -> Fixations:
    n = len(fb.start_index)
    return Fixations(
        fb.start_s,
        fb.end_s,
        fb.x_px,
        fb.y_px,
        {
            "fixation_id": np.arange(n, dtype=np.int64),
            "duration_s": fb.end_s - fb.start_s,
            "n_samples": (fb.end_index - fb.start_index).astype(np.int64),
            "start_index": fb.start_index.astype(np.int64),
            "end_index": fb.end_index.astype(np.int64),
        },
    )


def sample_events(timestamp_s: np.ndarray, codes: np.ndarray) -> SampleEvents:
    """SampleEvents from label codes into the fixed vocabulary ``EVENT_NAMES``.

    ``EVENT_NAMES`` is a numpy string array, which the SampleEvents constructor keeps as
    it is (no element-wise conversion), so this costs one gather (~45 ms on 4.3 M rows).
    """
    return SampleEvents(timestamp_s, EVENT_NAMES[codes])


class Detector:
    """Base class of the fixation detectors (I-VT, I-DT, I-BMM).

    Parameters (all keyword-only; see :class:`~gazeassist.events.postprocess.PostProcessParams`)
    ----------
    min_confidence : float, default 0.6
        Samples with lower confidence are noise.
    max_gap_s : float, default 0.075
        Longest gap (blink, loss, dropped rows) a fixation may span, seconds.
    max_hole_s : float, default 0.012
        Longest saccade blip filled inside a fixation / fixation blip inside a saccade, s.
    merge_angle_deg : float, default 0.75
        Largest direction change between two fixation fragments that merge, degrees.
    merge_window_s : float, default 0.05
        Stretch at a fragment's end/start whose mean direction is compared, seconds.
    min_duration_s : float, default 0.1
        Shortest fixation kept, seconds.
    max_duration_s : float, default 1.0
        Longer fixations are cut into pieces no longer than this, seconds.
    binocular : bool, default True
        Also classify per-eye streams when the gaze has per-eye columns, and fuse by vote
        (:mod:`gazeassist.events.binocular`). Streaming does the same when its pushes
        carry ``eyes=`` (see :class:`~gazeassist.events.StreamingDetector`).
    head_compensation : bool, default True
        When the gaze has head-orientation columns (``head_qx, head_qy, head_qz, head_qw``,
        :mod:`gazeassist.events.head`), detect on gaze relative to the scene: a head turn
        with the eyes on one target (VOR) is then a fixation. Streaming: ``head=`` per push.
    pursuit_speed_deg_s : float or None, default 5.0
        In the per-sample events, fixation samples whose centred ``pursuit_window_s`` moves
        the gaze faster than this (net, deg/s) are ``pursuit`` (slow smooth pursuit,
        :mod:`gazeassist.events.pursuit`); ``None`` turns it off. Fixations are unaffected.
    pursuit_window_s : float, default 0.2
        The window that net speed is measured over, seconds.
    """

    name: ClassVar[str] = ""
    #: Whether ``fit`` looks at the gaze itself (I-BMM) or only at its sample period.
    fits_on_data: ClassVar[bool] = False

    def __init__(
        self,
        *,
        min_confidence: float = 0.6,
        max_gap_s: float = 0.075,
        max_hole_s: float = 0.012,
        merge_angle_deg: float = 0.75,
        merge_window_s: float = 0.05,
        min_duration_s: float = 0.1,
        max_duration_s: float = 1.0,
        binocular: bool = True,
        head_compensation: bool = True,
        pursuit_speed_deg_s: float | None = PURSUIT_SPEED_DEG_S,
        pursuit_window_s: float = PURSUIT_WINDOW_S,
    ) -> None:
        self.post = PostProcessParams(
            min_confidence=float(min_confidence),
            max_gap_s=float(max_gap_s),
            max_hole_s=float(max_hole_s),
            merge_angle_deg=float(merge_angle_deg),
            merge_window_s=float(merge_window_s),
            min_duration_s=float(min_duration_s),
            max_duration_s=float(max_duration_s),
        )
        self.binocular = bool(binocular)
        self.head_compensation = bool(head_compensation)
        if pursuit_speed_deg_s is not None and not pursuit_speed_deg_s > 0:
            raise GazeassistError(f"pursuit_speed_deg_s must be > 0 (or None: off), got {pursuit_speed_deg_s}", column="pursuit_speed_deg_s")
        if not pursuit_window_s > 0:
            raise GazeassistError(f"pursuit_window_s must be > 0, got {pursuit_window_s}", column="pursuit_window_s")
        self.pursuit_speed_deg_s = None if pursuit_speed_deg_s is None else float(pursuit_speed_deg_s)
        self.pursuit_window_s = float(pursuit_window_s)
        self.sample_period_s_: float | None = None
        # Per-call scratch (e.g. velocities) shared by fit and predict inside fit_predict.
        self._scratch: dict | None = None

    # ------------------------------------------------------------------ parameters
    @classmethod
    def param_names(cls) -> list[str]:
        """Every keyword parameter the detector takes (its own and the shared ones)."""
        names: list[str] = []
        for klass in cls.__mro__:
            if "__init__" in klass.__dict__:
                for p in inspect.signature(klass.__dict__["__init__"]).parameters.values():
                    if p.kind is p.KEYWORD_ONLY and p.name not in names:
                        names.append(p.name)
        return names

    def get_params(self) -> dict:
        out = self.post.to_dict()
        out["binocular"] = self.binocular
        out["head_compensation"] = self.head_compensation
        out["pursuit_speed_deg_s"] = self.pursuit_speed_deg_s
        out["pursuit_window_s"] = self.pursuit_window_s
        out.update(self._own_params())
        return out

    def _own_params(self) -> dict:
        return {}

    # ------------------------------------------------------------------ the contract
    @property
    def is_fitted(self) -> bool:
        return self.sample_period_s_ is not None

    def _streams(self, gaze: GazeSamples, camera: CameraModel) -> dict:
        head = head_quaternions(gaze) if self.head_compensation else None
        streams = {WORLD: world_stream(gaze, camera, self.post.min_confidence, head)}
        if self.binocular:
            streams.update(eye_streams(gaze, camera, self.post.min_confidence, head))
        return streams

    def fit(self, gaze: GazeSamples, camera: CameraModel) -> "Detector":
        """Learn the nominal sample period (and the detector's own state) from ``gaze``."""
        check_gaze(gaze)
        self._learn_period(gaze.timestamp_s)
        if self.fits_on_data:
            self._fit_streams(self._streams(gaze, camera), gaze.timestamp_s)
        return self

    def fit_predict(self, gaze: GazeSamples, camera: CameraModel, *, checked: bool = False) -> DetectionResult:
        """``fit(gaze, camera).predict(gaze, camera)``, computing rays and velocities once.

        ``checked=True`` skips :func:`check_gaze` when the caller has just run it.
        """
        if not checked:
            check_gaze(gaze)
        self._learn_period(gaze.timestamp_s)
        streams = self._streams(gaze, camera)
        self._scratch = {}
        try:
            if self.fits_on_data:
                self._fit_streams(streams, gaze.timestamp_s)
            return self._predict_streams(gaze, streams)
        finally:
            self._scratch = None

    def _learn_period(self, timestamp_s: np.ndarray) -> None:
        """Set ``sample_period_s_``; warn when ``max_gap_s`` makes every sample noise."""
        self.sample_period_s_ = sample_period_s(timestamp_s)
        if len(timestamp_s) > 1:
            warn_gap_below_period(self.post.max_gap_s, self.sample_period_s_, stacklevel=4)

    def _fit_streams(self, streams: dict, timestamp_s: np.ndarray) -> None:
        """Fit the detector's own state (nothing for fixed-threshold detectors)."""

    def classify(self, stream: str, rays: np.ndarray, valid: np.ndarray, timestamp_s: np.ndarray) -> np.ndarray:
        """Raw per-sample labels (``FIX``, ``SAC``, ``NOISE``) of one stream."""
        raise NotImplementedError

    def stream_classifier(self, stream: str = WORLD):
        """Sample-by-sample twin of :meth:`classify` for one stream (see streaming.py)."""
        raise NotImplementedError

    def votes(self, stream: str) -> bool:
        """Whether ``stream`` takes part in the vote (I-BMM: only streams it has a mixture for)."""
        return True

    def raw_labels(self, gaze: GazeSamples, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
        """(fused raw labels (n,), world rays (n, 3)) before post-processing."""
        self._require_fitted()
        check_gaze(gaze)
        return self._raw_labels(gaze, self._streams(gaze, camera))

    def _raw_labels(self, gaze: GazeSamples, streams: dict) -> tuple[np.ndarray, np.ndarray]:
        t = gaze.timestamp_s
        labels = {name: self.classify(name, rays, valid, t) for name, (rays, valid) in streams.items()}
        world = labels.pop(WORLD)
        return fuse_votes(world, list(labels.values())), streams[WORLD][0]

    def predict(self, gaze: GazeSamples, camera: CameraModel) -> DetectionResult:
        """Fixations and per-sample events of ``gaze`` (the detector must be fitted)."""
        self._require_fitted()
        check_gaze(gaze)
        own = self._scratch is None
        if own:
            self._scratch = {}
        try:
            return self._predict_streams(gaze, self._streams(gaze, camera))
        finally:
            if own:
                self._scratch = None

    def _memo(self, tag: str, args: tuple, compute):
        """``compute()`` once per fit/predict call for the same argument objects.

        The scratch keeps the argument objects alive next to the result, so their ids
        cannot be reused by other arrays while the entry exists.
        """
        if self._scratch is None:
            return compute()
        key = (tag,) + tuple(id(a) for a in args)
        hit = self._scratch.get(key)
        if hit is not None and all(x is y for x, y in zip(hit[1], args)):
            return hit[0]
        out = compute()
        self._scratch[key] = (out, args)
        return out

    def _compressed_rays(self, rays: np.ndarray, valid: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """``rays[sel]`` (the usable rows), computed once per call and shared."""
        return self._memo("compressed", (rays, valid), lambda: rays[sel])

    def _finish_events(self, codes: np.ndarray, sel: np.ndarray, gaze: GazeSamples, streams: dict) -> np.ndarray:
        """Hook for detector-specific refinements of the final labels of the rows ``sel``."""
        return codes

    def _split_pursuit(self, codes: np.ndarray, rays: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Slow pursuit inside fixation stretches (events only; :mod:`gazeassist.events.pursuit`)."""
        if self.pursuit_speed_deg_s is None:
            return codes
        return split_pursuit(codes, rays, t, self.sample_period_s_, fix_code=FIX, pursuit_code=PURSUIT,
                             min_speed_deg_s=self.pursuit_speed_deg_s, window_s=self.pursuit_window_s).astype(codes.dtype, copy=False)

    def _predict_streams(self, gaze: GazeSamples, streams: dict) -> DetectionResult:
        self._require_fitted()
        labels, rays = self._raw_labels(gaze, streams)
        # Post-processing runs over the usable world samples; unusable rows are noise and
        # count only through the time gaps they leave (a fixation spans gaps up to
        # max_gap_s). The streaming detector skips them the same way.
        valid = streams[WORLD][1]
        t = gaze.timestamp_s
        if valid.all():  # nothing to skip: no copies
            sel = np.arange(len(gaze))
            codes, fb = postprocess(labels, t, gaze.x_px, gaze.y_px, rays, self.post, self.sample_period_s_)
            codes = self._split_pursuit(self._finish_events(codes, sel, gaze, streams), rays, t)
        else:
            sel = np.flatnonzero(valid)
            rays_c = self._compressed_rays(rays, valid, sel)
            codes_c, fb = postprocess(labels[sel], t[sel], gaze.x_px[sel], gaze.y_px[sel], rays_c, self.post, self.sample_period_s_)
            codes = np.full(len(gaze), NOISE, dtype=np.int8)
            codes[sel] = self._split_pursuit(self._finish_events(codes_c, sel, gaze, streams), rays_c, t[sel])
            fb = BatchFixations(sel[fb.start_index], sel[fb.end_index - 1] + 1, fb.start_s, fb.end_s, fb.x_px, fb.y_px)
        n_noise = int(np.count_nonzero(labels == NOISE))
        if len(gaze) and n_noise == len(gaze):
            warnings.warn(
                f"all {len(gaze)} gaze samples are noise (lost, below min_confidence={self.post.min_confidence}, "
                "or without a usable neighbour): no fixations",
                DataWarning,
                stacklevel=2,
            )
        return DetectionResult(_fixations(fb, len(gaze)), sample_events(gaze.timestamp_s, codes))

    def _require_fitted(self) -> None:
        if not self.is_fitted:
            raise GazeassistError(f"the {self.name} detector is not fitted: call fit(gaze, camera) first")

    # ------------------------------------------------------------------ persistence
    def _fitted_state(self) -> dict:
        return {"sample_period_s": self.sample_period_s_}

    def _set_fitted_state(self, state: dict) -> None:
        self.sample_period_s_ = None if state.get("sample_period_s") is None else float(state["sample_period_s"])

    def save(self, path: str | Path) -> Path:
        """Write parameters and fitted state as JSON."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"format": FORMAT, "method": self.name, "params": self.get_params(), "fitted": self._fitted_state()}
        path.write_text(json.dumps(doc, indent=2))
        return path

    def load(self, path: str | Path) -> "Detector":
        """Restore parameters and fitted state saved by :meth:`save` (in place; returns self)."""
        path = Path(path)
        try:
            doc = json.loads(path.read_text())
        except FileNotFoundError:
            raise GazeassistError("file not found", file=path) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise GazeassistError(f"not a detector file (invalid JSON: {exc})", file=path) from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise GazeassistError(f"not a detector file (format must be '{FORMAT}')", file=path, column="format")
        if doc.get("method") != self.name:
            raise GazeassistError(f"detector file holds method '{doc.get('method')}', not '{self.name}'", file=path, column="method")
        try:
            fresh = type(self)(**doc["params"])
            fresh._set_fitted_state(doc.get("fitted", {}))
        except (TypeError, KeyError, ValueError) as exc:
            raise GazeassistError(f"bad detector parameters or state: {exc}", file=path) from None
        self.__dict__.update(fresh.__dict__)
        return self


def make_detector(method: str, **params) -> Detector:
    """A detector by name (``ibmm``, ``ivt``, ``idt``) configured with keyword parameters.

    Raises :class:`GazeassistError` for an unknown method or parameter (listing the valid ones).
    """
    cls = REGISTRY.get(method)
    if cls is None:
        raise GazeassistError(f"unknown detection method '{method}': use one of {sorted(REGISTRY)}", column="method")
    allowed = cls.param_names()
    unknown = [k for k in params if k not in allowed]
    if unknown:
        raise GazeassistError(f"unknown parameter(s) {unknown} for method '{method}'; valid: {allowed}", column=unknown[0])
    for k, v in params.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise GazeassistError(f"parameter {k} must be finite, got {v}", column=k)
    return cls(**params)
