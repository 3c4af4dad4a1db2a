"""Damped least squares: exact when well conditioned, bounded near singularities, limits respected."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.sim import mico
from gazeassist.sim.control import DLSController
from gazeassist.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def start_q():
    return load_scenario("default").start_q_rad


@pytest.fixture()
def ctl():
    return DLSController(mico.JOINT_LIMITS_RAD, mico.JOINT_VEL_LIMITS_RAD_S)


def test_well_conditioned_solution_is_exact(ctl, start_q):
    _, J = mico.tool_jacobian_fk(start_q)
    tw = np.array([0.02, -0.01, 0.015, 0.05, -0.02, 0.03])
    res = ctl.solve(J, tw, start_q, 0.01)
    assert res.damping == 0.0 and res.velocity_scale == 1.0 and res.limited_joints == ()
    np.testing.assert_allclose(res.qdot_rad_s, np.linalg.solve(J, tw), atol=1e-10)
    np.testing.assert_allclose(res.achieved_twist, tw, atol=1e-10)
    assert res.direction_progress == pytest.approx(1.0)
    assert res.manipulability == pytest.approx(abs(np.linalg.det(J)))


def test_velocity_limits_scale_the_whole_solution(ctl, start_q):
    _, J = mico.tool_jacobian_fk(start_q)
    tw = np.array([2.0, -1.0, 1.5, 0, 0, 0])  # far beyond what the joints can do
    res = ctl.solve(J, tw, start_q, 0.01)
    assert np.all(np.abs(res.qdot_rad_s) <= mico.JOINT_VEL_LIMITS_RAD_S * (1 + 1e-12))
    assert np.max(np.abs(res.qdot_rad_s) / mico.JOINT_VEL_LIMITS_RAD_S) == pytest.approx(1.0)
    assert res.velocity_scale < 1
    # Direction kept: the achieved twist is parallel to the command.
    a = res.achieved_twist
    assert np.dot(a, tw) / (np.linalg.norm(a) * np.linalg.norm(tw)) == pytest.approx(1.0, abs=1e-9)


def test_position_limits_are_never_crossed(ctl, start_q):
    rng = np.random.default_rng(5)
    lo, hi = mico.JOINT_LIMITS_RAD[:, 0], mico.JOINT_LIMITS_RAD[:, 1]
    q = start_q.copy()
    q[1] = hi[1] - 0.002  # joint 2 two milliradians from its stop
    _, J = mico.tool_jacobian_fk(q)
    for _ in range(200):
        tw = rng.normal(0, 0.2, 6)
        res = ctl.solve(J, tw, q, 0.05)
        q_next = q + res.qdot_rad_s * 0.05
        assert np.all(q_next >= lo - 1e-12) and np.all(q_next <= hi + 1e-12)
        assert np.all(np.abs(res.qdot_rad_s) <= mico.JOINT_VEL_LIMITS_RAD_S * (1 + 1e-12))


def test_joint_pushed_into_its_limit_is_clamped_and_reported(ctl, start_q):
    q = start_q.copy()
    q[1] = mico.JOINT_LIMITS_RAD[1, 1]
    _, J = mico.tool_jacobian_fk(q)
    res = ctl.solve(J, 0.1 * J[:, 1], q, 0.01)  # the motion joint 2 alone would make
    assert res.limited_joints == (1,)
    assert res.qdot_rad_s[1] == pytest.approx(0.0, abs=1e-12)
    # The other joints take over what they can; moving away from the stop is free.
    res_back = ctl.solve(J, -0.1 * J[:, 1], q, 0.01)
    assert res_back.limited_joints == ()
    assert res_back.qdot_rad_s[1] < 0


def test_singular_pose_is_damped_and_bounded(ctl):
    # The straight-up "candle" pose (Kinova 270, 180, 180, 0, 0, 0): elbow stretched, wrist aligned.
    q = mico.READY_Q_RAD
    _, J = mico.tool_jacobian_fk(q)
    res = ctl.solve(J, np.array([0, 0, 0.1, 0, 0, 0]), q, 0.01)
    assert res.sigma_min < 1e-9 and res.damping == pytest.approx(ctl.max_damping)
    assert res.manipulability < 1e-9
    assert np.all(np.isfinite(res.qdot_rad_s))
    assert np.all(np.abs(res.qdot_rad_s) <= mico.JOINT_VEL_LIMITS_RAD_S * (1 + 1e-12))
    # Straight up is impossible at full extension: little of the command is realised.
    assert res.direction_progress < 0.5


def test_damping_rises_smoothly_below_the_threshold(ctl):
    eps = ctl.singular_threshold
    assert ctl.damping_for(2 * eps) == 0.0
    assert ctl.damping_for(eps) == 0.0
    vals = [ctl.damping_for(s) for s in np.linspace(eps, 0, 20)]
    assert np.all(np.diff(vals) >= 0) and vals[-1] == pytest.approx(ctl.max_damping)


def test_zero_command_gives_zero_velocity(ctl, start_q):
    _, J = mico.tool_jacobian_fk(start_q)
    res = ctl.solve(J, np.zeros(6), start_q, 0.01)
    np.testing.assert_allclose(res.qdot_rad_s, 0)
    assert np.isnan(res.direction_progress)
