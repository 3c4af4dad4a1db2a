"""The gaze-goal benchmark protocol on hand-made trials: held-out scoring, paired deltas, the blind control."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "intent"))
from _gaze_synthetic import synthetic_trials  # noqa: E402

from gazeassist.bench.gaze_goal import (  # noqa: E402
    GazeGoalBenchConfig,
    bootstrap_ci,
    make_models,
    run_gaze_goal_bench,
)


@pytest.fixture(scope="module")
def result():
    train = synthetic_trials(41, n_users=4, n_trials=3, p_goal=0.7)
    test = synthetic_trials(42, n_users=5, n_trials=3, p_goal=0.7)
    models = {k: v for k, v in make_models((1, 2)).items() if k in ("uniform", "constant N=1", "hmm (cv)")}
    cfg = GazeGoalBenchConfig(n_boot=300, controls=("informative", "goal-blind"))
    return run_gaze_goal_bench(cfg, trials=(train, test), models=models)


def rows(result, control):
    return {r["model"]: r for r in result.rows if r["control"] == control}


def test_uniform_baseline_scores_ln3_and_models_beat_it_when_gaze_is_informative(result):
    r = rows(result, "informative")
    assert r["uniform"]["log_loss_integral"] == pytest.approx(np.log(3))
    assert r["uniform"]["n_users"] == 5 and r["uniform"]["n_trials"] == 15
    for m in ("constant N=1", "hmm (cv)"):
        assert r[m]["vs_uniform_ci"][1] < 0, r[m]
        assert r[m]["acc@75"] > 0.6


def test_goal_blind_control_shows_no_gain(result):
    r = rows(result, "goal-blind")
    for m in ("constant N=1", "hmm (cv)"):
        assert r[m]["log_loss_integral"] > np.log(3) - 0.05, r[m]
        assert r[m]["vs_uniform_ci"][1] > -0.05


def test_curves_cover_the_progress_grid(result):
    fr = sorted({c["fraction"] for c in result.curves})
    assert fr[0] == 0.0 and fr[-1] == 1.0 and len(fr) == 21
    first = [c for c in result.curves if c["fraction"] == 0.0 and c["control"] == "informative"]
    assert all(c["log_loss"] == pytest.approx(np.log(3)) for c in first)  # no fixation has ended at t = 0


def test_held_out_users_must_differ_from_training_users():
    tr = synthetic_trials(1, n_users=2, n_trials=1)
    with pytest.raises(ValueError, match="held-out users also in training"):
        run_gaze_goal_bench(GazeGoalBenchConfig(controls=("informative",)), trials=(tr, tr), models={})


def test_bootstrap_interval_brackets_the_mean():
    x = np.random.default_rng(0).normal(1.0, 0.5, 40)
    lo, hi = bootstrap_ci(x, n_boot=1000)
    assert lo < x.mean() < hi and hi - lo < 0.5
