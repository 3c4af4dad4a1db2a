"""Population-level gaze behaviour of full closed-loop trials (slow: ~24 trials).

The tool share and planning-glance rate of the simulated truth are the users' configuration
(drawn around the thesis' 68 % and 76 %): asserting that they come out at those numbers only
checks the generator against its own setting, so they are measured and reported instead
(:func:`gazeassist.study.gaze_statistics.gaze_statistics`, the demo's report). What is tested
here is behaviour that the closed loop produces and the configuration does not state.
"""

import numpy as np
import pandas as pd
import pytest

from gazeassist.study import StudyConfig, run_study


@pytest.mark.slow
def test_population_gaze_behaviour_in_the_closed_loop():
    st = run_study(StudyConfig(n_users=8, n_trials=3, seed=11, analyse=False))
    t = st.table
    assert t["success"].mean() > 0.8
    ft = pd.concat([tr.fixations_truth.iloc[:-1] for tr in st.trials])  # last dwell cut by the end
    # every planning glance ends before the arm first moves (the user waits for it)
    for tr in st.trials:
        if tr.info["planning_glance"]:
            f = tr.fixations_truth
            assert (f["reason"] == "planning").any()
            assert f.loc[f["reason"] == "planning", "start_s"].max() < tr.info["first_move_s"] + 1e-9
    # refixations on one object stay on it in the real scene (issue 9: the offset used to walk away)
    for tr in st.trials[:6]:
        gt, kp = tr.ground_truth, tr.keypoints
        for obj in ("end_effector", "fork_tip"):
            on = (gt["event"].isin(["fixation", "pursuit"]) & (gt["target"] == obj)).to_numpy()
            assert on.any()
            k = kp.name == obj
            kt, kxy = kp.timestamp_s[k], np.column_stack([kp.x_px[k], kp.y_px[k]])
            t = gt["timestamp_s"].to_numpy()[on]
            j = np.clip(np.searchsorted(kt, t), 0, len(kt) - 1)
            near = np.abs(kt[j] - t) < 0.02  # a keypoint frame within 20 ms (the object is visible)
            g = tr.camera.pixels_to_rays(np.column_stack([gt["true_x_px"], gt["true_y_px"]]).astype(float)[on][near])
            q = tr.camera.pixels_to_rays(kxy[j[near]])
            ang = np.degrees(np.arccos(np.clip(np.sum(g * q, axis=1), -1, 1)))
            # the hand is 8 cm wide, the fork's working end 5 cm long, 0.5-0.9 m away; was up to 15 deg (issue 9)
            assert np.nanmax(ang) < 6.0, (tr.info["trial_id"], obj, np.nanmax(ang))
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
