"""ConstantGazeGoalModel: the closed form, causality, prior, fit, streaming == batch, save/load."""

import numpy as np
import pytest
from _gaze_synthetic import fixations_from, goal_set, synthetic_trials, streamed_beliefs

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.gaze_constant import ConstantGazeGoalModel
from gazeassist.intent.gaze_features import load_gaze_goal_model
from gazeassist.intent.gaze_hmm import HMMGazeGoalModel
from gazeassist.study.gaze_training import permute_goals

ROWS = [(0.0, 0.45, {"morsel_0": 0.8, "morsel_1": 0.2}),   # N = 2 at dtau 0.2
        (0.5, 0.7, {"fork_tip": 1.0}),                     # no goal: nothing changes
        (0.8, 1.9, {"morsel_2": 1.0})]                     # N = 5 (capped)


def _softmax(z):
    e = np.exp(z - z.max())
    return e / e.sum()


def test_closed_form_by_hand():
    m = ConstantGazeGoalModel(alpha=3.0, repeat="per_dtau", dtau_s=0.2, cap=5)
    p = m.predict_proba(fixations_from(ROWS), goal_set(), [0.0, 0.45, 0.8, 2.0])
    la = np.log(3.0)
    np.testing.assert_allclose(p[0], [1 / 3] * 3)
    np.testing.assert_allclose(p[1], _softmax(np.array([2 * 0.8 * la, 2 * 0.2 * la, 0.0])))
    np.testing.assert_allclose(p[2], p[1])
    np.testing.assert_allclose(p[3], _softmax(np.array([1.6 * la, 0.4 * la, 5 * la])))


def test_n_equal_one_counts_each_fixation_once():
    m = ConstantGazeGoalModel(alpha=3.0, repeat="one")
    p = m.predict_proba(fixations_from(ROWS), goal_set(), [2.0])
    la = np.log(3.0)
    np.testing.assert_allclose(p[0], _softmax(np.array([0.8 * la, 0.2 * la, la])))


def test_non_uniform_prior_multiplies_the_gaze_likelihood():
    m = ConstantGazeGoalModel(alpha=3.0, repeat="one")
    prior = np.array([0.6, 0.3, 0.1])
    p = m.predict_proba(fixations_from(ROWS), goal_set(), [-1.0, 2.0], prior=prior)
    np.testing.assert_allclose(p[0], prior)
    la = np.log(3.0)
    np.testing.assert_allclose(p[1], _softmax(np.log(prior) + np.array([0.8 * la, 0.2 * la, la])))


def test_prediction_is_causal():
    m = ConstantGazeGoalModel(alpha=2.0)
    t = np.linspace(0, 1.0, 11)
    short = m.predict_proba(fixations_from(ROWS[:2]), goal_set(), t)
    full = m.predict_proba(fixations_from(ROWS), goal_set(), t)
    np.testing.assert_array_equal(short, full)  # the third fixation ends at 1.9 s


def test_streaming_equals_batch():
    trials = synthetic_trials(3, n_users=1, n_trials=2)
    m = ConstantGazeGoalModel(alpha=2.5)
    for tr in trials:
        t = np.linspace(0, tr.end_s, 57)
        np.testing.assert_array_equal(streamed_beliefs(m, tr, t), m.predict_proba(tr.fixations, tr.goals, t))


def test_stream_rejects_fixations_out_of_order():
    s = ConstantGazeGoalModel(alpha=2.0).stream(goal_set())
    s.push(0.0, 1.0, "morsel_0")
    with pytest.raises(GazeassistError, match="pushed after"):
        s.push(0.2, 0.5, "morsel_1")


def test_fit_learns_a_larger_alpha_when_gaze_is_informative():
    trials = synthetic_trials(5, n_users=4, n_trials=3)
    informative = ConstantGazeGoalModel(repeat="one").fit(trials)
    blind = ConstantGazeGoalModel(repeat="one").fit(permute_goals(trials, seed=1))
    assert informative.alpha_ > 1.5
    assert blind.alpha_ < informative.alpha_


def test_alpha_must_exceed_one_and_unfitted_models_say_so():
    with pytest.raises(GazeassistError, match="alpha"):
        ConstantGazeGoalModel(alpha=1.0)
    with pytest.raises(GazeassistError, match="not fitted"):
        ConstantGazeGoalModel().predict_proba(fixations_from(ROWS), goal_set(), [1.0])


def test_save_load_round_trip_and_wrong_type(tmp_path):
    m = ConstantGazeGoalModel(alpha=2.2, repeat="one")
    path = tmp_path / "c.json"
    m.save(path)
    back = ConstantGazeGoalModel.load(path)
    t = [0.5, 1.0, 2.0]
    np.testing.assert_array_equal(back.predict_proba(fixations_from(ROWS), goal_set(), t),
                                  m.predict_proba(fixations_from(ROWS), goal_set(), t))
    assert load_gaze_goal_model(path).alpha_ == 2.2
    with pytest.raises(GazeassistError, match="not a HMMGazeGoalModel") as exc:
        HMMGazeGoalModel.load(path)
    assert str(path) in str(exc.value)
    with pytest.raises(GazeassistError, match="not a hmm model"):
        load_gaze_goal_model(path, kind="hmm")
