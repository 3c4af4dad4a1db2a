"""Per-keypoint biases of the HMM labeler: parallax that one calibration rotation cannot take.

A 2-D gaze mapper calibrated at one depth reports objects nearer than that depth shifted
against farther ones (sim/eyetracker.py). Here a moving "tool" (most fixations) and two
static "morsels" 1.8° apart, whose fixations land 0.8° toward each other's side on top
of a shared rotation: one rotation fits the tool and leaves the morsels half confused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.labeling import HMMLabeler
from gazeassist.labeling.fixation_rays import FixationRays, features_from_rays
from gazeassist.labeling.hmm import KEYPOINT_BIAS_PSEUDO, HMMFilter, HMMParams, decode_hmm, fit_hmm

NAMES = ("tool", "morsel_a", "morsel_b", "joint")


def _ray(az_deg, el_deg):
    az, el = np.radians(az_deg), np.radians(el_deg)
    return np.stack([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)], axis=-1)


def _recording(seed: int, *, bias_deg: float = 0.8, rotation_deg: float = 3.0, m: int = 150, noise_deg: float = 0.45,
               separation_deg: float = 1.4, stay: float = 0.2):
    """(rays, truth index) of one recording: the tool wanders, morsels and a joint stay put."""
    rng = np.random.default_rng(seed)
    t = np.arange(m) * 0.4
    sway = 0.3 * np.stack([np.sin(t / 3.0), np.cos(t / 4.0)], axis=1)  # head sway, deg
    tool = np.cumsum(rng.normal(0, 0.6, (m, 2)), axis=0) * 0.3 + np.array([-6.0, 2.0])
    kp_deg = np.stack([tool, np.tile([0.0, 6.0], (m, 1)), np.tile([separation_deg, 6.0], (m, 1)), np.tile([-10.0, -4.0], (m, 1))], axis=1)
    kp_deg = kp_deg + sway[:, None, :]
    # truth: a sticky chain, about 60 % tool
    truth = np.empty(m, dtype=int)
    freq = np.array([0.6, 0.17, 0.17, 0.06])
    truth[0] = 0
    for i in range(1, m):
        truth[i] = truth[i - 1] if rng.random() < stay else rng.choice(4, p=freq)
    # where gaze lands: the keypoint, the morsels moved by the bias (both toward +x, e.g.
    # nearer than the calibration depth), noise; then the shared rotation
    land = kp_deg[np.arange(m), truth] + rng.normal(0, noise_deg, (m, 2))
    land[np.isin(truth, (1, 2)), 0] += bias_deg
    g = Rotation.from_euler("y", rotation_deg, degrees=True).apply(_ray(land[:, 0], land[:, 1]))
    link = np.ones(m, dtype=bool)
    link[0] = False
    rays = FixationRays(NAMES, t, g, _ray(kp_deg[..., 0], kp_deg[..., 1]), link)
    return rays, truth


def _accuracy(rays, truth, **kw):
    params, _ = fit_hmm(rays, **kw)
    path, _ = decode_hmm(rays, params)
    return float(np.mean(path == truth)), params


@pytest.mark.slow
def test_biases_untangle_morsels_that_one_rotation_leaves_confused():
    accs_on, accs_off = [], []
    for seed in range(3):
        rays, truth = _recording(seed)
        accs_on.append(_accuracy(rays, truth)[0])  # default: biases on
        accs_off.append(_accuracy(rays, truth, keypoint_bias_pseudo=None)[0])
    assert KEYPOINT_BIAS_PSEUDO is not None
    assert min(accs_on) > 0.94
    assert np.mean(accs_on) > np.mean(accs_off) + 0.02


def test_fitted_biases_are_the_morsels_shift_relative_to_the_tool():
    rays, truth = _recording(4)
    _, params = _accuracy(rays, truth)
    b = np.degrees(params.keypoint_bias)
    rel = b[1:3, 0] - b[0, 0]  # x (right) shift of the morsels against the tool, deg
    # 0.8 deg, shrunk by the pseudo-fixations and partly taken by the rotation (which the
    # tool's many fixations pull toward the morsels' side)
    assert np.all((rel > 0.15) & (rel < 0.9)) and rel.mean() > 0.25
    assert np.linalg.norm(b[0]) < 0.3 and np.linalg.norm(b[3]) < 0.3  # tool and joint: no parallax
    angle = math.degrees(np.linalg.norm(params.offset_rotvec_rad[-1]))
    assert abs(angle - 3.0) < 0.6


def test_without_parallax_the_biases_stay_small_and_cost_nothing():
    rays, truth = _recording(5, bias_deg=0.0)
    acc_on, params = _accuracy(rays, truth)
    acc_off, _ = _accuracy(rays, truth, keypoint_bias_pseudo=None)
    assert np.degrees(np.linalg.norm(params.keypoint_bias, axis=1)).max() < 0.25
    assert acc_on >= acc_off - 0.01


def test_a_large_offset_is_still_found_with_biases_on():
    """The cold starts fit without biases; biases fitted on diffuse early posteriors would
    split a large offset between the rotation and every keypoint."""
    rays, truth = _recording(6, rotation_deg=16.0)
    acc, params = _accuracy(rays, truth)
    assert acc > 0.95
    assert abs(math.degrees(np.linalg.norm(params.offset_rotvec_rad[-1])) - 16.0) < 1.0


def test_streaming_filter_applies_the_biases():
    rays, truth = _recording(7)
    params, _ = fit_hmm(rays)
    from dataclasses import replace

    def stream(p):
        f = HMMFilter(NAMES, calibration_fixations=10**6, start=p)
        return np.array([NAMES.index(lab) if lab in NAMES else -1
                         for lab in (f.push(s, s, g, k, linked=bool(lk))[1] for s, g, k, lk in zip(rays.mid_s, rays.gaze_ray, rays.keypoint_ray, rays.link))])

    with_bias = np.mean(stream(params) == truth)
    without = np.mean(stream(replace(params, keypoint_bias=None)) == truth)
    assert with_bias >= without
    # a wrong bias that moves morsel_a onto morsel_b must cost the filter (it reads the biases)
    wrong = np.zeros((len(NAMES), 3))
    wrong[1, 0] = math.radians(1.4)
    assert np.mean(stream(replace(params, keypoint_bias=wrong)) == truth) < with_bias - 0.05


def test_biases_round_trip_through_saved_parameters():
    rays, truth = _recording(8)
    lab = HMMLabeler()
    lab.fit_features(features_from_rays(rays))
    back = HMMLabeler.from_dict(lab.to_dict())
    np.testing.assert_allclose(back.params_.keypoint_bias, lab.params_.keypoint_bias, rtol=1e-12, atol=1e-15)
    assert back.keypoint_bias_pseudo == lab.keypoint_bias_pseudo == KEYPOINT_BIAS_PSEUDO
    old = HMMParams.from_dict({k: v for k, v in lab.params_.to_dict().items() if k != "keypoint_bias_deg"})
    assert old.keypoint_bias is None  # parameters saved before biases existed still load


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_bias_shrinkage_is_checked(bad):
    with pytest.raises(GazeassistError, match="keypoint_bias_pseudo must be a positive number of pseudo-fixations or None, got [^X]*$") as e:
        HMMLabeler(keypoint_bias_pseudo=bad)
    assert e.value.column == "keypoint_bias_pseudo"


@pytest.mark.parametrize("seed", [4, 9])
def test_the_position_spread_is_measured_after_the_biases(seed):
    """With biases the gaze's spread around each keypoint is the generated noise (0.45°);
    without them the morsels' parallax shift adds to it."""
    rays, _ = _recording(seed, m=400)
    with_b, _ = fit_hmm(rays)
    without, _ = fit_hmm(rays, keypoint_bias_pseudo=None)
    s_with, s_without = math.degrees(with_b.sigma_position_rad), math.degrees(without.sigma_position_rad)
    assert s_with == pytest.approx(0.45, abs=0.04)
    assert s_with < s_without - 0.03
