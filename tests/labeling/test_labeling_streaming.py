"""Streaming Viterbi against the batch decoders on the same data."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.labeling import FixationRecord, StreamingLabeler, make_labeler, records_from_recording
from gazeassist.labeling.decoding import forward_backward
from gazeassist.labeling.labelers import chain_inputs, subset_features
from gazeassist.labeling.synthetic import GAP_S, make_synthetic


@pytest.fixture(scope="module")
def small():
    # Two trajectories (a chain break between them) with a 15° offset.
    return make_synthetic(n_trajectories=2, n_samples=450, offset_deg=15.0, seed=11)


def test_streaming_equals_batch(small):
    d = small
    gamma, tau, gap = 0.1, 2e-5, GAP_S / 2
    batch = make_labeler("viterbi", gamma=gamma, temperature=tau, max_gap_s=gap)
    feats = batch.features(d.fixations, d.gaze, d.keypoints, d.camera)
    batch.classes_ = feats.names
    full_labels, _ = batch.decode_features(feats)

    stream = StreamingLabeler(d.camera, d.names, gamma=gamma, temperature=tau, max_gap_s=gap, lag=3)
    results = [stream.push_fixation(r) for r in records_from_recording(d.fixations, d.gaze, d.keypoints)]
    assert len(results) == len(d.fixations) and not feats.link.all()

    np.testing.assert_array_equal(stream.best_path(), full_labels)
    for t, res in enumerate(results):
        assert res.index == t
        prefix = subset_features(feats, slice(0, t + 1))
        prefix.rays.link[0] = feats.link[0]
        labels_t, _ = batch.decode_features(prefix)
        u, p, lk, _ = chain_inputs(prefix, gamma)
        filtered = forward_backward(u, p, lk, tau)[-1]
        assert res.label == labels_t[-1]
        np.testing.assert_allclose(res.probabilities, filtered, atol=1e-8)
        if t >= 3:
            assert res.settled_index == t - 3 and res.settled_label == labels_t[t - 3]
        else:
            assert res.settled_label is None


def test_streaming_none_and_invisible_keypoints():
    from gazeassist.base.camera import CameraModel

    cam = CameraModel.pinhole(1280, 720, 800.0)
    s = StreamingLabeler(cam, ["a", "b"], none_threshold=10.0, temperature=1e-4)
    r0 = s.push_fixation(FixationRecord(0.0, 0.2, np.array([[301.0, 300.0], [299.0, 301.0]]), {"a": np.array([[300.0, 300.0]]), "b": np.array([[900.0, 300.0]])}))
    assert r0.label == "a" and r0.probabilities[0] > 0.99
    # Only 'b' visible: it must be chosen whatever the gaze says (within the threshold).
    r1 = s.push_fixation(FixationRecord(0.3, 0.5, np.array([[700.0, 300.0]]), {"b": np.array([[800.0, 300.0], [810.0, 300.0]])}))
    assert r1.label == "b" and r1.probabilities.tolist() == [0.0, 1.0]
    # Far from everything: none, zero probabilities.
    r2 = s.push_fixation(FixationRecord(0.6, 0.8, np.array([[640.0, 710.0]]), {"a": np.array([[300.0, 300.0]]), "b": np.array([[900.0, 300.0]])}))
    assert r2.label == "none" and not r2.probabilities.any()
    # No gaze samples: the record's own mean position is used.
    r3 = s.push_fixation(FixationRecord(0.9, 1.0, np.full((2, 2), np.nan), {"a": np.array([[300.0, 300.0]]), "b": np.array([[900.0, 300.0]])}, x_px=905.0, y_px=300.0))
    assert r3.label == "b"
    assert s.best_path().tolist() == ["a", "b", "none", "b"]
    with pytest.raises(GazeassistError, match="'fork' is not one of"):
        s.push_fixation(FixationRecord(1.1, 1.2, np.zeros((1, 2)), {"fork": np.zeros((1, 2))}))
    s.reset()
    assert s.best_path().size == 0


def test_keypoint_rows_without_position_stream_like_batch(small):
    # NaN keypoint rows (tracker misses) are frames in which that keypoint is not visible,
    # in batch and in both record forms of the streaming labeler.
    import warnings

    from gazeassist.base import DataWarning

    d = small
    kp = d.keypoints
    rng = np.random.default_rng(5)
    x = kp.x_px.copy()
    x[rng.random(len(x)) < 0.3] = np.nan
    holed = type(kp)(kp.timestamp_s, kp.name, x, kp.y_px)
    batch = make_labeler("viterbi", gamma=0.1, max_gap_s=GAP_S / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        labels, _ = batch.label(d.fixations, d.gaze, holed, d.camera)
    stream = StreamingLabeler(d.camera, d.names, gamma=0.1, max_gap_s=GAP_S / 2)
    for r in records_from_recording(d.fixations, d.gaze, holed, frame_tolerance_s=0.0):
        stream.push_fixation(r)
    np.testing.assert_array_equal(stream.best_path(), labels)

    cam = d.camera
    a = StreamingLabeler(cam, ["a", "b"])
    b = StreamingLabeler(cam, ["a", "b"])
    gaze = np.array([[600.0, 300.0]])
    ra = a.push_fixation(FixationRecord(0.0, 0.2, gaze, {"a": np.array([[610.0, 300.0], [np.nan, np.nan]]), "b": np.array([[900.0, 300.0]])}))
    rb = b.push_fixation(FixationRecord(0.0, 0.2, gaze, {"a": np.array([[610.0, 300.0]]), "b": np.array([[900.0, 300.0]])}))
    assert ra.label == rb.label == "a"
    np.testing.assert_allclose(ra.probabilities, rb.probabilities)


@pytest.mark.parametrize("gamma, none_threshold", [(0.0, None), (1.0, None), (0.3, 4.0)])
def test_streaming_equals_batch_filtering_at_gamma_edges(small, gamma, none_threshold):
    # The streaming step writes costs/transfer/Viterbi out on its own buffers; check it
    # against the batch decoders at the gamma edges (gamma = 0: invisible keypoints must
    # stay impossible; gamma = 1: no velocity term) and with none fixations.
    from gazeassist.labeling.decoding import initial_log_alpha, log_forward_step, log_transfer, viterbi

    import warnings

    from gazeassist.base import DataWarning

    d = small
    tau, gap = 2e-5, GAP_S / 2
    # Tracker misses (NaN rows) leave some keypoints invisible during some fixations.
    kp = d.keypoints
    x = kp.x_px.copy()
    x[np.random.default_rng(8).random(len(x)) < 0.5] = np.nan
    holed = type(kp)(kp.timestamp_s, kp.name, x, kp.y_px)
    batch = make_labeler("viterbi", gamma=gamma, temperature=tau, max_gap_s=gap, none_threshold=none_threshold)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        feats = batch.features(d.fixations, d.gaze, holed, d.camera)
    assert (~np.isfinite(feats.position)).any()
    u, p, lk, none = chain_inputs(feats, gamma, none_threshold)
    labels = np.where(none, "none", np.asarray(feats.names)[viterbi(u, p, lk)])
    if none_threshold is not None:
        assert none.any() and not none.all()
    M = log_transfer(u, p, lk, tau)
    stream = StreamingLabeler(d.camera, d.names, gamma=gamma, temperature=tau, max_gap_s=gap, none_threshold=none_threshold)
    a = initial_log_alpha(len(d.names))
    for t, r in enumerate(records_from_recording(d.fixations, d.gaze, holed, frame_tolerance_s=0.0)):
        res = stream.push_fixation(r)
        a, _ = log_forward_step(a, M[t])
        if none[t]:
            assert res.label == "none" and not res.probabilities.any()
        else:
            np.testing.assert_allclose(res.probabilities, np.exp(a), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(stream.best_path(), labels)


def test_one_transition_velocity_equals_batch_path():
    # velocity_distance has a fast path for one transition ((3,) gaze rays, (n, 3)
    # keypoint rays), the streaming labeler's case; it must equal the batch path.
    from gazeassist.labeling.features import velocity_distance

    rng = np.random.default_rng(3)

    def rays(shape):
        r = rng.normal(size=shape + (3,)) * 0.4
        r[..., 2] = 1.0
        return r / np.linalg.norm(r, axis=-1, keepdims=True)

    for trial in range(200):
        n = 1 + trial % 12
        g0, g1, k0, k1 = rays(()), rays(()), rays((n,)), rays((n,))
        if trial % 3 == 0:
            k0[rng.integers(n)] = np.nan
        one = velocity_distance(g0, g1, k0, k1)
        many = velocity_distance(g0[None], g1[None], k0[None], k1[None])[0]
        assert one.shape == (n, n)
        np.testing.assert_array_equal(np.isnan(one), np.isnan(many))
        np.testing.assert_allclose(one, many, rtol=0, atol=1e-12, equal_nan=True)
    assert np.isnan(velocity_distance(np.full(3, np.nan), g1, k0, k1)).all()


@pytest.mark.parametrize("method", ["viterbi", "hmm"])
def test_no_fixation_yet_and_a_fixation_with_no_gaze_position(method):
    from gazeassist.base.camera import CameraModel

    cam = CameraModel.pinhole(1280, 720, 800.0)
    s = StreamingLabeler(cam, ["a", "b"], method=method)
    empty = s.best_path()
    assert empty.size == 0 and empty.dtype.kind == "U"  # labels are strings, even none of them
    # every gaze sample lost and no mean position either: the fixation cannot be placed -> none
    r = s.push_fixation(FixationRecord(0.0, 0.2, np.full((2, 2), np.nan), {"a": np.array([[300.0, 300.0]])}))
    assert r.label == "none" and not r.probabilities.any()


def _sparse_recording():
    """Gaze at 100 Hz moving 100 px/s; keypoints 'a', 'b' in frames every 0.5 s (x grows
    10 px per frame); fixations of 0.1 s between frames and one spanning a frame."""
    from gazeassist.base.types import GazeSamples, KeypointTracks

    t = np.arange(0.0, 3.0, 0.01)
    gaze = GazeSamples(t, 500.0 + 100.0 * t, np.full(len(t), 300.0), np.ones(len(t)))
    kt = np.arange(0.0, 3.01, 0.5)
    kp = KeypointTracks(np.repeat(kt, 2), np.tile(["a", "b"], len(kt)), np.repeat(400.0 + 20.0 * kt, 2) + np.tile([0.0, 300.0], len(kt)),
                        np.full(2 * len(kt), 300.0))
    fix = Fixations(np.array([0.1, 0.62, 1.45]), np.array([0.2, 0.72, 1.55]), np.array([510.0, 567.0, 650.0]), np.full(3, 300.0))
    return fix, gaze, kp


def test_records_take_the_nearest_frame_within_the_median_interval_by_default():
    fix, gaze, kp = _sparse_recording()
    recs = list(records_from_recording(fix, gaze, kp))
    # fixation 0 (mid 0.15 s) has no frame inside: the nearest (0 s) is 0.15 s away, within 0.5 s
    np.testing.assert_allclose(recs[0].keypoint_xy_px, [[[400.0, 300.0], [700.0, 300.0]]])
    np.testing.assert_allclose(recs[1].keypoint_xy_px, [[[410.0, 300.0], [710.0, 300.0]]])  # 0.5 s frame
    np.testing.assert_allclose(recs[2].keypoint_xy_px, [[[430.0, 300.0], [730.0, 300.0]]])  # the frame inside (1.5 s)
    tight = list(records_from_recording(fix, gaze, kp, frame_tolerance_s=0.1))
    assert tight[0].keypoint_xy_px.shape == (0, 2, 2) and tight[1].keypoint_xy_px.shape == (0, 2, 2)
    np.testing.assert_allclose(tight[2].keypoint_xy_px, recs[2].keypoint_xy_px)


def test_records_select_the_same_samples_with_or_without_the_sample_index():
    fix, gaze, kp = _sparse_recording()
    lo = np.searchsorted(gaze.timestamp_s, fix.start_s - 1e-12, side="left")
    hi = np.searchsorted(gaze.timestamp_s, fix.end_s + 1e-12, side="right")
    indexed = Fixations(fix.start_s, fix.end_s, fix.x_px, fix.y_px, {"start_index": lo, "end_index": hi})
    plain = list(records_from_recording(fix, gaze, kp))
    fast = list(records_from_recording(indexed, gaze, kp))
    for a, b in zip(plain, fast):
        assert len(a.gaze_xy_px) >= 10
        np.testing.assert_array_equal(a.gaze_xy_px, b.gaze_xy_px)
        np.testing.assert_array_equal(a.keypoint_xy_px, b.keypoint_xy_px)
        assert (a.x_px, a.y_px, a.start_s, a.end_s) == (b.x_px, b.y_px, b.start_s, b.end_s)
    # ...and they are the samples inside each fixation
    np.testing.assert_allclose(plain[0].gaze_xy_px[:, 0], 500.0 + 100.0 * gaze.timestamp_s[(gaze.timestamp_s >= 0.1) & (gaze.timestamp_s <= 0.2)])
