"""Obstacle kinds in the simulated world: knock-over logic, arm samples, scenario checks, users steering around."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.sim import EatingWorld, load_scenario
from gazeassist.sim.scenario import scenario_from_dict, with_obstacle_kind
from gazeassist.sim.user import UserParams, avoid_obstacle


def _descend(world, until_m: float, vz: float = -0.05):
    """Drive the fork straight down (onto the obstacle below the start pose) until the arm's clearance is below ``until_m``."""
    for _ in range(1000):
        world.step(np.array([0.0, 0.0, vz, 0.0, 0.0, 0.0]), 0.01)
        if world.obstacle_clearance() < until_m:
            return


def _below_start(kind="precarious", hidden=0.03):
    """The obstacle scene's box (right below the start pose's fork) made ``kind``."""
    return with_obstacle_kind(load_scenario("obstacle"), kind, hidden)


def test_precarious_obstacle_falls_within_its_hidden_margin_not_before():
    w = EatingWorld(_below_start(), seed=0)
    hidden = w.obstacle_hidden_margin_m
    assert w.obstacle_kind == "precarious" and hidden == pytest.approx(0.03)
    _descend(w, hidden + 0.01)
    assert not w.knocked_over and w.min_obstacle_clearance_m > hidden
    _descend(w, hidden - 0.005)
    assert w.knocked_over and 0 < w.knockover_time_s <= w.time_s
    assert w.min_obstacle_clearance_m < hidden
    w.reset()
    assert not w.knocked_over and w.knockover_time_s is None


def test_safe_obstacle_is_never_knocked_over_even_in_contact():
    w = EatingWorld(load_scenario("obstacle"), seed=0)
    _descend(w, -1.0)  # until the arm stands on it (the world stops it at the surface)
    assert not w.knocked_over
    assert w.min_obstacle_clearance_m <= 1e-3


def test_sampled_clearance_is_close_to_mujocos_exact_one():
    w = EatingWorld(load_scenario("obstacle"), seed=0)
    for _ in range(8):
        _descend(w, w.obstacle_clearance() - 0.01)
        exact, _ = w.clearance("obstacle")
        # samples along a capsule can only overestimate the distance, by a few mm at most
        assert exact - 1e-9 <= w.obstacle_clearance() <= exact + 0.004


def test_arm_sample_jacobian_predicts_the_point_motion():
    w = EatingWorld(load_scenario("obstacle"), seed=0)
    k = 30
    s = w.arm_sample_with_jacobian(k)
    qdot = np.array([0.1, -0.2, 0.15, 0.3, -0.1, 0.2])
    w.set_q(w.q_rad + qdot * 1e-4)
    moved = w.arm_samples().points_m[k]
    np.testing.assert_allclose((moved - s.points_m[0]) / 1e-4, s.point_jacobians[0] @ qdot, atol=2e-3)


def test_robot_model_hides_kind_and_margin():
    w = EatingWorld(load_scenario("precarious"), seed=0)
    box = w.obstacle_model()
    np.testing.assert_allclose(box.center_m, [0.0, -0.27, 0.07])
    assert not hasattr(box, "kind") and not hasattr(box, "hidden_margin_m")


@pytest.mark.parametrize(("obstacle", "match"), [
    pytest.param({"center_m": [0.0, -0.30, 0.07], "size_m": [0.06, 0.06, 0.14], "kind": "wobbly"}, "must be one of", id="bad-kind"),
    pytest.param({"center_m": [0.0, -0.30, 0.07], "size_m": [0.06, 0.06, 0.14], "kind": "precarious"}, "needs hidden_margin_m", id="no-margin"),
    pytest.param({"center_m": [0.0, -0.30, 0.07], "size_m": [0.06, 0.06, 0.14], "kind": "precarious", "hidden_margin_m": 0.2},
                 "overlaps the goal", id="margin-over-goal"),
    pytest.param({"center_m": [0.0, -0.35, 0.07], "size_m": [0.06, 0.02, 0.14]}, "overlaps the plate", id="on-plate"),
])
def test_bad_obstacle_geometry_is_a_clear_error(obstacle, match):
    with pytest.raises(GazeassistError, match=match) as exc:
        scenario_from_dict({"obstacle": obstacle})
    assert exc.value.column.startswith("obstacle.")


def test_start_pose_inside_the_hidden_margin_is_an_error():
    # a tall box under the start pose's fork: 5 cm of clearance, a 6 cm knock-over margin
    sc = scenario_from_dict({"obstacle": {"center_m": [0.0, -0.30, 0.10], "size_m": [0.06, 0.06, 0.20],
                                          "kind": "precarious", "hidden_margin_m": 0.06}, "morsels": {"randomize": False}})
    with pytest.raises(GazeassistError, match="start pose passes within") as exc:
        EatingWorld(sc, seed=0)
    assert exc.value.column == "obstacle.hidden_margin_m"


def test_with_obstacle_kind_pairs_safe_and_precarious():
    safe = with_obstacle_kind(load_scenario("precarious"), "safe")
    assert safe.obstacle_kind == "safe" and safe.obstacle_hidden_margin_m == 0.0
    back = with_obstacle_kind(safe, "precarious", 0.05)
    assert back.obstacle_hidden_margin_m == 0.05
    with pytest.raises(GazeassistError, match="no obstacle"):
        with_obstacle_kind(load_scenario("default"), "safe")


def test_user_takes_the_approach_out_of_their_command_near_the_obstacle():
    w = EatingWorld(load_scenario("precarious"), seed=0)
    _descend(w, 0.09)
    down = np.array([0.0, -0.1, -0.3, 0.0, 0.0, 0.0])
    bent = avoid_obstacle(down, w, UserParams(obstacle_care=1.0))
    d, n, _ = w.obstacle_nearest()
    assert bent[:3] @ n > down[:3] @ n  # less motion toward the obstacle
    careless = avoid_obstacle(down, w, UserParams(obstacle_care=0.0))
    np.testing.assert_array_equal(careless, down)
