"""The obstacle plots draw from a real (short) simulated trial."""

from __future__ import annotations

import dataclasses

import numpy as np

from gazeassist.report.obstacle_plots import plot_concern_pair, plot_study
from gazeassist.sim import TrialConfig, run_trial
from gazeassist.study.obstacle_policies import ObstaclePolicy
from gazeassist.study.obstacle_study import obstacle_trial_metrics, sample_obstacle_user


def test_plots_are_written(tmp_path):
    u = dataclasses.replace(sample_obstacle_user(np.random.default_rng(1), "u", "linked"), patience_s=6.0)
    trials, rows = {}, []
    for cond in ("none", "distance"):
        pol = ObstaclePolicy(cond)
        res = run_trial(TrialConfig(user=u, seed=2, scenario="precarious"), policy=pol)
        trials[cond] = (pol.log_frame(), res, None)
        rows.append(obstacle_trial_metrics(res, pol.log_frame()))
    p1 = plot_concern_pair(trials, tmp_path / "pair.png")
    import pandas as pd

    p2 = plot_study(pd.DataFrame(rows), tmp_path / "study.png")
    assert p1.stat().st_size > 10_000 and p2.stat().st_size > 10_000
