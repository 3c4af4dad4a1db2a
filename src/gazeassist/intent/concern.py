"""Concern about an obstacle, r_obs(t), from the labeled fixation stream (seed Sec. 5.4).

Three scores, one streaming form each (:meth:`stream` -> push fixations as they close,
read ``score(t_s)``); the batch ``predict`` runs that same stream over a recording, so
batch and streaming are one implementation:

- :class:`WindowShareConcern` (the seed's): the share of fixation time on the obstacle in
  a moving window of ``window_s`` seconds, relative to a baseline share:
  ``r = share / baseline - 1`` clipped to ``[-1, r_max]``, so r > 0 means more looking
  than usual and r <= 0 less. The baseline is fixed (given, or learnt by :meth:`fit` as
  the population's time-weighted share) or ``"running"``: the user's own share so far in
  the trial, shrunk toward a prior. Absence of evidence is not "less than usual"
  (:meth:`WindowShareConcern.score_window`): r < 0 needs a window that holds enough
  fixation time for the baseline to have put at least ``min_expected_s`` of it on the
  obstacle (``fixation time * baseline >= min_expected_s``); with less, a share below
  the baseline gives r = 0 (no evidence), while any share above it still counts.
- :class:`LearnedConcern`: logistic regression on windowed gaze features
  (:data:`WINDOW_FEATURES`) fitted on trials with known concern; ``r = 2 p - 1``.
- :class:`DistanceConcern`: the gaze-independent baseline, a function of the
  end-effector–obstacle distance only: ``r = clip(1 - d / reference_m, -1, 1)``.
- :class:`MaxConcern`: gaze adds to distance: ``r = max(r_gaze, r_distance)``, so a
  worried glance can raise the margin before the arm is close, and gaze never lowers it
  below what the distance alone asks for.

A window holds the part of every fixation *ended by* t that lies in ``[t - window_s, t]``
(causal), and, in the streaming form, the fixation still in progress if the caller gives
it (:meth:`_GazeStream.set_open`: the streaming detector's open fixation, labeled
provisionally): a long look at the obstacle raises r while it lasts instead of only after
the detector closes it, up to ~0.35 s later. The open fixation is evidence of the moment,
not history: it is replaced at every step and forgotten once closed fixations take over,
so once a fixation has closed the score equals the batch one (closed fixations only). With soft labels (``p_<obstacle>`` column)
a fixation counts ``p`` of its time on the obstacle, otherwise 1 when its label is the
obstacle. A window without any fixation time (tracker lost, a long saccade) gives r = 0:
no evidence either way, so the margin update leaves beta unchanged.
"""

from __future__ import annotations

import json
import math
from collections import deque
from pathlib import Path
from typing import Sequence

import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations

#: Names of the windowed gaze features (:meth:`ObstacleWindow.features`), in order.
WINDOW_FEATURES = (
    "share",          # share of fixation time on the obstacle in the window
    "recent_share",   # the same over the most recent half window
    "n_glances",      # obstacle fixations (p-weighted) overlapping the window
    "since_last_s",   # time since the last obstacle fixation ended, capped at the window
    "fixation_time_s",  # fixation time in the window (how much evidence there is)
)


def _check_window(window_s: float) -> float:
    w = float(window_s)
    if not (math.isfinite(w) and w > 0):
        raise GazeassistError(f"window_s must be a positive number of seconds, got {window_s}", column="window_s")
    return w


def _obstacle_weights(fixations: Fixations, obstacle: str, soft: bool) -> np.ndarray:
    """(m,) share of each fixation's time that is on the obstacle."""
    col = f"p_{obstacle}"
    if soft and col in fixations.extra:
        p = np.asarray(fixations.extra[col], dtype=np.float64)
        return np.where(np.isfinite(p), np.clip(p, 0.0, 1.0), 0.0)
    if "label" not in fixations.extra:
        raise GazeassistError("fixations need a 'label' column (labeled fixations) for a concern score", column="label")
    return (np.asarray(fixations.extra["label"]).astype(str) == obstacle).astype(np.float64)


def _check_times(times_s: np.ndarray, window_s: float, fixations: Fixations) -> np.ndarray:
    t = np.asarray(times_s, dtype=np.float64).ravel()
    if t.size and np.any(np.diff(t) < 0):
        raise GazeassistError("score times must be non-decreasing", column="timestamp_s")
    start = min(float(t[0]) if t.size else 0.0, float(fixations.start_s[0]) if len(fixations) else np.inf)
    span = (float(t[-1]) - start) if t.size else 0.0
    if span < window_s:
        raise GazeassistError(
            f"the concern window ({window_s:g} s) is longer than the trial ({span:.2f} s of data)", column="window_s"
        )
    return t


class ObstacleWindow:
    """The moving window over closed fixations that every gaze-based score reads.

    Parameters
    ----------
    window_s: window length, s.
    """

    def __init__(self, window_s: float) -> None:
        self.window_s = _check_window(window_s)
        self.reset()

    def reset(self) -> None:
        self._fix: deque = deque()  # (start_s, end_s, obstacle weight)
        self._last_obstacle_end_s = -math.inf
        self.total_fixation_s = 0.0  # since reset, for running baselines
        self.total_obstacle_s = 0.0

    def push(self, start_s: float, end_s: float, weight: float) -> None:
        """One closed fixation: its interval (s) and the share of it on the obstacle."""
        s, e, w = float(start_s), float(end_s), float(weight)
        if e < s:
            raise GazeassistError(f"fixation ends ({e}) before it starts ({s})", column="end_s")
        self._fix.append((s, e, w))
        self.total_fixation_s += e - s
        self.total_obstacle_s += w * (e - s)
        if w >= 0.5:
            self._last_obstacle_end_s = max(self._last_obstacle_end_s, e)

    def _sums(self, lo: float, hi: float, open_fix: tuple | None = None) -> tuple[float, float, float]:
        tot = obs = n = 0.0
        for s, e, w in self._fix if open_fix is None else (*self._fix, open_fix):
            a, b = max(s, lo), min(e, hi)
            if b > a:
                tot += b - a
                obs += w * (b - a)
                n += w
        return tot, obs, n

    def features(self, t_s: float, open_fix: tuple | None = None) -> np.ndarray:
        """(len(WINDOW_FEATURES),) features of the window ending at ``t_s``; ``open_fix``: the
        fixation in progress as ``(start_s, end_s so far, obstacle weight)``, counted like a
        closed one (never stored)."""
        t, w = float(t_s), self.window_s
        while self._fix and self._fix[0][1] < t - w:
            self._fix.popleft()
        tot, obs, n = self._sums(t - w, t, open_fix)
        rtot, robs, _ = self._sums(t - w / 2, t, open_fix)
        last = self._last_obstacle_end_s
        if open_fix is not None and open_fix[2] >= 0.5:
            last = max(last, min(float(open_fix[1]), t))
        since = min(t - last, w)
        return np.array([obs / tot if tot > 0 else 0.0, robs / rtot if rtot > 0 else 0.0, n, since, tot])


class _GazeStream:
    """Streaming form shared by the gaze scores: push closed fixations, read ``score(t_s)``."""

    def __init__(self, owner) -> None:
        self._owner = owner
        self.window = ObstacleWindow(owner.window_s)

        self.open_fix: tuple | None = None

    def reset(self) -> None:
        self.window.reset()
        self.open_fix = None

    def _weight(self, label: str, p_obstacle: float | None) -> float:
        o = self._owner
        if o.soft and p_obstacle is not None and np.isfinite(p_obstacle):
            return float(np.clip(p_obstacle, 0.0, 1.0))
        return 1.0 if str(label) == o.obstacle else 0.0

    def push_fixation(self, start_s: float, end_s: float, label: str, p_obstacle: float | None = None) -> None:
        """One closed, labeled fixation (``p_obstacle``: its soft label for the obstacle, if any)."""
        self.window.push(start_s, end_s, self._weight(label, p_obstacle))
        # a closed fixation that overlaps the open one is (what became of) it: the closed one counts
        if self.open_fix is not None and float(end_s) >= self.open_fix[0]:
            self.open_fix = None

    def set_open(self, start_s: float | None = None, end_s: float | None = None, label: str | None = None,
                 p_obstacle: float | None = None) -> None:
        """The fixation in progress (start and last sample so far, s; its provisional label), or
        none (no arguments). It counts in :meth:`score` until it is replaced or a closed
        fixation reaches it; it is never added to the window's history."""
        if start_s is None or end_s is None or not float(end_s) >= float(start_s):
            self.open_fix = None
            return
        last_closed = self.window._fix[-1][1] if self.window._fix else -math.inf
        s = max(float(start_s), last_closed)  # never count time a closed fixation already holds
        self.open_fix = (s, float(end_s), self._weight(label, p_obstacle)) if float(end_s) > s else None

    def score(self, t_s: float, distance_m: float | None = None) -> float:
        """r_obs at ``t_s`` from the fixations pushed so far and the open one (``distance_m`` is not used)."""
        return self._owner._score(self.window, self.window.features(t_s, self.open_fix))


def _run(stream, fixations: Fixations, times_s: np.ndarray, obstacle: str, soft: bool) -> np.ndarray:
    """Feed ``fixations`` to ``stream`` in end-time order and read a score at each time."""
    wts = _obstacle_weights(fixations, obstacle, soft)
    labels = np.asarray(fixations.extra.get("label", np.full(len(fixations), "none"))).astype(str)
    order = np.argsort(fixations.end_s, kind="stable")
    out = np.empty(len(times_s))
    j = 0
    for i, t in enumerate(times_s):
        while j < len(order) and fixations.end_s[order[j]] <= t:
            k = order[j]
            stream.push_fixation(fixations.start_s[k], fixations.end_s[k], labels[k], wts[k] if soft else None)
            j += 1
        out[i] = stream.score(t)
    return out


class WindowShareConcern:
    """The seed's concern score: windowed share of fixation time on the obstacle vs a baseline.

    Parameters
    ----------
    obstacle: the obstacle's keypoint name (the fixation label that means "on the obstacle").
    window_s: moving window length, s.
    baseline_share: the usual share of fixation time on the obstacle (0 < b < 1), or
        ``"running"`` (the user's own share so far in the trial, shrunk toward
        ``prior_share`` with ``prior_s`` seconds of pseudo-fixation time). :meth:`fit`
        replaces a fixed baseline by the training data's share.
    r_max: upper clip of r (the lower is -1, "not looking at all").
    soft: use the labeler's ``p_<obstacle>`` probabilities when present.
    prior_share, prior_s: the running baseline's prior.
    min_expected_s: evidence needed for r < 0, s: the window must hold enough fixation time
        that the baseline share of it is at least this (about one short fixation, 0.25 s).
        Why: with a 5 % baseline a 3 s window would hold 0.15 s on the obstacle, less than
        one fixation, so seeing none there is what the usual user does too; calling it
        "less than usual" (r = -1) dropped beta to its minimum right when motion starts.
        0 restores the plain rule.
    """

    def __init__(self, *, obstacle: str = "obstacle", window_s: float = 3.0, baseline_share: float | str = 0.05,
                 r_max: float = 3.0, soft: bool = True, prior_share: float = 0.05, prior_s: float = 10.0,
                 min_expected_s: float = 0.25) -> None:
        self.obstacle = obstacle
        self.window_s = _check_window(window_s)
        if baseline_share != "running" and not (isinstance(baseline_share, (int, float)) and 0 < baseline_share < 1):
            raise GazeassistError(f"baseline_share must be in (0, 1) or 'running', got {baseline_share!r}", column="baseline_share")
        self.baseline_share = baseline_share
        self.r_max = float(r_max)
        self.soft = bool(soft)
        self.prior_share = float(prior_share)
        self.prior_s = float(prior_s)
        if not (math.isfinite(float(min_expected_s)) and float(min_expected_s) >= 0):
            raise GazeassistError(f"min_expected_s must be >= 0 s, got {min_expected_s}", column="min_expected_s")
        self.min_expected_s = float(min_expected_s)

    # ---------------------------------------------------------------- learning
    def fit(self, trials: Sequence[Fixations]) -> "WindowShareConcern":
        """Baseline = time-weighted share of fixation time on the obstacle over ``trials``.

        Only a fixed baseline is fitted; a ``"running"`` baseline has nothing to learn.
        """
        if self.baseline_share == "running":
            return self
        tot = obs = 0.0
        for fx in trials:
            d = np.asarray(fx.duration_s)
            tot += float(d.sum())
            obs += float((d * _obstacle_weights(fx, self.obstacle, self.soft)).sum())
        if tot <= 0 or obs <= 0:
            raise GazeassistError("no fixation time on the obstacle in the training trials: cannot fit a baseline",
                                  column="baseline_share")
        self.baseline_share = obs / tot
        return self

    # ---------------------------------------------------------------- scoring
    def baseline(self, window: ObstacleWindow) -> float:
        if self.baseline_share == "running":
            return (window.total_obstacle_s + self.prior_share * self.prior_s) / (window.total_fixation_s + self.prior_s)
        return float(self.baseline_share)

    def score_window(self, share: float, fixation_s: float, baseline: float) -> float:
        """r from a window's obstacle share, its fixation time (s) and the baseline share.

        ``share / baseline - 1`` clipped to ``[-1, r_max]``; 0 without fixation time; and
        a below-baseline share counts (r < 0) only when ``fixation_s * baseline >=
        min_expected_s``, i.e. the usual user would have looked at the obstacle in a
        window this full. Above-baseline shares count at once (a glance is evidence).
        """
        if fixation_s <= 0:
            return 0.0
        r = float(np.clip(share / baseline - 1.0, -1.0, self.r_max))
        if r < 0 and fixation_s * baseline < self.min_expected_s:
            return 0.0
        return r

    def _score(self, window: ObstacleWindow, feats: np.ndarray) -> float:
        return self.score_window(float(feats[0]), float(feats[4]), self.baseline(window))

    def stream(self) -> _GazeStream:
        """A streaming scorer (push closed fixations, read ``score(t_s)``)."""
        return _GazeStream(self)

    def predict(self, fixations: Fixations, times_s: np.ndarray) -> np.ndarray:
        """(T,) r_obs at each time from the fixations ended by then (the streaming form, run over a recording).

        Raises
        ------
        GazeassistError
            The window is longer than the data; times go backwards; no labels.
        """
        t = _check_times(times_s, self.window_s, fixations)
        return _run(self.stream(), fixations, t, self.obstacle, self.soft)

    # ---------------------------------------------------------------- persistence
    def get_params(self) -> dict:
        return {"obstacle": self.obstacle, "window_s": self.window_s, "baseline_share": self.baseline_share,
                "r_max": self.r_max, "soft": self.soft, "prior_share": self.prior_share, "prior_s": self.prior_s,
                "min_expected_s": self.min_expected_s}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps({"model": "window_share", **self.get_params()}, indent=2))

    @classmethod
    def load(cls, path: str | Path) -> "WindowShareConcern":
        d = _read_model(path, "window_share")
        return cls(**d)


def _read_model(path: str | Path, kind: str) -> dict:
    p = Path(path)
    try:
        d = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise GazeassistError(f"cannot read concern model: {exc}", file=p) from None
    if d.pop("model", None) != kind:
        raise GazeassistError(f"not a '{kind}' concern model", file=p, column="model")
    return d


class LearnedConcern:
    """Logistic regression on windowed gaze features (:data:`WINDOW_FEATURES`), scikit-learn style.

    ``fit`` takes trials with known concern (simulated: the user was worried at that time);
    ``predict_proba`` gives p(concern | window) and ``predict`` the signed score
    ``r = 2 p - 1`` that drives the margin update like the other scores.

    Parameters
    ----------
    obstacle, window_s, soft: as :class:`WindowShareConcern`.
    C: inverse L2 regularisation strength (scikit-learn's ``C``).
    class_weight: passed to scikit-learn (``"balanced"`` by default: concern is rare).
    """

    def __init__(self, *, obstacle: str = "obstacle", window_s: float = 3.0, soft: bool = True, C: float = 1.0,
                 class_weight: str | None = "balanced") -> None:
        self.obstacle = obstacle
        self.window_s = _check_window(window_s)
        self.soft = bool(soft)
        self.C = float(C)
        self.class_weight = class_weight
        self.coef_: np.ndarray | None = None
        self.intercept_: float = 0.0
        self.mean_: np.ndarray | None = None
        self.scale_: np.ndarray | None = None

    def features(self, fixations: Fixations, times_s: np.ndarray) -> np.ndarray:
        """(T, len(WINDOW_FEATURES)) window features at each time (the streaming window, run)."""
        t = _check_times(times_s, self.window_s, fixations)
        win = _FeatureStream(self)
        _run(win, fixations, t, self.obstacle, self.soft)
        return np.array(win.rows).reshape(len(t), len(WINDOW_FEATURES))

    def fit(self, trials: Sequence[tuple[Fixations, np.ndarray, np.ndarray]]) -> "LearnedConcern":
        """Fit on ``(fixations, times_s, concern (T,) bool)`` triples (one per trial)."""
        from sklearn.linear_model import LogisticRegression
        from sklearn.preprocessing import StandardScaler

        X = np.concatenate([self.features(f, t) for f, t, _ in trials])
        y = np.concatenate([np.asarray(c, dtype=bool).ravel() for _, _, c in trials])
        if len(X) != len(y):
            raise GazeassistError("each trial needs one concern value per score time", column="concern")
        if y.all() or not y.any():
            raise GazeassistError("training trials need both concerned and unconcerned times", column="concern")
        sc = StandardScaler().fit(X)
        lr = LogisticRegression(C=self.C, class_weight=self.class_weight, max_iter=1000).fit(sc.transform(X), y)
        self.mean_, self.scale_ = sc.mean_.copy(), sc.scale_.copy()
        self.coef_, self.intercept_ = lr.coef_.ravel().copy(), float(lr.intercept_[0])
        return self

    def _check_fitted(self) -> None:
        if self.coef_ is None:
            raise GazeassistError("LearnedConcern is not fitted (fit it or load a model file)", column="model")

    def _proba_row(self, feats: np.ndarray) -> float:
        z = float(((feats - self.mean_) / self.scale_) @ self.coef_ + self.intercept_)
        return 1.0 / (1.0 + math.exp(-z)) if z > -700 else 0.0

    def _score(self, window: ObstacleWindow, feats: np.ndarray) -> float:
        return 2.0 * self._proba_row(feats) - 1.0

    def stream(self) -> _GazeStream:
        self._check_fitted()
        return _GazeStream(self)

    def predict_proba(self, fixations: Fixations, times_s: np.ndarray) -> np.ndarray:
        """(T,) p(concern) at each time."""
        return (self.predict(fixations, times_s) + 1.0) / 2.0

    def predict(self, fixations: Fixations, times_s: np.ndarray) -> np.ndarray:
        """(T,) r = 2 p - 1 at each time, from the fixations ended by then."""
        self._check_fitted()
        t = _check_times(times_s, self.window_s, fixations)
        return _run(self.stream(), fixations, t, self.obstacle, self.soft)

    def save(self, path: str | Path) -> None:
        self._check_fitted()
        d = {"model": "learned", "obstacle": self.obstacle, "window_s": self.window_s, "soft": self.soft, "C": self.C,
             "class_weight": self.class_weight, "features": list(WINDOW_FEATURES), "coef": self.coef_.tolist(),
             "intercept": self.intercept_, "mean": self.mean_.tolist(), "scale": self.scale_.tolist()}
        Path(path).write_text(json.dumps(d, indent=2))

    @classmethod
    def load(cls, path: str | Path) -> "LearnedConcern":
        d = _read_model(path, "learned")
        if d.pop("features", None) != list(WINDOW_FEATURES):
            raise GazeassistError("the model was fitted on other features", file=path, column="features")
        fitted = {k: d.pop(k) for k in ("coef", "intercept", "mean", "scale")}
        obj = cls(**d)
        obj.coef_, obj.intercept_ = np.array(fitted["coef"]), float(fitted["intercept"])
        obj.mean_, obj.scale_ = np.array(fitted["mean"]), np.array(fitted["scale"])
        return obj


class _FeatureStream(_GazeStream):
    """A gaze stream that records the raw window features at each score call (for fitting)."""

    def __init__(self, owner) -> None:
        super().__init__(owner)
        self.rows: list[np.ndarray] = []

    def score(self, t_s: float, distance_m: float | None = None) -> float:
        f = self.window.features(t_s, self.open_fix)
        self.rows.append(f)
        return 0.0


class DistanceConcern:
    """Gaze-independent baseline: concern from the end-effector–obstacle distance only.

    ``r = clip(1 - d / reference_m, -1, 1)``: 1 in contact, 0 at ``reference_m``, -1 from
    twice that on.

    Parameters
    ----------
    reference_m: distance at which r = 0, m.
    """

    def __init__(self, *, reference_m: float = 0.15) -> None:
        if not reference_m > 0:
            raise GazeassistError(f"reference_m must be positive, got {reference_m}", column="reference_m")
        self.reference_m = float(reference_m)

    def predict(self, distance_m: np.ndarray) -> np.ndarray:
        """(T,) r at each distance (m)."""
        s = self.stream()
        return np.array([s.score(0.0, d) for d in np.asarray(distance_m, dtype=np.float64).ravel()])

    def stream(self) -> "_DistanceStream":
        return _DistanceStream(self.reference_m)


class _DistanceStream:
    def __init__(self, reference_m: float) -> None:
        self.reference_m = reference_m

    def reset(self) -> None:
        pass

    def push_fixation(self, start_s, end_s, label, p_obstacle=None) -> None:
        """Ignored: this score does not use gaze."""

    def set_open(self, *args, **kwargs) -> None:
        """Ignored: this score does not use gaze."""

    def score(self, t_s: float, distance_m: float | None = None) -> float:
        if distance_m is None or not math.isfinite(distance_m):
            return 0.0
        # plain floats: the control loop calls this per obstacle and step
        return min(max(1.0 - float(distance_m) / self.reference_m, -1.0), 1.0)


class MaxConcern:
    """Gaze adds to distance: ``r = max(r_gaze, r_distance)`` at every step.

    A streaming combination of a gaze score (:class:`WindowShareConcern` or a fitted
    :class:`LearnedConcern`) and :class:`DistanceConcern`: the distance keeps the margin
    a gaze-blind robot would use, a worried glance can only raise it (users who never
    look get the distance condition's behaviour, not a lowered margin).

    Parameters
    ----------
    gaze: the gaze score.
    distance: the distance score.
    """

    def __init__(self, gaze, distance: DistanceConcern) -> None:
        self.gaze = gaze
        self.distance = distance

    def stream(self) -> "_MaxStream":
        return _MaxStream(self.gaze.stream(), self.distance.stream())


class _MaxStream:
    def __init__(self, gaze_stream, distance_stream) -> None:
        self.gaze_stream, self.distance_stream = gaze_stream, distance_stream

    def reset(self) -> None:
        self.gaze_stream.reset()
        self.distance_stream.reset()

    def push_fixation(self, start_s, end_s, label, p_obstacle=None) -> None:
        self.gaze_stream.push_fixation(start_s, end_s, label, p_obstacle)

    def set_open(self, *args, **kwargs) -> None:
        self.gaze_stream.set_open(*args, **kwargs)

    def score(self, t_s: float, distance_m: float | None = None) -> float:
        """max of the gaze score at ``t_s`` and the distance score at ``distance_m`` (m)."""
        return max(self.gaze_stream.score(t_s), self.distance_stream.score(t_s, distance_m))
