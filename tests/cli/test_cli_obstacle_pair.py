"""``gazeassist obstacle study --scene pair``: a two-box study end to end, its new columns, and its errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gazeassist.cli import main


def _run(*args):
    with pytest.raises(SystemExit) as e:
        main(["obstacle", *args])
    return e.value.code


@pytest.mark.slow
def test_a_short_two_box_study_writes_the_new_columns(tmp_path):
    """1 user (+1 training user), none / distance / gaze on the pair scene: 4 real trials (~20 s on an idle machine)."""
    out = tmp_path / "pair"
    code = _run("study", "--scene", "pair", "--users", "1", "--train-users", "1", "--conditions", "none,distance,gaze",
                "--workers", "1", "--seed", "5", "-o", str(out))
    assert code in (0, None)
    t = pd.read_csv(out / "trials.csv")
    assert len(t) == 3 and set(t["kind"]) == {"pair"}
    new = {"precarious_box", "precarious_side", "hidden_margin_m", "start_clearance_m", "start_clearance_safe_m",
           "min_clearance_safe_m", "time_near_safe_s", "beta_max_safe", "precarious_x_m", "safe_x_m"}
    assert new <= set(t.columns)
    # one scene per trial, the same in every condition (paired); the precarious box is the side's
    for col in ("precarious_box", "hidden_margin_m", "start_clearance_m", "start_clearance_safe_m", "safe_x_m"):
        assert t[col].nunique() == 1, col
    r = t.iloc[0]
    assert r["precarious_box"] == ("obstacle" if r["precarious_side"] == "-x" else "obstacle_2")
    assert np.sign(r["precarious_x_m"]) == (-1 if r["precarious_side"] == "-x" else 1) == -np.sign(r["safe_x_m"])
    assert r["hidden_margin_m"] > 0 and 0.1 < r["start_clearance_m"] < 0.2 and 0.1 < r["start_clearance_safe_m"] < 0.2
    # the per-step logs carry every box's r, beta and clearance; the gaze condition's r moves per box
    log = pd.read_csv(next((out / "concern").glob("*_gaze.csv")))
    for box in ("obstacle", "obstacle_2"):
        assert {f"r_{box}", f"beta_{box}", f"clearance_m_{box}"} <= set(log.columns)
    safe = "obstacle_2" if r["precarious_box"] == "obstacle" else "obstacle"
    g = t[t["condition"] == "gaze"].iloc[0]
    assert g["beta_max_safe"] == pytest.approx(log[f"beta_{safe}"].max())
    assert g["min_clearance_safe_m"] <= log[f"clearance_m_{safe}"].min() + 1e-9
    m = json.loads((out / "metrics.json").read_text())
    assert m["config"]["scene"] == "pair" and m["config"]["kinds"] == ["pair"]
    assert {"time_near_safe_s_mean", "beta_max_safe_mean"} <= set(m["conditions"]["gaze"]["pair"])
    assert "knockover_rate_pair" in m["tests"]["gaze_vs_distance"]


def test_pair_with_one_kind_is_an_error_before_any_work(tmp_path, capsys):
    assert _run("study", "--scene", "pair", "--obstacle", "safe", "-o", str(tmp_path / "s")) == 2
    assert "--scene pair" in capsys.readouterr().err
    assert not (tmp_path / "s" / "trials.csv").exists()


def test_scene_is_an_option_of_study_and_sweep(capsys):
    for cmd in ("study", "sweep"):
        assert _run(cmd, "--help") in (0, None)
        assert "--scene" in capsys.readouterr().out
