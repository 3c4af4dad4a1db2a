"""Gaze-goal informativeness: at 0 the goal is looked at exactly as often as any other morsel."""

import numpy as np
import pytest

from gazeassist.sim.gaze_model import GazeContext, GazeModel, GazeParams, morsel_glance_weights

MORSELS = ("morsel_0", "morsel_1", "morsel_2")


def _points():
    return {"end_effector": np.array([0.3, 0.0, 0.95]), "fork_tip": np.array([0.3, 0.0, 0.8]),
            "morsel_0": np.array([0.50, 0.20, 0.78]), "morsel_1": np.array([0.45, 0.28, 0.78]),
            "morsel_2": np.array([0.56, 0.12, 0.78])}


@pytest.mark.parametrize("goal_w", [0.0, 0.2, 0.7])
def test_weights_keep_the_total_and_flatten_at_zero(goal_w):
    g1, o1 = morsel_glance_weights(goal_w, 0.12, 3, 1.0)
    assert g1 == goal_w and o1 == pytest.approx(0.06)
    g0, o0 = morsel_glance_weights(goal_w, 0.12, 3, 0.0)
    assert g0 == pytest.approx(o0)
    for lam in (0.0, 0.3, 1.0):
        g, o = morsel_glance_weights(goal_w, 0.12, 3, lam)
        assert g + 2 * o == pytest.approx(goal_w + 0.12)


def _choices(lam, phase, mode, n, planning_glance=True):
    model = GazeModel(GazeParams(goal_informativeness=lam), np.random.default_rng(3))
    ctx = GazeContext(0.0, np.array([0.6, -0.45, 1.25]), _points(), phase, mode, "morsel_1")
    model.reset(ctx, planning_s=1.5)
    model.planning_glance = planning_glance
    return [model._choose_off_tool(ctx)[0] for _ in range(n)]


@pytest.mark.parametrize(("phase", "mode", "planning_glance"), [("moving", 0, True), ("moving", 2, True),
                                                                ("still", 0, True), ("planning", 0, False)])
def test_uninformative_glances_are_uniform_over_morsels(phase, mode, planning_glance):
    n = 20000
    picks = np.array(_choices(0.0, phase, mode, n, planning_glance))
    counts = np.array([(picks == m).sum() for m in MORSELS])
    # equal expected counts; a chi-square at 3 sd of its 2 d.o.f. would be ~ 2 + 3*2 = 8
    expected = counts.sum() / 3
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 13.8  # p = 0.001 for 2 d.o.f.
    informative = np.array(_choices(1.0, phase, mode, n, planning_glance))
    if phase != "planning":
        assert (informative == "morsel_1").sum() > 2 * (informative == "morsel_0").sum()


def test_planning_glance_target_uniform_when_uninformative():
    def targets(lam):
        out = []
        for seed in range(600):
            model = GazeModel(GazeParams(goal_informativeness=lam, p_planning_glance=1.0), np.random.default_rng(seed))
            ctx = GazeContext(0.0, np.array([0.6, -0.45, 1.25]), _points(), "planning", 0, "morsel_1")
            model.reset(ctx, planning_s=2.0)
            out.append(model._queue[0][0])
        return np.array(out)

    assert (targets(1.0) == "morsel_1").all()
    t0 = targets(0.0)
    counts = np.array([(t0 == m).sum() for m in MORSELS])
    assert counts.min() > 150 and counts.max() < 250  # 200 each expected (sd ~ 11.5)


def test_informativeness_is_validated():
    with pytest.raises(ValueError, match="goal_informativeness"):
        GazeParams(goal_informativeness=1.5)
