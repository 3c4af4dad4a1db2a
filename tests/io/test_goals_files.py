"""goals.json read/write: round trip through a file, bad files named."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.io.goals import read_goals, write_goals


def test_round_trip_through_a_file(tmp_path):
    rots = Rotation.random(4, random_state=2).as_quat()
    gs = GoalSet([Goal("morsel_1", np.array([[0.1, -0.2, 0.05], [0.1, -0.2, 0.06]]), rots[:2], "morsel_1"),
                  Goal("cup", [0.3, 0.0, 0.1], rots[2], "cup_handle")])
    path = write_goals(gs, tmp_path / "sub" / "goals.json")
    raw = json.loads(path.read_text())
    assert raw["cup"]["keypoint"] == "cup_handle" and len(raw["morsel_1"]["poses"]) == 2
    back = read_goals(path)
    assert back == gs and back.names == ["morsel_1", "cup"] and back.source == str(path)


def test_extra_keys_are_ignored(tmp_path):
    p = tmp_path / "goals.json"
    p.write_text(json.dumps({"m": {"poses": [{"position_m": [0, 0, 0], "rotation_xyzw": [0, 0, 0, 1], "note": "x"}],
                                   "keypoint": "m", "colour": "red"}}))
    assert read_goals(p).names == ["m"]


@pytest.mark.parametrize(
    ("text", "match", "column"),
    [
        pytest.param("", "empty", None, id="empty"),
        pytest.param('{"m": {"poses": [', "not valid JSON.*line 1", None, id="truncated"),
        pytest.param('{"m": {"poses": [], "keypoint": "m"}}', "no poses", "m.poses", id="no-poses"),
    ],
)
def test_bad_files_name_the_file(tmp_path, text, match, column):
    p = tmp_path / "goals.json"
    p.write_text(text)
    with pytest.raises(GazeassistError, match=match) as e:
        read_goals(p)
    assert e.value.file == str(p) and e.value.column == column


def test_missing_file(tmp_path):
    with pytest.raises(GazeassistError, match="not found") as e:
        read_goals(tmp_path / "nope.json")
    assert e.value.file.endswith("nope.json")
