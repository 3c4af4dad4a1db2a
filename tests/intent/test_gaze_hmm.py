"""HMMGazeGoalModel: the forward recursion against brute force, goal symmetry, learning,
the goal-blind control, cross-validation, streaming == batch, save/load and bad files."""

import itertools
import json

import numpy as np
import pytest
from _gaze_synthetic import fixations_from, goal_set, synthetic_trials, streamed_beliefs

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.gaze_duration import DurationGazeGoalModel
from gazeassist.intent.gaze_features import (
    GoalRoles,
    keypoint_probabilities,
    load_gaze_goal_model,
    mean_log_loss,
    role_probabilities,
    role_sizes,
)
from gazeassist.intent.gaze_hmm import HMMGazeGoalModel
from gazeassist.study.gaze_training import permute_goals

PI = [0.7, 0.3]
A = [[0.8, 0.2], [0.4, 0.6]]
B = [[0.1, 0.1, 0.6, 0.1, 0.1], [0.5, 0.3, 0.1, 0.05, 0.05]]


def fixed_model(tmp_path, *, repeat="one", weight=1.0, **kw):
    """A model with hand-set parameters, built through the JSON loader (the public way in)."""
    m = HMMGazeGoalModel(n_states=2, evidence_weight=weight, repeat=repeat, **kw)
    d = {"model": "HMMGazeGoalModel", "format_version": 1, "roles": GoalRoles().to_dict(), "params": m.get_params(),
         "fitted": {"n_states": 2, "evidence_weight": weight, "hmms": {"*": {"startprob": PI, "transmat": A,
                                                                             "emissionprob": B}}}}
    path = tmp_path / "fixed.json"
    path.write_text(json.dumps(d))
    return HMMGazeGoalModel.load(path), path


ROWS = [(0.0, 0.3, {"morsel_1": 0.7, "fork_tip": 0.3}),
        (0.4, 0.9, {"end_effector": 1.0}),
        (1.0, 1.4, {"morsel_0": 0.5, "morsel_2": 0.4}),
        (1.5, 1.8, {})]


def brute_force_loglik(rows, goals, roles):
    """Σ over all hidden paths of π A B with soft emissions, per goal (no recursion)."""
    fix = fixations_from(rows)
    names, P = keypoint_probabilities(fix)
    Q = role_probabilities(names, P, goals.keypoints, roles)
    sizes = role_sizes(goals, roles)
    pi, a, b = np.array(PI), np.array(A), np.array(B)
    out = []
    for g in range(len(goals)):
        e = (Q[:, g, :] / sizes) @ b.T  # (m, S)
        total = 0.0
        for path in itertools.product(range(2), repeat=len(rows)):
            p = pi[path[0]] * e[0, path[0]]
            for i in range(1, len(rows)):
                p *= a[path[i - 1], path[i]] * e[i, path[i]]
            total += p
        out.append(np.log(total))
    return np.array(out)


def test_forward_recursion_matches_brute_force_over_paths(tmp_path):
    m, _ = fixed_model(tmp_path)
    goals = goal_set()
    ll = brute_force_loglik(ROWS, goals, GoalRoles())
    p = m.predict_proba(fixations_from(ROWS), goals, [1.9])[0]
    expected = np.exp(ll - ll.max()) / np.exp(ll - ll.max()).sum()
    np.testing.assert_allclose(p, expected, rtol=1e-12)


def test_evidence_weight_tempers_the_likelihood(tmp_path):
    m, _ = fixed_model(tmp_path, weight=0.3)
    ll = 0.3 * brute_force_loglik(ROWS, goal_set(), GoalRoles())
    p = m.predict_proba(fixations_from(ROWS), goal_set(), [1.9])[0]
    np.testing.assert_allclose(p, np.exp(ll - ll.max()) / np.exp(ll - ll.max()).sum(), rtol=1e-12)


def test_a_look_at_another_goal_is_split_among_the_other_goals(tmp_path):
    # one state would need its own file; with one hard look the first step is π·B only
    m, _ = fixed_model(tmp_path)
    p = m.predict_proba(fixations_from([(0.0, 0.3, {"morsel_1": 1.0})]), goal_set(), [0.3])[0]
    b = np.array(B)
    goal = PI @ b[:, 0]
    other = PI @ b[:, 1] / 2  # two other goals share the "another goal" role
    np.testing.assert_allclose(p, np.array([other, goal, other]) / (2 * other + goal))


def test_label_repetition_repeats_the_forward_step_of_one_look(tmp_path):
    """A 0.4 s fixation (2 repeats per 0.2 s) is a run of 2 symbols of ONE keypoint: the soft
    label mixes over which keypoint, outside the run, and a look at another goal pays the
    1/(n_goals - 1) "which one" factor once, not once per repeat."""
    m, _ = fixed_model(tmp_path, repeat="per_dtau", dtau_s=0.2, cap=5)
    rows = [(0.0, 0.4, {"morsel_1": 0.7, "fork_tip": 0.3})]
    got = m.predict_proba(fixations_from(rows), goal_set(), [0.4])[0]
    fix = fixations_from(rows)
    names, P = keypoint_probabilities(fix)
    goals = goal_set()
    Q = role_probabilities(names, P, goals.keypoints, GoalRoles())[0]  # (n_goals, roles)
    w = Q / role_sizes(goals, GoalRoles())
    pi, a, b = np.array(PI), np.array(A), np.array(B)
    lik = []
    for g in range(len(goals)):
        total = 0.0
        for k in range(b.shape[1]):  # which role the look had, then its run of 2
            for s1, s2 in itertools.product(range(2), repeat=2):
                total += w[g, k] * pi[s1] * b[s1, k] * a[s1, s2] * b[s2, k]
        lik.append(total)
    lik = np.array(lik)
    np.testing.assert_allclose(got, lik / lik.sum(), rtol=1e-12)
    # two separate 0.2 s looks at morsel 1 are two choices of "which other goal": more evidence
    two = m.predict_proba(fixations_from([(0.0, 0.2, {"morsel_1": 1.0}), (0.2, 0.4, {"morsel_1": 1.0})]), goals, [0.4])[0]
    one = m.predict_proba(fixations_from([(0.0, 0.4, {"morsel_1": 1.0})]), goals, [0.4])[0]
    assert two[1] > one[1]


@pytest.fixture(scope="module")
def data():
    return (synthetic_trials(11, n_users=6, n_trials=3, p_goal=0.7),
            synthetic_trials(12, n_users=6, n_trials=3, p_goal=0.7))


@pytest.fixture(scope="module")
def fitted(data):
    return HMMGazeGoalModel(n_states_grid=(1, 2), n_restarts=1).fit(data[0])


def test_fit_learns_goal_information_that_transfers_to_held_out_users(fitted, data):
    assert set(fitted.cv_scores_) == {1, 2} and fitted.n_states_ in (1, 2)
    assert mean_log_loss(fitted, data[1]) < np.log(3) - 0.2


def test_goal_blind_trials_give_no_gain(data):
    m = HMMGazeGoalModel(n_states_grid=(1, 2), n_restarts=1).fit(permute_goals(data[0], seed=3))
    assert mean_log_loss(m, permute_goals(data[1], seed=4)) > np.log(3) - 0.03


def test_goal_blind_training_chooses_no_evidence_and_the_prior(data):
    """The one-standard-error rule: trained on goal-blind gaze, κ = 0 and the belief is the prior
    (the plain CV minimum picked a noise-fitting κ > 0 on few users)."""
    m = HMMGazeGoalModel(n_states_grid=(1, 2), n_restarts=1).fit(permute_goals(data[0], seed=3))
    assert m.evidence_weight_ == 0.0
    tr = data[1][0]
    p = m.predict_proba(tr.fixations, tr.goals, np.linspace(tr.start_s, tr.end_s, 7))
    np.testing.assert_array_equal(p, np.full_like(p, 1.0 / len(tr.goals)))
    # and the same users with their real goals keep evidence
    assert HMMGazeGoalModel(n_states_grid=(1, 2), n_restarts=1).fit(data[0]).evidence_weight_ > 0.1


def test_cross_validation_needs_two_users(data):
    one_user = [t for t in data[0] if t.user_id == data[0][0].user_id]
    with pytest.raises(GazeassistError, match="at least two users"):
        HMMGazeGoalModel().fit(one_user)
    m = HMMGazeGoalModel(n_states=2, evidence_weight=1.0).fit(one_user)
    assert m.n_states_ == 2 and not m.cv_scores_


def test_streaming_equals_batch(fitted, data):
    for tr in data[1][:3]:
        t = np.linspace(0, tr.end_s, 41)
        np.testing.assert_array_equal(streamed_beliefs(fitted, tr, t), fitted.predict_proba(tr.fixations, tr.goals, t))


def test_save_load_round_trip(fitted, data, tmp_path):
    path = tmp_path / "hmm.json"
    fitted.save(path)
    back = load_gaze_goal_model(path, kind="hmm")
    assert back.n_states_ == fitted.n_states_ and back.evidence_weight_ == fitted.evidence_weight_
    tr = data[1][0]
    t = np.linspace(0, tr.end_s, 20)
    np.testing.assert_array_equal(back.predict_proba(tr.fixations, tr.goals, t),
                                  fitted.predict_proba(tr.fixations, tr.goals, t))


def test_loading_for_another_role_set_or_type_names_the_file(fitted, tmp_path):
    path = tmp_path / "hmm.json"
    fitted.save(path)
    with pytest.raises(GazeassistError, match="trained for tool") as exc:
        HMMGazeGoalModel.load(path, roles=GoalRoles(tool_keypoints=("gripper",)))
    assert str(path) in str(exc.value) and exc.value.column == "roles"
    with pytest.raises(GazeassistError, match="not a DurationGazeGoalModel"):
        DurationGazeGoalModel.load(path)
    d = json.loads(path.read_text())
    d["fitted"]["hmms"]["*"]["transmat"][0][0] += 0.5
    path.write_text(json.dumps(d))
    with pytest.raises(GazeassistError, match="not probability distributions") as exc:
        HMMGazeGoalModel.load(path)
    assert str(path) in str(exc.value)


def test_per_goal_hmms_refuse_another_goal_set(data, tmp_path):
    m = HMMGazeGoalModel(n_states=1, evidence_weight=1.0, tie_goals=False).fit(data[0])
    assert set(m.params_) == set(goal_set().names)
    path = tmp_path / "per_goal.json"
    m.save(path)
    back = HMMGazeGoalModel.load(path)
    other = goal_set(4)  # morsel_3 has no HMM
    with pytest.raises(GazeassistError, match="not for goal") as exc:
        back.predict_proba(data[1][0].fixations, other, [1.0])
    assert str(path) in str(exc.value)


def test_vocabulary_check_names_the_model_file(fitted, tmp_path):
    path = tmp_path / "hmm.json"
    fitted.save(path)
    m = HMMGazeGoalModel.load(path)
    m.check_vocabulary(goal_set(), ["fork_tip", "morsel_0", "morsel_1", "morsel_2"])
    with pytest.raises(GazeassistError, match="tool keypoints") as exc:
        m.check_vocabulary(goal_set(), ["gripper", "morsel_0", "morsel_1", "morsel_2"])
    assert str(path) in str(exc.value) and exc.value.column == "roles"
    with pytest.raises(GazeassistError, match="goal keypoint") as exc:
        m.check_vocabulary(goal_set(), ["fork_tip", "morsel_0"])
    assert exc.value.column == "goals"


# ---------------------------------------------------------------------------- mutation round 2
def test_bad_model_parameters_and_files_are_named(fitted, tmp_path):
    with pytest.raises(GazeassistError, match="n_states must be >= 1") as e:
        HMMGazeGoalModel(n_states=0)
    assert e.value.column == "n_states"
    m = HMMGazeGoalModel(n_states=2)
    assert m.cv_scores_ == {} and m.cv_table_ == {} and m.cv_se_ == {}  # nothing cross-validated yet
    path = tmp_path / "hmm.json"
    fitted.save(path)
    d = json.loads(path.read_text())

    def first_hmm(obj):  # the first dict holding a "transmat"
        if isinstance(obj, dict):
            if "transmat" in obj:
                return obj
            for v in obj.values():
                r = first_hmm(v)
                if r is not None:
                    return r
        elif isinstance(obj, list):
            for v in obj:
                r = first_hmm(v)
                if r is not None:
                    return r
        return None

    h = first_hmm(d)
    h["transmat"] = [row + [0.0] for row in h["transmat"]]  # one column too many
    path.write_text(json.dumps(d))
    with pytest.raises(GazeassistError, match="has shapes") as e:
        HMMGazeGoalModel.load(path)
    assert e.value.column == "hmms" and str(path) in str(e.value)


def test_cross_validation_losses_are_the_tempered_models_losses(data):
    """The CV's per-trial loss at evidence weight w (from the κ = 1 model) equals the mean
    goal log loss of the same HMMs with κ = w, over the progress grid."""
    from gazeassist.intent.gaze_features import DEFAULT_FRACTIONS, goal_log_loss, progress_times
    from gazeassist.intent.gaze_hmm import _weighted_log_losses

    trials = data[1]
    base = HMMGazeGoalModel(n_states=2, evidence_weight=1.0, n_restarts=1).fit(data[0])
    weights = [0.0, 0.5, 1.0, 2.0]
    got = np.array(_weighted_log_losses(base, trials, weights))
    for j, w in enumerate(weights):
        base.evidence_weight_ = w
        for i, tr in enumerate(trials):
            t = progress_times(tr, DEFAULT_FRACTIONS)
            want = goal_log_loss(base.predict_proba(tr.fixations, tr.goals, t), tr.goal_index_at(t)).mean()
            assert got[i, j] == pytest.approx(want, rel=1e-12)
    base.evidence_weight_ = 1.0
    # ...and the first fixation counts as soon as it has ended (a trial whose only fixation
    # ends early: every later progress time carries its evidence)
    tr = trials[0]
    one = type(tr)(fixations_from([(0.0, 0.3, {"morsel_1": 1.0})]), tr.goals, tr.goal, [], duration_s=2.0)
    loss = _weighted_log_losses(base, [one], [1.0])[0][0]
    t = progress_times(one, DEFAULT_FRACTIONS)
    assert loss == pytest.approx(goal_log_loss(base.predict_proba(one.fixations, one.goals, t), one.goal_index_at(t)).mean(), rel=1e-12)
    assert loss != pytest.approx(np.log(3))


def test_predict_proba_refuses_fixations_out_of_end_order_and_takes_a_scalar_time(tmp_path):
    m, _ = fixed_model(tmp_path)
    goals = goal_set()
    rows = [(1.0, 1.4, {"morsel_0": 1.0}), (0.0, 0.3, {"morsel_1": 1.0})]
    fix = fixations_from(rows)
    with pytest.raises(GazeassistError, match="sorted by end time") as e:
        m.predict_proba(fix, goals, [2.0])
    assert e.value.column == "end_s"
    ok = fixations_from(ROWS)
    np.testing.assert_array_equal(m.predict_proba(ok, goals, 1.5), m.predict_proba(ok, goals, [1.5]))
    np.testing.assert_array_equal(m.predict_proba(ok, goals, [[0.5, 1.5]]), m.predict_proba(ok, goals, [0.5, 1.5]))


def test_a_negative_probability_is_refused_even_if_its_row_sums_to_one(tmp_path):
    _, path = fixed_model(tmp_path)
    d = json.loads(path.read_text())
    d["fitted"]["hmms"]["*"]["transmat"] = [[1.2, -0.2], [0.4, 0.6]]
    path.write_text(json.dumps(d))
    with pytest.raises(GazeassistError, match="transmat rows are not probability distributions$") as e:
        HMMGazeGoalModel.load(path)
    assert e.value.column == "hmms"


def test_cross_validation_tables_every_candidate_and_picks_within_one_standard_error(data):
    """cv_table_ / cv_se_ hold the mean and standard error over users of every (states,
    weight) pair; cv_scores_ is each count's best; the pick is the smallest weight (then
    fewest states) within one standard error of the best."""
    from gazeassist.intent.gaze_hmm import EVIDENCE_WEIGHT_GRID

    trials = data[0][:12]
    m = HMMGazeGoalModel(n_states_grid=(1, 2), n_restarts=1, n_iter=20).fit(trials)
    assert set(m.cv_table_) == set(m.cv_se_) == {1, 2}
    for n in (1, 2):
        assert list(m.cv_table_[n]) == list(EVIDENCE_WEIGHT_GRID)
        assert m.cv_scores_[n] == min(m.cv_table_[n].values())
        assert all(v >= 0 for v in m.cv_se_[n].values())
    best_n = min(m.cv_scores_, key=m.cv_scores_.get)
    best_w = min(m.cv_table_[best_n], key=m.cv_table_[best_n].get)
    limit = m.cv_table_[best_n][best_w] + m.cv_se_[best_n][best_w]
    ok = sorted((w, n) for n in (1, 2) for w in EVIDENCE_WEIGHT_GRID if m.cv_table_[n][w] <= limit)
    assert (m.evidence_weight_, m.n_states_) == ok[0]


def test_no_training_trials_is_an_error_naming_them():
    with pytest.raises(GazeassistError, match="no training trials") as e:
        HMMGazeGoalModel(n_states=1, evidence_weight=1.0).fit([])
    assert e.value.column == "trials"


def test_per_goal_hmms_train_each_goal_on_the_fixations_while_it_was_wanted(data):
    """A trial whose goal changes feeds its fixations before the change to the first goal's
    HMM and after it to the second's: the same fit as the trial cut in two at the change."""
    from gazeassist.intent.gaze_features import GazeGoalTrial

    base = data[0][:6]
    tr = base[0]
    f = tr.fixations
    cut = 0.5 * (f.end_s[5] + f.end_s[6])
    other = next(g for g in tr.goals.names if g != tr.goal)
    changed = GazeGoalTrial(f, tr.goals, tr.goal, [(cut, other)], duration_s=tr.duration_s, trial_id="c", user_id=tr.user_id)
    before = np.flatnonzero(f.end_s < cut)
    after = np.flatnonzero(f.end_s >= cut)

    def part(idx, goal):
        sub = type(f)(f.start_s[idx], f.end_s[idx], f.x_px[idx], f.y_px[idx], {k: np.asarray(v)[idx] for k, v in f.extra.items()})
        return GazeGoalTrial(sub, tr.goals, goal, duration_s=tr.duration_s, trial_id="p", user_id=tr.user_id)

    kw = dict(n_states=1, evidence_weight=1.0, tie_goals=False, n_restarts=1)
    a = HMMGazeGoalModel(**kw).fit([changed, *base[1:]])
    b = HMMGazeGoalModel(**kw).fit([part(before, tr.goal), part(after, other), *base[1:]])
    assert set(a.params_) == set(b.params_) >= {tr.goal, other}
    for key in a.params_:
        np.testing.assert_allclose(a.params_[key]["emissionprob"], b.params_[key]["emissionprob"], atol=1e-9)


def test_trials_without_fixations_cannot_train():
    from gazeassist.base.types import Fixations
    from gazeassist.intent.gaze_features import GazeGoalTrial

    empty = Fixations(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), {"label": np.zeros(0, dtype=str)})
    tr = GazeGoalTrial(empty, goal_set(), "morsel_0", duration_s=2.0)
    with pytest.raises(GazeassistError, match="no fixations in the training trials$") as e:
        HMMGazeGoalModel(n_states=1, evidence_weight=1.0).fit([tr])
    assert e.value.column == "trials"
