"""Scenes with several obstacle boxes (issue 19, two-box scenes): TOML, MuJoCo geoms, knock-over and clearance per box.

Every check runs the real MuJoCo model of the world: the boxes are geoms of their own,
the clearance of each is compared with MuJoCo's exact distance, and a precarious box is
knocked over by the arm passing within *its* hidden margin, never by the arm near the
safe box beside it.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.sim import EatingWorld, load_scenario
from gazeassist.sim.scenario import ObstacleBox, with_obstacles

#: Two boxes below the ``precarious`` start pose's fork (tip at about (0, -0.16, 0.24)): one on
#: each side of it, 10 cm apart at their inner edges.
PAIR_TOML = """
[scenario]
name = "two boxes"

[robot]
start_q_deg = [17.0, 230.9, 82.1, 242.4, 122.4, 283.2]

[[obstacles]]
center_m = [-0.08, -0.22, 0.05]
size_m = [0.06, 0.06, 0.10]
kind = "safe"

[[obstacles]]
center_m = [0.08, -0.22, 0.05]
size_m = [0.06, 0.06, 0.10]
kind = "precarious"
hidden_margin_m = 0.03
"""


def _pair(tmp_path, text: str = PAIR_TOML):
    p = tmp_path / "pair.toml"
    p.write_text(text)
    return load_scenario(p)


def _swap_kinds(sc):
    """The same two boxes with the kinds exchanged (the safe one made precarious, same margin)."""
    a, b = sc.obstacles
    return with_obstacles(sc, [ObstacleBox("", a.center_m, a.size_m, b.kind, b.hidden_margin_m),
                               ObstacleBox("", b.center_m, b.size_m, a.kind, a.hidden_margin_m)])


def _drive_toward(world, name: str, *, speed_m_s: float = 0.05, until_m: float = 0.0, max_steps: int = 600):
    """Move the fork tip straight at box ``name``'s top centre until the arm's clearance to it is below ``until_m``."""
    box = next(b for b in world.obstacle_models() if b.name == name)
    target = box.center_m + np.array([0.0, 0.0, box.size_m[2] / 2])
    for _ in range(max_steps):
        d = target - world.tool_position()
        world.step(np.r_[speed_m_s * d / np.linalg.norm(d), 0.0, 0.0, 0.0], 0.01)
        if world.obstacle_clearance(name) < until_m:
            return


def test_toml_declares_several_boxes_with_their_own_kind_and_margin(tmp_path):
    sc = _pair(tmp_path)
    boxes = sc.obstacles
    assert [b.name for b in boxes] == ["obstacle", "obstacle_2"]
    assert [b.kind for b in boxes] == ["safe", "precarious"]
    assert [b.hidden_margin_m for b in boxes] == [0.0, 0.03]
    # the one-box fields stay the first box's, so one-box callers keep working
    assert sc.obstacle_kind == "safe" and np.allclose(sc.obstacle_center_m, [-0.08, -0.22, 0.05])


def test_every_box_is_a_mujoco_geom_and_a_keypoint_and_the_robot_knows_only_boxes(tmp_path):
    w = EatingWorld(_pair(tmp_path), seed=0)
    for name, centre in (("obstacle", [-0.08, -0.22, 0.05]), ("obstacle_2", [0.08, -0.22, 0.05])):
        g = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert g >= 0 and np.allclose(w.model.geom_pos[g], centre) and np.allclose(w.model.geom_size[g], [0.03, 0.03, 0.05])
    assert w.keypoint_names[-2:] == ["obstacle", "obstacle_2"]
    assert np.allclose(w.keypoints_world()["obstacle_2"], [0.08, -0.22, 0.05])
    models = w.obstacle_models()
    assert [m.name for m in models] == ["obstacle", "obstacle_2"]
    assert w.obstacle_model() is models[0]
    # what the robot knows is the box: nothing names a kind or a margin
    assert not any(hasattr(m, "kind") or hasattr(m, "hidden_margin_m") for m in models)
    assert w.obstacle_kinds == {"obstacle": "safe", "obstacle_2": "precarious"}


def test_clearance_per_box_is_mujocos_exact_distance_to_that_box(tmp_path):
    w = EatingWorld(_pair(tmp_path), seed=0)
    seen = set()
    # down onto the +x box, then over to the -x box, checking every quarter second
    for step in range(16):
        _drive_toward(w, "obstacle_2" if step < 8 else "obstacle", until_m=0.005, max_steps=25)
        near = w.obstacle_clearances()
        for name in ("obstacle", "obstacle_2"):
            exact, _ = w.clearance(name)
            # samples along a capsule can only overestimate the distance, by a few mm at most
            assert exact - 1e-9 <= near[name] <= exact + 0.004, name
            assert near[name] == pytest.approx(w.obstacle_clearance(name))
        seen.add(min(near, key=near.get))
    assert seen == {"obstacle", "obstacle_2"}  # each box was the nearer one at some point


def _falls_exactly_within_its_own_margin(w) -> None:
    """The per-box invariant: a box is down iff it is precarious and the arm came within its hidden margin."""
    for name, kind in w.obstacle_kinds.items():
        inside = w.min_obstacle_clearances_m[name] < w.obstacle_hidden_margins_m[name]
        assert w.knocked_over_by[name] == (kind == "precarious" and inside), name
    assert w.knocked_over == any(w.knocked_over_by.values())


def test_contact_with_the_safe_box_knocks_nothing_over(tmp_path):
    w = EatingWorld(_pair(tmp_path), seed=0)  # safe on -x, precarious on +x
    _drive_toward(w, "obstacle", until_m=0.001)
    assert w.min_obstacle_clearances_m["obstacle"] < 0.002
    assert w.min_obstacle_clearances_m["obstacle_2"] > 0.03  # the arm kept out of the other box's margin
    assert not w.knocked_over and not any(w.knocked_over_by.values())
    _falls_exactly_within_its_own_margin(w)


@pytest.mark.parametrize("swap", [pytest.param(False, id="precarious-on-plus-x"), pytest.param(True, id="precarious-on-minus-x")])
def test_only_the_precarious_box_falls_and_only_within_its_own_margin(tmp_path, swap):
    sc = _pair(tmp_path)
    sc = _swap_kinds(sc) if swap else sc
    prec, safe = ("obstacle", "obstacle_2") if swap else ("obstacle_2", "obstacle")
    w = EatingWorld(sc, seed=0)
    # toward the precarious box: standing outside its margin, down at its margin
    _drive_toward(w, prec, until_m=0.03 + 0.01)
    assert not w.knocked_over_by[prec] and w.min_obstacle_clearances_m[prec] > 0.03
    _falls_exactly_within_its_own_margin(w)
    _drive_toward(w, prec, until_m=0.03 - 0.005)
    assert w.knocked_over_by[prec] and not w.knocked_over_by[safe]
    assert w.knocked_over and w.knockover_times_s[prec] == w.knockover_time_s and 0 < w.knockover_time_s <= w.time_s
    assert w.min_obstacle_clearances_m[prec] < 0.03
    assert w.min_obstacle_clearance_m == min(w.min_obstacle_clearances_m.values())
    _falls_exactly_within_its_own_margin(w)
    # and onto the safe box (which may pass the precarious one: the invariant decides)
    w.reset()
    assert not any(w.knocked_over_by.values()) and all(v is None for v in w.knockover_times_s.values())
    _drive_toward(w, safe, until_m=0.001)
    assert w.min_obstacle_clearances_m[safe] < 0.002
    _falls_exactly_within_its_own_margin(w)


@pytest.mark.parametrize(
    "text, column, words",
    [
        pytest.param(PAIR_TOML + "[obstacle]\ncenter_m = [0.0, -0.3, 0.07]\n", "obstacles", "not both", id="both-forms"),
        pytest.param(PAIR_TOML.replace('kind = "safe"', 'kind = "safe"\ncolour = "red"'), "obstacles[0].colour",
                     "unknown key", id="unknown-key"),
        pytest.param(PAIR_TOML.replace('kind = "safe"', 'kind = "wobbly"'), "obstacles[0].kind", "safe, precarious", id="bad-kind"),
        pytest.param(PAIR_TOML.replace("hidden_margin_m = 0.03", "hidden_margin_m = 0.0"), "obstacles[1].hidden_margin_m",
                     "needs hidden_margin_m > 0", id="precarious-without-margin"),
        pytest.param(PAIR_TOML.replace("center_m = [0.08, -0.22, 0.05]", "center_m = [-0.06, -0.22, 0.05]"),
                     "obstacles[1].center_m", "overlaps obstacles[0]", id="boxes-overlap"),
        pytest.param(PAIR_TOML.replace("center_m = [0.08, -0.22, 0.05]", ""),
                     "obstacles[1].center_m", "needs center_m", id="no-centre"),
        pytest.param(PAIR_TOML.replace("center_m = [0.08, -0.22, 0.05]", "center_m = [0.05, -0.22]"),
                     "obstacles[1].center_m", "3 numbers", id="centre-shape"),
        pytest.param(PAIR_TOML.replace("center_m = [0.08, -0.22, 0.05]", "center_m = [0.05, -0.45, 0.05]"),
                     "obstacles[1].center_m", "overlaps the plate", id="on-the-plate"),
    ],
)
def test_bad_box_tables_name_file_and_key(tmp_path, text, column, words):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(GazeassistError) as exc:
        load_scenario(p)
    assert exc.value.column == column
    assert exc.value.file == str(p) and str(p) in str(exc.value)
    assert words in str(exc.value)


def test_a_start_inside_a_second_boxs_margin_names_that_box(tmp_path):
    text = PAIR_TOML.replace("hidden_margin_m = 0.03", "hidden_margin_m = 0.09").replace(
        "center_m = [0.08, -0.22, 0.05]", "center_m = [0.05, -0.20, 0.09]").replace("size_m = [0.06, 0.06, 0.10]\nkind = \"precarious\"",
                                                                                     "size_m = [0.06, 0.06, 0.18]\nkind = \"precarious\"")
    sc = _pair(tmp_path, text)
    with pytest.raises(GazeassistError, match="obstacle_2") as exc:
        EatingWorld(sc, seed=0)
    assert exc.value.column == "obstacles[1].hidden_margin_m"


def test_the_one_box_scenes_are_unchanged():
    for name in ("obstacle", "precarious"):
        w = EatingWorld(load_scenario(name), seed=0)
        assert w.obstacle_names == ["obstacle"] and len(w.obstacle_models()) == 1
        assert w.keypoint_names[-1] == "obstacle" and "obstacle_2" not in w.keypoint_names
        assert w.obstacle_clearance() == pytest.approx(w.obstacle_clearances()["obstacle"])


def test_a_trial_in_the_shipped_two_box_scene_records_each_box():
    """``scenarios/pair.toml``: the trial's info gives every box's kind, knock-over and closest approach,
    the world camera sees both boxes as keypoints, and the closest approach is the world's own."""
    from gazeassist.sim import TrialConfig, run_trial

    res = run_trial(TrialConfig(seed=3, scenario="pair"))
    boxes = {o["name"]: o for o in res.info["obstacles"]}
    assert {n: o["kind"] for n, o in boxes.items()} == {"obstacle": "safe", "obstacle_2": "precarious"}
    assert res.info["knocked_over"] == any(o["knocked_over"] for o in boxes.values())
    assert not boxes["obstacle"]["knocked_over"]  # a safe box never falls
    assert boxes["obstacle_2"]["knocked_over"] == (boxes["obstacle_2"]["min_clearance_m"] < 0.03)
    assert res.info["min_obstacle_clearance_m"] == pytest.approx(min(o["min_clearance_m"] for o in boxes.values()))
    assert {"obstacle", "obstacle_2"} <= set(res.keypoints.name) and res.info["keypoint_names"][-2:] == ["obstacle", "obstacle_2"]
