"""Viterbi with a jointly estimated, slowly varying gaze offset (our step beyond the seed).

The error the velocity feature fights is a calibration offset between gaze and scene: a
rotation of the gaze rays that drifts slowly. This decoder alternates, EM style:

1. decode labels (Viterbi on the current gaze rays);
2. for every labelled fixation, the residual rotation from the chosen keypoint's ray to
   the gaze ray (a rotation vector, radians); the offset at time t is a robust,
   box-windowed mean of the residuals within ``bandwidth_s`` of t (within one chain);
3. un-rotate the gaze rays by the offset and recompute both features,

and after ``n_iter`` rounds decodes once more with position weight ``gamma_corrected``:
once the offset is removed the position feature is trustworthy again, so it gets more
weight than in the first pass. Velocity features are nearly unchanged by a slowly varying
offset, so the chain still protects against a wrong first estimate.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.labeling.decoding import forward_backward, viterbi
from gazeassist.labeling.features import rotation_between
from gazeassist.labeling.fixation_rays import FixationFeatures, FixationRays, features_from_rays
from gazeassist.labeling.labelers import ViterbiLabeler, _check_gamma, _check_positive, chain_inputs

#: Position weight after the offset is removed.
DEFAULT_GAMMA_CORRECTED = 0.5


def smooth_offsets(mid_s: np.ndarray, chain: np.ndarray, residual: np.ndarray, weight: np.ndarray, half_width_s: float | None) -> np.ndarray:
    """Weighted box-window mean of residual rotation vectors, per chain.

    Parameters
    ----------
    mid_s: (m,) fixation midpoints, seconds, increasing within each chain.
    chain: (m,) int chain ids, contiguous and non-decreasing.
    residual: (m, 3) rotation vectors, radians (rows with weight 0 are ignored).
    weight: (m,) non-negative weights.
    half_width_s: window half-width, seconds; None = the whole chain (a constant offset).

    Returns
    -------
    (m, 3) offset rotation vectors, radians (zero where the window holds no weight).
    """
    m = len(mid_s)
    if m == 0:
        return np.zeros((0, 3))
    span = float(mid_s.max() - mid_s.min()) + 1.0
    hw = span if half_width_s is None else min(float(half_width_s), span)
    # One increasing key over all chains, with chains further apart than any window.
    key = (mid_s - mid_s.min()) + chain.astype(np.float64) * (3.0 * span + 3.0)
    lo = np.searchsorted(key, key - hw, side="left")
    hi = np.searchsorted(key, key + hw, side="right")
    wr = np.concatenate([np.zeros((1, 3)), np.cumsum(residual * weight[:, None], axis=0)])
    ws = np.concatenate([[0.0], np.cumsum(weight)])
    total = ws[hi] - ws[lo]
    out = np.zeros((m, 3))
    ok = total > 0
    out[ok] = (wr[hi] - wr[lo])[ok] / total[ok, None]
    return out


class OffsetViterbiLabeler(ViterbiLabeler):
    """Viterbi labeling with a jointly estimated gaze offset (EM over labels and offset).

    Parameters
    ----------
    bandwidth_s: half-width of the offset's time window, seconds; None (default) treats
        the offset as constant within each chain (a calibration error).
    n_iter: label/offset rounds.
    gamma_corrected: position weight for the decoding after the offset is removed.
    **kwargs: as :class:`~gazeassist.labeling.labelers.ChainLabeler`; ``gamma`` is the
        weight of the first, uncorrected pass.
    """

    method = "offset"

    def __init__(self, *, bandwidth_s: float | None = None, n_iter: int = 3, gamma_corrected: float = DEFAULT_GAMMA_CORRECTED, **kwargs) -> None:
        super().__init__(**kwargs)
        self.bandwidth_s = None if bandwidth_s is None else _check_positive(bandwidth_s, "bandwidth_s")
        self.n_iter = int(n_iter)
        self.gamma_corrected = _check_gamma(gamma_corrected)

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
        residual = np.zeros((m, 3))
        if ok.any():
            residual[ok] = rotation_between(kp[ok], rays.gaze_ray[ok]).as_rotvec()
        weight = ok.astype(np.float64)
        offset = smooth_offsets(rays.mid_s, chain, residual, weight, self.bandwidth_s)
        # One robust re-weighting (Cauchy): fixations the labels got wrong have residuals far
        # from the offset and should not pull it.
        dev = np.linalg.norm(residual - offset, axis=1)
        scale = max(2.0 * float(np.median(dev[ok])) if ok.any() else 0.0, 1e-4)
        weight = np.where(ok, 1.0 / (1.0 + (dev / scale) ** 2), 0.0)
        return smooth_offsets(rays.mid_s, chain, residual, weight, self.bandwidth_s)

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
        index = viterbi(unary, pairwise, link)
        current = features
        for _ in range(max(self.n_iter, 0)):
            offset = self.estimate_offset(features, index, none)
            current = self.corrected(features, offset)
            u, p, lk, _none = chain_inputs(current, self.gamma_corrected, None)
            u[none] = 0.0
            index = viterbi(u, p, lk & link)
        if current is features:
            return index, forward_backward(unary, pairwise, link, temperature)
        u, p, lk, _ = chain_inputs(current, self.gamma_corrected, None)
        u[none] = 0.0
        lk &= link
        return viterbi(u, p, lk), forward_backward(u, p, lk, temperature)
