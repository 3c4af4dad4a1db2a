"""The task-state gaze generator: the thesis figures it must keep, and what sets it apart from ``glance``.

Two kinds of data: a scripted scene (no physics: a fork that moves from a start to the
goal with a planning pause and mode switches, three morsels, one right on the fork's path
and one far from it; many trials in a second or two), and a few real simulated trials.
"""

from __future__ import annotations

import warnings
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.sim.gaze_generators import DEFAULT_GAZE_GENERATOR, GAZE_GENERATORS, make_gaze_model
from gazeassist.sim.gaze_model import TOOL_TARGETS, GazeContext, GazeModel, GazeParams
from gazeassist.sim.gaze_taskstate import TaskStateGazeModel, TaskStateParams
from gazeassist.sim.user import UserParams

EYE = np.array([0.2, -1.0, 0.45])
GOAL = np.array([0.0, -0.45, 0.02])
START = np.array([0.25, -0.2, 0.25])
ON_PATH = START + 0.8 * (GOAL - START)  # on the fork's remaining way for most of the trial
ON_PATH[2] = 0.02
FAR = np.array([-0.12, -0.60, 0.02])


def drive(model, ctx, *, duration_s: float, planning_s: float):
    """Run a gaze model on ``ctx(t)`` every 0.08 s from 0 to ``duration_s`` s; its fixation records."""
    model.reset(ctx(0.0), planning_s=planning_s)
    t = 0.0
    while t < duration_s:
        t += 0.08
        model.advance(ctx(t))
    model.finish(t)
    return model.fixations


def scripted_trial(model, *, informativeness_goal="morsel_0", duration_s=9.0, planning_s=1.6,
                   switches=((4.0, 0.7), (6.5, 0.7))):
    """Drive a gaze model through a scripted trial; returns its fixation records."""
    def ctx(t):
        moving_t = max(0.0, t - planning_s)
        s = min(1.0, moving_t / (duration_s - planning_s - 0.5))
        tool = START + s * (GOAL + np.array([0, 0, 0.04]) - START)
        phase, resume = ("planning", planning_s) if t < planning_s else ("moving", None)
        mode = 0
        for k, (ts, dur) in enumerate(switches):
            if ts <= t < ts + dur:
                phase, resume = "still", ts + dur
            if t >= ts + dur:
                mode = (k + 1) % 2
        pts = {"end_effector": tool + np.array([0.0, 0.0, 0.12]), "fork_tip": tool,
               "morsel_0": GOAL, "morsel_1": ON_PATH, "morsel_2": FAR}
        return GazeContext(t, EYE, pts, phase, mode, informativeness_goal, resume_at_s=resume)

    return drive(model, ctx, duration_s=duration_s, planning_s=planning_s)


def morsel_glances(kind: str, n_trials: int, seed: int = 0, **ts_params):
    out = []
    for k in range(n_trials):
        rng = np.random.default_rng([seed, k])
        if kind == "glance":
            m = GazeModel(GazeParams(), rng)
        else:
            m = TaskStateGazeModel(GazeParams(), rng, taskstate=TaskStateParams(**ts_params))
        out.append(scripted_trial(m))
    return out


@pytest.fixture(scope="module")
def scripted():
    return {kind: morsel_glances(kind, 36) for kind in ("glance", "taskstate")}


def test_registry_names_the_generators_and_refuses_unknown_ones():
    assert DEFAULT_GAZE_GENERATOR == "taskstate" and set(GAZE_GENERATORS) == {"taskstate", "glance"}
    rng = np.random.default_rng(0)
    assert type(make_gaze_model(UserParams(gaze_generator="glance"), rng)) is GazeModel
    assert isinstance(make_gaze_model(UserParams(), rng), TaskStateGazeModel)
    with pytest.raises(GazeassistError, match="unknown gaze generator 'nope'"):
        make_gaze_model(UserParams(gaze_generator="nope"), rng)


def _counts(trials):
    c = Counter()
    for fx in trials:
        c.update(f.target for f in fx if f.target.startswith("morsel_"))
    return c


def test_distractor_glances_follow_the_fork_path_so_the_per_glance_ratio_is_not_one_number(scripted):
    """The constant model's update is one likelihood ratio for a glance at any non-goal
    morsel (every other morsel equally likely). Measured: under ``glance`` the morsel on
    the fork's path and the far one draw about equal shares (ratio ~1); under
    ``taskstate`` the on-path one draws clearly more, so P(goal)/P(that morsel) differs
    between the two non-goal morsels."""
    g, t = _counts(scripted["glance"]), _counts(scripted["taskstate"])
    ratio_glance = g["morsel_1"] / max(g["morsel_2"], 1)
    ratio_task = t["morsel_1"] / max(t["morsel_2"], 1)
    lr_task = (t["morsel_0"] / t["morsel_1"], t["morsel_0"] / max(t["morsel_2"], 1))
    print(f"on-path/far distractor glances: glance {ratio_glance:.2f}, taskstate {ratio_task:.2f}; "
          f"taskstate LR vs on-path {lr_task[0]:.1f}, vs far {lr_task[1]:.1f}")
    assert 0.6 < ratio_glance < 1.6
    assert ratio_task > 1.3
    assert lr_task[1] > 1.3 * lr_task[0]


def test_glances_away_return_to_what_they_looked_at_before(scripted):
    """Successive glances away are correlated (a return glance), not independent draws."""
    def same_share(trials):
        same = n = 0
        for fx in trials:
            away = [f.target for f in fx if f.target.startswith("morsel_")]
            for a, b in zip(away, away[1:]):
                n += 1
                same += a != "morsel_0" and a == b  # a distractor looked at again
        return same / max(n, 1)

    assert same_share(scripted["taskstate"]) > 2.0 * same_share(scripted["glance"])


def test_look_ahead_fixations_lead_the_movement_onset(scripted):
    """A look-ahead fixation starts some hundreds of ms before the stick moves again."""
    leads = []
    onsets = (1.6, 4.7, 7.2)
    for fx in scripted["taskstate"]:
        for f in fx:
            if f.reason == "lookahead":
                after = [o for o in onsets if o >= f.start_s]
                leads.append(after[0] - f.start_s)
    leads = np.array(leads)
    assert len(leads) > 30
    assert 0.05 <= leads.min() and leads.max() <= 0.9  # context times are 80 ms chunks
    assert 0.2 < np.median(leads) < 0.8


def test_informativeness_zero_makes_morsel_glances_say_nothing_about_the_goal():
    c0 = Counter()
    for k in range(30):
        m = TaskStateGazeModel(GazeParams(goal_informativeness=0.0), np.random.default_rng([3, k]))
        c0.update(f.target for f in scripted_trial(m) if f.target.startswith("morsel_"))
    shares = np.array([c0[f"morsel_{j}"] for j in range(3)], dtype=float)
    shares /= shares.sum()
    # no morsel stands out (the goal's share is not above the others' by more than noise)
    assert abs(shares[0] - 1 / 3) < 0.08 and shares.min() > 0.22, shares


def test_planning_glance_rate_is_the_thesis_one():
    """Planning glances in 76 % of trials (the per-user probability, drawn around it)."""
    n = 400
    hits = 0
    for k in range(n):
        m = TaskStateGazeModel(GazeParams(p_planning_glance=0.76), np.random.default_rng([9, k]))
        m.reset(GazeContext(0.0, EYE, {"end_effector": START, "fork_tip": START, "morsel_0": GOAL,
                                       "morsel_1": ON_PATH, "morsel_2": FAR}, "planning", resume_at_s=1.6), planning_s=1.6)
        hits += m.planning_glance
    assert abs(hits / n - 0.76) < 0.06


@pytest.fixture(scope="module")
def trials():
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.study.runner import StudyConfig, study_plan

    out = []
    for ui, user, tracker, ti, seed, _ in study_plan(StudyConfig(n_users=6, n_trials=1, seed=11)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(run_trial(TrialConfig(user=user, tracker=tracker, seed=seed)))
    return out


def test_simulated_trials_keep_the_thesis_figures(trials):
    """Tool share ~68 %, fixations 200-1200 ms, monitoring more in translation than rotation."""
    assert all(r.info["gaze_generator"] == "taskstate" and r.info["user"]["gaze_generator"] == "taskstate" for r in trials)
    shares, trans, rot, durs = [], [0, 0], [0, 0], []
    for r in trials:
        f = r.fixations_truth
        tool = f.target.isin(TOOL_TARGETS)
        shares.append(tool.mean())
        moving = f.phase == "moving"
        for acc, sel in ((trans, moving & (f["mode"] != 2)), (rot, moving & (f["mode"] == 2))):
            acc[0] += int((~tool & sel).sum())
            acc[1] += int(sel.sum())
        durs.extend((f.end_s - f.start_s).to_numpy()[:-1])  # the last one is cut by the trial's end
    print(f"tool share {np.mean(shares):.3f} ± {np.std(shares):.3f}; monitoring translation {trans[0] / trans[1]:.2f}, "
          f"rotation {rot[0] / max(rot[1], 1):.2f}")
    assert 0.63 < np.mean(shares) < 0.73
    assert min(durs) >= 0.2 - 1e-6 and max(durs) <= 1.2 + 1e-6
    assert trans[0] / trans[1] > rot[0] / max(rot[1], 1)


def test_goal_share_varies_widely_between_users(trials):
    goal_shares = [t.info["user"]["taskstate"]["goal_share"] for t in trials]
    assert max(goal_shares) - min(goal_shares) > 0.25
    assert all(0.25 <= g <= 0.9 for g in goal_shares)


def test_params_are_checked():
    with pytest.raises(ValueError, match="goal_share"):
        TaskStateParams(goal_share=1.5)
    with pytest.raises(ValueError, match="lookahead_lead_s"):
        TaskStateParams(lookahead_lead_s=(0.8, 0.3))


# ---------------------------------------------------------------------------- honesty checks
def _morsel_glance_vs_stick(result, step_s: float = 0.25):
    """Per step: did a morsel glance start (gaze evidence arrives), and was the stick moving."""
    f, js = result.fixations_truth, result.joystick
    t = js.timestamp_s
    moving = (np.abs(js.axis_0) + np.abs(js.axis_1)) > 0
    starts = f.start_s[f.target.str.startswith("morsel_")].to_numpy()
    edges = np.arange(0.0, t[-1], step_s)
    glance = np.array([np.any((starts >= a) & (starts < a + step_s)) for a in edges], dtype=int)
    stick = moving[np.minimum(np.searchsorted(t, edges), len(t) - 1)].astype(int)
    return glance, stick


def _glances_and_sticks(results):
    g, s = zip(*(_morsel_glance_vs_stick(r) for r in results))
    return np.concatenate(g), np.concatenate(s)


@pytest.fixture(scope="module")
def glance_trials():
    """The same users and trial seeds as ``trials``, with the glance generator."""
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.study.runner import StudyConfig, study_plan

    out = []
    for ui, user, tracker, ti, seed, _ in study_plan(StudyConfig(n_users=6, n_trials=1, seed=11)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(run_trial(TrialConfig(user=replace(user, gaze_generator="glance"), tracker=tracker, seed=seed)))
    return out


def test_gaze_evidence_depends_on_the_joystick(trials, glance_trials):
    """Fusion assumes gaze and joystick independent given the goal. Measured per 0.25 s step:
    the mutual information between "a morsel glance starts" (gaze evidence arrives) and
    "the stick is moving", and the glance rates with the stick idle vs moving. Under
    ``taskstate`` glances bunch while the stick is idle (pauses, mode switches, look-ahead);
    under ``glance`` the chain's rate does not depend on the stick."""
    from sklearn.metrics import mutual_info_score

    out = {}
    for name, res in (("taskstate", trials), ("glance", glance_trials)):
        g, s = _glances_and_sticks(res)
        out[name] = (mutual_info_score(g, s), g[s == 0].mean() / max(g[s == 1].mean(), 1e-9), len(g))
    print({k: f"MI {v[0]:.4f} nats, idle/moving glance rate {v[1]:.2f}, n {v[2]}" for k, v in out.items()})
    assert out["taskstate"][1] > 1.6
    assert out["taskstate"][0] > 3.0 * out["glance"][0]


def _truth_gaze_goal_trials(results):
    """GazeGoalTrials with the simulator's own fixations and labels (no detection or labeling noise)."""
    from gazeassist.base.types import Fixations
    from gazeassist.intent.gaze_features import GazeGoalTrial

    out = []
    for r in results:
        f = r.fixations_truth
        lab = f.target.to_numpy(dtype=object)
        extra = {"label": lab, **{f"p_{k}": (lab == k).astype(float) for k in r.info["keypoint_names"]}}
        fx = Fixations(f.start_s.to_numpy(float), f.end_s.to_numpy(float), np.zeros(len(f)), np.zeros(len(f)), extra)
        out.append(GazeGoalTrial(fx, r.goals, r.info["goal"], [(c["t_s"], c["goal"]) for c in r.info["goal_changes"]],
                                 duration_s=r.info["duration_s"], trial_id=r.info["trial_id"],
                                 user_id=r.info["user"]["user_id"]))
    return out


@pytest.mark.xfail(strict=True, reason="measured finding (issue 19): on 6 taskstate users (truth labels) the "
                   "grouped cross-validation picks a 1-state HMM, and not because of the selection rule: the lowest "
                   "held-out loss itself is at 1 state (here 0.22 nats vs 0.29-0.35 for 2-4 states; on 16 design users "
                   "too), while on 8 glance users it picks 4 states on one seed of two; "
                   "the taskstate process's sequential structure (returns, look-ahead) is not what this HMM's hidden "
                   "states capture")
def test_hmm_cross_validation_does_not_pick_one_state(trials):
    from gazeassist.intent.gaze_hmm import HMMGazeGoalModel

    h = HMMGazeGoalModel().fit(_truth_gaze_goal_trials(trials))
    print("HMM CV losses by states:", {k: round(v, 3) for k, v in h.cv_scores_.items()}, "chosen", h.n_states_)
    assert h.n_states_ > 1
