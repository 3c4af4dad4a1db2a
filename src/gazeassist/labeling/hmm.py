"""The default labeler: an HMM whose weights are estimated from the recording it labels.

A fixed position weight (gamma) does not transfer between settings (DESIGN.md pitfall 6):
on the random-walk benchmark the gaze is tens of degrees off and only the velocity
feature is trustworthy; on the eating task the offset is a degree or two and the arm's
keypoints move together, so position is what tells them apart. Here both features are
likelihoods with their own spread, and the spreads (with the stickiness, the state
frequencies, the ``none`` state and a calibration offset) are fitted by EM on the
recording's own fixations, with no labelled data. The weight of position against
velocity is then ``(1/σ_p²) : (2/σ_v²)``, set by the data.

Model
-----
Hidden state per fixation t: ``l_t ∈ {k_1 … k_n, none}`` (the n keypoints and "looking at
no keypoint"). Observed: the fixation's mean gaze ray ``g_t`` and the keypoints' mean rays
``k_tj`` (features on rays, :mod:`~gazeassist.labeling.features`). With the gaze ray
corrected by a calibration rotation ``R`` (``g̃_t = R⁻¹ g_t``; constant per recording):

- position emission, 2-D isotropic Gaussian on the tangent plane in the chord
  θ_tj² = |g̃_t − k_tj|² = 2 p_tj (p = 1 − cos θ, the position feature)::

      e_p(t, k_j) = exp(−θ_tj² / 2σ_p²) / (2π σ_p²)        (0 if k_j not visible)
      e_p(t, none) = 1 / Ω

  with Ω the camera's field of view as tangent-plane area (W·H / (f_x f_y), sr): a
  fixation on nothing lands anywhere in the image. ``none`` therefore wins where every
  keypoint is farther than about ``σ_p √(2 ln(π_j Ω / (2π σ_p² π_none)))``: a threshold
  that follows the fitted spread and frequencies rather than a fixed angle.
- velocity emission on each transition (i at t−1 → j at t), in the angle φ of the
  rotation between the gaze's move δf_t and the keypoints' move δk_t(i, j)
  (d_v = sin²(φ/2), φ² ≈ 4 d_v), a Gaussian with a uniform outlier share ε (keypoint
  glitches, corrective saccades)::

      e_v(t, i, j) = (1 − ε) exp(−φ² / 2σ_v²) / (2π σ_v²) + ε / Ω      (keypoints i, j)
      e_v(t, i, j) = 1 / Ω                                            (i or j = none)

- transitions: sticky with state frequencies, ``A_ij = s δ_ij + (1 − s) π_j``; a chain
  (recording, or after a gap longer than ``max_gap_s``) starts from π.

p(l, g) ∝ Π_t A_{l_{t−1} l_t} e_v(t, l_{t−1}, l_t) e_p(t, l_t). The position and velocity
terms share the gaze rays, so this is a pseudo-likelihood (a product of experts); EM on it
is still well defined.

Fitting (EM, :func:`fit_hmm`): E-step by forward-backward in log space (unary and
pairwise posteriors γ, ξ); M-step in closed form: σ_p² = Σγ p / Σγ, σ_v² and ε from
ξ-weighted responsibilities of the Gaussian vs the outlier part, s and π from the sticky
and non-sticky shares of ξ, and R by a γ-weighted Wahba fit of keypoint rays onto gaze rays
(the exact M-step of the position term). Per-keypoint biases b_j (where fixations on
keypoint j land relative to it once R is applied: a 2-D mapper's parallax shifts near
objects against far ones, which one rotation cannot take; DESIGN.md) are the γ-weighted
mean residual of each keypoint, shrunk toward zero by :data:`KEYPOINT_BIAS_PSEUDO`
pseudo-fixations and kept relative to their weighted mean (what they share is R's); the
position term then measures the gaze against k_tj + b_j. Weak conjugate priors (two pseudo-fixations at
1°; Beta/Dirichlet pseudo-counts) keep a short recording from collapsing a spread or a
frequency to zero. EM starts twice, once position-led (σ_p = 1.5°) and once velocity-led
(σ_p = 30°), and keeps the fit with the higher log likelihood, so a large offset (where
only velocity is right at first) and a small one are both found.

Decoding: the Viterbi path of the fitted model gives the labels, forward-backward the
``p_<keypoint>`` marginals (they sum to 1 − p(none)).

Streaming (:class:`HMMFilter`, used by :class:`~gazeassist.labeling.StreamingLabeler`):
labels each fixation as it closes with the parameters in force (Viterbi end state and the
filtered marginals). Before ``calibration_fixations`` fixations it uses the generic start
parameters; at ``calibration_fixations`` (:data:`CALIBRATION_FIXATIONS`) it runs the same
EM (both starts) on the fixations seen so far and switches; it refits at 2×, 4×, … that count and then every
``refit_every`` fixations on the last ``window`` fixations, each refit a few EM rounds
warm-started from the parameters in force, so a drifting calibration is followed. A
refit on the 400-fixation window blocks for tens to a few hundred milliseconds (10
keypoints; ``gazeassist bench labeling`` reports the spread); every other fixation costs
one filter step (about twice the fixed-weight Viterbi step). Batch
:meth:`HMMLabeler.decode_causal` runs the same filter over precomputed features (tested
equal to streaming).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import NONE_LABEL
from gazeassist.labeling.decoding import (backtrack, forward_backward_log, initial_log_alpha, log_forward_step, log_transfer,
                                          settled_state, viterbi, viterbi_step)
from gazeassist.labeling.features import velocity_distance
from gazeassist.labeling.fixation_rays import FixationFeatures, FixationRays, features_from_rays
from gazeassist.labeling.labelers import ChainLabeler, _check_optional_seconds, _none_mask
from gazeassist.labeling.offset import _align

_DEG = math.pi / 180.0
#: Per-keypoint biases (:attr:`HMMParams.keypoint_bias`): each keypoint's mean residual is
#: shrunk toward zero as if this many more fixations had landed on its centre; None = no
#: biases. Chosen on the offset sweep's design seed (``gazeassist bench labeling
#: --offset-sweep``, seed 0: 5 and 10 tie, 20 is lower at 8°, off is 1 point lower in the
#: default scene and 0.3–0.8 in the crowded one) and reported on other seeds.
KEYPOINT_BIAS_PSEUDO: float | None = 10.0

#: Fixations the streaming filter labels with the generic start values before its first EM
#: fit. A simulated trial has about 30 fixations, so with 20 two thirds of a trial went by
#: on generic values, which are only right when the tracker's offset is small. Chosen on
#: design seed 0 (default scene, 6 users x 2 teleoperation trials, offsets 0.5-16 deg; the
#: largest mean accuracy over offsets of 4, 6, 8, 12, 20): 8, at 95.2 / 94.2 / 90.4 / 75.8
#: / 53.1 % (tool-merged) for 0.5 / 2 / 4 / 8 / 16 deg against 20's 96.5 / 94.0 / 81.9 /
#: 43.1 / 39.3. Held out: report seed 11 (default scene, 6 users x 3 trials) at 2 / 4 / 8 /
#: 16 deg, 95.6 / 92.4 / 72.5 / 60.4 % against 94.9 / 88.1 / 37.3 / 39.0; report seed 12
#: (crowded scene, 6 users x 2) at 0.5 / 2 / 4 / 8 / 16 deg, 96.1 / 94.5 / 92.7 / 75.5 / 73.6 %
#: against 95.6 / 93.2 / 85.9 / 40.2 / 41.0. Still short of the batch fit (95-97 % at every
#: offset) beyond 4 deg. Carrying the fit into a session's next trial does not help here:
#: the simulated tracker's offset direction is drawn per trial (a recalibration per trial).
CALIBRATION_FIXATIONS = 8


def _check_pseudo(value) -> float | None:
    """None or a positive finite number of pseudo-fixations."""
    if value is None:
        return None
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise GazeassistError(f"keypoint_bias_pseudo must be a positive number of pseudo-fixations or None, got {value!r}", column="keypoint_bias_pseudo")
    return v
#: Field of view (tangent-plane area, sr) of a Pupil Core-like 1280x720 px, f = 830 px
#: world camera; used when no camera is known.
DEFAULT_FIELD_SR = 1280 * 720 / 830.0**2


def camera_field_sr(camera) -> float:
    """The camera's field of view as tangent-plane area W·H / (f_x f_y), steradians (≈)."""
    return float(camera.width * camera.height / (camera.fx * camera.fy))


@dataclass(frozen=True)
class HMMParams:
    """Parameters of the labeling HMM (see the module docstring).

    Attributes
    ----------
    sigma_position_rad: σ_p, spread of the gaze around the looked-at keypoint, radians.
    sigma_velocity_rad: σ_v, spread of the gaze move around the keypoints' move, radians.
    outlier_velocity: ε, share of transitions whose velocity is uninformative.
    stay: s, stickiness (probability of keeping the state beyond chance).
    frequency: (n + 1,) π over the keypoints then ``none``.
    offset_rotvec_rad: (k, 3) calibration rotation R per chain (recording, or stretch between
        gaps) as rotation vectors, radians; the last row is the one in force for new data.
    field_sr: Ω, field of view, steradians (tangent-plane area).
    keypoint_bias: (n, 3) b_j, where fixations on keypoint j land relative to its ray
        after the calibration rotation (camera frame, unit-ray units ≈ radians), or None
        (zero). A 2-D mapper's parallax depends on depth (DESIGN.md: not one rotation), so
        objects nearer than the calibration depth are seen shifted against farther ones;
        one rotation fits the tool (most fixations) and leaves the plate off.
    """

    sigma_position_rad: float
    sigma_velocity_rad: float
    outlier_velocity: float
    stay: float
    frequency: np.ndarray
    offset_rotvec_rad: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    field_sr: float = DEFAULT_FIELD_SR
    keypoint_bias: np.ndarray | None = None

    @classmethod
    def start(cls, n: int, *, sigma_position_deg: float = 1.5, field_sr: float = DEFAULT_FIELD_SR) -> "HMMParams":
        """Generic start values: σ_v = 1.5°, ε = 0.05, s = 0.3, π uniform with 5 % ``none``."""
        freq = np.full(n + 1, 0.95 / max(n, 1))
        freq[-1] = 0.05
        return cls(sigma_position_deg * _DEG, 1.5 * _DEG, 0.05, 0.3, freq / freq.sum(), np.zeros((1, 3)), float(field_sr))

    def to_dict(self) -> dict[str, Any]:
        return {
            "sigma_position_deg": self.sigma_position_rad / _DEG,
            "sigma_velocity_deg": self.sigma_velocity_rad / _DEG,
            "outlier_velocity": self.outlier_velocity,
            "stay": self.stay,
            "frequency": [float(x) for x in self.frequency],
            "offset_rotvec_deg": (np.atleast_2d(self.offset_rotvec_rad) / _DEG).tolist(),
            "field_sr": self.field_sr,
            "keypoint_bias_deg": None if self.keypoint_bias is None else (np.asarray(self.keypoint_bias) / _DEG).tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "HMMParams":
        return cls(
            float(d["sigma_position_deg"]) * _DEG, float(d["sigma_velocity_deg"]) * _DEG, float(d["outlier_velocity"]),
            float(d["stay"]), np.asarray(d["frequency"], dtype=np.float64), np.atleast_2d(np.asarray(d["offset_rotvec_deg"], dtype=np.float64)) * _DEG,
            float(d["field_sr"]),
            None if d.get("keypoint_bias_deg") is None else np.asarray(d["keypoint_bias_deg"], dtype=np.float64) * _DEG,
        )

    @property
    def weight_position_vs_velocity(self) -> float:
        """(1/σ_p²) / (1/σ_p² + 2/σ_v²): the gamma this fit amounts to (for reports)."""
        a = 1.0 / self.sigma_position_rad**2
        b = 2.0 / self.sigma_velocity_rad**2
        return a / (a + b)


# ---------------------------------------------------------------------------- potentials
def _log_transition(params: HMMParams) -> np.ndarray:
    n1 = len(params.frequency)
    a = (1.0 - params.stay) * np.tile(params.frequency, (n1, 1))
    a[np.diag_indices(n1)] += params.stay
    with np.errstate(divide="ignore"):
        return np.log(a)


def _log_velocity(v: np.ndarray, params: HMMParams) -> np.ndarray:
    """log e_v over keypoint pairs from d_v (any shape)."""
    s2 = params.sigma_velocity_rad**2
    log_g = np.log1p(-params.outlier_velocity) - 2.0 * v / s2 - math.log(2 * math.pi * s2)
    log_u = math.log(params.outlier_velocity) - math.log(params.field_sr)
    return np.logaddexp(log_g, log_u)


def hmm_costs(position: np.ndarray, velocity: np.ndarray, link: np.ndarray, forced_none: np.ndarray, params: HMMParams):
    """Unary (m, n+1) and pairwise (m, n+1, n+1) costs (negative log potentials).

    Row ``t`` of the unary holds −log e_p (plus −log π where the chain starts); the pairwise
    −log A − log e_v at linked rows. ``forced_none`` rows (no gaze, no visible keypoint)
    can only be ``none``. :func:`~gazeassist.labeling.decoding.viterbi` on these gives the
    MAP labels and ``log_transfer(unary, pairwise, link, 1)`` the log weights of
    forward-backward.
    """
    m, n = position.shape
    s2 = params.sigma_position_rad**2
    log_norm = math.log(2 * math.pi * s2)
    log_none = -math.log(params.field_sr)
    unary = np.empty((m, n + 1))
    with np.errstate(invalid="ignore"):
        unary[:, :n] = position / s2 + log_norm
    unary[:, :n][~np.isfinite(position)] = np.inf
    unary[:, n] = -log_none
    unary[forced_none, :n] = np.inf
    unary[forced_none, n] = 0.0
    with np.errstate(divide="ignore"):
        log_pi = np.log(params.frequency)
    start = ~np.asarray(link, dtype=bool)
    unary[start] -= log_pi
    pairwise = np.zeros((m, n + 1, n + 1))
    lt = _log_transition(params)
    pairwise[:] = -lt
    pairwise[:, :n, :n] -= _log_velocity(velocity, params)
    pairwise[:, n, :] -= log_none
    pairwise[:, :n, n] -= log_none
    pairwise[start] = 0.0
    return unary, pairwise


def _forward_one(log_alpha: np.ndarray, logw: np.ndarray) -> np.ndarray:
    """:func:`~gazeassist.labeling.decoding.log_forward_step`'s distribution, bit for bit,
    in fewer numpy calls when every state has a finite predecessor (the usual case).

    The same operations on the same (1, n, n) / (1, n) shapes (so the reductions add in
    the same order); the ``where`` guards against all −inf columns and the error-state
    context are needed only when some column is all −inf, which goes the general way.
    """
    s = log_alpha[None, :, None] + logw[None]
    top = s.max(axis=1)
    if not top.min() > -np.inf:
        return log_forward_step(log_alpha, logw)[0]
    a = np.log(np.exp(s - top[:, None, :]).sum(axis=1)) + top
    # _log_normalise: the row's max is finite here (so ok, and safe = top)
    top2 = a.max(axis=1)
    c = np.log(np.exp(a - top2[:, None]).sum(axis=1)) + top2
    return (a - c[:, None])[0]


def forced_none_mask(features: FixationFeatures, none_threshold_deg: float | None = None) -> np.ndarray:
    """(m,) fixations that can only be ``none``: no gaze ray or no visible keypoint (or an
    optional hard threshold, off by default)."""
    return _none_mask(features, none_threshold_deg)


def chain_ids(link: np.ndarray) -> np.ndarray:
    """(m,) 0-based chain number of each fixation (a chain starts where link is False)."""
    lk = np.asarray(link, dtype=bool).copy()
    if len(lk):
        lk[0] = False
    return np.cumsum(~lk) - 1


def biased_keypoints(keypoint_ray: np.ndarray, keypoint_bias: np.ndarray | None) -> np.ndarray:
    """Keypoint rays (..., n, 3) moved by their biases (n, 3) and renormalised (NaN stays NaN)."""
    if keypoint_bias is None or not np.any(keypoint_bias):
        return keypoint_ray
    k = keypoint_ray + np.asarray(keypoint_bias, dtype=np.float64)
    return k / np.linalg.norm(k, axis=-1, keepdims=True)


def corrected_rays(rays: FixationRays, offset_rotvec_rad: np.ndarray, keypoint_bias: np.ndarray | None = None) -> FixationRays:
    """The rays with the gaze un-rotated by the calibration rotation(s) and the keypoints
    moved by their biases (:attr:`HMMParams.keypoint_bias`, optional).

    ``offset_rotvec_rad`` is (k, 3), one rotation per chain; if ``rays`` has a different
    number of chains (another recording), the last row applies to every fixation.
    """
    if keypoint_bias is not None and np.any(keypoint_bias):
        rays = FixationRays(rays.names, rays.mid_s, rays.gaze_ray, biased_keypoints(rays.keypoint_ray, keypoint_bias), rays.link)
    rv = np.atleast_2d(np.asarray(offset_rotvec_rad, dtype=np.float64))
    if not np.any(rv):
        return rays
    g = rays.gaze_ray.copy()
    ok = np.all(np.isfinite(g), axis=1)
    chain = chain_ids(rays.link)
    per = rv[chain] if len(chain) and chain[-1] + 1 == len(rv) else np.repeat(rv[-1:], len(g), axis=0)
    if ok.any():
        g[ok] = Rotation.from_rotvec(per[ok]).inv().apply(g[ok])
    return FixationRays(rays.names, rays.mid_s, g, rays.keypoint_ray, rays.link)


# ---------------------------------------------------------------------------- EM
@dataclass(frozen=True)
class FitReport:
    """What one EM fit did: per start, the log likelihood and iterations; the chosen start."""

    log_likelihood: float
    n_iter: int
    start: str
    per_start: dict = field(default_factory=dict)


def _e_step(features, forced, params):
    unary, pairwise = hmm_costs(features.position, features.velocity, features.link, forced, params)
    post, loglik, xi = forward_backward_log(log_transfer(unary, pairwise, features.link, 1.0), features.link, pairwise=True)
    return post, loglik, xi


def _m_step(rays, features, forced, post, xi, params, *, estimate_offset: bool, fixed: tuple[str, ...] = (),
            keypoint_bias_pseudo: float | None = None) -> HMMParams:
    m, n = features.position.shape
    link = features.link
    field_sr = params.field_sr
    nu0, s0 = 2.0, (1.0 * _DEG) ** 2
    kp = post[:, :n]
    # ---- offset: γ-weighted Wahba fit of keypoint rays onto the (raw) gaze rays
    offset = params.offset_rotvec_rad
    if estimate_offset and "offset" not in fixed:
        vis = np.all(np.isfinite(rays.keypoint_ray), axis=-1) & rays.has_gaze[:, None]
        w = np.where(vis, kp, 0.0)
        chain = chain_ids(rays.link)
        k_chains = int(chain[-1]) + 1 if len(chain) else 0
        offset = np.zeros((k_chains, 3)) if offset.shape != (k_chains, 3) else offset.copy()
        t_idx, j_idx = np.nonzero(w > 1e-6)
        # the keypoints where fixations on them land (their biases), not their centres
        kb = biased_keypoints(rays.keypoint_ray, params.keypoint_bias)
        bounds = np.searchsorted(chain[t_idx], np.arange(k_chains + 1))
        for c in range(k_chains):
            sel = slice(bounds[c], bounds[c + 1])
            wc = w[t_idx[sel], j_idx[sel]]
            # fewer than ~3 fixations' worth of weight: the rotation is not determined
            if wc.sum() > 3.0:
                offset[c] = _align(rays.gaze_ray[t_idx[sel]], kb[t_idx[sel], j_idx[sel]], wc)
        features = features_from_rays(corrected_rays(rays, offset, params.keypoint_bias))
    # ---- keypoint biases: the γ-weighted mean of (corrected gaze − keypoint), shrunk to 0 by
    # ``keypoint_bias_pseudo`` pseudo-fixations (a keypoint seen a few times keeps a small
    # bias; the rotation, shared by all, takes what they have in common)
    bias = params.keypoint_bias
    if keypoint_bias_pseudo is not None:
        g = corrected_rays(rays, offset).gaze_ray
        resid = g[:, None, :] - rays.keypoint_ray
        ok = np.all(np.isfinite(resid), axis=-1)
        wb = np.where(ok, kp, 0.0)
        n_j = wb.sum(axis=0)
        bias = np.einsum("tj,tjk->jk", wb, np.where(ok[..., None], resid, 0.0)) / (n_j + keypoint_bias_pseudo)[:, None]
        # what the biases share is the rotation's: keep them relative to their weighted mean,
        # or a large offset is split between the rotation and every bias
        bias -= (n_j @ bias) / max(float(n_j.sum()), 1e-12)
        features = features_from_rays(corrected_rays(rays, offset, bias))
    # ---- position spread
    p = features.position
    fin = np.isfinite(p)
    wp = np.where(fin, kp, 0.0)
    sp2 = (float(np.sum(wp * np.where(fin, p, 0.0))) + nu0 * s0) / (float(wp.sum()) + nu0)
    if "sigma_position" in fixed:
        sp2 = params.sigma_position_rad**2
    # ---- velocity spread and outlier share, from ξ over keypoint pairs
    lk = np.flatnonzero(link)
    lk = lk[lk > 0]
    v = features.velocity[lk]
    xk = xi[lk][:, :n, :n]
    sv2 = params.sigma_velocity_rad**2
    eps = params.outlier_velocity
    log_g = np.log1p(-eps) - 2.0 * v / sv2 - math.log(2 * math.pi * sv2)
    log_u = math.log(eps) - math.log(field_sr)
    resp = np.exp(log_g - np.logaddexp(log_g, log_u))
    wg = xk * resp
    sv2_new = (float(np.sum(wg * 2.0 * v)) + nu0 * s0) / (float(wg.sum()) + nu0)
    tot = float(xk.sum())
    eps_new = (float(np.sum(xk * (1.0 - resp))) + 1.0) / (tot + 1.0 + 19.0)  # Beta(1, 19): ~5 % a priori
    # ---- stickiness and frequencies
    s, pi = params.stay, params.frequency
    xall = xi[lk]
    diag = np.einsum("tii->ti", xall)  # (T, n+1)
    sticky_share = s / np.maximum(s + (1.0 - s) * pi, 1e-300)
    sticky = diag * sticky_share[None, :]
    n_trans = float(xall.sum())
    s_new = (float(sticky.sum()) + 1.0) / (n_trans + 2.0)  # Beta(1, 1)
    counts = xall.sum(axis=1).sum(axis=0) - sticky.sum(axis=0)
    starts = ~link
    counts = counts + post[starts].sum(axis=0) + 0.5  # Dirichlet(1.5): no frequency exactly 0
    pi_new = counts / counts.sum()
    return HMMParams(
        math.sqrt(sp2), math.sqrt(sv2_new), float(np.clip(eps_new, 1e-4, 0.5)), float(np.clip(s_new, 0.0, 0.99)),
        pi_new, np.asarray(offset, dtype=np.float64), field_sr, None if bias is None else np.asarray(bias, dtype=np.float64),
    )


def _em(rays, start: HMMParams, *, none_threshold_deg, estimate_offset, max_iter, tol, keypoint_bias_pseudo=None):
    params = start
    features = features_from_rays(corrected_rays(rays, params.offset_rotvec_rad, params.keypoint_bias))
    forced = forced_none_mask(features, none_threshold_deg)
    m = max(len(rays), 1)
    prev = -np.inf
    it = 0
    for it in range(1, max_iter + 1):
        post, loglik, xi = _e_step(features, forced, params)
        params = _m_step(rays, features, forced, post, xi, params, estimate_offset=estimate_offset,
                         keypoint_bias_pseudo=keypoint_bias_pseudo)
        features = features_from_rays(corrected_rays(rays, params.offset_rotvec_rad, params.keypoint_bias))
        if abs(loglik - prev) < tol * m:
            break
        prev = loglik
    _, loglik, _ = _e_step(features, forced, params)
    return params, float(loglik), it


def fit_hmm(
    rays: FixationRays,
    *,
    field_sr: float = DEFAULT_FIELD_SR,
    none_threshold_deg: float | None = None,
    estimate_offset: bool = True,
    start_sigmas_deg: tuple[float, ...] = (1.5, 30.0),
    max_iter: int = 40,
    tol: float = 1e-4,
    warm_start: HMMParams | None = None,
    keypoint_bias_pseudo: float | None = KEYPOINT_BIAS_PSEUDO,
) -> tuple[HMMParams, FitReport]:
    """EM fit of :class:`HMMParams` on one recording's fixation rays (no labels).

    Parameters
    ----------
    rays: mean gaze and keypoint rays of the fixations (:func:`~gazeassist.labeling.fixation_rays.fixation_rays`).
    field_sr: Ω of the camera, steradians (:func:`camera_field_sr`).
    none_threshold_deg: optional hard ``none`` threshold, degrees (off by default).
    estimate_offset: fit the calibration rotation R (else R = identity).
    start_sigmas_deg: σ_p of the EM starts; the fit with the highest log likelihood wins.
    max_iter, tol: EM stops after ``max_iter`` rounds or when the log likelihood changes
        by less than ``tol`` per fixation.
    warm_start: start from these parameters only (the streaming refits), instead of the
        ``start_sigmas_deg`` starts.
    keypoint_bias_pseudo: shrinkage of the per-keypoint biases, pseudo-fixations (default
        :data:`KEYPOINT_BIAS_PSEUDO`; None: no biases). The cold starts fit without them;
        the winning fit is then refined with them (kept if its log likelihood is not lower).

    Returns
    -------
    (params, report).
    """
    n = len(rays.names)
    best, best_ll, per = None, -np.inf, {}
    if warm_start is not None:
        starts = [("warm", replace(warm_start, field_sr=float(field_sr)))]
    else:
        starts = [(f"{sd:g}", HMMParams.start(n, sigma_position_deg=sd, field_sr=field_sr)) for sd in start_sigmas_deg]
    for name, start in starts:
        # Cold starts fit without the keypoint biases: early rounds have diffuse posteriors,
        # and biases fitted to them lock EM into a wrong labeling; the biases then refine the
        # winning fit (below). A warm start already has its biases.
        bias_here = keypoint_bias_pseudo if name == "warm" else None
        params, ll, it = _em(rays, start, none_threshold_deg=none_threshold_deg, estimate_offset=estimate_offset, max_iter=max_iter, tol=tol,
                             keypoint_bias_pseudo=bias_here)
        per[f"start_{name}"] = {"log_likelihood": ll, "n_iter": it}
        if best is None or ll > best_ll + 1e-9:
            best, best_ll, best_it, best_start = params, ll, it, name
    if keypoint_bias_pseudo is not None and warm_start is None:
        params, ll, it = _em(rays, best, none_threshold_deg=none_threshold_deg, estimate_offset=estimate_offset, max_iter=max_iter, tol=tol,
                             keypoint_bias_pseudo=keypoint_bias_pseudo)
        per["bias_refinement"] = {"log_likelihood": ll, "n_iter": it}
        if ll >= best_ll:
            best, best_ll, best_it, best_start = params, ll, best_it + it, best_start + "+bias"
    return best, FitReport(best_ll, best_it, best_start, per)


def decode_hmm(rays: FixationRays, params: HMMParams, *, none_threshold_deg: float | None = None):
    """(state index (m,), marginals (m, n+1)) of the fitted model: Viterbi path and forward-backward."""
    features = features_from_rays(corrected_rays(rays, params.offset_rotvec_rad, params.keypoint_bias))
    forced = forced_none_mask(features, none_threshold_deg)
    unary, pairwise = hmm_costs(features.position, features.velocity, features.link, forced, params)
    path = viterbi(unary, pairwise, features.link)
    post, _ = forward_backward_log(log_transfer(unary, pairwise, features.link, 1.0), features.link)
    return path, post


# ---------------------------------------------------------------------------- streaming engine
class HMMFilter:
    """Fixation-by-fixation HMM labeling with a calibration period and scheduled refits.

    Parameters
    ----------
    names: the n keypoint names.
    field_sr: Ω, steradians.
    calibration_fixations: fixations labelled with the generic start parameters before the
        first EM fit (on all fixations so far).
    refit_every, window: after the doubling schedule (calibration × 1, 2, 4, … while below
        ``window``), refit every ``refit_every`` fixations on the last ``window``.
    max_gap_s: a gap longer than this restarts the chain (seconds; None: never).
    none_threshold_deg: optional hard ``none`` threshold, degrees.
    estimate_offset, fit options: as :func:`fit_hmm`.
    lag: fixed-lag decisions for fixation t − lag (0: off).
    """

    def __init__(self, names, *, field_sr: float = DEFAULT_FIELD_SR, calibration_fixations: int = CALIBRATION_FIXATIONS, refit_every: int = 100,
                 window: int = 400, max_gap_s: float | None = None, none_threshold_deg: float | None = None,
                 estimate_offset: bool = True, lag: int = 0, start: HMMParams | None = None, refit_executor=None,
                 keypoint_bias_pseudo: float | None = KEYPOINT_BIAS_PSEUDO) -> None:
        self.names = tuple(names)
        # refit_executor (a concurrent.futures executor, or None): where refits run. None =
        # inline, in the push that is due (deterministic). Otherwise a due refit is
        # submitted and the pushes go on with the parameters in force; the fitted ones are
        # swapped in, whole, at the first push after the fit is done (never waited for).
        self.refit_executor = refit_executor
        n = len(self.names)
        for name, v in (("calibration_fixations", calibration_fixations), ("refit_every", refit_every), ("window", window)):
            if int(v) != v or v < 1:
                raise GazeassistError(f"{name} must be a positive integer, got {v!r}", column=name)
        self.calibration_fixations = int(calibration_fixations)
        self.refit_every = int(refit_every)
        self.window = int(window)
        self.max_gap_s = _check_optional_seconds(max_gap_s, "max_gap_s")
        self.none_threshold_deg = none_threshold_deg
        self._none_limit = None if none_threshold_deg is None else 1.0 - math.cos(math.radians(none_threshold_deg))
        self.estimate_offset = bool(estimate_offset)
        self.keypoint_bias_pseudo = _check_pseudo(keypoint_bias_pseudo)
        self.field_sr = float(field_sr)
        self.lag = int(lag)
        self.start = start if start is not None else HMMParams.start(n, field_sr=self.field_sr)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new recording); back to the start parameters."""
        self.params = self.start
        self._inv = None
        self._refit_rotation()
        self._set_constants()
        # the last fixations (mid time, raw gaze ray, keypoint rays, link) for the refits: rows
        # [0, _w_len) of buffers that grow (doubling) to 2 x window, then drop their oldest
        # half when full, so a refit's window is a slice, not a stack of small arrays
        n = len(self.names)
        cap = min(64, 2 * self.window)
        self._w_mid = np.empty(cap)
        self._w_gaze = np.empty((cap, 3))
        self._w_kp = np.empty((cap, n, 3))
        self._w_link = np.empty(cap, dtype=bool)
        self._w_len = 0
        self._count = 0
        self._prev = None  # (end_s, raw gaze ray, keypoint rays, forced none, rotation used, corrected gaze ray)
        self._delta = None
        self._log_alpha = None
        self._back: list[np.ndarray] = []
        self._labels_none: list[bool] = []
        self._next_refit = self.calibration_fixations
        self.n_refits = 0
        self.n_refit_errors = 0
        self._refit_future = None

    @property
    def refit_pending(self) -> bool:
        """A background refit is running."""
        return self._refit_future is not None

    def _swap_in(self, params: HMMParams) -> None:
        self.params = params
        self._refit_rotation()
        self._set_constants()
        self.n_refits += 1

    def _set_constants(self) -> None:
        """What :func:`hmm_costs` derives from the parameters, once per parameter set.

        The per-fixation step (:meth:`push`) then does only the fixation's own arithmetic,
        with the same operations in the same order as :func:`hmm_costs` and
        :func:`~gazeassist.labeling.decoding.log_transfer` on one row (so the result is
        bit for bit the batch one; tested): at n ~ 10 keypoints a step's cost is numpy
        call overhead, and rebuilding these per fixation was most of it.
        """
        p = self.params
        n = len(self.names)
        self._lt = lt = _log_transition(p)
        s2 = p.sigma_position_rad**2
        self._pos_s2 = s2
        self._pos_log = math.log(2 * math.pi * s2)
        self._bias = p.keypoint_bias if p.keypoint_bias is not None and np.any(p.keypoint_bias) else None
        self._log_none = log_none = -math.log(p.field_sr)
        with np.errstate(divide="ignore"):
            self._log_pi = np.log(p.frequency)
        # pairwise of a linked row before the velocity term: −log A, and −log(1/Ω) on the none row/column
        base = np.zeros((n + 1, n + 1))
        base[:] = -lt
        base[n, :] -= log_none
        base[:n, n] -= log_none
        self._pair_base = base
        sv2 = p.sigma_velocity_rad**2
        self._vel_s2 = sv2
        self._vel_g0 = np.log1p(-p.outlier_velocity)
        self._vel_log = math.log(2 * math.pi * sv2)
        self._vel_u = math.log(p.outlier_velocity) - math.log(p.field_sr)
        self._zeros_pair = np.zeros((n + 1, n + 1))
        self._start_alpha = initial_log_alpha(n + 1)

    def _collect_refit(self) -> None:
        fut = self._refit_future
        if fut is not None and fut.done():
            self._refit_future = None
            try:
                params = fut.result()[0]
            except Exception:  # noqa: BLE001 - a failed background fit keeps the parameters in force
                self.n_refit_errors += 1
                return
            self._swap_in(params)

    def _refit_rotation(self) -> None:
        rv = np.atleast_2d(self.params.offset_rotvec_rad)[-1]
        self._inv = None if not np.any(rv) else Rotation.from_rotvec(rv).inv()

    def _correct(self, g: np.ndarray) -> np.ndarray:
        if self._inv is None or not math.isfinite(g[0]):
            return g
        return self._inv.apply(g)

    def _correct_prev(self, prev: tuple) -> np.ndarray:
        """The previous fixation's corrected gaze: the one computed at its push if the
        rotation in force is still the same object (a swap makes a new one), else anew."""
        if prev[4] is self._inv:
            return prev[5]
        return self._correct(prev[1])

    def _remember(self, mid_s: float, gaze_ray: np.ndarray, keypoint_rays: np.ndarray, linked: bool) -> None:
        """Keep one fixation's rays for the refits (see :meth:`reset`)."""
        k = self._w_len
        if k == len(self._w_mid):
            if k < 2 * self.window:
                grow = min(2 * k, 2 * self.window) - k
                self._w_mid = np.concatenate([self._w_mid, np.empty(grow)])
                self._w_gaze = np.concatenate([self._w_gaze, np.empty((grow, 3))])
                self._w_kp = np.concatenate([self._w_kp, np.empty((grow,) + self._w_kp.shape[1:])])
                self._w_link = np.concatenate([self._w_link, np.empty(grow, dtype=bool)])
            else:
                # full: keep the newest window (a refit reads at most that many)
                w = self.window
                for buf in (self._w_mid, self._w_gaze, self._w_kp, self._w_link):
                    buf[:w] = buf[k - w:k]
                k = w
        self._w_mid[k] = mid_s
        self._w_gaze[k] = gaze_ray
        self._w_kp[k] = keypoint_rays
        self._w_link[k] = linked
        self._w_len = k + 1
        self._count += 1

    def _maybe_refit(self) -> None:
        count = self._count
        if count < self._next_refit:
            return
        if self.refit_executor is not None and self._refit_future is not None:
            return  # the previous refit still runs: this one is due again at the next push
        # the last min(count, window) fixations
        b = self._w_len
        a = b - min(count, self.window)
        link = self._w_link[a:b].copy()
        link[0] = False
        rays = FixationRays(self.names, self._w_mid[a:b].copy(), self._w_gaze[a:b].copy(), self._w_kp[a:b].copy(), link)
        # The first fit runs both EM starts; later ones continue from the parameters in
        # force (a few rounds), which bounds the cost of a refit on the window.
        warm = self.params if self.n_refits else None
        kw = dict(field_sr=self.field_sr, none_threshold_deg=self.none_threshold_deg, estimate_offset=self.estimate_offset,
                  warm_start=warm, max_iter=10 if warm is not None else 40,
                  keypoint_bias_pseudo=self.keypoint_bias_pseudo)
        if self.refit_executor is None:
            self._swap_in(fit_hmm(rays, **kw)[0])
        else:
            self._refit_future = self.refit_executor.submit(fit_hmm, rays, **kw)
        nxt = 2 * self._next_refit
        self._next_refit = nxt if nxt <= self.window else count + self.refit_every

    def push(self, start_s: float, end_s: float, gaze_ray: np.ndarray, keypoint_rays: np.ndarray, *, linked: bool | None = None):
        """Add one fixation's raw mean gaze ray (3,) and keypoint rays (n, 3) (NaN: none).

        ``linked`` (optional) overrides the gap rule: whether this fixation continues the
        chain of the previous one (batch callers pass their rays' ``link``).

        Returns
        -------
        (index, label, probabilities (n,), settled_index, settled_label).
        """
        n = len(self.names)
        prev = self._prev
        if linked is None:
            linked = prev is not None
            if linked and self.max_gap_s is not None:
                linked = (start_s - prev[0]) <= self.max_gap_s
        linked = bool(linked) and prev is not None
        g_raw = np.asarray(gaze_ray, dtype=np.float64)
        kp = np.asarray(keypoint_rays, dtype=np.float64)
        self._remember(0.5 * (start_s + end_s), g_raw, kp, linked)
        if self._refit_future is not None:
            self._collect_refit()
        self._maybe_refit()
        g = self._correct(g_raw)
        kpb = kp if self._bias is None else biased_keypoints(kp, self._bias)
        d = kpb - g
        position = 0.5 * np.einsum("ij,ij->i", d, d)
        position[position != position] = np.inf
        best = float(position.min())
        forced = not math.isfinite(g[0]) or not math.isfinite(best)
        if not forced and self._none_limit is not None:
            forced = best > self._none_limit
        # hmm_costs() on this one row (same operations, constants from _set_constants)
        # (hmm_costs' "+inf where not finite" is a no-op here: position is finite or +inf,
        # and +inf / σ² + c is +inf already)
        unary = np.empty(n + 1)
        unary[:n] = position / self._pos_s2 + self._pos_log
        unary[n] = -self._log_none
        if forced:
            unary[:n] = np.inf
            unary[n] = 0.0
        if linked:
            prev_kp = prev[2] if self._bias is None else biased_keypoints(prev[2], self._bias)
            v = velocity_distance(self._correct_prev(prev), g, prev_kp, kpb)
            v[v != v] = 0.0
            log_g = self._vel_g0 - 2.0 * v / self._vel_s2 - self._vel_log
            pairwise = self._pair_base.copy()
            pairwise[:n, :n] -= np.logaddexp(log_g, self._vel_u)
        else:
            unary -= self._log_pi
            pairwise = self._zeros_pair
        # log_transfer() of this row at temperature 1 (pairwise · 1 is pairwise; where() with
        # every state possible is the identity)
        possible = np.isfinite(unary)
        every = bool(possible.all())
        u = unary if every else np.where(possible, unary, 0.0)
        logw = ((pairwise if linked else pairwise * 0.0) + u[None, :]) * -1.0
        if not every:
            logw = np.where(possible[None, :], logw, -np.inf)
        if self._delta is None or not linked:
            best_prev = 0 if self._delta is None else int(self._delta.argmin())
            self._delta, _ = viterbi_step(np.zeros(n + 1) if self._delta is None else self._delta, unary, self._zeros_pair)
            back = np.full(n + 1, best_prev, dtype=np.int64)
            self._log_alpha = _forward_one(self._start_alpha, logw)
        else:
            self._delta, back = viterbi_step(self._delta, unary, pairwise)
            self._log_alpha = _forward_one(self._log_alpha, logw)
        self._back.append(back)
        self._prev = (end_s, g_raw, kp, forced, self._inv, g)
        t = len(self._back) - 1
        end = int(self._delta.argmin())
        label = NONE_LABEL if end == n else self.names[end]
        proba = np.exp(self._log_alpha[:n])
        settled_index = settled_label = None
        if self.lag > 0 and t >= self.lag:
            s = settled_state(self._back, t, end, self.lag)
            settled_index = t - self.lag
            settled_label = NONE_LABEL if s == n else self.names[s]
        return t, label, proba, settled_index, settled_label

    def best_path(self) -> np.ndarray:
        """(t,) str: the Viterbi labels of every fixation so far under the piecewise parameters."""
        if not self._back:
            return np.zeros(0, dtype=str)
        path = backtrack(self._back, int(np.argmin(self._delta)))
        names = np.asarray(self.names + (NONE_LABEL,), dtype=object)
        return names[path].astype(str)


# ---------------------------------------------------------------------------- labeler
class HMMLabeler(ChainLabeler):
    """The default labeler: the HMM of this module, fitted by EM on each recording it labels.

    Parameters
    ----------
    adapt: True (default): every :meth:`label` / :meth:`predict` fits the model on the
        recording it labels (no labelled data). False: use the parameters of the last
        :meth:`fit` (frozen).
    estimate_offset: fit a calibration rotation of the gaze (default True).
    none_threshold: optional hard ``none`` threshold, degrees (default off: ``none`` is a
        state of the model).
    **kwargs: ``keypoint_names``, ``frame_tolerance_s``, ``max_gap_s`` as
        :class:`~gazeassist.labeling.labelers.ChainLabeler` (gamma and temperature do not
        apply: the model sets its own weights).

    Attributes (after labeling or fitting)
    --------------------------------------
    params_: :class:`HMMParams`; fit_report_: :class:`FitReport`.
    """

    method = "hmm"
    _tunes_gamma = False

    def __init__(self, *, adapt: bool = True, estimate_offset: bool = True, none_threshold: float | None = None,
                 keypoint_names=None, frame_tolerance_s: float | None = None, max_gap_s: float | None = None,
                 keypoint_bias_pseudo: float | None = KEYPOINT_BIAS_PSEUDO) -> None:
        super().__init__(none_threshold=none_threshold, keypoint_names=keypoint_names, frame_tolerance_s=frame_tolerance_s, max_gap_s=max_gap_s)
        self.adapt = bool(adapt)
        self.estimate_offset = bool(estimate_offset)
        self.keypoint_bias_pseudo = _check_pseudo(keypoint_bias_pseudo)
        self.keypoint_bias_pseudo = None if keypoint_bias_pseudo is None else float(keypoint_bias_pseudo)
        self.field_sr = DEFAULT_FIELD_SR

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "params_") and not self.adapt

    def get_params(self) -> dict[str, Any]:
        return {
            "adapt": self.adapt, "estimate_offset": self.estimate_offset, "none_threshold": self.none_threshold,
            "keypoint_names": None if self.keypoint_names is None else list(self.keypoint_names),
            "frame_tolerance_s": self.frame_tolerance_s, "max_gap_s": self.max_gap_s,
            "keypoint_bias_pseudo": self.keypoint_bias_pseudo,
        }

    def to_dict(self) -> dict[str, Any]:
        fitted = {}
        if hasattr(self, "params_"):
            fitted = {"params_": self.params_.to_dict(), "classes_": list(self.classes_)}
        return {"method": self.method, "params": self.get_params(), "fitted": fitted}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "HMMLabeler":
        obj = cls(**dict(data.get("params", {})))
        fitted = data.get("fitted") or {}
        if fitted:
            obj.params_ = HMMParams.from_dict(fitted["params_"])
            obj.classes_ = tuple(fitted["classes_"])
            obj.field_sr = obj.params_.field_sr
        return obj

    def features(self, fixations, gaze, keypoints, camera):
        self.field_sr = camera_field_sr(camera)
        return super().features(fixations, gaze, keypoints, camera)

    def fit(self, fixations, gaze, keypoints, camera, labels=None) -> "HMMLabeler":
        """EM on this recording (``labels`` are not used: the model needs none)."""
        features = self.features(fixations, gaze, keypoints, camera)
        return self.fit_features(features)

    def fit_features(self, features: FixationFeatures, truth=None) -> "HMMLabeler":
        self.classes_ = tuple(features.names)
        self.params_, self.fit_report_ = fit_hmm(features.rays, field_sr=self.field_sr, none_threshold_deg=self.none_threshold,
                                                  estimate_offset=self.estimate_offset, keypoint_bias_pseudo=self.keypoint_bias_pseudo)
        return self

    def decode_features(self, features: FixationFeatures, *, gamma=None, temperature=None, true_labels=None):
        """Labels (m,) and keypoint marginals (m, n) (rows sum to 1 − p(none))."""
        if self.adapt or not hasattr(self, "params_"):
            self.fit_features(features)
        n = len(features.names)
        path, post = decode_hmm(features.rays, self.params_, none_threshold_deg=self.none_threshold)
        names = np.asarray(tuple(features.names) + (NONE_LABEL,), dtype=object)
        return names[path].astype(str), post[:, :n]

    def decode_causal(self, features: FixationFeatures, **filter_options):
        """What the streaming labeler says fixation by fixation (calibration, then refits).

        Returns (labels (m,) str, filtered keypoint probabilities (m, n), best path (m,) str).
        """
        filter_options.setdefault("keypoint_bias_pseudo", self.keypoint_bias_pseudo)
        f = HMMFilter(features.names, field_sr=self.field_sr, max_gap_s=None, none_threshold_deg=self.none_threshold,
                      estimate_offset=self.estimate_offset, **filter_options)
        rays = features.rays
        labels, proba = [], []
        for t in range(len(rays)):
            # the chain link of the batch rays decides (the gap rule was applied when they were built)
            _, lab, p, _, _ = f.push(rays.mid_s[t], rays.mid_s[t], rays.gaze_ray[t], rays.keypoint_ray[t], linked=bool(rays.link[t]))
            labels.append(lab)
            proba.append(p)
        return np.asarray(labels, dtype=str), np.asarray(proba).reshape(len(rays), len(features.names)), f.best_path()
