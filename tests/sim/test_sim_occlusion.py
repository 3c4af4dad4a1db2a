"""Keypoint visibility in the world camera: occlusion by the arm, never by a keypoint's own part."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gazeassist.sim import mico
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.world import KEYPOINT_PARTS, EatingWorld

ARM_KEYPOINTS = [*mico.JOINT_NAMES, "end_effector", "fork_tip"]


@pytest.fixture(scope="module")
def obstacle_world():
    return EatingWorld(load_scenario("obstacle"), seed=2)


@pytest.fixture()
def world():
    return EatingWorld(load_scenario("default"), seed=0)


def _random_configurations(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(mico.JOINT_LIMITS_RAD[:, 0]), mico.JOINT_LIMITS_RAD[:, 0], 0.0)
    hi = np.where(np.isfinite(mico.JOINT_LIMITS_RAD[:, 1]), mico.JOINT_LIMITS_RAD[:, 1], 2 * np.pi)
    return rng.uniform(lo, hi, size=(n, 6))


def _geom(world: EatingWorld, name: str) -> int:
    return mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, name)


def _ray_entry(world: EatingWorld, g: int, c: np.ndarray, u: np.ndarray) -> float:
    """Distance along the ray to geom g's surface (inf if missed), from MuJoCo's geometry."""
    d, m = world.data, world.model
    x = mujoco.mju_rayGeom(d.geom_xpos[g], d.geom_xmat[g], m.geom_size[g], c, u, int(m.geom_type[g]))
    return float(x) if x >= 0 else np.inf


def test_start_pose_shows_hand_fork_and_every_joint(world):
    img = world.keypoints_image(0.0)
    assert img["end_effector"][1] and img["fork_tip"][1]
    assert all(img[j][1] for j in mico.JOINT_NAMES)
    assert all(img[m][1] for m in world.morsel_names)


def test_hand_on_the_line_of_sight_hides_a_morsel_but_not_itself(world):
    c, _ = world.head_pose(0.0)
    morsel = world.keypoints_world()["morsel_0"]
    # put the hand centre 70 % of the way from the eyes to the morsel, keeping the start
    # orientation of the hand
    hand = c + 0.7 * (morsel - c)
    _, R_tool = world.tool_pose()
    tip = hand + world.ee_rotation().apply(mico.FORK_TIP_OFFSET_M)
    q, converged = mico.solve_ik(tip, R_tool, world.q_rad)
    assert converged
    world.set_q(q)
    np.testing.assert_allclose(world.ee_position(), hand, atol=1e-3)
    img = world.keypoints_image(0.0)
    assert not img["morsel_0"][1]
    assert img["end_effector"][1]
    assert img["morsel_2"][1]  # elsewhere on the plate, in plain view
    # the same answer from a bare MuJoCo ray: the hand is what the eyes meet first
    u = (morsel - c) / np.linalg.norm(morsel - c)
    gid = np.zeros(1, dtype=np.int32)
    mujoco.mj_ray(world.model, world.data, c, u, np.array([0, 1, 0, 0, 0, 0], np.uint8), 1, -1, gid)
    assert gid[0] == _geom(world, "hand")


@pytest.mark.parametrize("name", ARM_KEYPOINTS)
def test_arm_keypoints_lie_inside_their_own_part(world, name):
    m, d = world.model, world.data
    for q in _random_configurations(20, seed=5):
        world.set_q(q)
        p = world.keypoints_world()[name]
        for part in KEYPOINT_PARTS[name]:
            g = _geom(world, part)
            assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
            axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
            half = m.geom_size[g, 1]
            a, b = d.geom_xpos[g] - half * axis, d.geom_xpos[g] + half * axis
            s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            assert np.linalg.norm(p - (a + s * (b - a))) <= m.geom_size[g, 0] + 1e-6, (name, part)


def test_visibility_matches_a_brute_force_ray_cast(obstacle_world):
    """Independent reference: every arm geom's ray entry from MuJoCo, one geom at a time."""
    w = obstacle_world
    m = w.model
    arm = [g for g in range(m.ngeom) if m.geom_group[g] == 1]
    names = w.keypoint_names
    n_hidden = n_seen = 0
    for k, q in enumerate(_random_configurations(60, seed=11)):
        w.set_q(q)
        t = 0.37 * k
        c, _ = w.head_pose(t)
        img = w.keypoints_image(t)
        _, in_view = w.head_camera.project(np.array([w.keypoints_world()[n] for n in names]), t)
        for i, name in enumerate(names):
            if not in_view[i]:
                assert not img[name][1]
                continue
            p = w.keypoints_world()[name]
            dist = np.linalg.norm(p - c)
            u = (p - c) / dist
            own = {_geom(w, part) for part in KEYPOINT_PARTS[name]}
            own_entry = min([_ray_entry(w, g, c, u) for g in own] + [dist])
            blocker = min([_ray_entry(w, g, c, u) for g in arm if g not in own] + [np.inf])
            hidden = blocker < own_entry - 1e-3
            if abs(blocker - own_entry) < 2e-3:
                continue  # a grazing tie: either answer is right
            assert img[name][1] == (not hidden), (k, name, blocker, own_entry)
            n_hidden += hidden
            n_seen += not hidden
    # the sample exercises both answers, on and off the arm
    assert n_hidden > 20 and n_seen > 100


def test_a_bare_point_behind_the_hand_is_hidden_but_the_hand_centre_is_not(world):
    c, _ = world.head_pose(0.0)
    hand = world.ee_position()
    u = (hand - c) / np.linalg.norm(hand - c)
    behind = hand + 0.1 * u
    _, vis = world.project(np.array([behind, hand, hand]), 0.0, parts=[None, None, "end_effector"])
    # without its part the hand centre counts as an arbitrary point inside the hand
    assert vis.tolist() == [False, False, True]


def test_project_checks_parts(world):
    with pytest.raises(ValueError, match="parts"):
        world.project(np.zeros((2, 3)) + [0, -0.5, 0.1], 0.0, parts=["fork_tip"])
