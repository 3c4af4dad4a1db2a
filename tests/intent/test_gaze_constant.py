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
    with pytest.raises(GazeassistError, match="not a hmm model") as exc:
        load_gaze_goal_model(path, kind="hmm")
    assert exc.value.column == "model" and str(path) in str(exc.value)
    with pytest.raises(GazeassistError, match=r"unknown model kind 'neural' \(have \['constant', 'duration', 'hmm'\]\)$") as exc:
        load_gaze_goal_model(path, kind="neural")
    assert exc.value.column == "model"


# ---------------------------------------------------------------- written from the mutation run
# (mutation-report/README.md): the defaults (dtau 0.2 s, cap 5), the parameter checks by name,
# fit's bookkeeping, the fitted alpha's check on load.

import json  # noqa: E402

from gazeassist.intent.gaze_features import GoalRoles  # noqa: E402


def test_defaults_are_per_dtau_0_2_s_capped_at_5():
    m = ConstantGazeGoalModel(alpha=3.0)
    assert m.get_params() == {"alpha": 3.0, "repeat": "per_dtau", "dtau_s": 0.2, "cap": 5}
    rows = ROWS + [(2.0, 3.5, {"morsel_1": 1.0})]
    p = m.predict_proba(fixations_from(rows), goal_set(), [4.0])
    la = np.log(3.0)  # N = 2 for 0.45 s, 5 for 1.1 s, 5 (capped, not 7) for 1.5 s at 0.2 s per look
    np.testing.assert_allclose(p[0], _softmax(np.array([1.6 * la, 0.4 * la + 5 * la, 5 * la])))


def test_cap_one_counts_each_fixation_once():
    m = ConstantGazeGoalModel(alpha=3.0, cap=1)
    la = np.log(3.0)
    np.testing.assert_allclose(m.predict_proba(fixations_from(ROWS), goal_set(), [2.0])[0],
                               _softmax(np.array([0.8 * la, 0.2 * la, la])))


def test_parameter_checks_name_the_parameter():
    with pytest.raises(GazeassistError) as e:
        ConstantGazeGoalModel(alpha=1.0)
    assert (e.value.column, e.value.reason) == ("alpha", "alpha must be > 1, got 1.0")
    for kw in (dict(dtau_s=0.0), dict(cap=0), dict(dtau_s=-1.0, cap=5), dict(dtau_s=0.2, cap=0)):
        with pytest.raises(GazeassistError) as e:
            ConstantGazeGoalModel(alpha=2.0, **kw)
        assert (e.value.column, e.value.reason) == ("dtau_s", "need dtau_s > 0 and cap >= 1"), kw
    with pytest.raises(GazeassistError, match="unknown repeat mode"):
        ConstantGazeGoalModel(alpha=2.0, repeat="twice")
    with pytest.raises(GazeassistError) as e:
        ConstantGazeGoalModel().predict_proba(fixations_from(ROWS), goal_set(), [1.0])
    assert e.value.reason == "ConstantGazeGoalModel is not fitted (give alpha or call fit)"


def test_the_roles_given_are_the_models():
    roles = GoalRoles(tool_keypoints=("fork_tip",), body_keypoints=("base",))
    assert ConstantGazeGoalModel(alpha=2.0, roles=roles).roles == roles
    assert ConstantGazeGoalModel(alpha=2.0).roles == GoalRoles()


def test_fit_keeps_a_given_alpha_and_records_the_grid_scores():
    trials = synthetic_trials(3, n_users=1, n_trials=2)
    fixed = ConstantGazeGoalModel(alpha=2.0).fit(trials)
    assert fixed.alpha_ == 2.0 and fixed.fit_scores_ == {}
    m = ConstantGazeGoalModel(repeat="one").fit(trials, alpha_grid=(1.2, 3.0, 20.0))
    assert sorted(m.fit_scores_) == [1.2, 3.0, 20.0]
    assert m.alpha_ == min(m.fit_scores_, key=m.fit_scores_.get)
    with pytest.raises(GazeassistError) as e:
        ConstantGazeGoalModel().fit([])
    assert (e.value.column, e.value.reason) == ("trials", "no training trials")


@pytest.mark.parametrize("alpha, ok", [(1.0, False), (0.5, False), (1.5, True)])
def test_load_checks_the_fitted_alpha(tmp_path, alpha, ok):
    path = tmp_path / "c.json"
    ConstantGazeGoalModel(alpha=2.0).save(path)
    d = json.loads(path.read_text())
    d["fitted"]["alpha"] = alpha
    path.write_text(json.dumps(d))
    if ok:
        assert ConstantGazeGoalModel.load(path).alpha_ == alpha
    else:
        with pytest.raises(GazeassistError) as e:
            ConstantGazeGoalModel.load(path)
        assert e.value.column == "alpha" and e.value.reason == f"fitted alpha must be > 1, got {alpha}"
