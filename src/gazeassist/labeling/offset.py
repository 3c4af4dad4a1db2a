"""Viterbi with a jointly estimated, slowly varying gaze offset (our step beyond the seed).

The error the velocity feature fights is a calibration offset between gaze and scene: a
rotation of the gaze rays that drifts slowly. This decoder alternates, EM style:

1. decode labels (Viterbi on the current gaze rays);
2. fit the offset: the rotation that best maps the chosen keypoints' rays onto the gaze
   rays (Wahba's problem, :meth:`scipy.spatial.transform.Rotation.align_vectors`), per
   chain, or on windows of ``bandwidth_s`` for a drifting offset, with one robust
   (Cauchy) re-weighting against fixations the labels got wrong;
3. un-rotate the gaze rays by the offset and recompute both features,

and after ``n_iter`` rounds decodes once more with position weight ``gamma_corrected``:
once the offset is removed the position feature is trustworthy again, so it gets more
weight than in the first pass. Velocity features are nearly unchanged by a slowly varying
offset, so the chain still protects against a wrong first estimate.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.labeling.decoding import forward_backward, viterbi
from gazeassist.labeling.features import rotation_between
from gazeassist.labeling.fixation_rays import FixationFeatures, FixationRays, features_from_rays
from gazeassist.labeling.labelers import ViterbiLabeler, _check_gamma, _check_positive, chain_inputs

#: Position weight after the offset is removed.
DEFAULT_GAMMA_CORRECTED = 0.5


def _align(gaze: np.ndarray, keypoint: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Rotation vector (radians) of the rotation R minimising Σ w |gaze − R keypoint|² (Wahba).

    Solved by :meth:`scipy.spatial.transform.Rotation.align_vectors`; with fewer than two
    weighted pairs the problem is underdetermined and the minimal rotation of the single
    pair (or none) is used.
    """
    use = weight > 0
    if use.sum() == 0:
        return np.zeros(3)
    if use.sum() == 1:
        return rotation_between(keypoint[use], gaze[use]).as_rotvec()[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # near-degenerate sets: still the best fit
        rot, _ = Rotation.align_vectors(gaze[use], keypoint[use], weights=weight[use])
    return rot.as_rotvec()


def fit_offsets(
    mid_s: np.ndarray,
    chain: np.ndarray,
    gaze: np.ndarray,
    keypoint: np.ndarray,
    weight: np.ndarray,
    half_width_s: float | None,
) -> np.ndarray:
    """Offset rotation per fixation: the best rotation of keypoint rays onto gaze rays.

    Parameters
    ----------
    mid_s: (m,) fixation midpoints, seconds, increasing within each chain.
    chain: (m,) int chain ids (contiguous runs); offsets never mix chains.
    gaze, keypoint: (m, 3) unit rays (the gaze and the labelled keypoint); rows with
        weight 0 are ignored.
    weight: (m,) non-negative weights.
    half_width_s: None: one rotation per chain (a constant calibration offset). Otherwise
        the rotation is fitted on a box window of this half-width around grid points
        every ``half_width_s`` seconds and interpolated linearly (as rotation vectors)
        in between, so it can drift.

    Returns
    -------
    (m, 3) rotation vectors, radians.
    """
    m = len(mid_s)
    out = np.zeros((m, 3))
    bounds = np.flatnonzero(np.r_[True, chain[1:] != chain[:-1], True])
    for a, b in zip(bounds[:-1], bounds[1:]):
        t, g, k, w = mid_s[a:b], gaze[a:b], keypoint[a:b], weight[a:b]
        if half_width_s is None or t[-1] - t[0] <= half_width_s:
            out[a:b] = _align(g, k, w)
            continue
        grid = np.arange(t[0], t[-1] + half_width_s, half_width_s)
        rv = np.array([_align(g, k, w * (np.abs(t - c) <= half_width_s)) for c in grid])
        for j in range(3):
            out[a:b, j] = np.interp(t, grid, rv[:, j])
    return out


class OffsetViterbiLabeler(ViterbiLabeler):
    """Viterbi labeling with a jointly estimated gaze offset (EM over labels and offset).

    Parameters
    ----------
    bandwidth_s: half-width of the offset's time window, seconds; None (default) treats
        the offset as constant within each chain (a calibration error).
    n_iter: label/offset rounds (>= 0; 0 is plain Viterbi).
    gamma_corrected: position weight for the decoding after the offset is removed.
    **kwargs: as :class:`~gazeassist.labeling.labelers.ChainLabeler`; ``gamma`` is the
        weight of the first, uncorrected pass.
    """

    method = "offset"

    def __init__(self, *, bandwidth_s: float | None = None, n_iter: int = 3, gamma_corrected: float = DEFAULT_GAMMA_CORRECTED, **kwargs) -> None:
        super().__init__(**kwargs)
        self.bandwidth_s = None if bandwidth_s is None else _check_positive(bandwidth_s, "bandwidth_s")
        if int(n_iter) != n_iter or n_iter < 0:
            raise GazeassistError(f"n_iter must be a non-negative integer (label/offset rounds), got {n_iter!r}", column="n_iter")
        self.n_iter = int(n_iter)
        self.gamma_corrected = _check_gamma(gamma_corrected)

    @property
    def _tuned_param(self) -> str:
        # with no correction round the first pass produces the labels: tune its gamma
        return "gamma_corrected" if self.n_iter > 0 else "gamma"

    @property
    def gamma_corrected_(self) -> float:
        """The position weight of the final (corrected) pass: fitted if ``fit`` ran."""
        return getattr(self, "_gamma_corrected_fit", self.gamma_corrected)

    def _set_tuned(self, value: float) -> None:
        if self.n_iter == 0:
            return super()._set_tuned(value)
        # ``fit`` tunes the weight of the pass that produces the final labels; the first,
        # uncorrected pass keeps its configured gamma.
        self._gamma_corrected_fit = value
        self._gamma_fit = self.gamma

    def _decode_tuned(self, features, value, true_labels):
        if self.n_iter == 0:
            return super()._decode_tuned(features, value, true_labels)
        saved = getattr(self, "_gamma_corrected_fit", None)
        self._gamma_corrected_fit = value
        try:
            return self.decode_features(features, true_labels=true_labels)
        finally:
            if saved is None:
                del self._gamma_corrected_fit
            else:
                self._gamma_corrected_fit = saved

    def to_dict(self):
        d = super().to_dict()
        if self.is_fitted:
            d["fitted"]["gamma_corrected_"] = self.gamma_corrected_
        return d

    @classmethod
    def from_dict(cls, data):
        obj = super().from_dict(data)
        fitted = data.get("fitted") or {}
        if "gamma_corrected_" in fitted:
            obj._gamma_corrected_fit = float(fitted["gamma_corrected_"])
        return obj

    def get_params(self):
        params = super().get_params()
        params.update(bandwidth_s=self.bandwidth_s, n_iter=self.n_iter, gamma_corrected=self.gamma_corrected)
        return params

    def estimate_offset(self, features: FixationFeatures, index: np.ndarray, none: np.ndarray) -> np.ndarray:
        """(m, 3) offset rotation vectors (radians) given labels ``index`` (state indices)."""
        rays = features.rays
        m = len(rays)
        chain = np.cumsum(~rays.link) - 1
        kp = rays.keypoint_ray[np.arange(m), index]
        ok = ~none & np.all(np.isfinite(kp), axis=1) & rays.has_gaze
        g = np.where(ok[:, None], rays.gaze_ray, 0.0)
        k = np.where(ok[:, None], kp, 0.0)
        weight = ok.astype(np.float64)
        offset = fit_offsets(rays.mid_s, chain, g, k, weight, self.bandwidth_s)
        # One robust re-weighting (Cauchy on the residual angle after the fit): fixations the
        # labels got wrong sit far from the offset and should not pull it.
        if ok.any():
            fitted = Rotation.from_rotvec(offset[ok]).apply(k[ok])
            dev = np.zeros(m)
            dev[ok] = np.arccos(np.clip(np.einsum("ij,ij->i", fitted, g[ok]), -1.0, 1.0))
            scale = max(2.0 * float(np.median(dev[ok])), 1e-4)
            weight = np.where(ok, 1.0 / (1.0 + (dev / scale) ** 2), 0.0)
            offset = fit_offsets(rays.mid_s, chain, g, k, weight, self.bandwidth_s)
        return offset

    @staticmethod
    def corrected(features: FixationFeatures, offset_rotvec: np.ndarray) -> FixationFeatures:
        """Features recomputed after un-rotating the gaze rays by ``offset_rotvec`` (m, 3)."""
        r = features.rays
        g = r.gaze_ray.copy()
        ok = np.all(np.isfinite(g), axis=1)
        if ok.any():
            g[ok] = Rotation.from_rotvec(offset_rotvec[ok]).inv().apply(g[ok])
        return features_from_rays(FixationRays(r.names, r.mid_s, g, r.keypoint_ray, r.link))

    def _decode(self, unary, pairwise, link, temperature, true_index, *, features=None, none=None):
        u, p, lk = unary, pairwise, link
        index = viterbi(u, p, lk)
        for _ in range(self.n_iter):
            offset = self.estimate_offset(features, index, none)
            u, p, lk, _ = chain_inputs(self.corrected(features, offset), self.gamma_corrected_, None)
            u[none] = 0.0
            lk &= link
            index = viterbi(u, p, lk)
        # Marginals of the last round's (corrected) costs, the ones the labels come from.
        return index, forward_backward(u, p, lk, temperature)
