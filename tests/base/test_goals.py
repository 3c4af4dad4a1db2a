"""Goal / GoalSet: validation naming the field, the dict (goals.json) form, stacking."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.base.goals import Goal, GoalSet


def _goal(name="a", k=1, keypoint=None):
    rng = np.random.default_rng(len(name) + k)
    return Goal(name, rng.normal(size=(k, 3)), Rotation.random(k, random_state=k).as_quat(), keypoint or name)


def test_single_pose_is_accepted_as_vectors_and_arrays_are_read_only():
    g = Goal("m", [0.1, 0.2, 0.3], [0, 0, 0, 1], "morsel_0")
    assert g.positions_m.shape == (1, 3) and g.rotations_xyzw.shape == (1, 4) and g.n_poses == 1
    with pytest.raises(ValueError):
        g.positions_m[0, 0] = 5.0


@pytest.mark.parametrize(
    ("positions", "rotations", "field"),
    [
        pytest.param(np.zeros((0, 3)), np.zeros((0, 4)), "m.poses", id="no-poses"),
        pytest.param([[0, 0, np.nan]], [[0, 0, 0, 1]], "m.poses[0].position_m", id="nan-position"),
        pytest.param([[0, 0, 0]], [[0, 0, 0, 2]], "m.poses[0].rotation_xyzw", id="non-unit-rotation"),
        pytest.param([[0, 0, 0], [1, 1, 1]], [[0, 0, 0, 1], [0, 0, 0, 0]], "m.poses[1].rotation_xyzw", id="zero-rotation"),
        pytest.param([[0, 0, 0]], [[0, 0, 0, 1], [0, 0, 0, 1]], "m.poses", id="count-mismatch"),
    ],
)
def test_bad_goal_names_the_field(positions, rotations, field):
    with pytest.raises(GazeassistError) as e:
        Goal("m", positions, rotations, "morsel_0")
    assert e.value.column == field


def test_rotation_rounding_is_normalised():
    g = Goal("m", [0, 0, 0], [0, 0, 0, 1.0004], "k")
    assert np.linalg.norm(g.rotations_xyzw[0]) == pytest.approx(1.0, abs=1e-12)


def test_goal_set_rejects_duplicates_and_empty():
    with pytest.raises(GazeassistError, match="duplicate goal name 'a'") as e:
        GoalSet([_goal("a"), _goal("b"), _goal("a", k=2)], source="g.json")
    assert e.value.file == "g.json" and e.value.column == "a"
    with pytest.raises(GazeassistError, match="at least one goal"):
        GoalSet([])


def test_goal_set_order_names_lookup_and_stacking():
    gs = GoalSet([_goal("b", 2, "kb"), _goal("a", 3, "ka")])
    assert gs.names == ["b", "a"] and gs.keypoints == ["kb", "ka"] and len(gs) == 2
    assert gs.by_name("a").n_poses == 3 and gs.index("a") == 1
    with pytest.raises(KeyError, match="have"):
        gs.by_name("c")
    pos, rot, idx = gs.stacked()
    assert pos.shape == (5, 3) and rot.shape == (5, 4)
    np.testing.assert_array_equal(idx, [0, 0, 1, 1, 1])
    np.testing.assert_array_equal(pos[2:], gs.by_name("a").positions_m)


def test_dict_round_trip_keeps_order_and_values():
    gs = GoalSet([_goal("z", 2), _goal("y", 1)])
    d = gs.to_dict()
    assert list(d) == ["z", "y"] and set(d["z"]) == {"poses", "keypoint"}
    assert GoalSet.from_dict(d) == gs


@pytest.mark.parametrize(
    ("d", "field"),
    [
        pytest.param({"m": {"poses": [], "keypoint": "m"}}, "m.poses", id="empty-poses"),
        pytest.param({"m": {"keypoint": "m"}}, "m.poses", id="missing-poses"),
        pytest.param({"m": {"poses": [{"position_m": [0, 0], "rotation_xyzw": [0, 0, 0, 1]}], "keypoint": "m"}},
                     "m.poses[0].position_m", id="short-position"),
        pytest.param({"m": {"poses": [{"position_m": [0, 0, 0], "rotation_xyzw": ["a", 0, 0, 1]}], "keypoint": "m"}},
                     "m.poses[0].rotation_xyzw", id="text-rotation"),
        pytest.param({"m": {"poses": [{"position_m": [0, 0, 0], "rotation_xyzw": [0, 0, 0, 3]}], "keypoint": "m"}},
                     "m.poses[0].rotation_xyzw", id="non-unit"),
        pytest.param({"m": {"poses": [{"position_m": [0, 0, 0], "rotation_xyzw": [0, 0, 0, 1]}]}}, "m.keypoint",
                     id="no-keypoint"),
        pytest.param({"m": [1, 2]}, "m", id="goal-not-object"),
        pytest.param([1, 2], "goals", id="not-object"),
    ],
)
def test_from_dict_errors_name_file_and_field(d, field):
    with pytest.raises(GazeassistError) as e:
        GoalSet.from_dict(d, source="trial/goals.json")
    assert e.value.file == "trial/goals.json" and e.value.column == field
    assert "trial/goals.json" in str(e.value)


def test_pickled_goals_stay_equal_and_read_only():
    import pickle

    gs = GoalSet([_goal("z", 2), _goal("y", 1)])
    back = pickle.loads(pickle.dumps(gs))
    assert back == gs and back.names == ["z", "y"]
    with pytest.raises(ValueError):
        back.by_name("z").positions_m[0, 0] = 1.0
