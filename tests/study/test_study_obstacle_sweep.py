"""Matched-cost comparison of obstacle conditions: Pareto fronts, budgets, design-seed choice."""

from __future__ import annotations

import pandas as pd
import pytest

from gazeassist.study.obstacle_sweep import (
    DEFAULT_GRID,
    choose_on_design_seeds,
    cost_and_harm,
    knockovers_at_cost,
    pareto_front,
    sweep_points,
)


def _points():
    return pd.DataFrame([
        {"condition": "fixed", "setting": {"margin_m": 0.02}, "safe_time_s": 10.0, "knockover_rate": 0.8},
        {"condition": "fixed", "setting": {"margin_m": 0.04}, "safe_time_s": 11.0, "knockover_rate": 0.5},
        {"condition": "fixed", "setting": {"margin_m": 0.06}, "safe_time_s": 12.0, "knockover_rate": 0.6},  # dominated
        {"condition": "fixed", "setting": {"margin_m": 0.08}, "safe_time_s": 14.0, "knockover_rate": 0.1},
        {"condition": "gaze", "setting": {"gamma": 1.05}, "safe_time_s": 10.5, "knockover_rate": 0.3},
    ])


def test_pareto_front_drops_dominated_settings():
    f = pareto_front(_points())
    fixed = f[f["condition"] == "fixed"]
    assert [s["margin_m"] for s in fixed["setting"]] == [0.02, 0.04, 0.08]


def test_matched_cost_and_design_choice():
    k = knockovers_at_cost(_points(), [10.6, 12.0])
    at = {(r.condition, r.budget_s): r.knockover_rate for r in k.itertuples()}
    assert at[("fixed", 10.6)] == 0.8 and at[("gaze", 10.6)] == 0.3 and at[("fixed", 12.0)] == 0.5
    assert choose_on_design_seeds(_points(), reference_time_s=10.0, slack=1.2) == {"fixed": {"margin_m": 0.04},
                                                                                   "gaze": {"gamma": 1.05}}


def test_sweep_runs_every_setting_and_scores_cost_and_harm():
    seen = []

    def run(cond, params):
        seen.append((cond, params.margin_m, params.gamma, params.distance_reference_m))
        return pd.DataFrame([
            {"condition": cond, "kind": "safe", "success": True, "completion_time_s": 10.0 + 10 * params.margin_m, "knockover": 0.0},
            {"condition": cond, "kind": "precarious", "success": True, "completion_time_s": 9.0, "knockover": 1.0},
            {"condition": cond, "kind": "precarious", "success": False, "completion_time_s": float("nan"), "knockover": 0.0},
        ])

    pts = sweep_points(run)
    assert len(pts) == sum(len(v) for v in DEFAULT_GRID.values()) == len(seen)
    assert set(pts["knockover_rate"]) == {0.5}
    fixed = pts[pts["condition"] == "fixed"]
    assert list(fixed["safe_time_s"].round(6)) == [10.2, 10.4, 10.6, 10.8]
    assert cost_and_harm(pd.DataFrame(columns=["condition", "kind", "success", "completion_time_s", "knockover"]),
                         "fixed")["n_precarious"] == 0


# ---------------------------------------------------------------------- the sweep's summary (constructed trials)
def _sweep_trials(design_best: str, report_best: str):
    """Trials of a 2-seed sweep: fixed at 2 and 6 cm margins on one design and one report seed,
    2 users; the knock-overs make ``design_best`` best on the design seed and ``report_best`` on the report one."""
    from gazeassist.study.obstacle_sweep import setting_name

    rows = []
    for sset, seed, best in (("design", 1, design_best), ("report", 2, report_best)):
        for cond, setting, time_s in (("none", "default", 20.0), ("fixed", setting_name({"margin_m": 0.02}), 10.0),
                                      ("fixed", setting_name({"margin_m": 0.06}), 11.0)):
            for u in ("user_0", "user_1"):
                ko = 0.0 if setting == best else 1.0
                rows.append(dict(seed_set=sset, master_seed=seed, setting=setting, condition=cond, kind="safe", user_id=u, trial_index=0,
                                 success=True, completion_time_s=time_s, knockover=0.0, collision_steps=0, obstacle_contact=0.0,
                                 min_clearance_m=0.05, path_length_m=0.5, disagreement_mean=0.1))
                rows.append(dict(rows[-1], kind="precarious", knockover=ko if cond != "none" else 1.0))
    return pd.DataFrame(rows)


def _summary(trials, slack=1.2):
    from gazeassist.study.obstacle_sweep import summarize_sweep

    grid = {"fixed": [{"margin_m": 0.02}, {"margin_m": 0.06}]}
    return summarize_sweep(trials, grid, slack=slack, budgets=(1.0, 1.2), seed=0, notes={}, wall_time_s=0.0)


def test_the_setting_is_chosen_on_the_design_seeds_and_reported_on_the_others():
    res = _summary(_sweep_trials(design_best="margin_m=0.06", report_best="margin_m=0.02"))
    assert res["chosen"] == {"fixed": {"margin_m": 0.06}}
    # held out: the chosen (6 cm) setting's report-seed result, not the report seed's best
    held = res["metrics"]["held_out"]["summary"]["fixed"]["precarious"]
    assert held["knockover_rate"] == 1.0 and held["n_trials"] == 2
    # the time reference is the fastest assisted setting (10 s), not no assistance (20 s):
    # with slack 1.05 the 11 s setting is unaffordable, so the fastest is taken
    assert res["metrics"]["reference_safe_time_s"] == {"design": 10.0, "report": 10.0}
    assert _summary(_sweep_trials(design_best="margin_m=0.06", report_best="margin_m=0.02"), slack=1.05)["chosen"] == \
        {"fixed": {"margin_m": 0.02}}


def test_points_fronts_and_matched_cost_of_the_sweep():
    res = _summary(_sweep_trials(design_best="margin_m=0.06", report_best="margin_m=0.02"))
    pts = res["points"]
    pooled = pts[(pts["seed"] == -1) & (pts["seed_set"] == "report")].set_index("setting")
    assert pooled.loc["margin_m=0.02", "knockover_rate"] == 0.0 and pooled.loc["margin_m=0.06", "knockover_rate"] == 1.0
    assert set(pts["seed"]) == {-1, 1, 2}
    front = res["pareto"]
    rep = front[(front["seed_set"] == "report") & (front["condition"] == "fixed")]
    assert list(rep["setting"]) == ["margin_m=0.02"]  # the 6 cm setting is slower and knocks over more: dominated
    m = res["matched_cost"]
    assert list(m["budget_ratio"]) == [1.0, 1.2] and list(m["knockover_rate"]) == [0.0, 0.0]


def test_overlapping_or_missing_seeds_are_errors():
    from gazeassist.base.errors import GazeassistError
    from gazeassist.study.obstacle_study import ObstacleStudyConfig
    from gazeassist.study.obstacle_sweep import run_obstacle_sweep

    with pytest.raises(GazeassistError, match="overlap"):
        run_obstacle_sweep(ObstacleStudyConfig(n_users=1), [1, 2], [2, 3])
    with pytest.raises(GazeassistError, match="at least one design seed"):
        run_obstacle_sweep(ObstacleStudyConfig(n_users=1), [], [3])


def test_cost_is_the_safe_time_over_trials_every_setting_finished():
    """A setting whose slowest user gave up must not look fast: the cost averages the common successes only."""
    t = _sweep_trials(design_best="margin_m=0.06", report_best="margin_m=0.02")
    slow = (t["seed_set"] == "report") & (t["user_id"] == "user_1") & (t["kind"] == "safe")
    t.loc[slow & (t["setting"] == "margin_m=0.06"), "completion_time_s"] = 30.0  # user 1 is slow here ...
    t.loc[slow & (t["setting"] == "margin_m=0.02"), ["success", "completion_time_s"]] = [False, float("nan")]  # ... gives up here
    pts = _summary(t)["points"]
    rep = pts[(pts["seed"] == -1) & (pts["seed_set"] == "report")].set_index("setting")
    # only user 0 finished in every arm: both settings' cost is user 0's time
    assert rep.loc["margin_m=0.02", "safe_time_s"] == 10.0 and rep.loc["margin_m=0.06", "safe_time_s"] == 11.0
    assert rep.loc["margin_m=0.02", "n_safe_common"] == 1 and rep.loc["margin_m=0.02", "safe_success_rate"] == 0.5
    assert rep.loc["margin_m=0.06", "safe_success_rate"] == 1.0
