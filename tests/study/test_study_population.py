"""Population-level gaze statistics of full simulated trials (slow: ~24 trials)."""

import numpy as np
import pandas as pd
import pytest

from gazeassist.sim.gaze_model import TOOL_TARGETS
from gazeassist.study import StudyConfig, run_study


@pytest.mark.slow
def test_population_matches_the_thesis_numbers():
    st = run_study(StudyConfig(n_users=8, n_trials=3, seed=11, analyse=False))
    t = st.table
    assert t["success"].mean() > 0.8
    ft = pd.concat([tr.fixations_truth.iloc[:-1] for tr in st.trials])  # last dwell cut by the end
    share = np.isin(ft["target"], TOOL_TARGETS).mean()
    assert share == pytest.approx(t["configured_tool_share"].mean(), abs=0.04)  # thesis 68.1 %
    assert share == pytest.approx(0.681, abs=0.05)
    assert t["truth_planning_glance"].mean() == pytest.approx(0.76, abs=0.18)  # 24 trials: wide
    d = (ft["end_s"] - ft["start_s"]).to_numpy()
    assert d.min() >= 0.2 - 1e-6 and d.max() <= 1.2 + 0.01
    # monitoring glances: goal checks per second while moving, translation modes vs rotation
    rate = {}
    for m in (0, 1, 2):
        n = secs = 0.0
        for tr in st.trials:
            js, f = tr.joystick, tr.fixations_truth
            secs += ((js.extra["phase"] == "moving") & (js.mode == m)).sum() * 0.01
            n += ((f["reason"] == "goal_check") & (f["phase"] == "moving") & (f["mode"] == m)).sum()
        rate[m] = n / secs
    assert min(rate[0], rate[1]) > rate[2]
