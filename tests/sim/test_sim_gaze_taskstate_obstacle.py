"""Obstacle glances of the task-state generator (issue 19): worried users look at a
precarious box near the fork's path, graded by their worry, and nothing else changes.

A scripted scene (no physics, many trials in seconds): the fork moves from a start to the
goal past a box 5 cm beside the straight way; the context's arm clearance is the fork's
distance to the box's surface. Users are drawn as the obstacle study draws them (worry
weight U(0.8, 2.5) within a clearance U(0.10, 0.18) m).
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import spearmanr

from gazeassist.sim.gaze_model import GazeContext, GazeParams
from gazeassist.sim.gaze_taskstate import TaskStateGazeModel, TaskStateParams, sample_taskstate_params

sys.path.insert(0, str(Path(__file__).parent))
from test_sim_gaze_taskstate import EYE, FAR, GOAL, ON_PATH, START, drive, scripted_trial  # noqa: E402

#: The box: beside the straight way from START to GOAL (5 cm off it, in the plane), 6 cm wide.
_MID = START + 0.5 * (GOAL - START)
_SIDE = np.array([GOAL[1] - START[1], -(GOAL[0] - START[0]), 0.0])
BOX = np.array([*(_MID[:2] + 0.05 * _SIDE[:2] / np.linalg.norm(_SIDE[:2])), 0.07])
HALF_M = 0.03


def scripted_pose(t: float, duration_s: float, planning_s: float):
    """The scripted trial's fork tip at ``t`` (s), its phase and resume time, and the tool and morsel keypoints."""
    s = min(1.0, max(0.0, t - planning_s) / (duration_s - planning_s - 0.5))
    tool = START + s * (GOAL + np.array([0, 0, 0.04]) - START)
    phase, resume = ("planning", planning_s) if t < planning_s else ("moving", None)
    pts = {"end_effector": tool + np.array([0.0, 0.0, 0.12]), "fork_tip": tool, "morsel_0": GOAL,
           "morsel_1": ON_PATH, "morsel_2": FAR}
    return tool, phase, resume, pts


def obstacle_trial(model, *, precarious: bool, duration_s: float = 9.0, planning_s: float = 1.6):
    """The scripted trial of ``test_sim_gaze_taskstate`` with the box in the scene."""
    def ctx(t):
        tool, phase, resume, pts = scripted_pose(t, duration_s, planning_s)
        pts["obstacle"] = BOX
        clearance = max(float(np.linalg.norm(tool - BOX)) - HALF_M, 0.0)
        return GazeContext(t, EYE, pts, phase, 0, "morsel_0", obstacle_precarious=precarious,
                           obstacle_clearance_m=clearance, resume_at_s=resume)

    return drive(model, ctx, duration_s=duration_s, planning_s=planning_s)


def study_like_user(k: int, *, link: float = 1.0) -> tuple[GazeParams, TaskStateParams]:
    rng = np.random.default_rng([41, k])
    gaze = GazeParams(obstacle_worry_weight=float(rng.uniform(0.8, 2.5)),
                      obstacle_worry_clearance_m=float(rng.uniform(0.10, 0.18)), obstacle_kind_link=link)
    return gaze, sample_taskstate_params(rng)


def obstacle_shares(n_users: int = 8, n_seeds: int = 6, *, link: float = 1.0, gaze_edit=None) -> dict:
    """Per kind: (n_users,) share of fixations on the box, and the users' worry weights."""
    out = {"worry": []}
    for k in range(n_users):
        gaze, ts = study_like_user(k, link=link)
        if gaze_edit is not None:
            gaze = gaze_edit(gaze)
        out["worry"].append(gaze.obstacle_worry_weight)
        for kind in ("precarious", "safe"):
            on = n = 0
            for s in range(n_seeds):
                m = TaskStateGazeModel(gaze, np.random.default_rng([k, s]), taskstate=ts)
                fx = obstacle_trial(m, precarious=kind == "precarious")
                on += sum(f.target == "obstacle" for f in fx)
                n += len(fx)
            out.setdefault(kind, []).append(on / n)
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def linked():
    return obstacle_shares()


def test_worried_users_look_at_a_precarious_box_more_than_at_a_safe_one(linked):
    pre, safe = linked["precarious"], linked["safe"]
    print(f"share of fixations on the box: precarious {pre.mean():.3f} (per user {np.round(pre, 3)}), "
          f"safe {safe.mean():.3f}")
    assert (pre > safe).all()
    assert pre.mean() > 3 * safe.mean()
    # the safe box still draws the odd casual look (not zero by construction) ...
    assert safe.mean() > 0
    # ... and the precarious one is looked at, not stared at: no all-or-nothing constants
    assert 0.05 < pre.min() and pre.max() < 0.4


def test_how_much_a_user_looks_follows_their_worry_weight(linked):
    """Graded by the user's parameters: the precarious share rises with the worry weight and differs between users."""
    rho = spearmanr(linked["worry"], linked["precarious"]).statistic
    pre = linked["precarious"]
    assert rho > 0.5, rho
    assert pre.max() > 1.5 * pre.min()


def test_looks_start_during_planning_before_the_hand_passes_the_box():
    """Worried users look at the box before the fork is closest to it (a look-ahead to the landmark)."""
    first = []
    for k in range(8):
        gaze, ts = study_like_user(k)
        for s in range(4):
            fx = obstacle_trial(TaskStateGazeModel(gaze, np.random.default_rng([k, s]), taskstate=ts), precarious=True)
            t = [f.start_s for f in fx if f.target == "obstacle"]
            if t:
                first.append(t[0])
    # the fork is closest to the box half way along its way (1.6 s + 0.5 x 6.9 s = 5.05 s)
    assert len(first) >= 24 and np.median(first) < 5.05
    assert np.mean(np.array(first) < 1.6) > 0.2  # some during the planning pause


def test_unrelated_gaze_looks_at_either_kind_alike():
    """The honesty control (kind link 0): closeness alone draws looks, the kind does not."""
    u = obstacle_shares(n_users=6, n_seeds=6, link=0.0)
    assert u["precarious"].mean() > 0.05
    assert abs(u["precarious"].mean() - u["safe"].mean()) < 0.3 * u["precarious"].mean()


def test_users_who_never_look_do_not_look():
    never = obstacle_shares(n_users=4, n_seeds=4, gaze_edit=lambda g: replace(g, obstacle_worry_weight=0.0, obstacle_weight=0.0))
    assert never["precarious"].sum() == 0 and never["safe"].sum() == 0


def _fingerprint(fixations) -> str:
    h = hashlib.sha256()
    for f in fixations:
        h.update(f"{f.target},{f.reason},{f.start_s:.6f},{f.planned_end_s:.6f};".encode())
    return h.hexdigest()


def test_without_an_obstacle_the_fixations_are_the_same_as_before_obstacle_glances_existed():
    """Same seed, same fixation sequence: the goal-glance behaviour the goal study runs on is unchanged.

    The digest was taken from the generator before obstacle glances were added (commit
    a90c7e6): 8 users (sampled task-state parameters) through the scripted scene.
    """
    h = hashlib.sha256()
    for k in range(8):
        m = TaskStateGazeModel(GazeParams(), np.random.default_rng([7, k]),
                               taskstate=sample_taskstate_params(np.random.default_rng([8, k])))
        for f in scripted_trial(m):
            h.update(f"{f.target},{f.reason},{f.start_s:.6f},{f.planned_end_s:.6f};".encode())
    assert h.hexdigest() == "d60015ce3822d3394e3cc496cda897588c702e27eac1fbccd19fca7a79aae40b"


def test_a_simulated_trial_without_an_obstacle_is_unchanged():
    """The same, through a whole simulated trial of the default scene (digest from commit a90c7e6)."""
    from gazeassist.sim.eyetracker import sample_tracker
    from gazeassist.sim.scenario import load_scenario
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.sim.user import sample_user

    rng = np.random.default_rng(3)
    user, tracker = sample_user(rng, "u0"), sample_tracker(rng)
    res = run_trial(TrialConfig(user=user, tracker=tracker, seed=11, scenario=load_scenario("default"), trial_id="x"))
    h = hashlib.sha256()
    for r in res.fixations_truth.itertuples():
        h.update(f"{r.target},{r.reason},{r.start_s:.6f};".encode())
    assert len(res.fixations_truth) == 32
    assert h.hexdigest() == "298abb7f413d9d3e2eb1c15bf90be1db3d6eec78f2a877aadc6b1dea8dc0b019"


def test_obstacle_glance_params_are_checked():
    for name in ("obstacle_plan_half", "obstacle_check_half", "obstacle_falloff_m"):
        with pytest.raises(ValueError, match=name):
            TaskStateParams(**{name: 0.0})
    with pytest.raises(ValueError, match="obstacle_dwell_gain"):
        TaskStateParams(obstacle_dwell_gain=-1.0)
