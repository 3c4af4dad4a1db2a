"""DurationGazeGoalModel: duration bins, that duration carries evidence, streaming == batch, save/load."""

import json

import numpy as np
import pytest
from _gaze_synthetic import fixations_from, goal_set, synthetic_trials, streamed_beliefs

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.gaze_duration import DurationGazeGoalModel
from gazeassist.intent.gaze_features import ROLES, load_gaze_goal_model, mean_log_loss
from gazeassist.intent.gaze_hmm import HMMGazeGoalModel


@pytest.fixture(scope="module")
def duration_data():
    """Goal and other-goal glances equally frequent; only their durations differ."""
    return (synthetic_trials(21, n_users=6, n_trials=3, long_goal_looks=True),
            synthetic_trials(22, n_users=6, n_trials=3, long_goal_looks=True))


def test_bins_are_training_quantiles_and_symbols_cross_role_and_bin(duration_data):
    m = DurationGazeGoalModel(n_states=1, evidence_weight=1.0, n_bins=3).fit(duration_data[0])
    d = np.concatenate([t.fixations.duration_s for t in duration_data[0]])
    np.testing.assert_allclose(m.bin_edges_s_, np.quantile(d, [1 / 3, 2 / 3]))
    assert m.n_symbols == 3 * len(ROLES)
    assert np.array(m.params_["*"]["emissionprob"]).shape == (1, 15)


def test_duration_carries_goal_evidence_the_label_model_cannot_see(duration_data):
    train, test = duration_data
    dur = DurationGazeGoalModel(n_states=1, n_bins=3).fit(train)
    hmm = HMMGazeGoalModel(n_states=1, repeat="one").fit(train)
    ll_dur, ll_hmm = mean_log_loss(dur, test), mean_log_loss(hmm, test)
    assert ll_dur < ll_hmm - 0.1
    assert ll_dur < np.log(3) - 0.1


def test_streaming_equals_batch(duration_data):
    m = DurationGazeGoalModel(n_states=2, evidence_weight=0.7, n_restarts=1).fit(duration_data[0])
    for tr in duration_data[1][:3]:
        t = np.linspace(0, tr.end_s, 33)
        np.testing.assert_array_equal(streamed_beliefs(m, tr, t), m.predict_proba(tr.fixations, tr.goals, t))


def test_save_load_round_trip_and_bad_bins(duration_data, tmp_path):
    m = DurationGazeGoalModel(n_states=1, evidence_weight=1.0).fit(duration_data[0])
    path = tmp_path / "d.json"
    m.save(path)
    back = load_gaze_goal_model(path, kind="duration")
    fix = fixations_from([(0.0, 0.9, {"morsel_1": 1.0}), (1.0, 1.25, {"morsel_0": 1.0})])
    np.testing.assert_array_equal(back.predict_proba(fix, goal_set(), [2.0]), m.predict_proba(fix, goal_set(), [2.0]))
    with pytest.raises(GazeassistError, match="not a HMMGazeGoalModel"):
        HMMGazeGoalModel.load(path)
    d = json.loads(path.read_text())
    d["fitted"]["bin_edges_s"] = [0.5]
    path.write_text(json.dumps(d))
    with pytest.raises(GazeassistError, match="bin_edges_s must be 2 increasing durations$") as exc:
        DurationGazeGoalModel.load(path)
    assert str(path) in str(exc.value) and exc.value.column == "bin_edges_s"


def test_duration_model_emits_once_per_fixation():
    with pytest.raises(GazeassistError, match=r"one symbol per fixation \(repeat='one'\)$") as e:
        DurationGazeGoalModel(repeat="per_dtau")
    assert e.value.column == "repeat"


def test_n_bins_is_checked_by_name():
    with pytest.raises(GazeassistError, match="n_bins must be >= 1") as e:
        DurationGazeGoalModel(n_bins=0)
    assert e.value.column == "n_bins"


def test_mean_log_loss_of_no_trials_is_nan():
    assert np.isnan(mean_log_loss(DurationGazeGoalModel(), []))


def test_the_duration_model_keeps_its_fit_options():
    m = DurationGazeGoalModel(n_restarts=4, n_iter=7, cv_folds=2, random_state=3)
    assert (m.n_restarts, m.n_iter, m.cv_folds, m.random_state) == (4, 7, 2, 3)
    assert m.get_params()["n_restarts"] == 4
