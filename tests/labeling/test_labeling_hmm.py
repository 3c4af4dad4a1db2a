"""The self-fitting HMM labeler: EM sets its own weights, `none` is a state, streaming = batch."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.labeling import HMMLabeler, StreamingLabeler, make_labeler, records_from_recording
from gazeassist.labeling.fixation_rays import FixationRays
from gazeassist.labeling.hmm import decode_hmm, fit_hmm
from gazeassist.labeling.synthetic import GAP_S, make_synthetic


@pytest.fixture(scope="module")
def small():
    return make_synthetic(n_trajectories=2, n_samples=450, offset_deg=15.0, seed=11)


@pytest.mark.parametrize("offset_deg", [0.0, 30.0])
def test_em_finds_the_weights_with_no_labels(offset_deg):
    d = make_synthetic(n_trajectories=6, n_samples=600, offset_deg=offset_deg, seed=21)
    lab = make_labeler("hmm", max_gap_s=GAP_S / 2)
    labels, proba = lab.label(d.fixations, d.gaze, d.keypoints, d.camera)
    assert np.mean(labels == d.fixations.extra["label"]) > 0.97
    # One calibration rotation per trajectory (chain), of the generated magnitude.
    angles = np.degrees(np.linalg.norm(lab.params_.offset_rotvec_rad, axis=1))
    assert angles.shape == (6,)
    np.testing.assert_allclose(angles, offset_deg, atol=1.5)
    # After the correction the gaze sits within about the generated noise (0.5°).
    assert np.degrees(lab.params_.sigma_position_rad) < 1.0
    assert proba.shape == (len(labels), 4) and np.all(proba.sum(axis=1) <= 1 + 1e-9)


def test_without_the_offset_state_the_fit_moves_the_weight_to_velocity():
    weights = {}
    for off in (0.0, 25.0):
        d = make_synthetic(n_trajectories=6, n_samples=600, offset_deg=off, seed=22)
        lab = make_labeler("hmm", max_gap_s=GAP_S / 2, estimate_offset=False)
        labels, _ = lab.label(d.fixations, d.gaze, d.keypoints, d.camera)
        weights[off] = lab.params_.weight_position_vs_velocity
        if off == 0.0:
            assert np.mean(labels == d.fixations.extra["label"]) > 0.97
    # Position is trusted without an offset and all but ignored with a 25° one. (Without
    # the rotation the model is wrong there, and labels suffer: the offset state is on by
    # default.)
    assert weights[0.0] > 0.2 and weights[25.0] < 0.01


def _with_off_task(d, share, seed):
    """The synthetic rays with a share of fixations turned to look at nothing (>= 12° away)."""
    lab = make_labeler("hmm", max_gap_s=GAP_S / 2)
    feats = lab.features(d.fixations, d.gaze, d.keypoints, d.camera)
    r = feats.rays
    rng = np.random.default_rng(seed)
    g = r.gaze_ray.copy()
    truth = np.asarray(d.fixations.extra["label"]).astype(object)
    for t in np.flatnonzero(rng.random(len(g)) < share):
        for _ in range(50):
            cand = Rotation.from_rotvec(rng.normal(size=3) * np.radians(20)).apply(g[t])
            angles = np.degrees(np.arccos(np.clip(r.keypoint_ray[t] @ cand, -1, 1)))
            if angles.min() > 12.0 and cand[2] > 0.8:
                g[t] = cand
                truth[t] = "none"
                break
    return FixationRays(r.names, r.mid_s, g, r.keypoint_ray, r.link), truth.astype(str), lab.field_sr


def test_none_is_a_state_found_without_a_threshold():
    d = make_synthetic(n_trajectories=6, n_samples=600, offset_deg=5.0, seed=23)
    rays, truth, field_sr = _with_off_task(d, 0.1, seed=1)
    params, _ = fit_hmm(rays, field_sr=field_sr)
    path, post = decode_hmm(rays, params)
    labels = np.asarray(rays.names + ("none",))[path]
    is_none, said_none = truth == "none", labels == "none"
    assert is_none.sum() >= 15
    precision = np.mean(is_none[said_none])
    recall = np.mean(said_none[is_none])
    assert precision > 0.9 and recall > 0.9
    assert np.mean(labels[~is_none] == truth[~is_none]) > 0.95
    # The fitted none frequency is close to the injected share.
    assert params.frequency[-1] == pytest.approx(np.mean(is_none), abs=0.04)


def test_streaming_equals_batch_causal_decoding_through_refits(small):
    d = small
    opts = dict(calibration_fixations=8, refit_every=15, window=32)
    batch = make_labeler("hmm", max_gap_s=GAP_S / 2)
    feats = batch.features(d.fixations, d.gaze, d.keypoints, d.camera)
    labels, proba, path = batch.decode_causal(feats, **opts)
    stream = StreamingLabeler(d.camera, d.names, max_gap_s=GAP_S / 2, lag=2, **opts)
    assert stream.method == "hmm"
    results = [stream.push_fixation(r) for r in records_from_recording(d.fixations, d.gaze, d.keypoints)]
    assert stream._hmm.n_refits >= 4 and not feats.link.all()
    assert [r.label for r in results] == labels.tolist()
    np.testing.assert_allclose(np.array([r.probabilities for r in results]), proba, atol=1e-8)
    np.testing.assert_array_equal(stream.best_path(), path)
    # Once calibrated on the first trajectory (its own 15° offset) the labels are right.
    truth = d.fixations.extra["label"]
    first = int(np.flatnonzero(~feats.link[1:])[0]) + 1
    assert np.mean(labels[8:first] == truth[8:first]) > 0.9
    assert results[5].settled_index == 3
    stream.reset()
    assert stream.best_path().size == 0 and stream._hmm.n_refits == 0


def test_frozen_fit_round_trips_and_labels_another_recording(small):
    d = small
    lab = HMMLabeler(adapt=False, max_gap_s=GAP_S / 2).fit(d.fixations, d.gaze, d.keypoints, d.camera)
    again = HMMLabeler.from_dict(json.loads(json.dumps(lab.to_dict())))
    np.testing.assert_array_equal(again.predict(d.fixations, d.gaze, d.keypoints, d.camera),
                                  lab.predict(d.fixations, d.gaze, d.keypoints, d.camera))
    assert again.params_.stay == pytest.approx(lab.params_.stay)


def test_streaming_method_options_are_checked(small):
    with pytest.raises(GazeassistError, match="sets its own weights"):
        StreamingLabeler(small.camera, small.names, method="hmm", gamma=0.3)
    with pytest.raises(GazeassistError, match="'hmm' or 'viterbi'"):
        StreamingLabeler(small.camera, small.names, method="crf")
    assert StreamingLabeler(small.camera, small.names, gamma=0.3).method == "viterbi"
    with pytest.raises(GazeassistError, match="calibration_fixations"):
        StreamingLabeler(small.camera, small.names, calibration_fixations=0)


def _ray(deg_x: float, deg_y: float = 0.0) -> np.ndarray:
    v = np.array([np.tan(np.radians(deg_x)), np.tan(np.radians(deg_y)), 1.0])
    return v / np.linalg.norm(v)


def test_streaming_filter_applies_the_hard_none_threshold():
    """With the generic start parameters (σ_p 1.5°) a fixation 3° from the nearest keypoint
    is that keypoint's; a 2° hard threshold makes it `none` (and 4° leaves it)."""
    from gazeassist.labeling.hmm import HMMFilter

    kp = np.stack([_ray(0.0), _ray(20.0)])
    for threshold, expect in ((None, "a"), (4.0, "a"), (2.0, "none")):
        f = HMMFilter(("a", "b"), none_threshold_deg=threshold, calibration_fixations=50)
        _, label, proba, _, _ = f.push(0.0, 0.3, _ray(3.0), kp)
        assert label == expect
        if expect == "none":
            np.testing.assert_array_equal(proba, 0.0)
        else:
            assert proba[0] > 0.9
        # a fixation on the keypoint is the keypoint's at every threshold
        _, label, _, _, _ = f.push(0.5, 0.8, _ray(0.5), kp)
        assert label == "a"


def test_a_labeler_from_a_dict_without_params_has_the_defaults():
    lab = HMMLabeler.from_dict({"method": "hmm"})
    assert lab.get_params() == HMMLabeler().get_params()
    assert not hasattr(lab, "params_")


def test_biased_keypoints_are_unit_rays_and_corrected_rays_keep_the_rest():
    from gazeassist.labeling.hmm import biased_keypoints, corrected_rays

    rng = np.random.default_rng(3)
    k = rng.normal(size=(5, 2, 3)) * 0.2
    k[..., 2] = 1.0
    k /= np.linalg.norm(k, axis=-1, keepdims=True)
    bias = np.array([[0.02, -0.01, 0.0], [0.0, 0.03, 0.01]])
    kb = biased_keypoints(k, bias)
    np.testing.assert_allclose(np.linalg.norm(kb, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(kb, (k + bias) / np.linalg.norm(k + bias, axis=-1, keepdims=True), atol=1e-15)
    assert biased_keypoints(k, None) is k and biased_keypoints(k, np.zeros((2, 3))) is k
    g = k[:, 0]
    link = np.array([False, True, True, True, True])
    rays = FixationRays(("a", "b"), np.arange(5.0), g, k, link)
    out = corrected_rays(rays, np.zeros((1, 3)), bias)
    assert out.names == ("a", "b")
    np.testing.assert_array_equal(out.mid_s, rays.mid_s)
    np.testing.assert_array_equal(out.link, link)
    np.testing.assert_array_equal(out.gaze_ray, g)
    np.testing.assert_allclose(out.keypoint_ray, kb)


def test_filter_options_are_checked_by_name_and_estimate_the_offset_by_default():
    from gazeassist.labeling.hmm import HMMFilter

    for name, kw in (("refit_every", {"refit_every": 0}), ("window", {"window": 1.5}), ("calibration_fixations", {"calibration_fixations": -1})):
        with pytest.raises(GazeassistError, match=f"{name} must be a positive integer") as e:
            HMMFilter(("a", "b"), **kw)
        assert e.value.column == name
    with pytest.raises(GazeassistError, match="max_gap_s") as e:
        HMMFilter(("a", "b"), max_gap_s=-1.0)
    assert e.value.column == "max_gap_s"
    assert HMMFilter(("a", "b")).estimate_offset is True


def test_the_streaming_calibration_fit_finds_the_offset(small):
    d = small  # a 15° offset
    lab = make_labeler("hmm", max_gap_s=GAP_S / 2)
    feats = lab.features(d.fixations, d.gaze, d.keypoints, d.camera)
    from gazeassist.labeling.hmm import HMMFilter

    f = HMMFilter(feats.names, field_sr=lab.field_sr, calibration_fixations=30)
    rays = feats.rays
    for t in range(31):
        f.push(rays.mid_s[t], rays.mid_s[t], rays.gaze_ray[t], rays.keypoint_ray[t], linked=bool(rays.link[t]))
    assert f.n_refits == 1
    assert np.degrees(np.linalg.norm(f.params.offset_rotvec_rad[-1])) == pytest.approx(15.0, abs=1.5)


def test_streaming_reads_the_cameras_field_of_view():
    """Another camera (f = 500 px: a wider field): the streaming labeler equals the batch
    causal decoding, which takes Ω from the camera."""
    from gazeassist.base.camera import CameraModel

    cam = CameraModel.pinhole(1280, 720, 500.0)
    d = make_synthetic(n_trajectories=1, n_samples=300, offset_deg=3.0, camera=cam, seed=12)
    opts = dict(calibration_fixations=1000)
    batch = make_labeler("hmm")
    feats = batch.features(d.fixations, d.gaze, d.keypoints, d.camera)
    labels, proba, _ = batch.decode_causal(feats, **opts)
    stream = StreamingLabeler(d.camera, d.names, **opts)
    results = [stream.push_fixation(r) for r in records_from_recording(d.fixations, d.gaze, d.keypoints)]
    np.testing.assert_allclose(np.array([r.probabilities for r in results]), proba, atol=1e-8)


def test_the_report_names_a_kept_bias_refinement(small):
    lab = HMMLabeler(max_gap_s=GAP_S / 2).fit(small.fixations, small.gaze, small.keypoints, small.camera)
    rep = lab.fit_report_
    assert "bias_refinement" in rep.per_start
    refined = rep.per_start["bias_refinement"]["log_likelihood"]
    best_cold = max(v["log_likelihood"] for k, v in rep.per_start.items() if k.startswith("start_"))
    # here the refinement raises the likelihood (15° offset: the velocity-led start wins)
    assert refined > best_cold
    assert rep.start == "30+bias" and rep.log_likelihood == refined
    assert rep.n_iter == rep.per_start["start_30"]["n_iter"] + rep.per_start["bias_refinement"]["n_iter"]
