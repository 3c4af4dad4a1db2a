"""The obstacle study's two-box scene (issue 19): a safe and a precarious box both beside the fork's path.

The draws are per (user, trial), the same in every condition (paired) and they leave the
single-box scene's draws unchanged; the scene puts one box on each side of the fork's start,
which one is precarious drawn per trial; the sweep scores cost (the pair trials' time) and
harm (the precarious box's knock-overs) from the same trials.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.sim.world import EatingWorld
from gazeassist.study.obstacle_study import (PAIR_EDGE_RANGE_M, PAIR_HEIGHT_RANGE_M, ObstacleStudyConfig, hidden_draws,
                                             study_tasks, trial_scenario)
from gazeassist.study.obstacle_sweep import cost_and_harm, points_table


def _pair_cfg(**kw):
    return ObstacleStudyConfig(scene="pair", seed=7, n_users=4, n_trials=2, **kw)


def test_the_pair_option_leaves_the_single_scenes_draws_as_they_were():
    single, pair = ObstacleStudyConfig(seed=7), _pair_cfg()
    for u in range(4):
        a, b = hidden_draws(single, u, 0), hidden_draws(pair, u, 0)
        assert a["hidden_margin_m"] == b["hidden_margin_m"]
        assert "pair_edges_m" not in a and "pair_edges_m" in b


def test_pair_draws_vary_per_trial_and_are_the_same_in_every_condition():
    cfg = _pair_cfg(conditions=("none", "fixed", "distance", "gaze"))
    tasks = study_tasks(cfg, [(c, "", cfg.params) for c in cfg.conditions])
    assert {t["kind"] for t in tasks} == {"pair"} and len(tasks) == 4 * 2 * 4
    keys = ("hidden_margin_m", "pair_edges_m", "precarious_side", "pair_heights_m")
    per_trial = {}
    for t in tasks:
        per_trial.setdefault((t["user"].user_id, t["trial_index"]), set()).add(tuple(str(t[k]) for k in keys))
    assert all(len(v) == 1 for v in per_trial.values())  # paired across conditions
    draws = [hidden_draws(cfg, u, ti) for u in range(20) for ti in range(2)]
    sides = [d["precarious_side"] for d in draws]
    assert 10 <= sides.count("-x") <= 30  # a fair coin, both sides occur
    edges = np.array([d["pair_edges_m"] for d in draws])
    assert edges.min() >= PAIR_EDGE_RANGE_M[0] and edges.max() <= PAIR_EDGE_RANGE_M[1] and edges.std() > 0.01
    heights = np.array([d["pair_heights_m"] for d in draws])
    assert heights.min() >= PAIR_HEIGHT_RANGE_M[0] and heights.max() <= PAIR_HEIGHT_RANGE_M[1]


def test_the_scene_has_a_safe_and_a_precarious_box_beside_the_forks_start():
    cfg = _pair_cfg()
    starts = []
    for u in range(6):
        d = hidden_draws(cfg, u, 0)
        sc = trial_scenario({"scenario": cfg.scenario, "kind": "pair", **d})
        boxes = {b.name: b for b in sc.obstacles}
        assert sorted(b.kind for b in boxes.values()) == ["precarious", "safe"]
        prec = "obstacle" if d["precarious_side"] == "-x" else "obstacle_2"
        assert boxes[prec].kind == "precarious" and boxes[prec].hidden_margin_m == pytest.approx(d["hidden_margin_m"])
        # one box on each side of the fork's start (x = 0), inner edges as drawn, standing on the table
        a, b = boxes["obstacle"], boxes["obstacle_2"]
        assert a.center_m[0] + a.size_m[0] / 2 == pytest.approx(-d["pair_edges_m"][0])
        assert b.center_m[0] - b.size_m[0] / 2 == pytest.approx(d["pair_edges_m"][1])
        assert a.center_m[2] - a.size_m[2] / 2 == pytest.approx(b.center_m[2] - b.size_m[2] / 2)
        w = EatingWorld(sc, seed=1)
        starts += list(w.obstacle_clearances().values())
        assert not w.knocked_over
    # both near the path: every start within 20 cm of each box, some outside the 15 cm reference
    assert max(starts) < 0.20 and min(starts) > 0.10 and any(s > 0.15 for s in starts)


def test_the_pair_scene_holds_both_kinds_in_every_trial():
    with pytest.raises(GazeassistError, match="scene"):
        ObstacleStudyConfig(scene="trio")
    assert _pair_cfg().kinds == ("pair",)


def test_sweep_cost_and_harm_of_pair_trials():
    rows = []
    for i, (ok, t, k) in enumerate([(True, 10.0, 0.0), (True, 12.0, 1.0), (False, np.nan, 1.0), (True, 11.0, 0.0)]):
        rows.append({"condition": "gaze", "kind": "pair", "success": ok, "completion_time_s": t, "knockover": k})
    ch = cost_and_harm(pd.DataFrame(rows), "gaze")
    assert ch["safe_time_s"] == pytest.approx(11.0)  # the successful pair trials' time
    assert ch["knockover_rate"] == pytest.approx(0.5) and ch["n_precarious"] == 4


def test_points_use_only_pair_trials_every_setting_finished():
    rows = []
    for cond, setting, times in (("none", "default", (20.0, 22.0)), ("gaze", "gamma=1.05", (10.0, np.nan))):
        for u, t in enumerate(times):
            rows.append({"seed_set": "report", "master_seed": 1, "user_id": f"u{u}", "trial_index": 0, "condition": cond,
                         "setting": setting, "kind": "pair", "success": bool(np.isfinite(t)), "completion_time_s": t,
                         "knockover": float(u)})
    pts = points_table(pd.DataFrame(rows), {"gaze": [{"gamma": 1.05}]})
    pooled = pts[pts["seed"] == -1].set_index("condition")
    # user u1 failed under gaze: the cost is over u0 only, in both arms
    assert pooled.loc["none", "safe_time_s"] == pytest.approx(20.0) and pooled.loc["gaze", "safe_time_s"] == pytest.approx(10.0)
    assert pooled.loc["gaze", "knockover_rate"] == pytest.approx(0.5) and pooled.loc["gaze", "n_safe_common"] == 1
