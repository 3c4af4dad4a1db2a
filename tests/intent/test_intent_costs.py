"""Cost-to-go models: values and gradients against finite differences, soft-min over poses, helpers vs scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.goals import Goal, GoalSet
from gazeassist.intent.costs import (
    HUBER,
    SEED,
    DistanceCost,
    GoalCosts,
    apply_twist,
    make_pose_cost,
    pose_distances,
    quat_multiply,
    rotvec_to_quat,
)

COSTS = [pytest.param("huber", id="huber"), pytest.param("seed", id="seed")]


def _goals(n=3, k=1, seed=0, spread_m=0.3):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        p = rng.normal(scale=spread_m, size=(k, 3))
        q = Rotation.random(k, random_state=seed * 100 + i).as_quat()
        out.append(Goal(f"g{i}", p, q, f"kp{i}"))
    return GoalSet(out)


def test_huber_constants_are_javdanis():
    t, r = HUBER.translation, HUBER.rotation
    assert t.far_rate == pytest.approx(2.25 + 0.2)
    assert r.far_rate == pytest.approx(0.07 * (0.20 + 0.01))
    # inside the switch the rate is L/delta * d + k (ada's quadratic multiplier)
    assert t.rate(np.array(0.035)) == pytest.approx(2.25 / 0.07 * 0.035 + 0.2)
    # outside, the value is (L + k) d - L delta / 2
    assert t.value(np.array(0.5)) == pytest.approx(2.45 * 0.5 - 2.25 * 0.07 / 2)
    assert r.value(np.array(1.0)) == pytest.approx(0.07 * (0.21 * 1.0 - 0.20 * np.pi / 32 / 2))


def test_seed_cost_is_constant_outside_and_linear_inside():
    c = DistanceCost.seed(alpha=2.0, radius=0.1)
    d = np.array([0.0, 0.05, 0.1, 0.3])
    np.testing.assert_allclose(c.rate(d), [0.0, 1.0, 2.0, 2.0])
    np.testing.assert_allclose(c.value(d), [0.0, 0.025, 0.1, 0.1 + 2.0 * 0.2])  # alpha d^2 / (2 delta) inside
    assert SEED.translation.far_rate == pytest.approx(HUBER.translation.far_rate)


@pytest.mark.parametrize("cost", [HUBER.translation, HUBER.rotation, SEED.translation, SEED.rotation])
def test_distance_value_derivative_is_the_rate(cost):
    d = np.linspace(1e-3, 3 * cost.switch, 200)
    h = 1e-7
    fd = (cost.value(d + h) - cost.value(d - h)) / (2 * h)
    np.testing.assert_allclose(fd, cost.rate(d), rtol=1e-6, atol=1e-9)
    # continuous at the switch
    s = cost.switch
    assert cost.value(np.array(s + 1e-12)) == pytest.approx(float(cost.value(np.array(s - 1e-12))), abs=1e-9)


def test_unknown_cost_model():
    with pytest.raises(ValueError, match="unknown cost model"):
        make_pose_cost("l2")


def test_quaternion_helpers_match_scipy():
    a, b = Rotation.random(5, random_state=1), Rotation.random(5, random_state=2)
    np.testing.assert_allclose(Rotation.from_quat(quat_multiply(a.as_quat(), b.as_quat())).as_matrix(),
                               (a * b).as_matrix(), atol=1e-12)
    phi = np.random.default_rng(3).normal(size=(5, 3))
    phi[0] = 0.0
    phi[1] = 1e-10
    np.testing.assert_allclose(Rotation.from_quat(rotvec_to_quat(phi)).as_matrix(),
                               Rotation.from_rotvec(phi).as_matrix(), atol=1e-12)


def test_apply_twist_turns_in_the_base_frame():
    p, R = np.array([0.1, 0.2, 0.3]), Rotation.random(random_state=4)
    tw = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.4])
    p1, q1 = apply_twist(p, R.as_quat(), tw, 0.1)
    np.testing.assert_allclose(p1, p + 0.1 * tw[:3])
    np.testing.assert_allclose(Rotation.from_quat(q1).as_matrix(), (Rotation.from_rotvec(0.1 * tw[3:]) * R).as_matrix(),
                               atol=1e-12)


def test_pose_distances_match_scipy():
    rng = np.random.default_rng(5)
    p = rng.normal(size=3)
    R = Rotation.random(random_state=6)
    tp = rng.normal(size=(7, 3))
    tR = Rotation.random(7, random_state=7)
    dist, diff, axis = pose_distances(p, R.as_quat(), tp, tR.as_quat())
    np.testing.assert_allclose(dist[0], np.linalg.norm(p - tp, axis=1))
    np.testing.assert_allclose(dist[1], (tR * R.inv()).magnitude(), atol=1e-12)
    # turning the tool by angle * axis in the base frame lands on the target orientation
    for i in range(7):
        moved = Rotation.from_rotvec(axis[i] * dist[1, i]) * R
        assert (moved * tR[i].inv()).magnitude() < 1e-9


def _perturbed(p, q, i, h):
    """Pose with coordinate i (0-2 position, 3-5 base-frame rotation vector) moved by h."""
    p1 = p.copy()
    if i < 3:
        p1[i] += h
        return p1, q
    phi = np.zeros(3)
    phi[i - 3] = h
    return p1, (Rotation.from_rotvec(phi) * Rotation.from_quat(q)).as_quat()


def _fd_gradient(f, p, q, h=1e-6):
    return np.stack([(f(*_perturbed(p, q, i, h)) - f(*_perturbed(p, q, i, -h))) / (2 * h) for i in range(6)], axis=-1)


@pytest.mark.parametrize("cost", COSTS)
@pytest.mark.parametrize("k", [1, 4])
@pytest.mark.parametrize("temperature", [1.0, 0.01])
def test_value_gradients_match_finite_differences(cost, k, temperature):
    goals = _goals(n=4, k=k, seed=k)
    gc = GoalCosts(goals, cost, pose_temperature=temperature)
    rng = np.random.default_rng(11)
    for trial in range(6):
        # near (inside the switch radii) and far from the first goal's first pose
        scale = 0.03 if trial % 2 else 0.4
        p = goals[0].positions_m[0] + rng.normal(scale=scale, size=3)
        q = (Rotation.from_rotvec(rng.normal(scale=scale, size=3)) * Rotation.from_quat(goals[0].rotations_xyzw[0])).as_quat()
        v, g = gc.value_gradients(p, q)
        np.testing.assert_allclose(v, gc.values(p, q))
        fd = _fd_gradient(gc.values, p, q)
        np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("cost", COSTS)
def test_soft_min_over_poses(cost):
    goals = _goals(n=3, k=5, seed=2)
    p, q = np.array([0.05, -0.1, 0.2]), Rotation.random(random_state=9).as_quat()
    per_pose = GoalCosts(goals, cost).pose_values(p, q).reshape(3, 5)
    for tau in (1.0, 0.1):
        expected = -tau * np.log(np.exp(-per_pose / tau).sum(axis=1))
        np.testing.assert_allclose(GoalCosts(goals, cost, pose_temperature=tau).values(p, q), expected, rtol=1e-12)
    np.testing.assert_allclose(GoalCosts(goals, cost, pose_temperature=0.0).values(p, q), per_pose.min(axis=1))
    # a goal is never worse than its best pose, and the soft-min is below the hard min
    assert np.all(GoalCosts(goals, cost).values(p, q) <= per_pose.min(axis=1))


def test_unequal_pose_counts_reduce_per_goal():
    goals = GoalSet([*_goals(n=1, k=3, seed=1), Goal("b", [0.1, 0.0, 0.0], [0, 0, 0, 1], "b"),
                     Goal("c", np.zeros((2, 3)) + 0.2, Rotation.random(2, random_state=3).as_quat(), "c")])
    p, q = np.zeros(3), np.array([0, 0, 0, 1.0])
    gc = GoalCosts(goals, "huber", pose_temperature=0.5)
    per = gc.pose_values(p, q)
    blocks = [per[:3], per[3:4], per[4:]]
    np.testing.assert_allclose(gc.values(p, q), [-0.5 * np.log(np.exp(-b / 0.5).sum()) for b in blocks])
    grad_best, dist_best = gc.best_pose_gradients(p, q)
    assert grad_best.shape == (3, 6) and dist_best.shape == (2, 3)
    np.testing.assert_allclose(_fd_gradient(gc.values, p, q), gc.value_gradients(p, q)[1], rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("cost", COSTS)
def test_step_q_values(cost):
    goals = _goals(n=3, k=2, seed=4)
    gc = GoalCosts(goals, cost, pose_temperature=0.0)
    p, q = np.array([0.1, 0.0, 0.1]), Rotation.random(random_state=1).as_quat()
    u = np.array([0.1, -0.05, 0.0, 0.0, 0.2, 0.0])
    s = gc.step(p, q, u)
    p1, q1 = p + 0.1 * u[:3], (Rotation.from_rotvec(0.1 * u[3:]) * Rotation.from_quat(q)).as_quat()
    np.testing.assert_allclose(s.next_position_m, p1)
    # per pose: C = T (c_t(d) + c_r(theta)) at x, Q = C + V(x'); hard min over poses (temperature 0)
    cm = make_pose_cost(cost)
    tp, tq, _ = goals.stacked()
    d = np.linalg.norm(p - tp, axis=1)
    th = (Rotation.from_quat(tq) * Rotation.from_quat(q).inv()).magnitude()
    d1 = np.linalg.norm(p1 - tp, axis=1)
    th1 = (Rotation.from_quat(tq) * Rotation.from_quat(q1).inv()).magnitude()
    C = 0.1 * (cm.translation.rate(d) + cm.rotation.rate(th))
    Q = C + cm.translation.value(d1) + cm.rotation.value(th1)
    V = cm.translation.value(d) + cm.rotation.value(th)
    np.testing.assert_allclose(s.q_user, Q.reshape(3, 2).min(axis=1), rtol=1e-9)
    np.testing.assert_allclose(s.value, V.reshape(3, 2).min(axis=1), rtol=1e-9)
    np.testing.assert_allclose(s.q_zero, (C + V).reshape(3, 2).min(axis=1), rtol=1e-9)


@pytest.mark.parametrize("k", [1, 3])
def test_q_difference_matches_step(k):
    goals = _goals(n=4, k=k, seed=6)
    gc = GoalCosts(goals, "huber")
    p, q = np.array([0.02, 0.1, -0.05]), Rotation.random(random_state=5).as_quat()
    u = np.array([0.05, 0.1, -0.1, 0.3, 0.0, -0.2])
    s = gc.step(p, q, u)
    np.testing.assert_allclose(gc.q_difference(p, q, u), s.q_user - s.q_zero, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(gc.q_difference(p, q, u, reference="value"), s.q_user - s.value, rtol=1e-10, atol=1e-15)
    with pytest.raises(ValueError, match="reference"):
        gc.q_difference(p, q, u, reference="other")


def test_pose_table_angles_at_the_goals_own_rotations_are_zero_not_nan():
    """|q · q| of a unit quaternion with itself rounds above 1 for about one in five
    quaternions; the clamp keeps arccos finite (angle ~ 0, arccos's resolution)."""
    from gazeassist.intent.costs import PoseTable

    q = Rotation.random(400, random_state=1).as_quat()
    p = np.random.default_rng(2).normal(size=(400, 3))
    assert np.any(np.abs(np.einsum("ij,ij->i", q, q)) > 1.0)  # the case the clamp is for
    table = PoseTable(p, q)
    d = table.distances(p, q)
    assert np.all(np.isfinite(d))
    np.testing.assert_allclose(np.diag(d[0]), 0.0, atol=1e-7)
    np.testing.assert_allclose(np.diag(d[1]), 0.0, atol=1e-7)
    rows = np.column_stack([p, np.einsum("ij,ij->i", p, p), q, np.ones(400)])
    r = table.distances_rows(rows)
    assert np.all(np.isfinite(r))
    np.testing.assert_allclose(np.diag(r[1]), 0.0, atol=1e-7)
    # and q, -q are the same rotation
    np.testing.assert_allclose(table.distances(p, -q)[1], d[1], atol=1e-12)


def test_huber_weight_defaults_to_one():
    c = DistanceCost.huber(2.0, 0.1, 0.5)
    assert c.weight == 1.0
    assert c.far_rate == pytest.approx(2.0 + 0.5)
    assert DistanceCost.huber(2.0, 0.1, 0.5, weight=3.0).far_rate == pytest.approx(3.0 * 2.5)


@pytest.mark.parametrize("tau", [0.0, 0.5])
def test_unequal_pose_counts_pick_each_goals_best_pose(tau):
    """Goals of 3, 1 and 2 poses: the best pose's gradient and distances are each goal's
    lowest-value pose (not its first); at τ = 0 the value gradient is that pose's."""
    rng = np.random.default_rng(7)
    goals = GoalSet([Goal("a", rng.normal(scale=0.3, size=(3, 3)), Rotation.random(3, random_state=1).as_quat(), "a"),
                     Goal("b", [0.1, 0.0, 0.0], [0, 0, 0, 1], "b"),
                     Goal("c", rng.normal(scale=0.3, size=(2, 3)), Rotation.random(2, random_state=2).as_quat(), "c")])
    gc = GoalCosts(goals, "huber", pose_temperature=tau)
    for seed in range(5):
        p, q = rng.normal(scale=0.2, size=3), Rotation.random(random_state=10 + seed).as_quat()
        v, g, dist = gc.pose_value_gradients(p, q)
        best = np.array([0 + np.argmin(v[:3]), 3, 4 + np.argmin(v[4:])])
        grad_best, dist_best = gc.best_pose_gradients(p, q)
        np.testing.assert_allclose(dist_best, dist[:, best], rtol=1e-12)
        np.testing.assert_allclose(grad_best, g[best], rtol=1e-12)
        if tau == 0.0:
            vals, grads = gc.value_gradients(p, q)
            np.testing.assert_allclose(vals, v[best], rtol=1e-12)
            np.testing.assert_allclose(grads, g[best], rtol=1e-12)


def test_rotvec_to_quat_takes_one_vector_or_many():
    phi = np.array([[0.1, -0.2, 0.3], [0.0, 0.0, 0.0], [1e-9, 0.0, 0.0]])
    q = rotvec_to_quat(phi)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", q, Rotation.from_rotvec(phi).as_quat())), 1.0, atol=1e-12)
    for row in range(3):
        np.testing.assert_allclose(rotvec_to_quat(phi[row]), q[row], atol=1e-15)
