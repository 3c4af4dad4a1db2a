"""The eating world: stepping, collisions, stuck detection, goals, camera projection, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.assist import modal
from gazeassist.sim import mico
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.world import GOAL_TOLERANCE_M, GOAL_TOLERANCE_RAD, EatingWorld


@pytest.fixture(scope="module")
def default_scenario():
    return load_scenario("default")


@pytest.fixture()
def world(default_scenario):
    return EatingWorld(default_scenario, seed=1)


def test_reset_puts_the_arm_in_the_start_pose(world, default_scenario):
    world.step(np.array([0.1, 0, 0, 0, 0, 0]), 0.1)
    assert world.time_s == pytest.approx(0.1)
    world.reset()
    assert world.time_s == 0.0
    np.testing.assert_allclose(world.q_rad, default_scenario.start_q_rad)


def test_twist_moves_the_fork_tip_as_commanded(world):
    p0, R0 = world.tool_pose()
    tw = np.array([0.05, -0.03, 0.02, 0, 0, 0])
    for _ in range(50):
        info = world.step(tw, 0.01)
        assert not info.collision and not info.stuck
    p1, R1 = world.tool_pose()
    np.testing.assert_allclose(p1 - p0, tw[:3] * 0.5, atol=2e-3)
    assert (R0.inv() * R1).magnitude() < 0.01


def test_rotation_is_about_the_fork_tip(world):
    p0, R0 = world.tool_pose()
    for _ in range(50):
        world.step(np.array([0, 0, 0, 0, 0.3, 0]), 0.01)
    p1, R1 = world.tool_pose()
    assert np.linalg.norm(p1 - p0) < 3e-3
    np.testing.assert_allclose((R1 * R0.inv()).as_rotvec(), [0, 0.15, 0], atol=5e-3)


def test_keypoints_world_names_and_positions(world):
    kp = world.keypoints_world()
    assert list(kp) == [f"joint_{i}" for i in range(1, 7)] + ["end_effector", "fork_tip", "morsel_0", "morsel_1", "morsel_2"]
    assert list(kp) == world.keypoint_names
    np.testing.assert_allclose(kp["joint_2"], [0, 0, mico.D1])
    np.testing.assert_allclose(kp["fork_tip"], world.tool_pose()[0])
    np.testing.assert_allclose(kp["end_effector"], mico.forward_kinematics(world.q_rad)[6][:3, 3], atol=1e-9)


def test_obstacle_keypoint_only_with_an_obstacle():
    w = EatingWorld(load_scenario("obstacle"), seed=0)
    np.testing.assert_allclose(w.keypoints_world()["obstacle"], [0.0, -0.30, 0.07])


def test_table_collision_is_detected_and_blocks_the_motion(world):
    infos = [world.step(np.array([0, 0, -0.2, 0, 0, 0]), 0.01) for _ in range(200)]
    hits = [i for i in infos if i.collision]
    assert hits, "driving straight down must hit the table or the plate"
    assert set(hits[0].contact_with) & {"table", "plate"}
    assert hits[0].stuck and hits[0].stuck_joint is not None
    # The arm stopped at the surface: nothing is penetrating now and the fork is above z = 0.
    assert world.tool_pose()[0][2] > 0
    assert not world._contacts()[0]
    # Going back up is free.
    info = world.step(np.array([0, 0, 0.1, 0, 0, 0]), 0.01)
    assert not info.collision and not info.stuck


def test_obstacle_collision_is_detected():
    w = EatingWorld(load_scenario("obstacle"), seed=0)
    # The obstacle stands below the start pose's fork tip: go straight down.
    infos = [w.step(np.array([0, 0, -0.1, 0, 0, 0]), 0.01) for _ in range(300)]
    hits = [i for i in infos if i.collision]
    assert hits and hits[0].contact_with == ("obstacle",)


def test_goal_pose_is_fork_down_above_the_morsel(world, default_scenario):
    for name in world.morsel_names:
        p, R = world.goal_pose(name)
        kp = world.keypoints_world()[name]
        np.testing.assert_allclose(p, kp + [0, 0, default_scenario.goal_height_m])
        np.testing.assert_allclose(R.apply([0, 0, 1]), [0, 0, -1], atol=1e-12)
    with pytest.raises(KeyError):
        world.goal_pose("morsel_7")


def test_goal_reached_after_ik(world):
    p, R = world.goal_pose("morsel_1")
    q, ok = mico.solve_ik(p, R, world.q_rad)
    assert ok
    world.set_q(q)
    e_p, e_r = world.goal_error("morsel_1")
    assert e_p < 1e-3 and e_r < 1e-2
    assert world.goal_reached("morsel_1")
    assert not world.goal_reached("morsel_0")
    # Just outside the tolerance in position.
    p_off, _ = world.tool_pose()
    q2, _ = mico.solve_ik(p + [GOAL_TOLERANCE_M * 1.5, 0, 0], R, q)
    world.set_q(q2)
    assert not world.goal_reached("morsel_1")
    assert GOAL_TOLERANCE_RAD == pytest.approx(np.pi / 48)


def test_goal_is_reachable_by_servoing_with_the_dls_controller(world):
    p_goal, R_goal = world.goal_pose("morsel_0")
    for _ in range(1500):
        p, R = world.tool_pose()
        v = np.clip(2.0 * (p_goal - p), -0.2, 0.2)
        w = np.clip(2.0 * (R_goal * R.inv()).as_rotvec(), -0.4, 0.4)
        info = world.step(np.concatenate([v, w]), 0.01)
        assert not info.collision
        if world.goal_reached("morsel_0"):
            break
    assert world.goal_reached("morsel_0")


def test_same_seed_same_world(default_scenario):
    a = EatingWorld(default_scenario, seed=7)
    b = EatingWorld(default_scenario, seed=7)
    c = EatingWorld(default_scenario, seed=8)
    np.testing.assert_array_equal(a.morsel_positions_m, b.morsel_positions_m)
    assert not np.allclose(a.morsel_positions_m, c.morsel_positions_m)
    rng = np.random.default_rng(0)
    for _ in range(100):
        tw = rng.normal(0, 0.05, 6)
        ia, ib = a.step(tw, 0.01), b.step(tw, 0.01)
        assert ia == ib or (np.isnan(ia.progress) and np.isnan(ib.progress))
    np.testing.assert_array_equal(a.q_rad, b.q_rad)
    np.testing.assert_array_equal(a.head_pose(1.234)[0], b.head_pose(1.234)[0])
    # reset(seed) redraws; reset() keeps the trial's draw.
    m = a.morsel_positions_m
    a.reset()
    np.testing.assert_array_equal(a.morsel_positions_m, m)
    a.reset(seed=8)
    np.testing.assert_array_equal(a.morsel_positions_m, c.morsel_positions_m)


def test_randomised_morsels_stay_on_the_plate_and_apart(default_scenario):
    for seed in range(30):
        w = EatingWorld(default_scenario, seed=seed) if seed == 0 else w
        w.reset(seed=seed)
        xy = w.morsel_positions_m[:, :2]
        r = np.linalg.norm(xy - default_scenario.plate_center_m[:2], axis=1)
        assert np.all(r <= default_scenario.placement_radius_m + 1e-12)
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)[np.triu_indices(3, 1)]
        assert np.all(d >= default_scenario.min_separation_m)


def test_robot_state_matches_tool_pose(world):
    s = world.robot_state()
    p, R = world.tool_pose()
    np.testing.assert_allclose(s["ee_pos_m"], p)
    np.testing.assert_allclose(Rotation.from_quat(s["ee_quat_xyzw"]).as_matrix(), R.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(s["q_rad"], world.q_rad)


def test_modal_input_drives_the_world(world):
    # Mode 1, axis_1 forward: fork goes up at 0.2 m/s.
    p0, _ = world.tool_pose()
    tw = modal.twist_from_input(np.array([0.0, 1.0]), 1, world.ee_rotation())
    for _ in range(20):
        world.step(tw, 0.01)
    np.testing.assert_allclose(world.tool_pose()[0] - p0, [0, 0, 0.04], atol=1e-3)
