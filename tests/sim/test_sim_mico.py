"""Kinematics of the Mico: DH forward kinematics against hand-worked values and against MuJoCo."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.sim import mico
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.world import EatingWorld


def test_link_constants_follow_kinova_dh_note():
    k = np.sin(np.deg2rad(30)) / np.sin(np.deg2rad(60))
    assert mico.D4B == pytest.approx(0.1233 + k * 0.0741)
    assert mico.D5B == pytest.approx(k * (0.0741 + 0.0741))
    assert mico.D6B == pytest.approx(k * 0.0741 + 0.1600)


def test_fk_of_the_candle_pose_by_hand():
    # Kinova angles (270, 180, 180, 0, 0, 0): DH theta = (90, 90, 270, 0, -180, 100) deg.
    # Worked by hand: the shoulder sits D1 up, the upper arm points straight up (o2 = D1 + D2),
    # joint 3's -e2 offset runs along z2 = -x0, i.e. +7 mm in x, and the forearm (z3 = -z0)
    # rises by d4b to o4.
    F = mico.forward_kinematics(mico.READY_Q_RAD)
    np.testing.assert_allclose(F[1][:3, 3], [0, 0, 0.2755], atol=1e-12)
    np.testing.assert_allclose(F[1][:3, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(F[2][:3, 3], [0, 0, 0.2755 + 0.29], atol=1e-12)
    np.testing.assert_allclose(F[2][:3, 2], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(F[3][:3, 3], [0.007, 0, 0.5655], atol=1e-12)
    np.testing.assert_allclose(F[3][:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(F[4][:3, 3], [0.007, 0, 0.5655 + mico.D4B], atol=1e-12)
    # The wrist's two 60-degree bends: frames 4..6 stay within the wrist lengths of o4.
    assert np.linalg.norm(F[6][:3, 3] - F[4][:3, 3]) < mico.D5B + mico.D6B


def test_dh_transform_matches_elementary_rotations():
    alpha, a, d, theta = 0.3, 0.1, -0.2, 1.1
    T = mico.dh_transform(alpha, a, d, theta)
    R = Rotation.from_euler("z", theta) * Rotation.from_euler("x", alpha)
    np.testing.assert_allclose(T[:3, :3], R.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], Rotation.from_euler("z", theta).apply([a, 0, d]), atol=1e-12)


def test_joint_1_is_flipped():
    q = mico.READY_Q_RAD.copy()
    q1 = q.copy()
    q1[0] += 0.1
    assert mico.dh_theta(q1)[0] == pytest.approx(mico.dh_theta(q)[0] - 0.1)
    assert mico.dh_theta(q1)[1] == pytest.approx(mico.dh_theta(q)[1])


@pytest.fixture(scope="module")
def world():
    return EatingWorld(load_scenario("default"), seed=0)


def test_mujoco_sites_match_dh_fk(world):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(np.deg2rad([0, 50, 20, 0, 0, 0]), np.deg2rad([360, 310, 340, 360, 360, 360]))
        world.set_q(q)
        F = mico.forward_kinematics(q)
        for i in range(7):
            sid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, f"frame_{i}")
            np.testing.assert_allclose(world.data.site_xpos[sid], F[i][:3, 3], atol=1e-9)
            np.testing.assert_allclose(world.data.site_xmat[sid].reshape(3, 3), F[i][:3, :3], atol=1e-9)
        p, R = world.tool_pose()
        p_fk, R_fk = mico.tool_pose_fk(q)
        np.testing.assert_allclose(p, p_fk, atol=1e-9)
        assert (R.inv() * R_fk).magnitude() < 1e-8
    world.reset()


def test_fork_tip_offset_in_end_effector_frame(world):
    p, _ = world.tool_pose()
    ee = world.ee_position()
    R_ee = world.ee_rotation()
    np.testing.assert_allclose(R_ee.inv().apply(p - ee), [-0.2765, -0.0213, -0.0012], atol=1e-9)


def test_mujoco_jacobian_matches_finite_differences(world):
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(5):
        q = world.scenario.start_q_rad + rng.normal(0, 0.3, 6)
        world.set_q(q)
        J = world.jacobian()
        J_fd = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            world.set_q(q + dq)
            p1, R1 = world.tool_pose()
            world.set_q(q - dq)
            p0, R0 = world.tool_pose()
            J_fd[:3, i] = (p1 - p0) / (2 * eps)
            J_fd[3:, i] = (R1 * R0.inv()).as_rotvec() / (2 * eps)
        np.testing.assert_allclose(J, J_fd, atol=1e-6)
        # ... and the DH-only geometric Jacobian agrees with MuJoCo's.
        np.testing.assert_allclose(mico.tool_jacobian_fk(q)[1], J, atol=1e-9)
    world.reset()


def test_ik_reaches_a_goal_above_the_plate():
    sc = load_scenario("default")
    goal = sc.goal_position(sc.morsel_nominal_m[0])
    q, ok = mico.solve_ik(goal, sc.goal_rotation(), sc.start_q_rad)
    assert ok
    p, R = mico.tool_pose_fk(q)
    np.testing.assert_allclose(p, goal, atol=1e-4)
    np.testing.assert_allclose(R.apply([0, 0, 1]), [0, 0, -1], atol=1e-3)  # fork down


def test_ik_reports_failure_out_of_reach():
    _, ok = mico.solve_ik(np.array([2.0, 0.0, 0.3]), None, mico.READY_Q_RAD, max_iter=50)
    assert not ok


def test_mjcf_has_limits_only_on_joints_2_and_3(world):
    m = world.model
    limited = [bool(m.jnt_limited[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"joint_{i}")]) for i in range(1, 7)]
    assert limited == [False, True, True, False, False, False]
    j2 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "joint_2")
    np.testing.assert_allclose(np.rad2deg(m.jnt_range[j2]), [47, 313])


def test_model_has_a_head_camera_at_the_eyes(world):
    cid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_CAMERA, "head")
    assert cid >= 0
    c, R = world.head_camera.position_m, world.head_camera.nominal_rotation.as_matrix()
    mujoco.mj_camlight(world.model, world.data)  # camera poses are not part of mj_kinematics
    np.testing.assert_allclose(world.data.cam_xpos[cid], c, atol=1e-9)
    # MuJoCo's camera looks along its -z: that is our forward (+z of the camera frame).
    np.testing.assert_allclose(-world.data.cam_xmat[cid].reshape(3, 3)[:, 2], R[:, 2], atol=1e-6)
    fovy = np.rad2deg(2 * np.arctan(360 / 830))
    assert world.model.cam_fovy[cid] == pytest.approx(fovy)
