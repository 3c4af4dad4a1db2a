"""Labelers on synthetic recordings: accuracy ordering, fit, persistence, none handling."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples, KeypointTracks
from gazeassist.labeling import LABELERS, label_fixations, make_labeler
from gazeassist.labeling.labelers import ChainLabeler
from gazeassist.labeling.synthetic import GAP_S


def accuracy(labeler, d, **kw):
    truth = d.fixations.extra["label"]
    extra = {"true_labels": truth} if labeler.method == "oracle" else {}
    return float(np.mean(labeler.predict(d.fixations, d.gaze, d.keypoints, d.camera, **extra) == truth))


@pytest.mark.parametrize("method", sorted(LABELERS))
def test_every_labeler_is_exact_without_offset(method, synth_clean):
    lab = make_labeler(method, max_gap_s=GAP_S / 2)
    assert accuracy(lab, synth_clean) > 0.99


def test_chain_labelers_beat_position_only_under_a_large_offset(synth_offset):
    d = synth_offset
    acc = {m: accuracy(make_labeler(m, max_gap_s=GAP_S / 2), d) for m in LABELERS}
    assert acc["position"] < 0.7
    assert acc["viterbi"] > acc["position"] + 0.25
    assert acc["viterbi"] >= acc["oracle"] - 0.03
    assert acc["offset"] >= acc["viterbi"] - 0.005
    assert acc["offset"] > 0.97


def test_predict_proba_rows_are_distributions_agreeing_with_labels(synth_offset):
    d = synth_offset
    lab = make_labeler("viterbi", max_gap_s=GAP_S / 2)
    labels, proba = lab.label(d.fixations, d.gaze, d.keypoints, d.camera)
    assert proba.shape == (len(d.fixations), 4)
    assert lab.classes_ == d.names
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    # Marginal argmax and the Viterbi path agree on nearly every fixation.
    assert np.mean(np.asarray(lab.classes_)[proba.argmax(axis=1)] == labels) > 0.95


def test_fit_cross_validates_gamma_and_round_trips(synth_offset):
    d = synth_offset
    lab = make_labeler("viterbi", max_gap_s=GAP_S / 2, gamma_grid=(0.02, 0.3, 1.0), temperature_grid=(1e-6, 2e-5, 1e-3), n_folds=3)
    lab.fit(d.fixations, d.gaze, d.keypoints, d.camera, d.fixations.extra["label"])
    assert set(lab.cv_results_) == {0.02, 0.3, 1.0}
    assert lab.gamma_ == 0.02  # the position feature is corrupted by the offset
    assert lab.cv_results_[0.02] > lab.cv_results_[1.0] + 0.2
    assert lab.temperature_ in (1e-6, 2e-5, 1e-3)
    again = type(lab).from_dict(json.loads(json.dumps(lab.to_dict())))
    assert again.gamma_ == lab.gamma_ and again.temperature_ == lab.temperature_ and again.classes_ == lab.classes_
    np.testing.assert_array_equal(
        again.predict(d.fixations, d.gaze, d.keypoints, d.camera), lab.predict(d.fixations, d.gaze, d.keypoints, d.camera)
    )


def test_fit_rejects_unknown_label_naming_the_row(synth_clean):
    d = synth_clean
    labels = d.fixations.extra["label"].astype(object).copy()
    labels[3] = "spoon"
    with pytest.raises(GazeassistError, match="row 4.*'spoon'"):
        make_labeler("viterbi").fit(d.fixations, d.gaze, d.keypoints, d.camera, labels)


def test_oracle_needs_the_truth(synth_clean):
    d = synth_clean
    with pytest.raises(GazeassistError, match="true labels"):
        make_labeler("oracle").predict(d.fixations, d.gaze, d.keypoints, d.camera)


def test_make_labeler_rejects_unknown_method_and_params():
    with pytest.raises(GazeassistError, match="unknown labeling method 'crf'"):
        make_labeler("crf")
    with pytest.raises(GazeassistError, match="bandwidth_s"):
        make_labeler("viterbi", bandwidth_s=3.0)
    with pytest.raises(GazeassistError, match=r"gamma must be in \[0, 1\], got 1.5$") as e:
        make_labeler("viterbi", gamma=1.5)
    assert e.value.column == "gamma"


def test_label_fixations_output_columns(synth_clean):
    d = synth_clean
    out = label_fixations(d.fixations, d.gaze, d.keypoints, d.camera)
    assert isinstance(out, Fixations) and len(out) == len(d.fixations)
    assert set(f"p_{n}" for n in d.names) <= set(out.extra)
    np.testing.assert_array_equal(out.extra["label"], d.fixations.extra["label"])
    assert "label" not in d.fixations.extra or d.fixations.extra["label"] is not out.extra["label"]
    with pytest.raises(GazeassistError, match="gamma"):
        label_fixations(d.fixations, d.gaze, d.keypoints, d.camera, method="position", gamma=0.5)


def test_times_alone_select_the_samples(synth_offset):
    # start_index/end_index are only a shortcut: dropping them must not change anything.
    d = synth_offset
    f = d.fixations
    bare = Fixations(f.start_s, f.end_s, f.x_px, f.y_px)
    a = label_fixations(f, d.gaze, d.keypoints, d.camera)
    b = label_fixations(bare, d.gaze, d.keypoints, d.camera)
    np.testing.assert_array_equal(a.extra["label"], b.extra["label"])
    np.testing.assert_allclose(a.extra["p_kp0"], b.extra["p_kp0"], atol=1e-9)
    # Inconsistent indices are ignored, not trusted.
    wrong = Fixations(f.start_s, f.end_s, f.x_px, f.y_px, {"start_index": f.extra["start_index"] + 3, "end_index": f.extra["end_index"] + 3})
    c = label_fixations(wrong, d.gaze, d.keypoints, d.camera)
    np.testing.assert_array_equal(a.extra["label"], c.extra["label"])


# ---------------------------------------------------------------------------- small hand-made scenes
def scene(hidden: dict | None = None, far_fixation: bool = False):
    """3 fixations of 0.2 s at 30 Hz; keypoints 'a' at (300, 300) and 'b' at (900, 300)."""
    from gazeassist.base.camera import CameraModel

    cam = CameraModel.pinhole(1280, 720, 800.0)
    t = np.arange(0, 1.0, 1 / 30)
    targets = [(300, 300), (900, 300), (300, 300)]
    spans = [(0.0, 0.2), (0.3, 0.5), (0.6, 0.8)]
    x = np.full(len(t), np.nan)
    y = np.full(len(t), np.nan)
    for (s, e), (tx, ty) in zip(spans, targets):
        sel = (t >= s) & (t <= e)
        x[sel], y[sel] = tx + 3, ty - 2
    if far_fixation:
        sel = (t >= 0.3) & (t <= 0.5)
        x[sel], y[sel] = 640, 700
    gaze = GazeSamples(t, x, y, np.ones(len(t)))
    rows = []
    for ti in t:
        for name, pos in (("a", (300, 300)), ("b", (900, 300))):
            if hidden and any(name == h and lo <= ti <= hi for h, (lo, hi) in hidden.items()):
                continue
            rows.append((ti, name, *pos))
    kp = KeypointTracks(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows], float), np.array([r[3] for r in rows], float))
    s = np.array([sp[0] for sp in spans])
    e = np.array([sp[1] for sp in spans])
    fx = Fixations(s, e, np.zeros(3), np.zeros(3))
    return fx, gaze, kp, cam


def test_scene_labels_by_position():
    fx, gaze, kp, cam = scene()
    out = label_fixations(fx, gaze, kp, cam, method="position")
    assert out.extra["label"].tolist() == ["a", "b", "a"]


def test_invisible_keypoint_is_excluded_for_that_fixation():
    fx, gaze, kp, cam = scene(hidden={"b": (0.25, 0.55)})
    out = label_fixations(fx, gaze, kp, cam, method="viterbi")
    assert out.extra["label"].tolist() == ["a", "a", "a"]
    assert out.extra["p_b"][1] == 0.0 and out.extra["p_a"][1] == 1.0
    # The default has a none state: the gaze sits where the hidden 'b' was, ~37° from the
    # only visible keypoint, so it looks at nothing visible.
    out = label_fixations(fx, gaze, kp, cam)
    assert out.extra["label"].tolist() == ["a", "none", "a"]
    assert out.extra["p_b"][1] == 0.0 and out.extra["p_a"][1] < 0.01


def test_fixation_without_visible_keypoint_is_none_with_warning():
    fx, gaze, kp, cam = scene(hidden={"a": (0.25, 0.55), "b": (0.25, 0.55)})
    with pytest.warns(DataWarning, match="1 of 3 fixations have no visible keypoint"):
        out = label_fixations(fx, gaze, kp, cam)
    assert out.extra["label"].tolist() == ["a", "none", "a"]
    assert out.extra["p_a"][1] == 0.0 and out.extra["p_b"][1] == 0.0


def test_none_threshold_marks_off_task_glances():
    fx, gaze, kp, cam = scene(far_fixation=True)
    assert label_fixations(fx, gaze, kp, cam, method="viterbi").extra["label"][1] != "none"  # threshold off by default
    out = label_fixations(fx, gaze, kp, cam, method="viterbi", none_threshold=10.0)
    assert out.extra["label"].tolist() == ["a", "none", "a"]
    # The default labeler needs no threshold: none is a state with its own emission.
    assert label_fixations(fx, gaze, kp, cam).extra["label"].tolist() == ["a", "none", "a"]


def test_duplicate_keypoint_rows_are_an_error():
    fx, gaze, kp, cam = scene()
    dup = KeypointTracks(np.r_[kp.timestamp_s, kp.timestamp_s[:1]], np.r_[kp.name, kp.name[:1]], np.r_[kp.x_px, kp.x_px[:1]], np.r_[kp.y_px, kp.y_px[:1]])
    with pytest.raises(GazeassistError, match="duplicate keypoint rows.*'a'.*1 duplicate") as e:
        label_fixations(fx, gaze, dup, cam)
    # the later of the two rows, 1-based: the appended copy is data row len(kp) + 1
    assert e.value.row == len(kp) + 1 and e.value.column == "name"


def test_keypoints_on_another_clock_are_an_error():
    fx, gaze, kp, cam = scene()
    late = KeypointTracks(kp.timestamp_s + 1000.0, kp.name, kp.x_px, kp.y_px)
    with pytest.raises(GazeassistError, match="do not overlap"):
        label_fixations(fx, gaze, late, cam)


def test_requested_keypoint_name_that_never_appears_is_an_error():
    fx, gaze, kp, cam = scene()
    with pytest.raises(GazeassistError, match=r"\['fork'\] never appear"):
        make_labeler("viterbi", keypoint_names=["a", "fork"]).predict(fx, gaze, kp, cam)


def test_keypoint_never_visible_during_fixations_warns():
    fx, gaze, kp, cam = scene(hidden={"b": (0.0, 0.9)})
    with pytest.warns(DataWarning, match=r"\['b'\] are never visible"):
        out = label_fixations(fx, gaze, kp, cam, method="viterbi")
    assert set(out.extra["label"]) == {"a"}
    # The default says none for the middle fixation (at the never-visible 'b'), never 'b'.
    with pytest.warns(DataWarning, match=r"\['b'\] are never visible"):
        out = label_fixations(fx, gaze, kp, cam)
    assert out.extra["label"].tolist() == ["a", "none", "a"]


def test_fixations_outside_gaze_range_warn_and_use_their_own_position():
    fx, gaze, kp, cam = scene()
    early = gaze.slice(gaze.timestamp_s < 0.55)  # the last fixation has no samples
    fx2 = Fixations(fx.start_s, fx.end_s, np.array([0, 0, 301.0]), np.array([0, 0, 299.0]))
    with pytest.warns(DataWarning, match="1 of 3 fixations have no gaze samples \\(1 lie outside the gaze time range"):
        out = label_fixations(fx2, early, kp, cam)
    assert out.extra["label"].tolist() == ["a", "b", "a"]


@pytest.mark.parametrize("method", ["viterbi", "offset", "sequential", "position"])
def test_no_fixations_gives_an_empty_labeled_table(method, synth_clean):
    d = synth_clean
    out = label_fixations(Fixations.empty(), d.gaze, d.keypoints, d.camera, method=method)
    assert len(out) == 0 and {"label", "p_kp0"} <= set(out.extra)


def test_an_unfitted_labeler_labels_recordings_with_other_keypoints(synth_clean):
    # predict on one recording must not pin an unfitted labeler to that recording's
    # keypoint names: the next recording, with other objects, is labelled with its own.
    d = synth_clean
    lab = make_labeler("viterbi")
    first = lab.predict(d.fixations, d.gaze, d.keypoints, d.camera)
    assert set(first) <= set(d.names)
    kp = d.keypoints
    renamed = type(kp)(kp.timestamp_s, np.char.add("other_", kp.name.astype(str)), kp.x_px, kp.y_px)
    second = lab.predict(d.fixations, d.gaze, renamed, d.camera)
    np.testing.assert_array_equal(second, np.char.add("other_", first.astype(str)))
    assert lab.classes_ == tuple("other_" + n for n in d.names)


@pytest.mark.parametrize("param", ["frame_tolerance_s", "max_gap_s"])
@pytest.mark.parametrize("bad", [-0.1, float("nan")])
def test_time_parameters_are_validated(param, bad):
    with pytest.raises(GazeassistError, match=param):
        make_labeler("viterbi", **{param: bad})


def test_streaming_labeler_parameters_are_validated():
    from gazeassist.base import CameraModel
    from gazeassist.labeling import StreamingLabeler

    cam = CameraModel.pinhole(640, 480, 500.0)
    with pytest.raises(GazeassistError, match="lag"):
        StreamingLabeler(cam, ["a"], lag=-1)
    with pytest.raises(GazeassistError, match="max_gap_s"):
        StreamingLabeler(cam, ["a"], max_gap_s=-1.0)


def test_fit_scores_the_choice_on_held_out_folds(synth_offset):
    d = synth_offset
    lab = make_labeler("viterbi", max_gap_s=GAP_S / 2, gamma_grid=(0.02, 0.3, 1.0), temperature_grid=(2e-5,), n_folds=4)
    lab.fit(d.fixations, d.gaze, d.keypoints, d.camera, d.fixations.extra["label"])
    assert len(lab.cv_folds_) == 4
    for fold in lab.cv_folds_:
        assert fold["gamma"] in (0.02, 0.3, 1.0) and fold["n_heldout"] > 0
        assert 0.0 <= fold["heldout_accuracy"] <= 1.0
    # Under a 20° offset the small gamma wins on the training folds and holds out.
    assert all(f["gamma"] == 0.02 for f in lab.cv_folds_)
    assert lab.cv_heldout_accuracy_ > 0.9
    assert lab.cv_heldout_accuracy_ == pytest.approx(np.mean([f["heldout_accuracy"] for f in lab.cv_folds_]))
    # the folds are contiguous blocks that partition the fixations: every labelled one is
    # held out exactly once, in blocks of about m / 4
    n_labelled = int(np.sum(d.fixations.extra["label"] != "none"))
    held = [f["n_heldout"] for f in lab.cv_folds_]
    assert sum(held) == n_labelled
    assert max(held) - min(held) <= 2


def test_offset_fit_tunes_the_weight_of_its_final_pass(synth_offset):
    d = synth_offset
    lab = make_labeler("offset", max_gap_s=GAP_S / 2, gamma_grid=(0.0, 1.0), temperature_grid=(2e-5,), n_folds=3)
    lab.fit(d.fixations, d.gaze, d.keypoints, d.camera, d.fixations.extra["label"])
    assert lab.cv_folds_[0].keys() >= {"gamma_corrected", "heldout_accuracy"}
    assert lab.gamma_ == lab.gamma  # the first pass keeps its configured weight
    assert lab.gamma_corrected_ in (0.0, 1.0)
    again = type(lab).from_dict(json.loads(json.dumps(lab.to_dict())))
    assert again.gamma_corrected_ == lab.gamma_corrected_


def test_true_labels_after_a_none_are_still_read_and_checked(synth_clean):
    # a 'none' truth label is skipped, not the end of the truth: a bad name after it is still
    # an error naming its row, and the oracle decodes every labelled fixation after it
    d = synth_clean
    labels = d.fixations.extra["label"].astype(object).copy()
    labels[1] = "none"
    labels[3] = "spoon"
    with pytest.raises(GazeassistError, match="row 4.*'spoon'"):
        make_labeler("viterbi").fit(d.fixations, d.gaze, d.keypoints, d.camera, labels)
    labels[3] = d.fixations.extra["label"][3]
    oracle = make_labeler("oracle").predict(d.fixations, d.gaze, d.keypoints, d.camera, true_labels=labels)
    keep = np.flatnonzero(labels != "none")
    assert (np.asarray(oracle)[keep[keep > 1]] == labels[keep[keep > 1]]).mean() > 0.9


def test_chain_labeler_defaults():
    lab = make_labeler("viterbi")
    assert lab.n_folds == 5


def test_no_keypoint_rows_is_an_error_by_name():
    fx, gaze, kp, cam = scene()
    none = KeypointTracks(np.zeros(0), np.zeros(0, dtype=str), np.zeros(0), np.zeros(0))
    with pytest.raises(GazeassistError, match="no keypoint rows: nothing to label fixations with$") as e:
        label_fixations(fx, gaze, none, cam)
    assert e.value.column == "name"


def test_fixations_out_of_time_order_are_an_error_naming_the_row():
    fx, gaze, kp, cam = scene()
    swapped = Fixations(fx.start_s[[0, 2, 1]], fx.end_s[[0, 2, 1]], fx.x_px, fx.y_px)
    for method in ("viterbi", "hmm"):
        with pytest.raises(GazeassistError, match="fixations must be in time order$") as e:
            make_labeler(method).features(swapped, gaze, kp, cam)
        assert e.value.row == 3 and e.value.column == "start_s"


def test_truth_indices_name_their_classes_and_minus_one_is_none():
    lab = make_labeler("oracle")
    lab.classes_ = ("a", "b")
    assert lab._names_of(np.array([0, 1, -1, 0])).tolist() == ["a", "b", "none", "a"]


def test_the_oracle_uses_the_chain_term_with_the_true_previous_label(synth_offset):
    """Under a 20° offset position alone is poor; the oracle, given the true previous label,
    is near perfect through the velocity term (so it must read the chain links)."""
    d = synth_offset
    acc_oracle = accuracy(make_labeler("oracle", max_gap_s=GAP_S / 2), d)
    acc_position = accuracy(make_labeler("position", max_gap_s=GAP_S / 2), d)
    assert acc_position < 0.7
    assert acc_oracle > 0.95


def test_temperature_losses_stay_finite_when_a_true_keypoint_is_invisible():
    """A fixation labelled with a keypoint that is not visible in it has probability 0 for
    its true label; its loss is floored (−ln 1e-300), so every temperature keeps a finite
    score and the choice still compares them."""
    fx, gaze, kp, cam = scene(hidden={"b": (0.3, 0.5)})
    lab = make_labeler("viterbi", temperature_grid=(0.5, 1.0))
    lab.fit(fx, gaze, kp, cam, np.array(["a", "b", "a"]))
    assert set(lab.nll_results_) == {0.5, 1.0}
    assert all(np.isfinite(v) for v in lab.nll_results_.values())
    assert max(lab.nll_results_.values()) >= -np.log(1e-300) / 3 - 1e-9


def test_input_errors_name_their_column():
    fx, gaze, kp, cam = scene()
    with pytest.raises(GazeassistError, match="unknown labeling method 'crf'") as e:
        make_labeler("crf")
    assert e.value.column == "method"
    with pytest.raises(GazeassistError, match=r"\['fork'\] never appear") as e:
        make_labeler("viterbi", keypoint_names=["a", "fork"]).predict(fx, gaze, kp, cam)
    assert e.value.column == "name"
    with pytest.raises(GazeassistError, match="label 'fork' is not a keypoint name") as e:
        make_labeler("viterbi").fit(fx, gaze, kp, cam, np.array(["a", "fork", "a"]))
    assert e.value.row == 2 and e.value.column == "label"
    with pytest.raises(GazeassistError, match="n_folds must be at least 2, got 1") as e:
        make_labeler("viterbi", n_folds=1)
    assert e.value.column == "n_folds"
    assert make_labeler("viterbi", n_folds=2).n_folds == 2


def test_one_keypoint_frame_gives_no_numpy_warning():
    """A single keypoint frame has no frame interval (the default tolerance is 0), not the
    median of nothing."""
    fx, gaze, kp, cam = scene()
    first = kp.timestamp_s == kp.timestamp_s[0]
    one = KeypointTracks(kp.timestamp_s[first], kp.name[first], kp.x_px[first], kp.y_px[first])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("ignore", DataWarning)
        out = label_fixations(fx, gaze, one, cam, method="viterbi")
    assert out.extra["label"][0] == "a"


def test_an_adapting_hmm_labeler_refits_on_every_recording(synth_clean, synth_offset):
    from gazeassist.labeling import HMMLabeler

    lab = HMMLabeler(max_gap_s=GAP_S / 2)
    assert lab.get_params()["adapt"] is True and not lab.is_fitted
    lab.label(synth_offset.fixations, synth_offset.gaze, synth_offset.keypoints, synth_offset.camera)
    lab.label(synth_clean.fixations, synth_clean.gaze, synth_clean.keypoints, synth_clean.camera)
    alone = HMMLabeler(max_gap_s=GAP_S / 2)
    alone.label(synth_clean.fixations, synth_clean.gaze, synth_clean.keypoints, synth_clean.camera)
    assert lab.params_.sigma_position_rad == alone.params_.sigma_position_rad
    np.testing.assert_array_equal(lab.params_.offset_rotvec_rad, alone.params_.offset_rotvec_rad)


def test_the_hmm_fit_uses_the_cameras_field_of_view(synth_clean):
    from gazeassist.base.camera import CameraModel
    from gazeassist.labeling import HMMLabeler
    from gazeassist.labeling.hmm import camera_field_sr

    d = synth_clean
    wide = CameraModel.pinhole(1280, 720, 500.0)  # same pixels, a wider field than the default camera
    lab = HMMLabeler(max_gap_s=GAP_S / 2).fit(d.fixations, d.gaze, d.keypoints, wide)
    assert lab.params_.field_sr == pytest.approx(camera_field_sr(wide))
    assert lab.field_sr == pytest.approx(camera_field_sr(wide))


def test_the_labelers_frame_tolerance_reaches_the_features():
    """Keypoint frames every 0.5 s and short fixations between them: the default tolerance
    (the median frame interval) places the keypoints, a tolerance of 0.01 s does not."""
    fx, gaze, kp, cam = scene()
    keep = np.isin(np.round(kp.timestamp_s, 6), np.round([0.0, 0.5, 1.0 - 1 / 30], 6))
    sparse = KeypointTracks(kp.timestamp_s[keep], kp.name[keep], kp.x_px[keep], kp.y_px[keep])
    short = Fixations(np.array([0.2, 0.7]), np.array([0.25, 0.75]), np.zeros(2), np.zeros(2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        loose = make_labeler("viterbi").features(short, gaze, sparse, cam)
        tight = make_labeler("viterbi", frame_tolerance_s=0.01).features(short, gaze, sparse, cam)
    assert loose.rays.visible.all()
    assert not tight.rays.visible.any()
