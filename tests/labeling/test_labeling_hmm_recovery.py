"""The labeling HMM's EM recovers known parameters, and its likelihood is the model's.

Recovery: fixations drawn from the HMM's own generative model (sticky transitions with
refixation runs, chain starts from π, 2-D Gaussian gaze around the looked-at keypoint,
``none`` uniform over the image) with known σ_p, stay and π; EM, given no labels, must
return them. (Here the simulation *should* speak the estimator's language: it checks that
the estimator is consistent, not that the model fits real gaze.)

Brute force: on tiny inputs the E-step's log likelihood and posteriors equal an
enumeration of every label sequence scored with the model's formulas written out afresh
(module docstring of labeling/hmm.py): start prior π at every chain start, A = s I +
(1 − s) π, e_p, e_v with outliers, 1/Ω for ``none``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.special import logsumexp

from gazeassist.base import CameraModel
from gazeassist.labeling.fixation_rays import FixationRays, features_from_rays
from gazeassist.labeling.hmm import HMMParams, _e_step, _m_step, camera_field_sr, fit_hmm, forced_none_mask

CAM = CameraModel.pinhole(1280, 720, 830.0)
FIELD_SR = camera_field_sr(CAM)
NAMES = ("a", "b", "c")


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _tangent_noise(rng, ray, sigma_rad):
    """ray turned by a 2-D isotropic Gaussian tangent offset of spread sigma_rad per axis."""
    e1 = _unit(np.cross(ray, [0.0, 1.0, 0.0]))
    e2 = np.cross(ray, e1)
    d = rng.normal(0.0, sigma_rad, 2)
    return _unit(ray + d[0] * e1 + d[1] * e2)


def sample_recording(seed: int, *, m: int, sigma_position_deg: float, stay: float, frequency, chain_len: int):
    """(rays, true state index (m,)) from the HMM's generative model; keypoints static per
    chain, at least 8 deg apart, within the image."""
    rng = np.random.default_rng(seed)
    n = len(NAMES)
    freq = np.asarray(frequency, dtype=float)
    link = np.ones(m, dtype=bool)
    link[::chain_len] = False
    states = np.empty(m, dtype=int)
    gaze = np.empty((m, 3))
    kp = np.empty((m, n, 3))
    for t in range(m):
        if not link[t]:  # a new chain: new keypoint layout, state drawn from π
            while True:
                px = rng.uniform([200, 120], [1080, 600], size=(n, 2))
                rays = CAM.pixels_to_rays(px)
                cos = rays @ rays.T
                if np.all(np.degrees(np.arccos(np.clip(cos[np.triu_indices(n, 1)], -1, 1))) > 8.0):
                    break
            states[t] = rng.choice(n + 1, p=freq)
        else:
            states[t] = states[t - 1] if rng.random() < stay else rng.choice(n + 1, p=freq)
        kp[t] = rays
        if states[t] == n:  # none: anywhere in the image
            gaze[t] = CAM.pixels_to_rays(rng.uniform([0, 0], [1280, 720], size=(1, 2)))[0]
        else:
            gaze[t] = _tangent_noise(rng, rays[states[t]], math.radians(sigma_position_deg))
    return FixationRays(NAMES, np.arange(m) * 0.5, gaze, kp, link), states


TRUTHS = [
    pytest.param(0.6, 0.6, (0.4, 0.3, 0.2, 0.1), 50, id="sticky-refixations"),
    pytest.param(1.2, 0.25, (0.3, 0.3, 0.25, 0.15), 50, id="broad-less-sticky"),
    pytest.param(0.8, 0.5, (0.5, 0.2, 0.2, 0.1), 4, id="short-chains"),
]


@pytest.mark.parametrize("sigma_deg, stay, frequency, chain_len", TRUTHS)
def test_em_recovers_spread_stickiness_and_frequencies(sigma_deg, stay, frequency, chain_len):
    rays, states = sample_recording(5, m=2400, sigma_position_deg=sigma_deg, stay=stay, frequency=frequency, chain_len=chain_len)
    # refixation runs are there: the data's own share of repeated states is ~ s + (1 - s) Σπ²
    same = states[1:] == states[:-1]
    assert same[rays.link[1:]].mean() > 0.3
    params, _ = fit_hmm(rays, field_sr=FIELD_SR, estimate_offset=False)
    assert math.degrees(params.sigma_position_rad) == pytest.approx(sigma_deg, rel=0.08)
    assert params.stay == pytest.approx(stay, abs=0.05)
    np.testing.assert_allclose(params.frequency, frequency, atol=0.04)


def test_recovery_needs_the_truth_not_the_start():
    # the same data fitted from another start: the same answer (EM finds it, the start does not set it)
    rays, _ = sample_recording(6, m=1500, sigma_position_deg=0.6, stay=0.6, frequency=(0.4, 0.3, 0.2, 0.1), chain_len=50)
    a, _ = fit_hmm(rays, field_sr=FIELD_SR, estimate_offset=False, start_sigmas_deg=(1.5,))
    b, _ = fit_hmm(rays, field_sr=FIELD_SR, estimate_offset=False, start_sigmas_deg=(5.0,))
    assert a.sigma_position_rad == pytest.approx(b.sigma_position_rad, rel=0.02)
    assert a.stay == pytest.approx(b.stay, abs=0.02)


# ---------------------------------------------------------------------------- brute force
def _model_log_joint(path, feats, params, n):
    """log p(path, observations) from the model's formulas (not from hmm_costs)."""
    sp2, sv2, eps, s, pi = params.sigma_position_rad**2, params.sigma_velocity_rad**2, params.outlier_velocity, params.stay, params.frequency
    omega = params.field_sr

    def log_ep(t, k):
        if k == n:
            return -math.log(omega)
        theta2 = 2.0 * feats.position[t, k]
        return -theta2 / (2 * sp2) - math.log(2 * math.pi * sp2)

    def log_ev(t, i, j):
        if i == n or j == n:
            return -math.log(omega)
        phi2 = 4.0 * feats.velocity[t, i, j]
        return math.log((1 - eps) * math.exp(-phi2 / (2 * sv2)) / (2 * math.pi * sv2) + eps / omega)

    total = 0.0
    for t, k in enumerate(path):
        if not feats.link[t]:
            total += math.log(pi[k]) + log_ep(t, k)
        else:
            i = path[t - 1]
            total += math.log(s * (i == k) + (1 - s) * pi[k]) + log_ev(t, i, k) + log_ep(t, k)
    return total


@pytest.mark.parametrize("breaks", [(), (3,), (2, 4)], ids=["one-chain", "one-break", "two-breaks"])
@pytest.mark.parametrize("seed", range(3))
def test_e_step_equals_brute_force_over_label_sequences(seed, breaks):
    n = 2
    rng = np.random.default_rng(seed)
    rays, _ = sample_recording(seed, m=6, sigma_position_deg=2.0, stay=0.5, frequency=(0.4, 0.3, 0.1, 0.2), chain_len=100)
    link = np.ones(6, dtype=bool)
    link[0] = False
    link[list(breaks)] = False
    rays = FixationRays(NAMES[:n], rays.mid_s, rays.gaze_ray, rays.keypoint_ray[:, :n], link)
    feats = features_from_rays(rays)
    params = HMMParams(math.radians(rng.uniform(1.5, 4.0)), math.radians(rng.uniform(1.0, 5.0)), 0.1, rng.uniform(0.2, 0.7),
                       _unit_sum(rng.uniform(0.2, 1.0, n + 1)), np.zeros((1, 3)), FIELD_SR)
    post, loglik, xi = _e_step(feats, forced_none_mask(feats), params)
    paths = list(itertools.product(range(n + 1), repeat=6))
    logw = np.array([_model_log_joint(p, feats, params, n) for p in paths])
    assert loglik == pytest.approx(logsumexp(logw), abs=1e-9)
    w = np.exp(logw - logsumexp(logw))
    P = np.array(paths)
    for t in range(6):
        np.testing.assert_allclose(post[t], [w[P[:, t] == k].sum() for k in range(n + 1)], atol=1e-10)
    # ...and the M-step's π, from those exact posteriors: chain starts plus non-sticky moves
    new = _m_step(rays, feats, forced_none_mask(feats), post, xi, params, estimate_offset=False)
    starts = ~link
    sticky = np.zeros(n + 1)
    moves = np.zeros(n + 1)
    for t in np.flatnonzero(link):
        for i in range(n + 1):
            for j in range(n + 1):
                pij = w[(P[:, t - 1] == i) & (P[:, t] == j)].sum()
                share = params.stay / (params.stay + (1 - params.stay) * params.frequency[j]) if i == j else 0.0
                sticky[j] += pij * share
                moves[j] += pij * (1 - share)
    at_starts = np.array([sum(w[P[:, t0] == k].sum() for t0 in np.flatnonzero(starts)) for k in range(n + 1)])
    counts = moves + at_starts + 0.5  # Dirichlet(1.5) pseudo-count
    np.testing.assert_allclose(new.frequency, counts / counts.sum(), atol=1e-10)
    n_links = int(link[1:].sum())
    assert new.stay == pytest.approx((sticky.sum() + 1.0) / (n_links + 2.0), abs=1e-10)
    # ...the position spread: the γ-weighted mean of θ²/2 over keypoint states, with two
    # pseudo-fixations at 1° (module docstring), from the brute-force γ
    gam = np.array([[w[P[:, t] == k].sum() for k in range(n + 1)] for t in range(6)])
    theta2 = 2.0 * feats.position
    sp2 = (np.sum(gam[:, :n] * theta2 / 2.0) + 2.0 * math.radians(1.0) ** 2) / (gam[:, :n].sum() + 2.0)
    assert new.sigma_position_rad == pytest.approx(math.sqrt(sp2), rel=1e-9)
    # ...the velocity spread and the outlier share: each keypoint pair's transition, weighted
    # by its brute-force ξ, split into the Gaussian part (responsibility r) and the outlier
    # part (1 − r); σ_v² = Σ ξ r φ²/2 / Σ ξ r (+ 2 pseudo-moves at 1°), ε with a Beta(1, 19) prior
    sv2, eps, omega = params.sigma_velocity_rad**2, params.outlier_velocity, params.field_sr
    num = den = out = tot = 0.0
    for t in np.flatnonzero(link):
        for i in range(n):
            for j in range(n):
                pij = w[(P[:, t - 1] == i) & (P[:, t] == j)].sum()
                phi2 = 4.0 * feats.velocity[t, i, j]
                g = (1 - eps) * math.exp(-phi2 / (2 * sv2)) / (2 * math.pi * sv2)
                r = g / (g + eps / omega)
                num += pij * r * phi2 / 2.0
                den += pij * r
                out += pij * (1 - r)
                tot += pij
    sv2_new = (num + 2.0 * math.radians(1.0) ** 2) / (den + 2.0)
    assert new.sigma_velocity_rad == pytest.approx(math.sqrt(sv2_new), rel=1e-9)
    assert new.outlier_velocity == pytest.approx(float(np.clip((out + 1.0) / (tot + 20.0), 1e-4, 0.5)), rel=1e-9)
    assert new.field_sr == params.field_sr
    assert new.keypoint_bias is None
    np.testing.assert_array_equal(new.offset_rotvec_rad, params.offset_rotvec_rad)


def _unit_sum(x):
    return np.asarray(x) / np.sum(x)


# ---------------------------------------------------------------------------- parameters and fit options
def test_start_parameters_are_the_documented_generic_ones():
    p = HMMParams.start(4, sigma_position_deg=2.0, field_sr=1.7)
    assert math.degrees(p.sigma_position_rad) == pytest.approx(2.0)
    assert math.degrees(p.sigma_velocity_rad) == pytest.approx(1.5)
    assert (p.outlier_velocity, p.stay, p.field_sr) == (0.05, 0.3, 1.7)
    np.testing.assert_allclose(p.frequency, [0.2375] * 4 + [0.05])
    np.testing.assert_array_equal(p.offset_rotvec_rad, np.zeros((1, 3)))
    assert p.keypoint_bias is None
    d = HMMParams.start(2)
    assert math.degrees(d.sigma_position_rad) == pytest.approx(1.5)
    assert d.field_sr == pytest.approx(1280 * 720 / 830.0**2)


def test_parameters_round_trip_through_a_dict_in_degrees():
    p = HMMParams(math.radians(0.7), math.radians(2.5), 0.08, 0.45, np.array([0.5, 0.3, 0.2]),
                  np.radians([[1.0, -2.0, 0.5], [0.0, 3.0, 0.0]]), 1.25, np.radians([[0.2, 0.0, -0.1], [-0.2, 0.0, 0.1]]))
    d = p.to_dict()
    assert d["sigma_position_deg"] == pytest.approx(0.7) and d["sigma_velocity_deg"] == pytest.approx(2.5)
    np.testing.assert_allclose(d["offset_rotvec_deg"], [[1.0, -2.0, 0.5], [0.0, 3.0, 0.0]])
    np.testing.assert_allclose(d["keypoint_bias_deg"], [[0.2, 0.0, -0.1], [-0.2, 0.0, 0.1]])
    q = HMMParams.from_dict(d)
    for name in ("sigma_position_rad", "sigma_velocity_rad", "outlier_velocity", "stay", "field_sr"):
        assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-12)
    np.testing.assert_allclose(q.frequency, p.frequency)
    np.testing.assert_allclose(q.offset_rotvec_rad, p.offset_rotvec_rad)
    np.testing.assert_allclose(q.keypoint_bias, p.keypoint_bias)
    no_bias = HMMParams.from_dict({k: v for k, v in d.items() if k != "keypoint_bias_deg"})
    assert no_bias.keypoint_bias is None


def test_the_field_of_view_reaches_the_fit():
    rays, _ = sample_recording(7, m=200, sigma_position_deg=0.8, stay=0.5, frequency=(0.4, 0.3, 0.2, 0.1), chain_len=50)
    for omega in (0.5, 3.0):
        p, _ = fit_hmm(rays, field_sr=omega, estimate_offset=False, max_iter=3)
        assert p.field_sr == omega
        w, _ = fit_hmm(rays, field_sr=omega, estimate_offset=False, max_iter=2, warm_start=HMMParams.start(3))
        assert w.field_sr == omega
    # a wider field makes `none` less likely (its density 1/Ω is lower)
    wide, _ = fit_hmm(rays, field_sr=30.0, estimate_offset=False)
    narrow, _ = fit_hmm(rays, field_sr=0.05, estimate_offset=False)
    assert wide.frequency[-1] < narrow.frequency[-1]


@pytest.mark.parametrize("offset_deg", [0.0, 25.0])
def test_the_fit_with_the_higher_likelihood_is_kept(offset_deg):
    """After two EM rounds the starts differ; the report's start is the better one."""
    from scipy.spatial.transform import Rotation

    rays, _ = sample_recording(8, m=300, sigma_position_deg=0.6, stay=0.5, frequency=(0.4, 0.3, 0.2, 0.1), chain_len=300)
    R = Rotation.from_rotvec([0.0, math.radians(offset_deg), 0.0])
    rays = FixationRays(rays.names, rays.mid_s, R.apply(rays.gaze_ray), rays.keypoint_ray, rays.link)
    p, rep = fit_hmm(rays, field_sr=FIELD_SR, max_iter=2, keypoint_bias_pseudo=None)
    lls = {k.removeprefix("start_"): v["log_likelihood"] for k, v in rep.per_start.items()}
    assert set(lls) == {"1.5", "30"}
    assert abs(lls["1.5"] - lls["30"]) > 1e-3
    assert rep.start == max(lls, key=lls.get)
    assert rep.log_likelihood == lls[rep.start]
    # the same start alone gives the same parameters
    alone, _ = fit_hmm(rays, field_sr=FIELD_SR, max_iter=2, keypoint_bias_pseudo=None, start_sigmas_deg=(float(rep.start),))
    assert alone.sigma_position_rad == p.sigma_position_rad


def test_one_rotation_per_chain_even_when_the_last_chain_is_one_fixation():
    from scipy.spatial.transform import Rotation

    rays, _ = sample_recording(9, m=241, sigma_position_deg=0.5, stay=0.5, frequency=(0.4, 0.3, 0.2, 0.1), chain_len=120)
    assert (~rays.link).sum() == 3  # chains of 120, 120 and 1 fixation
    rot = np.zeros((241, 3))
    rot[:120, 1] = math.radians(6.0)
    rot[120:, 0] = math.radians(-4.0)
    g = Rotation.from_rotvec(rot).apply(rays.gaze_ray)
    rays = FixationRays(rays.names, rays.mid_s, g, rays.keypoint_ray, rays.link)
    p, _ = fit_hmm(rays, field_sr=FIELD_SR, keypoint_bias_pseudo=None)
    assert p.offset_rotvec_rad.shape == (3, 3)
    np.testing.assert_allclose(np.degrees(p.offset_rotvec_rad[0]), [0.0, 6.0, 0.0], atol=0.3)
    np.testing.assert_allclose(np.degrees(p.offset_rotvec_rad[1]), [-4.0, 0.0, 0.0], atol=0.3)
    # one fixation cannot determine a rotation: the last chain keeps none
    np.testing.assert_array_equal(p.offset_rotvec_rad[2], 0.0)


@pytest.mark.parametrize("breaks", [(), (3,)], ids=["one-chain", "one-break"])
@pytest.mark.parametrize("seed", range(3))
def test_decoding_is_the_brute_force_map_path_and_posteriors(seed, breaks):
    from gazeassist.labeling.hmm import decode_hmm

    n = 2
    rng = np.random.default_rng(10 + seed)
    rays, _ = sample_recording(seed, m=6, sigma_position_deg=2.0, stay=0.5, frequency=(0.4, 0.3, 0.1, 0.2), chain_len=100)
    link = np.ones(6, dtype=bool)
    link[0] = False
    link[list(breaks)] = False
    rays = FixationRays(NAMES[:n], rays.mid_s, rays.gaze_ray, rays.keypoint_ray[:, :n], link)
    params = HMMParams(math.radians(rng.uniform(1.5, 4.0)), math.radians(rng.uniform(1.0, 5.0)), 0.1, rng.uniform(0.5, 0.9),
                       _unit_sum(rng.uniform(0.2, 1.0, n + 1)), np.zeros((1, 3)), FIELD_SR)
    path, post = decode_hmm(rays, params)
    feats = features_from_rays(rays)
    paths = list(itertools.product(range(n + 1), repeat=6))
    logw = np.array([_model_log_joint(p, feats, params, n) for p in paths])
    assert tuple(path) == paths[int(np.argmax(logw))]
    w = np.exp(logw - logsumexp(logw))
    P = np.array(paths)
    for t in range(6):
        np.testing.assert_allclose(post[t], [w[P[:, t] == k].sum() for k in range(n + 1)], atol=1e-10)


def test_a_chain_too_short_for_a_rotation_keeps_the_one_it_had():
    """A warm-started fit re-estimates each chain's rotation from its own fixations; a chain
    with too little weight to determine one keeps the rotation it started with."""
    from scipy.spatial.transform import Rotation

    rays, _ = sample_recording(12, m=122, sigma_position_deg=0.5, stay=0.5, frequency=(0.4, 0.3, 0.2, 0.1), chain_len=120)
    assert (~rays.link).sum() == 2  # chains of 120 and 2 fixations
    rot = np.zeros((122, 3))
    rot[:, 1] = math.radians(5.0)
    rays = FixationRays(rays.names, rays.mid_s, Rotation.from_rotvec(rot).apply(rays.gaze_ray), rays.keypoint_ray, rays.link)
    start = HMMParams.start(3, field_sr=FIELD_SR)
    kept = np.radians([[0.0, 4.0, 0.0], [1.0, 2.0, 3.0]])
    warm = HMMParams(start.sigma_position_rad, start.sigma_velocity_rad, start.outlier_velocity, start.stay,
                     start.frequency, kept, FIELD_SR)
    p, _ = fit_hmm(rays, field_sr=FIELD_SR, warm_start=warm, max_iter=5, keypoint_bias_pseudo=None)
    assert p.offset_rotvec_rad.shape == (2, 3)
    np.testing.assert_allclose(np.degrees(p.offset_rotvec_rad[0]), [0.0, 5.0, 0.0], atol=0.3)
    np.testing.assert_allclose(p.offset_rotvec_rad[1], kept[1], atol=1e-12)
