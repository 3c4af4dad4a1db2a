"""The offset-estimating decoder's pieces: smoothing, correction, recovery of a known offset."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.labeling import make_labeler
from gazeassist.labeling.fixation_rays import FixationRays, features_from_rays
from gazeassist.labeling.offset import OffsetViterbiLabeler, fit_offsets
from gazeassist.labeling.synthetic import GAP_S, make_synthetic


def _two_rotations(seed: int):
    """40 keypoint rays around the view axis, and gaze rays rotated by r1 (first 20) then r2."""
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(40, 3)) * 0.3
    k[:, 2] = 1.0
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    r1 = Rotation.from_rotvec([0.0, 0.2, 0.0])
    r2 = Rotation.from_rotvec([0.1, 0.0, 0.05])
    return k, r1, r2, np.r_[r1.apply(k[:20]), r2.apply(k[20:])]


def test_fit_offsets_per_chain_and_windowed():
    k, r1, r2, g = _two_rotations(0)
    mid = np.r_[np.arange(20.0), 100 + np.arange(20.0)]
    chain = np.r_[np.zeros(20, int), np.ones(20, int)]
    est = fit_offsets(mid, chain, g, k, np.ones(40), None)
    np.testing.assert_allclose(est[:20], np.tile(r1.as_rotvec(), (20, 1)), atol=1e-9)
    np.testing.assert_allclose(est[20:], np.tile(r2.as_rotvec(), (20, 1)), atol=1e-9)
    # Zero weight rows are ignored; a window follows a change within a chain.
    w = np.ones(40)
    w[:10] = 0.0
    np.testing.assert_allclose(fit_offsets(mid, chain, g, k, w, None)[0], r1.as_rotvec(), atol=1e-9)
    g2 = np.r_[r1.apply(k[:20]), r2.apply(k[20:])]
    est_w = fit_offsets(np.arange(40.0), np.zeros(40, int), g2, k, np.ones(40), 4.0)
    np.testing.assert_allclose(est_w[2], r1.as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(est_w[37], r2.as_rotvec(), atol=1e-9)


@pytest.mark.parametrize("t0", [-1000.0, -20.0, 0.0, 50.0])
def test_windowed_offsets_do_not_depend_on_the_clock_origin(t0):
    """Only time differences matter: the same chain at another clock origin (negative
    timestamps included) gives the same offsets, windowed (drift followed) or not."""
    k, r1, r2, g = _two_rotations(1)
    chain = np.zeros(40, int)
    ref = fit_offsets(np.arange(40.0), chain, g, k, np.ones(40), 4.0)
    got = fit_offsets(t0 + np.arange(40.0), chain, g, k, np.ones(40), 4.0)
    np.testing.assert_allclose(got, ref, atol=1e-9)
    np.testing.assert_allclose(got[2], r1.as_rotvec(), atol=1e-9)
    # a chain shorter than the window has one rotation (the window spans it)
    short = fit_offsets(t0 + np.arange(5.0) * 0.5, np.zeros(5, int), g[:5], k[:5], np.ones(5), 4.0)
    np.testing.assert_allclose(short, np.tile(r1.as_rotvec(), (5, 1)), atol=1e-9)


def test_estimate_offset_recovers_a_known_rotation_and_correction_undoes_it():
    d = make_synthetic(n_trajectories=1, n_samples=600, offset_deg=0.0, noise_deg=0.0, seed=5)
    lab = make_labeler("offset")
    clean = lab.features(d.fixations, d.gaze, d.keypoints, d.camera)
    truth = lab._label_index(d.fixations.extra["label"], clean.names)
    rot = Rotation.from_rotvec([0.0, np.deg2rad(12.0), 0.0])
    r = clean.rays
    shifted = features_from_rays(FixationRays(r.names, r.mid_s, rot.apply(r.gaze_ray), r.keypoint_ray, r.link))
    est = lab.estimate_offset(shifted, truth, np.zeros(len(truth), bool))
    np.testing.assert_allclose(est, np.tile(rot.as_rotvec(), (len(truth), 1)), atol=1e-9)
    undone = OffsetViterbiLabeler.corrected(shifted, est)
    assert np.max(np.abs(undone.position - clean.position)) < 1e-12


def test_offset_decoder_tracks_a_drifting_offset_with_a_window():
    # Offset grows from 0 to 30°: a constant estimate is wrong at both ends, a window is not.
    d = make_synthetic(n_trajectories=1, n_samples=3000, offset_deg=0.0, seed=6)
    lab_const = make_labeler("offset", max_gap_s=GAP_S / 2)
    lab_win = make_labeler("offset", max_gap_s=GAP_S / 2, bandwidth_s=10.0)
    clean = lab_const.features(d.fixations, d.gaze, d.keypoints, d.camera)
    r = clean.rays
    frac = (r.mid_s - r.mid_s.min()) / np.ptp(r.mid_s)
    rot = Rotation.from_rotvec(np.outer(frac, [np.deg2rad(30.0), 0.0, 0.0]))
    drifting = features_from_rays(FixationRays(r.names, r.mid_s, rot.apply(r.gaze_ray), r.keypoint_ray, r.link))
    truth = d.fixations.extra["label"]
    for lab in (lab_const, lab_win):
        lab.classes_ = clean.names
    acc_const = np.mean(lab_const.decode_features(drifting)[0] == truth)
    acc_win = np.mean(lab_win.decode_features(drifting)[0] == truth)
    acc_pos = np.mean(make_labeler("position").decode_features(drifting)[0] == truth)
    assert acc_win > 0.97 and acc_win >= acc_const and acc_win > acc_pos + 0.2


def test_n_iter_must_be_a_non_negative_integer():
    from gazeassist.base.errors import GazeassistError
    from gazeassist.labeling import OffsetViterbiLabeler

    for bad in (-1, 1.5):
        with pytest.raises(GazeassistError, match="n_iter"):
            OffsetViterbiLabeler(n_iter=bad)
    assert OffsetViterbiLabeler(n_iter=0).n_iter == 0


def test_n_iter_is_checked_by_name():
    from gazeassist.base.errors import GazeassistError
    from gazeassist.labeling import make_labeler

    for bad in (-1, 1.5):
        with pytest.raises(GazeassistError, match="n_iter must be a non-negative integer") as e:
            make_labeler("offset", n_iter=bad)
        assert e.value.column == "n_iter"


def test_corrected_features_keep_names_times_links_and_keypoints():
    rng = np.random.default_rng(2)
    k = rng.normal(size=(6, 2, 3)) * 0.2
    k[..., 2] = 1.0
    k /= np.linalg.norm(k, axis=-1, keepdims=True)
    r = Rotation.from_rotvec([0.0, 0.1, 0.0])
    g = r.apply(k[:, 0])
    g[3] = np.nan  # a fixation without gaze stays without
    link = np.array([False, True, True, False, True, True])
    feats = features_from_rays(FixationRays(("a", "b"), np.arange(6.0), g, k, link))
    out = OffsetViterbiLabeler.corrected(feats, np.tile(r.as_rotvec(), (6, 1)))
    assert tuple(out.names) == ("a", "b")
    np.testing.assert_array_equal(out.rays.mid_s, np.arange(6.0))
    np.testing.assert_array_equal(out.rays.link, link)
    np.testing.assert_array_equal(out.rays.keypoint_ray, k)
    ok = np.arange(6) != 3
    np.testing.assert_allclose(out.rays.gaze_ray[ok], k[ok, 0], atol=1e-12)
    assert np.all(np.isnan(out.rays.gaze_ray[3]))
    np.testing.assert_allclose(out.position[ok, 0], 0.0, atol=1e-12)


def test_zero_weight_rows_are_ignored_even_without_rays():
    rng = np.random.default_rng(3)
    k = rng.normal(size=(10, 3)) * 0.3
    k[:, 2] = 1.0
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    r = Rotation.from_rotvec([0.05, -0.1, 0.0])
    g = r.apply(k)
    w = np.ones(10)
    g[[2, 7]] = np.nan  # rows without a gaze ray carry weight 0
    w[[2, 7]] = 0.0
    est = fit_offsets(np.arange(10.0), np.zeros(10, int), g, k, w, None)
    np.testing.assert_allclose(est, np.tile(r.as_rotvec(), (10, 1)), atol=1e-9)
    # one weighted pair: the minimal rotation of that pair
    w1 = np.zeros(10)
    w1[4] = 1.0
    one = fit_offsets(np.arange(10.0), np.zeros(10, int), g, k, w1, None)[0]
    np.testing.assert_allclose(Rotation.from_rotvec(one).apply(k[4]), g[4], atol=1e-12)


def test_the_offset_labelers_options_round_trip():
    lab = make_labeler("offset", bandwidth_s=12.0, n_iter=3, max_gap_s=GAP_S / 2)
    params = lab.get_params()
    assert params["bandwidth_s"] == 12.0 and params["n_iter"] == 3
    back = type(lab).from_dict(lab.to_dict())
    assert back.bandwidth_s == 12.0 and back.n_iter == 3 and back.max_gap_s == GAP_S / 2
