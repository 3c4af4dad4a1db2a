"""JoystickGoalBelief: a hand-computed two-goal case for both normalisations, u = 0, clipping, streaming == batch."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.goals import Goal, GoalSet
from gazeassist.intent.joystick import JoystickGoalBelief, clip_top

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _two_goals():
    # tool at the origin, both goals in the tool's orientation: A 5 cm along x (inside the
    # 7 cm switch), B 30 cm along y (outside)
    return GoalSet([Goal("A", [0.05, 0.0, 0.0], IDENTITY, "a"), Goal("B", [0.0, 0.3, 0.0], IDENTITY, "b")])


def _huber_translation(d):
    """Javdani's Huber value by hand: L = 2.25, delta = 0.07, k = 0.2."""
    L, delta, k = 2.25, 0.07, 0.2
    if d <= delta:
        return 0.5 * (L / delta) * d * d + k * d
    return (L + k) * d - L * delta / 2


def _huber_rate(d):
    L, delta, k = 2.25, 0.07, 0.2
    return (L / delta) * d + k if d <= delta else L + k


@pytest.mark.parametrize("normalisation", ["seed", "javdani"])
def test_two_goal_update_by_hand(normalisation):
    u = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # 0.1 m/s toward A, held T = 0.1 s: 1 cm
    d_a, d_b = 0.05, 0.3
    d_a1, d_b1 = 0.04, math.hypot(0.01, 0.3)
    rot_rate = 0.07 * 0.01  # rotation rate at angle 0: w k
    V = {"A": _huber_translation(d_a), "B": _huber_translation(d_b)}
    V1 = {"A": _huber_translation(d_a1), "B": _huber_translation(d_b1)}
    C = {"A": 0.1 * (_huber_rate(d_a) + rot_rate), "B": 0.1 * (_huber_rate(d_b) + rot_rate)}
    Q = {g: C[g] + V1[g] for g in "AB"}
    ref = {g: (C[g] + V[g]) if normalisation == "seed" else V[g] for g in "AB"}
    log_b = {g: math.log(0.5) - (Q[g] - ref[g]) for g in "AB"}
    z = math.exp(log_b["A"]) + math.exp(log_b["B"])
    expected = [math.exp(log_b["A"]) / z, math.exp(log_b["B"]) / z]

    bel = JoystickGoalBelief(_two_goals(), cost="huber", normalisation=normalisation, clip_max=None)
    got = bel.update(0.0, np.zeros(3), IDENTITY, u)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert got[0] > 0.5  # moving toward A favours A either way
    # rationality scales the log-odds step
    bel2 = JoystickGoalBelief(_two_goals(), normalisation=normalisation, clip_max=None, rationality=3.0)
    got2 = bel2.update(0.0, np.zeros(3), IDENTITY, u)
    assert math.log(got2[0] / got2[1]) == pytest.approx(3 * math.log(expected[0] / expected[1]), rel=1e-10)


def test_javdani_normalisation_moves_without_input_seed_does_not():
    goals = _two_goals()
    seed = JoystickGoalBelief(goals, normalisation="seed")
    jav = JoystickGoalBelief(goals, normalisation="javdani", clip_max=None)
    for _ in range(5):
        b_seed = seed.update(0.0, np.zeros(3), IDENTITY, np.zeros(6))
        b_jav = jav.update(0.0, np.zeros(3), IDENTITY, np.zeros(6))
    np.testing.assert_array_equal(b_seed, [0.5, 0.5])
    # Javdani's normaliser charges each goal its one-step cost C_g: the near goal (A, lower
    # rate inside the switch) gains with the stick at rest
    rot_rate = 0.07 * 0.01
    step = 0.1 * (_huber_rate(0.3) - _huber_rate(0.05))
    assert math.log(b_jav[0] / b_jav[1]) == pytest.approx(5 * step, rel=1e-10)


@pytest.mark.parametrize("cost", ["huber", "seed"])
def test_zero_input_never_changes_the_seed_belief(cost):
    rng = np.random.default_rng(0)
    goals = GoalSet([Goal(f"g{i}", rng.normal(scale=0.3, size=(3, 3)), Rotation.random(3, random_state=i).as_quat(), f"k{i}")
                     for i in range(4)])
    bel = JoystickGoalBelief(goals, cost=cost, prior=[0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(bel.belief, [0.1, 0.2, 0.3, 0.4])
    p, q = np.zeros(3), IDENTITY
    for i in range(60):
        if i % 3 == 0:
            before = bel.log_belief
            bel.update(i * 0.01, p, q, np.zeros(6))
            np.testing.assert_array_equal(bel.log_belief, before)
        else:
            bel.update(i * 0.01, p, q, rng.normal(scale=0.1, size=6))
        p = p + rng.normal(scale=0.01, size=3)
    assert not np.allclose(bel.belief, [0.1, 0.2, 0.3, 0.4])  # the non-zero steps did move it


def test_clipping_caps_the_top_goal_and_lets_the_belief_recover():
    bel = JoystickGoalBelief(_two_goals(), clip_max=0.99)
    p = np.array([0.0, 0.0, 0.0])
    for _ in range(300):
        bel.update(0.0, p, IDENTITY, np.array([0.2, 0.0, 0.0, 0, 0, 0]))
    assert bel.belief[0] == pytest.approx(0.99, abs=1e-12) and bel.belief.sum() == pytest.approx(1.0)
    for _ in range(300):
        bel.update(0.0, p, IDENTITY, np.array([0.0, 0.2, 0.0, 0, 0, 0]))
    assert bel.belief[1] == pytest.approx(0.99, abs=1e-12)
    # unclipped, the same input runs away to certainty
    free = JoystickGoalBelief(_two_goals(), clip_max=None)
    for _ in range(300):
        free.update(0.0, p, IDENTITY, np.array([0.2, 0.0, 0.0, 0, 0, 0]))
    assert free.belief[0] > 0.9999


def test_clip_top_shares_the_excess_evenly():
    b = np.array([0.997, 0.002, 0.001])
    out = np.exp(clip_top(np.log(b), 0.99))
    np.testing.assert_allclose(out, [0.99, 0.002 + 0.0035, 0.001 + 0.0035])


@pytest.mark.parametrize("normalisation", ["seed", "javdani"])
def test_streaming_equals_batch(normalisation):
    rng = np.random.default_rng(3)
    goals = GoalSet([Goal(f"g{i}", rng.normal(scale=0.3, size=(2, 3)), Rotation.random(2, random_state=i).as_quat(), f"k{i}")
                     for i in range(5)])
    T = 400
    t = np.arange(T) * 0.01
    pos = np.cumsum(rng.normal(scale=0.005, size=(T, 3)), axis=0)
    rot = (Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.01, size=(T, 3)), axis=0))).as_quat()
    tw = rng.normal(scale=0.1, size=(T, 6))
    tw[rng.random(T) < 0.3] = 0.0
    batch = JoystickGoalBelief(goals, normalisation=normalisation).run(t, pos, rot, tw)
    stream = JoystickGoalBelief(goals, normalisation=normalisation)
    rows = np.array([stream.update(t[i], pos[i], rot[i], tw[i]) for i in range(T)])
    np.testing.assert_array_equal(batch, rows)
    assert batch.shape == (T, 5) and np.allclose(batch.sum(axis=1), 1.0)


def test_bad_parameters():
    g = _two_goals()
    with pytest.raises(ValueError, match="normalisation"):
        JoystickGoalBelief(g, normalisation="other")
    with pytest.raises(ValueError, match="prior"):
        JoystickGoalBelief(g, prior=[1.0, 0.0])
    with pytest.raises(ValueError, match="clip_max"):
        JoystickGoalBelief(g, clip_max=0.3)
    with pytest.raises(ValueError, match="equal lengths"):
        JoystickGoalBelief(g).run(np.zeros(3), np.zeros((2, 3)), np.zeros((3, 4)), np.zeros((3, 6)))


def test_reset_forgets_the_last_step_time():
    goals = GoalSet([Goal(f"g{i}", np.array([0.1 * i, -0.4, 0.1]), np.array([0.0, 0.0, 0.0, 1.0]), keypoint=f"g{i}") for i in range(2)])
    b = JoystickGoalBelief(goals)
    assert b.last_t_s is None
    b.update(0.5, np.array([0.0, -0.3, 0.2]), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(6))
    assert b.last_t_s == 0.5
    b.reset()
    assert b.last_t_s is None


def test_clip_max_above_one_is_refused_and_one_is_allowed():
    g = _two_goals()
    for bad in (1.5, 2.0):
        with pytest.raises(ValueError, match=r"clip_max must be in \(1/n_goals, 1\]"):
            JoystickGoalBelief(g, clip_max=bad)
    assert JoystickGoalBelief(g, clip_max=1.0).clip_max == 1.0


@pytest.mark.parametrize("normalisation", ["seed", "javdani"])
def test_the_normalisation_is_kept(normalisation):
    assert JoystickGoalBelief(_two_goals(), normalisation=normalisation).normalisation == normalisation
