"""Scoring labels and events against a reference, on hand-made inputs where every number can be counted."""

import numpy as np
import pandas as pd
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations, SampleEvents
from gazeassist.study.scoring import (
    pool_scores,
    read_reference,
    reference_labels_for_fixations,
    score_events,
    score_labels,
    score_trial,
    wilson_interval,
)


def reference():
    t = np.arange(20) / 10
    target = ["end_effector"] * 5 + ["none"] * 5 + ["morsel_1"] * 5 + ["fork_tip"] * 5
    event = ["fixation"] * 4 + ["saccade"] + ["fixation"] * 5 + ["pursuit"] * 5 + ["fixation"] * 3 + ["blink"] * 2
    return pd.DataFrame({"timestamp_s": t, "target": target, "event": event})


def fixations(labels, spans):
    start, end = zip(*spans)
    return Fixations(list(start), list(end), [0.0] * len(spans), [0.0] * len(spans), {"label": np.array(labels, dtype=object)})


def test_reference_votes_only_with_fixation_and_pursuit_samples():
    ref = reference()
    # 0.35-0.6 s holds the saccade sample (no vote) and two 'none' fixation samples
    got = reference_labels_for_fixations(np.array([0.0, 0.35, 1.75]), np.array([0.3, 0.6, 1.95]), ref)
    assert list(got) == ["end_effector", "none", "none"]  # the blink samples do not vote either
    # without an event column every sample votes
    got = reference_labels_for_fixations(np.array([1.75]), np.array([1.95]), ref.drop(columns="event"))
    assert list(got) == ["fork_tip"]


def test_label_scores_count_what_they_say():
    ref = reference()
    fx = fixations(["end_effector", "none", "morsel_1", "end_effector", "morsel_1"],
                   [(0.0, 0.35), (0.5, 0.9), (1.0, 1.4), (1.5, 1.7), (0.55, 0.6)])
    s = score_labels(fx, ref)
    assert list(s.truth) == ["end_effector", "none", "morsel_1", "fork_tip", "none"]
    assert s.n_fixations == 5 and s.n_correct == 3
    assert s.accuracy == pytest.approx(3 / 5)
    assert s.accuracy_tool_merged == pytest.approx(4 / 5)  # fork_tip labelled end_effector is still the tool
    n = s.none_scores()
    assert (n["n_predicted"], n["n_truth"], n["n_both"]) == (1, 2, 1)
    assert n["precision"] == 1.0 and n["recall"] == 0.5
    cf = s.confusion()
    assert cf.loc["none", "morsel_1"] == 1 and cf.loc["fork_tip", "end_effector"] == 1
    d = s.to_dict()
    assert d["tool_share_labels"] == pytest.approx(2 / 5) and d["tool_share_reference"] == pytest.approx(2 / 5)
    lo, hi = d["accuracy_ci95"]
    assert lo < 0.6 < hi


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 0)[0] != wilson_interval(0, 0)[0]  # NaN
    assert wilson_interval(10, 10)[1] == 1.0


def test_events_match_in_time_and_count_the_unmatched():
    ref = reference()
    t = ref["timestamp_s"].to_numpy()
    # the detector's clock is 10 ms off (within half a sample), it misses the last two samples and adds one far away
    det_t = np.concatenate([t[:-2] + 0.01, [5.0]])
    det_ev = np.array(list(ref["event"].iloc[:-2].replace({"pursuit": "fixation"})) + ["fixation"], dtype=object)
    es = score_events(SampleEvents(det_t, det_ev), ref)
    assert es.n_samples == 18
    assert (es.n_unmatched_detected, es.n_unmatched_reference) == (1, 2)
    k = es.kappa()
    assert k["saccade"] == pytest.approx(1.0)
    assert k["fixation_or_pursuit"] == pytest.approx(1.0)
    assert k["pursuit"] == pytest.approx(0.0)  # pursuit called fixation: no agreement beyond chance
    assert es.fixation_agreement == pytest.approx(1.0)


def test_pooling_adds_fixations_and_samples():
    ref = reference()
    a = score_labels(fixations(["end_effector"], [(0.0, 0.3)]), ref)
    b = score_labels(fixations(["morsel_0"], [(1.0, 1.4)]), ref)
    from gazeassist.study.scoring import TrialScore

    p = pool_scores([TrialScore("a", None, a), TrialScore("b", None, b)])
    assert p.labels.n_fixations == 2 and p.labels.accuracy == 0.5


def test_errors_name_file_and_column(tmp_path):
    bad = tmp_path / "ref.csv"
    pd.DataFrame({"timestamp_s": [0.0, 0.1], "label": ["a", "b"]}).to_csv(bad, index=False)
    with pytest.raises(GazeassistError) as e:
        read_reference(bad)
    assert e.value.column == "target" and str(bad) in str(e.value)
    back = tmp_path / "back.csv"
    pd.DataFrame({"timestamp_s": [0.0, 0.2, 0.1], "target": ["a", "b", "c"]}).to_csv(back, index=False)
    with pytest.raises(GazeassistError) as e:
        read_reference(back)
    assert e.value.column == "timestamp_s" and e.value.row == 3
    with pytest.raises(GazeassistError) as e:
        score_labels(Fixations([0.0], [0.1], [0.0], [0.0]), reference())
    assert e.value.column == "label"
    with pytest.raises(GazeassistError) as e:
        score_events(SampleEvents([0.0], np.array(["fixation"])), reference().drop(columns="event"))
    assert e.value.column == "event"
    # a folder without ground truth, and one with nothing to score
    with pytest.raises(GazeassistError, match="no reference"):
        score_trial(tmp_path)
    reference().to_csv(tmp_path / "ground_truth.csv", index=False)
    with pytest.raises(GazeassistError, match="nothing to score"):
        score_trial(tmp_path)
    with pytest.raises(GazeassistError, match="not found"):
        score_trial(tmp_path, labeled="missing.csv")


def test_reference_keeps_none_as_a_name(tmp_path):
    p = tmp_path / "ref.csv"
    p.write_text("timestamp_s,target,event\n0.0,none,fixation\n0.1,NA,fixation\n")
    ref = read_reference(p)
    assert list(ref["target"]) == ["none", "NA"]
