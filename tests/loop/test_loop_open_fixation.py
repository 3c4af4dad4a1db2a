"""The loop's gaze concern counts the fixation in progress: concern rises during a long look (issue 19).

One simulated precarious-obstacle trial under the ``gaze`` condition, run twice on the same
seed (closed-loop, through the whole assistance loop: streaming detector, pipeline, concern),
with and without the open fixation.
"""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.study.obstacle_policies import ObstacleAssistParams
from gazeassist.study.obstacle_study import _run_task, _users


@pytest.fixture(scope="module")
def runs():
    users = _users(np.random.SeedSequence(0), 12, 1, "linked", "user_")
    # the demo's worried user (obstacle_demo_pair's choice): looks at the box during planning
    user, tracker, seeds = next(u for u in users if u[0].gaze.obstacle_worry_weight > 1.2
                                and u[0].gaze.obstacle_worry_clearance_m > 0.13)
    out = {}
    for open_fix in (True, False):
        out[open_fix] = _run_task(dict(scenario="precarious", kind="precarious", condition="gaze",
                                       params=ObstacleAssistParams(open_fixation=open_fix), user=user, tracker=tracker,
                                       seed=seeds[0], trial_id="t", trial_index=0, keep=open_fix))
    out["truth"] = out[True]["result"].fixations_truth
    return out


def test_concern_rises_while_the_first_look_at_the_box_lasts(runs):
    ft = runs["truth"]
    first = ft[ft["target"] == "obstacle"].iloc[0]
    # the same seed: the gaze is the same in both runs until the arms move differently (after r rises)
    lg_open, lg_closed = runs[True]["log"], runs[False]["log"]
    rise_open = float(lg_open["t_s"][lg_open["r"] > 0].min())
    rise_closed = float(lg_closed["t_s"][lg_closed["r"] > 0].min())
    print(f"first look {first.start_s:.2f}-{first.end_s:.2f} s; r > 0 from {rise_open:.2f} s (open) / {rise_closed:.2f} s (closed only)")
    assert first.start_s < rise_open < first.end_s  # during the look
    assert rise_closed > first.end_s  # only after the detector closed it
    # and beta follows: higher at the end of the look with the open fixation
    at = lambda lg: float(lg["beta"][lg["t_s"] <= first.end_s].iloc[-1])  # noqa: E731
    assert at(lg_open) > at(lg_closed)
