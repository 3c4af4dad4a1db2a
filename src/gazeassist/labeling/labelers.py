"""The labelers: one scikit-learn style interface over the decoders.

Each labeler is configured in ``__init__``, learns in ``fit`` (its weight chosen on
training folds and scored on held-out folds of labelled fixations, then the marginal
temperature by log-loss) and answers in
``predict`` (labels: keypoint names or ``"none"``) and ``predict_proba`` ((m, n)
marginals over ``classes_``). Unfitted, they use fixed defaults chosen on the synthetic
benchmark (``gazeassist bench labeling``); those do not transfer to other settings
(DESIGN.md pitfall 6), which is why the default labeler is the self-fitting HMM
(:mod:`gazeassist.labeling.hmm`, method ``hmm``).

Methods (``LABELERS``):

- ``position``: nearest keypoint by the position feature (gamma = 1).
- ``sequential``: greedy; fixation t conditions on the labeler's own label of t−1 (the
  seed's practical variant; an error propagates).
- ``oracle``: like sequential but conditions on the *true* label of t−1 (evaluation only;
  ``predict`` needs ``true_labels``).
- ``viterbi``: exact minimiser of Σ_t [gamma p_t + (1 − gamma) v_t] over whole label
  sequences, with forward-backward marginals.
- ``offset``: Viterbi that also estimates the slowly varying gaze offset
  (:mod:`gazeassist.labeling.offset`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import NONE_LABEL, Fixations, GazeSamples, KeypointTracks
from gazeassist.labeling.decoding import costs, forward_backward, greedy, viterbi
from gazeassist.labeling.fixation_rays import FixationFeatures, FixationRays, compute_features

#: Position weight used without labelled data. Chosen on the synthetic benchmark (seed
#: Fig. 4.4 set-up): with both features on the same quadratic scale, a small gamma keeps
#: Viterbi at the oracle over the whole offset sweep (see ``gazeassist bench labeling``).
DEFAULT_GAMMA = 0.01
#: Temperature of the marginals' softmax, in cost units (1 − cos θ ≈ θ²/2). Chosen on the
#: synthetic benchmark by log-loss; ``fit`` re-tunes it on labelled data.
DEFAULT_TEMPERATURE = 2e-3
#: Candidate gammas for cross-validation in ``fit``.
GAMMA_GRID = (0.003, 0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0)
#: Candidate temperatures (cost units) for ``fit``.
TEMPERATURE_GRID = tuple(float(x) for x in np.geomspace(1e-6, 1e-1, 16))


def _none_mask(features: FixationFeatures, none_threshold_deg: float | None) -> np.ndarray:
    """(m,) bool: fixations that get ``none`` (no gaze, no visible keypoint, or off-task)."""
    rays = features.rays
    mask = ~rays.has_gaze | ~features.visible.any(axis=1)
    if none_threshold_deg is not None:
        limit = 1.0 - np.cos(np.deg2rad(float(none_threshold_deg)))
        mask |= np.min(features.position, axis=1) > limit
    return mask


def chain_inputs(features: FixationFeatures, gamma: float, none_threshold_deg: float | None = None):
    """Unary, pairwise and link arrays for the decoders, with ``none`` fixations cut out.

    A ``none`` fixation gets a flat unary (any state, no cost) and breaks the chain on
    both sides, so it neither takes nor passes on a velocity term.

    Returns
    -------
    (unary (m, n), pairwise (m, n, n), link (m,), none (m,) bool).
    """
    none = _none_mask(features, none_threshold_deg)
    link = features.link.copy()
    link &= ~none
    link[1:] &= ~none[:-1]
    unary, pairwise = costs(features.position, features.velocity, link, gamma)
    unary[none] = 0.0
    return unary, pairwise, link, none


def subset_features(features: FixationFeatures, index: slice) -> FixationFeatures:
    """Features of a contiguous block of fixations, as an independent chain."""
    r = features.rays
    link = r.link[index].copy()
    if len(link):
        link[0] = False
    rays = FixationRays(r.names, r.mid_s[index], r.gaze_ray[index], r.keypoint_ray[index], link)
    return FixationFeatures(rays, features.position[index], features.velocity[index])


def _check_gamma(gamma: float) -> float:
    g = float(gamma)
    if not (np.isfinite(g) and 0.0 <= g <= 1.0):
        raise GazeassistError(f"gamma must be in [0, 1], got {gamma!r}", column="gamma")
    return g


def _check_optional_seconds(value: float | None, name: str) -> float | None:
    """None, or a finite non-negative number of seconds."""
    if value is None:
        return None
    v = float(value)
    if not (np.isfinite(v) and v >= 0):
        raise GazeassistError(f"{name} must be a non-negative number of seconds or None, got {value!r}", column=name)
    return v


def _check_positive(value: float, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise GazeassistError(f"{name} must be positive, got {value!r}", column=name)
    return v


class ChainLabeler:
    """Shared machinery of all labelers; subclasses implement :meth:`_decode`.

    Parameters
    ----------
    gamma: position weight in [0, 1] (cost = gamma·p + (1 − gamma)·v); default
        :data:`DEFAULT_GAMMA`. Replaced by the cross-validated value in ``fit``.
    temperature: softmax temperature of the marginals, cost units; default
        :data:`DEFAULT_TEMPERATURE`.
    none_threshold: angle in degrees; a fixation farther than this from every visible
        keypoint is labelled ``none`` (off-task glance). Default None: off.
    keypoint_names: candidate keypoints and their column order; default all names in the
        keypoint tracks.
    frame_tolerance_s, max_gap_s: see :func:`~gazeassist.labeling.fixation_rays.fixation_rays`.
    gamma_grid, temperature_grid: candidates searched by ``fit``.
    n_folds: contiguous folds for the cross-validation of gamma in ``fit``.
    """

    method = "chain"
    #: Whether gamma means anything for this labeler (position-only fixes it to 1).
    _tunes_gamma = True

    def __init__(
        self,
        *,
        gamma: float | None = None,
        temperature: float | None = None,
        none_threshold: float | None = None,
        keypoint_names: list[str] | tuple[str, ...] | None = None,
        frame_tolerance_s: float | None = None,
        max_gap_s: float | None = None,
        gamma_grid: tuple[float, ...] = GAMMA_GRID,
        temperature_grid: tuple[float, ...] = TEMPERATURE_GRID,
        n_folds: int = 5,
    ) -> None:
        self.gamma = DEFAULT_GAMMA if gamma is None else _check_gamma(gamma)
        self.temperature = DEFAULT_TEMPERATURE if temperature is None else _check_positive(temperature, "temperature")
        self.none_threshold = None if none_threshold is None else _check_positive(none_threshold, "none_threshold")
        self.keypoint_names = None if keypoint_names is None else tuple(str(n) for n in keypoint_names)
        self.frame_tolerance_s = _check_optional_seconds(frame_tolerance_s, "frame_tolerance_s")
        self.max_gap_s = _check_optional_seconds(max_gap_s, "max_gap_s")
        self.gamma_grid = tuple(_check_gamma(g) for g in gamma_grid)
        self.temperature_grid = tuple(_check_positive(t, "temperature") for t in temperature_grid)
        if int(n_folds) < 2:
            raise GazeassistError(f"n_folds must be at least 2, got {n_folds!r}", column="n_folds")
        self.n_folds = int(n_folds)

    # ------------------------------------------------------------------ state
    @property
    def gamma_(self) -> float:
        """The gamma in use: fitted if ``fit`` ran, else the configured one."""
        return getattr(self, "_gamma_fit", self.gamma)

    @property
    def is_fitted(self) -> bool:
        """Whether ``fit`` ran (or fitted state was loaded)."""
        return hasattr(self, "_gamma_fit")

    @property
    def temperature_(self) -> float:
        return getattr(self, "_temperature_fit", self.temperature)

    def get_params(self) -> dict[str, Any]:
        return {
            "gamma": self.gamma,
            "temperature": self.temperature,
            "none_threshold": self.none_threshold,
            "keypoint_names": None if self.keypoint_names is None else list(self.keypoint_names),
            "frame_tolerance_s": self.frame_tolerance_s,
            "max_gap_s": self.max_gap_s,
            "gamma_grid": list(self.gamma_grid),
            "temperature_grid": list(self.temperature_grid),
            "n_folds": self.n_folds,
        }

    def to_dict(self) -> dict[str, Any]:
        """Parameters and fitted state as plain JSON-able data (see :meth:`from_dict`)."""
        fitted = {}
        if self.is_fitted:
            fitted = {"gamma_": self._gamma_fit, "temperature_": self._temperature_fit, "classes_": list(self.classes_)}
        return {"method": self.method, "params": self.get_params(), "fitted": fitted}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ChainLabeler":
        """Rebuild a labeler saved with :meth:`to_dict`."""
        params = dict(data.get("params", {}))
        for key in ("gamma_grid", "temperature_grid"):
            if key in params:
                params[key] = tuple(params[key])
        obj = cls(**params)
        fitted = data.get("fitted") or {}
        if fitted:
            obj._gamma_fit = float(fitted["gamma_"])
            obj._temperature_fit = float(fitted["temperature_"])
            obj.classes_ = tuple(fitted["classes_"])
        return obj

    # ------------------------------------------------------------------ features
    def features(self, fixations: Fixations, gaze: GazeSamples, keypoints: KeypointTracks, camera: CameraModel) -> FixationFeatures:
        """Both features for these fixations, with this labeler's options."""
        if len(fixations) > 1 and np.any(np.diff(fixations.start_s) < 0):
            i = int(np.flatnonzero(np.diff(fixations.start_s) < 0)[0])
            raise GazeassistError("fixations must be in time order", row=i + 2, column="start_s")
        # A fitted labeler keeps the keypoints (and column order) it was fitted on; an
        # unfitted one takes each recording's own (``label`` records them in classes_).
        names = self.classes_ if self.is_fitted else self.keypoint_names
        return compute_features(
            fixations, gaze, keypoints, camera,
            keypoint_names=names, frame_tolerance_s=self.frame_tolerance_s, max_gap_s=self.max_gap_s,
        )

    # ------------------------------------------------------------------ decoding
    def _decode(self, unary, pairwise, link, temperature, true_index):  # pragma: no cover - abstract
        raise NotImplementedError

    def decode_features(
        self,
        features: FixationFeatures,
        *,
        gamma: float | None = None,
        temperature: float | None = None,
        true_labels: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Labels (m,) str and marginals (m, n) from precomputed features.

        ``none`` fixations get the label ``"none"`` and an all-zero probability row.
        """
        g = self.gamma_ if gamma is None else gamma
        tau = self.temperature_ if temperature is None else temperature
        unary, pairwise, link, none = chain_inputs(features, g if self._tunes_gamma else 1.0, self.none_threshold)
        true_index = None if true_labels is None else self._label_index(true_labels, features.names)
        idx, proba = self._decode(unary, pairwise, link, tau, true_index, features=features, none=none)
        names = np.asarray(features.names, dtype=object)
        labels = names[idx].astype(object)
        labels[none] = NONE_LABEL
        proba = np.where(none[:, None], 0.0, proba)
        return labels.astype(str), proba

    def _label_index(self, labels, names) -> np.ndarray:
        """Labels as state indices (−1 for ``none``); unknown names are an error naming the row."""
        labels = np.asarray(labels).astype(str)
        lookup = {n: i for i, n in enumerate(names)}
        idx = np.full(len(labels), -1, dtype=np.int64)
        for r, lab in enumerate(labels):
            if lab == NONE_LABEL:
                continue
            if lab not in lookup:
                raise GazeassistError(f"label '{lab}' is not a keypoint name ({list(names)}) nor '{NONE_LABEL}'", row=r + 1, column="label")
            idx[r] = lookup[lab]
        return idx

    # ------------------------------------------------------------------ estimator API
    def fit(self, fixations: Fixations, gaze: GazeSamples, keypoints: KeypointTracks, camera: CameraModel, labels) -> "ChainLabeler":
        """Choose the tuned weight (gamma; ``gamma_corrected`` for ``offset``) on labelled
        fixations by cross-validation, then the temperature by log-loss.

        The fixations are cut into ``n_folds`` contiguous blocks, each decoded as an
        independent chain for every candidate in ``gamma_grid``. Cross-validation: for
        each fold, the candidate with the best accuracy on the *other* folds is chosen and
        scored on the held-out fold; ``cv_folds_`` lists (chosen, training accuracy,
        held-out accuracy) per fold and ``cv_heldout_accuracy_`` / ``cv_train_accuracy_``
        their means (the held-out one estimates how well this selection generalises).
        The value finally used is then chosen the same way on all blocks
        (``cv_results_``: mean accuracy per candidate over all blocks; ties: the smaller).
        Temperature: the value in ``temperature_grid`` with the lowest mean negative
        log-likelihood of the true labels (in-sample).
        """
        labels = np.asarray(labels).astype(str)
        if len(labels) != len(fixations):
            raise GazeassistError(f"{len(labels)} labels for {len(fixations)} fixations", column="label")
        features = self.features(fixations, gaze, keypoints, camera)
        self.classes_ = tuple(features.names)
        truth = self._label_index(labels, features.names)
        self.fit_features(features, truth)
        return self

    #: Name of the weight ``fit`` tunes (what produces the final labels).
    _tuned_param = "gamma"

    def _set_tuned(self, value: float) -> None:
        self._gamma_fit = value

    def _decode_tuned(self, features: FixationFeatures, value: float, true_labels):
        return self.decode_features(features, gamma=value, true_labels=true_labels)

    def fit_features(self, features: FixationFeatures, truth: np.ndarray) -> "ChainLabeler":
        """:meth:`fit` on precomputed features and true state indices (−1 = none)."""
        self.classes_ = tuple(features.names)
        m = len(features)
        scored = truth >= 0
        if not scored.any():
            raise GazeassistError("fit needs at least one fixation labelled with a keypoint name", column="label")
        k = min(self.n_folds, max(1, m))
        edges = np.linspace(0, m, k + 1).astype(int)
        blocks = [slice(edges[i], edges[i + 1]) for i in range(k) if edges[i + 1] > edges[i]]
        grid = self.gamma_grid if self._tunes_gamma else (1.0,)
        # correct[g, b], n_scored[b]: accuracy counts of every candidate on every block
        correct = np.zeros((len(grid), len(blocks)))
        n_scored = np.zeros(len(blocks))
        classes = np.asarray(self.classes_)
        for bi, b in enumerate(blocks):
            sub = subset_features(features, b)
            t = truth[b]
            ok = t >= 0
            n_scored[bi] = ok.sum()
            for gi, g in enumerate(grid):
                lab, _ = self._decode_tuned(sub, g, self._names_of(t) if self._needs_truth else None)
                correct[gi, bi] = np.sum(lab[ok] == classes[t[ok]])

        def choose(cols) -> int:
            acc = correct[:, cols].sum(axis=1) / max(n_scored[cols].sum(), 1)
            best = acc.max()
            # ties: the smaller candidate
            return int(min((i for i in range(len(grid)) if acc[i] >= best - 1e-12), key=lambda i: grid[i])), acc

        folds = []
        for f in range(len(blocks)):
            train = [i for i in range(len(blocks)) if i != f]
            if not train or n_scored[f] == 0:
                continue
            gi, acc = choose(train)
            folds.append({self._tuned_param: float(grid[gi]), "train_accuracy": float(acc[gi]),
                          "heldout_accuracy": float(correct[gi, f] / n_scored[f]), "n_heldout": int(n_scored[f])})
        self.cv_folds_ = folds
        self.cv_train_accuracy_ = float(np.mean([r["train_accuracy"] for r in folds])) if folds else float("nan")
        self.cv_heldout_accuracy_ = float(np.mean([r["heldout_accuracy"] for r in folds])) if folds else float("nan")
        gi, acc = choose(list(range(len(blocks))))
        self.cv_results_ = {float(g): float(a) for g, a in zip(grid, acc)}
        self._set_tuned(float(grid[gi]))
        if not hasattr(self, "_gamma_fit"):
            self._gamma_fit = self.gamma
        true_names = self._names_of(truth) if self._needs_truth else None
        nll = {}
        for tau in self.temperature_grid:
            _, proba = self.decode_features(features, temperature=tau, true_labels=true_names)
            p = proba[np.flatnonzero(scored), truth[scored]]
            nll[tau] = float(-np.mean(np.log(np.clip(p, 1e-300, None))))
        self._temperature_fit = min(nll, key=nll.get)
        self.nll_results_ = nll
        return self

    _needs_truth = False

    def _names_of(self, idx: np.ndarray) -> np.ndarray:
        names = np.asarray(self.classes_ + (NONE_LABEL,), dtype=object)
        return names[np.where(idx >= 0, idx, len(self.classes_))].astype(str)

    def predict(self, fixations: Fixations, gaze: GazeSamples, keypoints: KeypointTracks, camera: CameraModel, **kwargs) -> np.ndarray:
        """(m,) str labels: a keypoint name or ``"none"``."""
        return self.label(fixations, gaze, keypoints, camera, **kwargs)[0]

    def predict_proba(self, fixations: Fixations, gaze: GazeSamples, keypoints: KeypointTracks, camera: CameraModel, **kwargs) -> np.ndarray:
        """(m, n) marginal probabilities over ``classes_`` (zero rows for ``none``)."""
        return self.label(fixations, gaze, keypoints, camera, **kwargs)[1]

    def label(self, fixations, gaze, keypoints, camera, *, true_labels=None) -> tuple[np.ndarray, np.ndarray]:
        """Labels and marginals in one pass (features computed once)."""
        features = self.features(fixations, gaze, keypoints, camera)
        if not self.is_fitted:
            self.classes_ = tuple(features.names)
        return self.decode_features(features, true_labels=true_labels)


class PositionLabeler(ChainLabeler):
    """Nearest keypoint by the position feature alone (gamma = 1)."""

    method = "position"
    _tunes_gamma = False

    def _decode(self, unary, pairwise, link, temperature, true_index, **_):
        return greedy(unary, np.zeros_like(pairwise), np.zeros_like(link), temperature)


class SequentialLabeler(ChainLabeler):
    """Greedy decoding conditioned on the labeler's own previous label (error stack-up)."""

    method = "sequential"

    def _decode(self, unary, pairwise, link, temperature, true_index, **_):
        return greedy(unary, pairwise, link, temperature)


class OracleLabeler(ChainLabeler):
    """Greedy decoding conditioned on the *true* previous label; for evaluation only.

    ``predict``/``predict_proba`` need ``true_labels=`` (names, one per fixation).
    """

    method = "oracle"
    _needs_truth = True

    def _decode(self, unary, pairwise, link, temperature, true_index, **_):
        if true_index is None:
            raise GazeassistError("the oracle labeler needs the true labels (true_labels=...); it is for evaluation only")
        prev = np.full(len(true_index), -1, dtype=np.int64)
        prev[1:] = true_index[:-1]
        return greedy(unary, pairwise, link, temperature, previous=prev)


class ViterbiLabeler(ChainLabeler):
    """Exact joint decoding (Viterbi) with forward-backward marginals."""

    method = "viterbi"

    def _decode(self, unary, pairwise, link, temperature, true_index, **_):
        return viterbi(unary, pairwise, link), forward_backward(unary, pairwise, link, temperature)
