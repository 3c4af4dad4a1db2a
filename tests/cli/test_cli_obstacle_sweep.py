"""``gazeassist obstacle sweep``: a real (tiny) sweep end to end, and bad seeds exit 2 before any work."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gazeassist.cli import main


def _run(args):
    with pytest.raises(SystemExit) as e:
        main(["obstacle", "sweep", *args])
    return e.value.code


@pytest.mark.slow
def test_a_tiny_sweep_writes_consistent_outputs(tmp_path):
    """1 user (+1 training user) per seed, the small grid, one design and one report seed: 24 real trials (~30 s)."""
    out = tmp_path / "sweep"
    code = _run(["-o", str(out), "--grid", "small", "--users", "1", "--train-users", "1", "--design-seeds", "5",
                 "--seeds", "6", "--workers", "1"])
    assert code in (0, None)
    for name in ("trials.csv", "points.csv", "pareto.csv", "matched_cost.csv", "cost_harm.png", "metrics.json", "manifest.json"):
        assert (out / name).is_file(), name
    trials = pd.read_csv(out / "trials.csv")
    # 2 seeds x 1 user x 1 trial x 2 kinds x (none + 4 settings)
    assert len(trials) == 20 and set(trials["seed_set"]) == {"design", "report"}
    assert {"hidden_margin_m", "start_clearance_m", "setting", "master_seed"} <= set(trials.columns)
    # paired: the hidden draws are the same in every setting of a user's trial and seed
    for _, g in trials.groupby(["master_seed", "user_id", "trial_index"]):
        assert g.loc[g["kind"] == "precarious", "hidden_margin_m"].nunique() == 1
        assert g["start_clearance_m"].nunique() == 1
    # the points are the trials, pooled per seed set
    pts = pd.read_csv(out / "points.csv")
    for r in pts[pts["seed"] == -1].itertuples():
        g = trials[(trials["seed_set"] == r.seed_set) & (trials["condition"] == r.condition) & (trials["setting"] == r.setting)]
        assert r.knockover_rate == pytest.approx(g.loc[g["kind"] == "precarious", "knockover"].mean())
    m = json.loads((out / "metrics.json").read_text())
    assert m["config"]["design_seeds"] == [5] and m["config"]["report_seeds"] == [6] and m["n_trials"] == 20
    small = m["config"]["grid_settings"]
    assert set(m["chosen"]) == {"fixed", "distance", "gaze"}
    assert all(m["chosen"][c] in small[c] for c in m["chosen"])
    # held out: the chosen settings' report-seed trials
    rep = trials[trials["seed_set"] == "report"]
    for cond, name in m["chosen_names"].items():
        g = rep[(rep["condition"] == cond) & (rep["setting"] == name) & (rep["kind"] == "precarious")]
        assert m["held_out"]["summary"][cond]["precarious"]["knockovers"] == int(g["knockover"].sum())
    mc = pd.read_csv(out / "matched_cost.csv")
    for _, g in mc.groupby("condition"):  # a larger budget never does worse
        k = g.sort_values("budget_s")["knockover_rate"].to_numpy()
        k = k[np.isfinite(k)]
        assert np.all(np.diff(k) <= 0)
    assert json.loads((out / "manifest.json").read_text())["command"] == "obstacle sweep"


@pytest.mark.parametrize(("args", "match"), [
    pytest.param(["--design-seeds", "1,x"], "--design-seeds takes comma-separated", id="not-integers"),
    pytest.param(["--design-seeds", "1", "--seeds", "1,2"], "must be fresh", id="overlap"),
    pytest.param(["--seeds", "2,2"], "repeats", id="repeat"),
])
def test_bad_seeds_exit_2_before_any_work(tmp_path, args, match, capsys):
    assert _run(["-o", str(tmp_path / "s"), *args]) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "s" / "trials.csv").exists()
