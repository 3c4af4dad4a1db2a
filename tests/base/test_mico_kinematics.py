"""The Mico kinematics in base/: FK keypoints are the simulator's keypoint sites."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.mico_kinematics import ROBOT_KEYPOINT_NAMES, robot_keypoints_fk, tool_pose_fk
from gazeassist.sim import mico
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.world import EatingWorld


def test_sim_mico_reexports_the_base_functions():
    assert mico.forward_kinematics is __import__("gazeassist.base.mico_kinematics", fromlist=["x"]).forward_kinematics
    assert mico.tool_pose_fk is tool_pose_fk


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fk_keypoints_match_the_mujoco_sites(seed):
    world = EatingWorld(load_scenario("default"), seed=0)
    rng = np.random.default_rng(seed)
    q = world.q_rad + rng.normal(0.0, 0.4, 6)
    world.set_q(q)
    truth = world.keypoints_world()
    pts = robot_keypoints_fk(world.q_rad)
    assert pts.shape == (len(ROBOT_KEYPOINT_NAMES), 3)
    for i, name in enumerate(ROBOT_KEYPOINT_NAMES):
        np.testing.assert_allclose(pts[i], truth[name], atol=1e-8, err_msg=name)


def test_fk_keypoints_batch_equals_one_by_one():
    rng = np.random.default_rng(5)
    q = rng.uniform(-np.pi, np.pi, (4, 6))
    batch = robot_keypoints_fk(q)
    assert batch.shape == (4, 8, 3)
    for k in range(4):
        np.testing.assert_array_equal(batch[k], robot_keypoints_fk(q[k]))
