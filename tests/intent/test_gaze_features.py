"""Goal-relative roles of labeled fixations, label repetition, the goal-trial record, scores."""

import json

import numpy as np
import pytest
from _gaze_synthetic import fixations_from, goal_set

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.intent.gaze_features import (
    BODY,
    GOAL,
    NONE,
    OTHER_GOAL,
    TOOL,
    GazeGoalTrial,
    GoalRoles,
    keypoint_probabilities,
    load_gaze_goal_model,
    repeat_counts,
    role_probabilities,
    role_sizes,
    top_goal_hit,
)

KPS = ["joint_2", "fork_tip", "morsel_0", "morsel_1", "morsel_2", "obstacle"]


def test_soft_labels_become_role_probabilities_relative_to_each_goal():
    P = np.array([[0.1, 0.2, 0.6, 0.0, 0.0, 0.1]])
    Q = role_probabilities(KPS, P, ["morsel_0", "morsel_1", "morsel_2"], GoalRoles())
    # relative to morsel_0 the look is mostly "this goal"; the obstacle is role none
    np.testing.assert_allclose(Q[0, 0], [0.6, 0.0, 0.2, 0.1, 0.1])
    np.testing.assert_allclose(Q[0, 1], [0.0, 0.6, 0.2, 0.1, 0.1])
    np.testing.assert_allclose(Q[0, 2], [0.0, 0.6, 0.2, 0.1, 0.1])


def test_an_all_zero_row_is_role_none_and_rows_over_one_are_rescaled():
    P = np.array([[0, 0, 0, 0, 0, 0], [0, 0.7, 0.7, 0, 0, 0]], dtype=float)
    Q = role_probabilities(KPS, P, ["morsel_0", "morsel_1"], GoalRoles())
    np.testing.assert_allclose(Q[0, 0], [0, 0, 0, 0, 1])
    np.testing.assert_allclose(Q[1, 0], [0.5, 0, 0.5, 0, 0])


def test_roles_are_configurable():
    roles = GoalRoles(tool_keypoints=("fork_tip",), body_keypoints=("joint_2", "obstacle"))
    Q = role_probabilities(KPS, np.array([[0.1, 0.2, 0.6, 0.0, 0.0, 0.1]]), ["morsel_0", "morsel_1"], roles)
    np.testing.assert_allclose(Q[0, 0, [TOOL, BODY, NONE]], [0.2, 0.2, 0.0])


def test_fixations_without_p_columns_use_the_label_one_hot():
    fix = Fixations(np.array([0.0, 1.0]), np.array([0.5, 1.5]), np.zeros(2), np.zeros(2),
                    {"label": np.array(["morsel_1", "none"], dtype=object)})
    names, P = keypoint_probabilities(fix)
    assert names == ["morsel_1"]
    np.testing.assert_array_equal(P, [[1.0], [0.0]])


def test_nan_probabilities_count_as_zero():
    fix = fixations_from([(0.0, 0.5, {"morsel_0": 0.9})])
    fix.extra["p_morsel_0"] = np.array([np.nan])
    _, P = keypoint_probabilities(fix)
    assert np.all(P == 0)


def test_role_sizes_split_the_other_goal_role_among_the_other_goals():
    np.testing.assert_array_equal(role_sizes(goal_set(4), GoalRoles()), [1, 3, 2, 6, 1])


@pytest.mark.parametrize(("mode", "expected"), [
    pytest.param("per_dtau", [1, 1, 2, 5, 1], id="per_dtau"),
    pytest.param("one", [1, 1, 1, 1, 1], id="one"),
])
def test_repeat_counts(mode, expected):
    got = repeat_counts([0.1, 0.2, 0.45, 5.0, np.nan], mode=mode, dtau_s=0.2, cap=5)
    np.testing.assert_array_equal(got, expected)


def test_repeat_mode_must_be_known():
    with pytest.raises(GazeassistError, match=r"unknown repeat mode 'twice' \(one, per_dtau\)$") as e:
        repeat_counts([1.0], mode="twice", dtau_s=0.2, cap=5)
    assert e.value.column == "repeat"


def test_goal_roles_validate_and_round_trip(tmp_path):
    with pytest.raises(GazeassistError, match="both tool and body"):
        GoalRoles(tool_keypoints=("a",), body_keypoints=("a",))
    r = GoalRoles(tool_keypoints=("gripper",))
    assert GoalRoles.from_dict(json.loads(json.dumps(r.to_dict()))) == r
    d = r.to_dict()
    d["roles"] = ["goal", "other_goal", "tool"]
    with pytest.raises(GazeassistError, match="roles") as exc:
        GoalRoles.from_dict(d, source=tmp_path / "m.json")
    assert "m.json" in str(exc.value)
    with pytest.raises(GazeassistError, match="also tool/body"):
        GoalRoles().check_goals(["morsel_0", "fork_tip"])


def test_goal_trial_follows_goal_changes_and_sorts_fixations():
    fix = fixations_from([(1.0, 2.0, {"morsel_0": 1.0}), (0.0, 0.5, {"morsel_1": 1.0})])
    tr = GazeGoalTrial(fix, goal_set(), "morsel_1", [(3.0, "morsel_2")], duration_s=5.0)
    np.testing.assert_array_equal(tr.fixations.end_s, [0.5, 2.0])
    assert list(tr.fixations.extra["label"]) == ["morsel_1", "morsel_0"]
    np.testing.assert_array_equal(tr.goal_index_at([0.0, 2.9, 3.0, 4.0]), [1, 1, 2, 2])
    assert tr.end_s == 5.0
    with pytest.raises(GazeassistError, match="not in the trial's goal set") as e:
        GazeGoalTrial(fix, goal_set(), "morsel_7")
    assert e.value.column == "goal"


def test_top_goal_hit_shares_credit_in_ties():
    p = np.array([[0.5, 0.5, 0.0], [0.2, 0.7, 0.1], [1 / 3, 1 / 3, 1 / 3]])
    np.testing.assert_allclose(top_goal_hit(p, np.array([0, 0, 2])), [0.5, 0.0, 1 / 3])


def test_model_files_that_are_not_models_are_user_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(GazeassistError, match="not JSON") as exc:
        load_gaze_goal_model(bad)
    assert str(bad) in str(exc.value)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format_version": 1, "model": "NeuralNet"}))
    with pytest.raises(GazeassistError, match="unknown model type"):
        load_gaze_goal_model(other)
    with pytest.raises(GazeassistError, match="cannot read"):
        load_gaze_goal_model(tmp_path / "missing.json")


def test_an_unreadable_model_file_is_named(tmp_path):
    from gazeassist.intent.gaze_features import read_model_json

    missing = tmp_path / "no_such_model.json"
    with pytest.raises(GazeassistError, match="cannot read model file") as e:
        read_model_json(missing)
    assert e.value.file == str(missing)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(GazeassistError, match="not JSON") as e:
        read_model_json(bad)
    assert e.value.file == str(bad)


def test_role_sizes_with_two_goals_have_one_other_goal():
    from gazeassist.intent.gaze_features import GoalRoles

    roles = GoalRoles()
    np.testing.assert_array_equal(role_sizes(goal_set(2), roles)[:2], [1.0, 1.0])
    np.testing.assert_array_equal(role_sizes(goal_set(1), roles)[:2], [1.0, 1.0])  # no other goal: at least 1
    np.testing.assert_array_equal(role_sizes(goal_set(4), roles)[:2], [1.0, 3.0])


def test_a_json_file_that_is_not_a_model_says_so(tmp_path):
    from gazeassist.intent.gaze_features import read_model_json

    p = tmp_path / "x.json"
    p.write_text(json.dumps({"model": "HMMGazeGoalModel"}))
    with pytest.raises(GazeassistError, match=r"not a gaze goal model file \(no format_version 1\)$") as e:
        read_model_json(p)
    assert str(p) in str(e.value)


def test_goal_roles_normalise_and_name_a_bad_vocabulary():
    from gazeassist.intent.gaze_features import GoalRoles

    r = GoalRoles(tool_keypoints=["fork_tip"], body_keypoints=["mouth"])
    assert r.tool_keypoints == ("fork_tip",) and r.body_keypoints == ("mouth",)
    assert r == GoalRoles(("fork_tip",), ("mouth",))
    with pytest.raises(GazeassistError, match="model emits over roles") as e:
        GoalRoles.from_dict({"roles": ["goal", "tool"], "tool_keypoints": [], "body_keypoints": []}, source="m.json")
    assert e.value.column == "roles"
    with pytest.raises(GazeassistError, match="role vocabulary incomplete") as e:
        GoalRoles.from_dict({"roles": []}, source="m.json")
    assert e.value.column == "roles"
